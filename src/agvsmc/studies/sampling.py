"""Sampling study: the paper's continuous-time law evaluated once per sample against the
discrete-time design, at 100 Hz to 10 kHz."""

from __future__ import annotations

import math
from typing import Any

from ..paths.trajectories import make_trajectory
from ..sim.simulate import run_montecarlo
from ..validation import Interval
from .base import Option, StudyResult, register_experiment
from .paper import PAPER_GAINS, PAPER_REFERENCES, paper_laws
from .verdicts import sampling_verdict

__all__ = ["sampling", "SAMPLING_RATES", "DESIGN_RATES", "STEADY_DURATION"]

SAMPLING_RATES = (100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10_000.0)
#: Rates of the design comparison on every paper reference.
DESIGN_RATES = (100.0, 1000.0)
#: Length of the run whose final error measures the line's steady state, s.
STEADY_DURATION = 40.0
_MODES = ("continuous", "discrete")


def _nominal(ref, **options) -> dict:
    """The metrics of one nominal run, from the compiled batch engine (the single-run
    simulator's numbers to rounding, a test checks it; two orders of magnitude faster at
    10 kHz)."""
    run = run_montecarlo(ref, runs=1, gains=PAPER_GAINS, **options)
    return {name: float(v[0]) for name, v in run.metrics.items()}


def _row(m: dict, rate: float) -> dict:
    return {
        "rate_hz": rate,
        "late_error": m["position_error_late_max"],
        "chattering": 0.5 * (m["chattering_left"] + m["chattering_right"]),
        "peak_voltage": m["peak_voltage"],
        "saturation_time": m["saturation_time_left"] + m["saturation_time_right"],
        "final_error": m["position_error_final"],
    }


def _on_reference(ref) -> tuple[float, float, float]:
    """The pose on the path at ``t = 0``, facing along it."""
    xd, yd = ref.derivatives(0.0)
    return (xd[0], yd[0], math.atan2(yd[1], xd[1]))


@register_experiment(
    "sampling",
    "Sampling study: late error and chattering against the controller rate",
    duration=Option(
        20.0,
        Interval(10.0, 600.0, low_open=False, high_open=False),
        "run length, s (late error over its second half)",
    ),
)
def sampling(*, duration: float = 20.0) -> StudyResult:
    """The sine (Eq 54) tracked at 100 Hz - 10 kHz by both designs and three laws, and the
    designs compared on every paper reference.

    Parameters
    ----------
    duration : float
        Run length, s.

    Returns
    -------
    StudyResult
        ``modes``: per mode, law and rate the late error (max position error over the
        second half, m), chattering index (V/s, mean of both wheels), peak voltage (V),
        time in saturation (s) and final error (m). ``designs``: the improved law's late
        error per reference, rate and mode from rest at the origin, the line's also from
        rest on the reference, and its error after a 40 s run (steady state).
        ``verdict``: :func:`~.verdicts.sampling_verdict`.
    """
    ref = make_trajectory("sine")
    table: dict[str, Any] = {}
    for mode in _MODES:
        table[mode] = {}
        for law in paper_laws():
            table[mode][law.name] = [
                _row(_nominal(ref, law=law, rate_hz=rate, duration=duration, controller=mode), rate)
                for rate in SAMPLING_RATES
            ]
    designs: dict[str, Any] = {"from_origin": {}, "line_on_reference": {}, "line_steady": {}}
    for name in PAPER_REFERENCES:
        path = make_trajectory(name)
        designs["from_origin"][name] = {
            mode: {
                f"{rate:g}": (
                    table[mode]["improved"][SAMPLING_RATES.index(rate)]["late_error"]
                    if name == "sine"
                    else _nominal(path, rate_hz=rate, duration=duration, controller=mode)[
                        "position_error_late_max"
                    ]
                )
                for rate in DESIGN_RATES
            }
            for mode in _MODES
        }
    line = make_trajectory("line")
    pose = _on_reference(line)
    designs["line_pose"] = list(pose)
    for mode in _MODES:
        designs["line_on_reference"][mode] = {
            f"{rate:g}": _nominal(line, rate_hz=rate, duration=duration, controller=mode, x0=pose)[
                "position_error_late_max"
            ]
            for rate in DESIGN_RATES
        }
        designs["line_steady"][mode] = _nominal(
            line, rate_hz=1000.0, duration=STEADY_DURATION, controller=mode
        )["position_error_final"]
    metrics = {
        "reference": "sine",
        "duration": duration,
        "rates_hz": list(SAMPLING_RATES),
        "modes": table,
        "designs": designs,
        "steady_duration": STEADY_DURATION,
    }
    metrics["verdict"] = sampling_verdict(metrics)
    return StudyResult("sampling", metrics, {"table": table})
