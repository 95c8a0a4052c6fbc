"""Sensors and state estimation: what a real AGV measures, and the controller's state
from it (docs/estimation.md)."""

from .estimator import (
    Estimator,
    EstimatorDesign,
    EstimatorFaults,
    EstimatorTuning,
    design_estimator,
)
from .sensors import FixTiming, Measurements, Sensors, parse_fix_timing, parse_sensors

__all__ = [
    "Sensors",
    "FixTiming",
    "parse_sensors",
    "parse_fix_timing",
    "Measurements",
    "Estimator",
    "EstimatorFaults",
    "EstimatorDesign",
    "EstimatorTuning",
    "design_estimator",
]
