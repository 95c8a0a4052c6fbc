"""Sensing: what the controller achieves from sensor readings through the state
estimator, against the exact state (docs/estimation.md)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..laws.improved import ImprovedLaw
from ..paths.trajectories import make_trajectory
from ..plant.vehicle import PHYSICAL
from ..sensing.estimator import EstimatorTuning
from ..sensing.sensors import Sensors
from ..sim.config import Disturbance, Uncertainty
from ..sim.results import LOST_TRACKING
from ..sim.simulate import run_montecarlo
from ..validation import Interval
from .base import Option, StudyResult, register_experiment
from .verdicts import sensing_verdict

__all__ = ["sensing", "SENSOR_SETS", "FIX_RATES", "FIX_NOISES", "CALIBRATED"]

#: The sensor sets of the nominal comparison, by label.
SENSOR_SETS = {
    "exact state": Sensors(),
    "encoders": Sensors(exact=False),
    "encoders + gyro": Sensors(exact=False, gyro=True),
    "encoders + gyro + fixes": Sensors.default(),
}
#: Fix rates (Hz) and fix position noises (m, the heading noise scaled alike) of the sweeps.
FIX_RATES = (5.0, 10.0, 20.0, 50.0, 100.0)
FIX_NOISES = (0.002, 0.005, 0.01, 0.02, 0.05)
#: Relative errors of the realistic case: r and l calibrated to +-2 %, the rest +-20 %.
CALIBRATED = {p: (0.02 if p in ("r", "l") else 0.2) for p in PHYSICAL}
_METHODS = {"on": EstimatorTuning(), "off": EstimatorTuning(method="raw")}


def _case(res) -> dict:
    """Medians of the late RMS and late max errors, failures and chattering."""
    m = res.metrics
    ok = ~res.diverged

    def med(values):
        v = np.asarray(values)[ok]
        v = v[np.isfinite(v)]
        return float(np.median(v)) if v.size else None

    def top(values):
        v = np.asarray(values)[ok]
        v = v[np.isfinite(v)]
        return float(np.max(v)) if v.size else None

    return {
        "late_rms": med(m["position_error_late_rms"]),
        "late_error": med(m["position_error_late_max"]),
        "late_error_max": top(m["position_error_late_max"]),
        "failures": int(np.count_nonzero(res.failed)),
        "diverged": int(np.count_nonzero(res.diverged)),
        "chattering": med(0.5 * (m["chattering_left"] + m["chattering_right"])),
    }


@register_experiment(
    "sensing",
    "Sensing: sensor readings through the state estimator, against the exact state",
    runs=Option(
        1000,
        Interval(10, 1e6, low_open=False, high_open=False),
        "vehicles of the realistic case (the sweeps use a tenth)",
        integer=True,
    ),
    seed=Option(0, Interval(0, 2**31, low_open=False), "random seed", integer=True),
)
def sensing(*, runs: int = 1000, seed: int = 0) -> StudyResult:
    """The sine (Eq 54), 20 s, improved law, robust discrete design, from rest at the
    origin (a known start pose).

    Parameters
    ----------
    runs : int
        Vehicles of the realistic case.
    seed : int
        Seed of the draws (parameters and sensor noise).

    Returns
    -------
    StudyResult
        ``nominal``: per sensor set and rate (1 kHz, 100 Hz) the nominal vehicle's late
        RMS and max errors and chattering, estimator on and off (``raw``: dead reckoning
        and finite differences); ``realistic``: ``runs`` vehicles with r and l within
        +-2 %, the rest +-20 %, a 0.1 N m load, the default sensors, estimator on and off,
        and the exact state for reference; ``fix_rate``, ``fix_noise``: the realistic
        case's medians against the fix rate and the fix noise, estimator on and off;
        ``verdict``: :func:`~.verdicts.sensing_verdict`.
    """
    ref = make_trajectory("sine")
    base: dict[str, Any] = dict(law=ImprovedLaw(), duration=20.0, controller="discrete")
    metrics: dict[str, Any] = {
        "reference": "sine",
        "duration": 20.0,
        "runs": int(runs),
        "seed": int(seed),
        "lost_tracking": LOST_TRACKING,
        "uncertainty": CALIBRATED,
        "load_torque": 0.1,
        "default_sensors": Sensors.default().describe(),
    }
    nominal: dict[str, Any] = {}
    for label, sensors in SENSOR_SETS.items():
        for rate in (1000.0, 100.0):
            row: dict[str, Any] = {}
            for method, tuning in _METHODS.items():
                if sensors.exact and method == "off":
                    continue
                res = run_montecarlo(
                    ref, runs=1, rate_hz=rate, sensors=sensors, estimator=tuning, seed=seed, **base
                )
                row[method] = _case(res)
            nominal[f"{label} @ {rate:g} Hz"] = {"sensors": label, "rate_hz": rate, **row}
    metrics["nominal"] = nominal
    unc = Uncertainty(CALIBRATED)
    load = Disturbance("constant", 0.1)
    realistic: dict[str, Any] = {}
    for label, sensors, tuning in (
        ("exact state", Sensors(), EstimatorTuning()),
        ("estimator on", Sensors.default(), _METHODS["on"]),
        ("estimator off", Sensors.default(), _METHODS["off"]),
    ):
        res = run_montecarlo(
            ref,
            runs=runs,
            uncertainty=unc,
            disturbance=load,
            seed=seed,
            sensors=sensors,
            estimator=tuning,
            **base,
        )
        realistic[label] = _case(res)
    metrics["realistic"] = realistic
    few = max(10, runs // 10)
    default = Sensors.default()
    for key, values in (("fix_rate", FIX_RATES), ("fix_noise", FIX_NOISES)):
        rows = []
        for value in values:
            if key == "fix_rate":
                sensors = replace(default, pose_rate=value)
            else:
                sensors = replace(
                    default,
                    pose_position_noise=value,
                    pose_heading_noise=default.pose_heading_noise
                    * value
                    / default.pose_position_noise,
                )
            row = {key: value}
            for method, tuning in _METHODS.items():
                res = run_montecarlo(
                    ref,
                    runs=few,
                    uncertainty=unc,
                    disturbance=load,
                    seed=seed,
                    sensors=sensors,
                    estimator=tuning,
                    **base,
                )
                row[method] = _case(res)
            rows.append(row)
        metrics[key] = {"runs": few, "rows": rows}
    metrics["verdict"] = sensing_verdict(metrics, fix_noise=default.pose_position_noise)
    return StudyResult("sensing", metrics)
