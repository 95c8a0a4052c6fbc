"""Fig 5: speed and attitude responses of the inner loop under Eq 34, 35, 36."""

from __future__ import annotations

import math
from typing import Any

from ..paths.base import Setpoint
from ..sim.simulate import simulate
from ..validation import Interval
from .base import Option, StudyResult, register_experiment
from .paper import PAPER_GAINS, paper_laws
from .verdicts import fig5_verdict

__all__ = ["fig5"]


@register_experiment(
    "fig5",
    "Fig 5: speed and attitude responses under the three laws (inner loop)",
    v_d=Option(1.0, Interval(-5.0, 5.0, low_open=False, high_open=False), "target speed, m/s"),
    theta_d=Option(1.0, Interval(-math.pi, math.pi, high_open=False), "target heading, rad"),
    rate=Option(
        10_000.0, Interval(10.0, 100_000.0, low_open=False, high_open=False), "controller rate, Hz"
    ),
    duration=Option(10.0, Interval(0.0, 600.0, high_open=False), "run length, s"),
)
def fig5(
    *, v_d: float = 1.0, theta_d: float = 1.0, rate: float = 10_000.0, duration: float = 10.0
) -> StudyResult:
    """From rest to ``v_d``, ``theta_d`` with the inner loop alone (continuous design).

    Parameters
    ----------
    v_d : float
        Target speed, m/s.
    theta_d : float
        Target heading, rad.
    rate : float
        Controller rate, Hz.
    duration : float
        Run length, s.

    Returns
    -------
    StudyResult
        Per law: settling times of ``v`` and ``theta`` (2 % band), reaching times of
        ``s3``, ``s4`` (1 % of ``|s(0)|``) in the run and from the law's exact solution,
        peak voltage; the ``verdict`` (:func:`~.verdicts.fig5_verdict`); data: the runs.
    """
    laws = paper_laws()
    target = Setpoint(v_d=v_d, theta_d=theta_d)
    runs = [
        (
            law.name,
            simulate(
                target,
                law=law,
                gains=PAPER_GAINS,
                rate_hz=rate,
                duration=duration,
                controller="continuous",
            ),
        )
        for law in laws
    ]
    metrics: dict[str, Any] = {
        "v_d": v_d,
        "theta_d": theta_d,
        "rate_hz": rate,
        "duration": duration,
        "laws": {},
    }
    for law, (name, r) in zip(laws, runs):
        mm = r.metrics
        metrics["laws"][name] = {
            "settling_time_v": mm["settling_time_v"],
            "settling_time_theta": mm["settling_time_theta"],
            "reaching_time_s3": mm["reaching_time_s3"],
            "reaching_time_s4": mm["reaching_time_s4"],
            "law_time_s3": law.time_to(r.s3[0], 0.01 * abs(r.s3[0])),
            "law_time_s4": law.time_to(r.s4[0], 0.01 * abs(r.s4[0])),
            "s3_0": float(r.s3[0]),
            "s4_0": float(r.s4[0]),
            "peak_voltage": mm["peak_voltage"],
        }
    metrics["verdict"] = fig5_verdict(metrics)
    return StudyResult("fig5", metrics, {"runs": runs})
