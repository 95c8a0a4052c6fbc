"""Simulation: the configuration of a run (:mod:`.config`), the closed loop written once
(:mod:`.loop`), its metrics (:mod:`.metrics`), running one vehicle or a batch
(:mod:`.engine`, :mod:`.simulate`), the result (:mod:`.results`), and the records' text
forms of the command line (:mod:`.specs`)."""

from .config import MAX_RUNS, MAX_SAMPLES, Disturbance, Noise, RunConfig, Uncertainty
from .configfile import ConfigFileError, load_config, load_output
from .engine import DivergenceError, batch_engine_ready, run_single, run_vehicles
from .loop import SERIES, LoopSpec, VehicleRun, loop_for
from .metrics import METRIC_NAMES
from .results import COLUMNS, LOST_TRACKING, EnsembleResult, RunResult, SimulationResult
from .specs import parse_disturbance, parse_noise
from .simulate import Vehicles, draw_vehicles, montecarlo, run_batch, run_montecarlo, simulate

__all__ = [
    "ConfigFileError",
    "load_config",
    "load_output",
    "MAX_RUNS",
    "MAX_SAMPLES",
    "Disturbance",
    "Noise",
    "RunConfig",
    "Uncertainty",
    "parse_disturbance",
    "parse_noise",
    "DivergenceError",
    "batch_engine_ready",
    "run_single",
    "run_vehicles",
    "SERIES",
    "LoopSpec",
    "VehicleRun",
    "loop_for",
    "METRIC_NAMES",
    "COLUMNS",
    "LOST_TRACKING",
    "SimulationResult",
    "RunResult",
    "EnsembleResult",
    "montecarlo",
    "run_batch",
    "run_montecarlo",
    "simulate",
    "draw_vehicles",
    "Vehicles",
]
