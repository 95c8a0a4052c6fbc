"""Fig 4: reaching of ``s`` under the quick power (Eq 34), double power (Eq 35) and improved
(Eq 36) laws with the paper's parameters."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..validation import Interval, OPEN_UNIT
from .base import Option, StudyResult, register_experiment
from .paper import paper_laws
from .verdicts import fig4_verdict

__all__ = ["fig4"]


@register_experiment(
    "fig4",
    "Fig 4: reaching of s under the quick power, double power and improved laws",
    s0=Option(10.0, Interval(0.0, 1e12, high_open=False), "initial sliding variable s(0)"),
    band=Option(0.01, OPEN_UNIT, "band |s| <= band * s(0) for the 'practical' reaching time"),
)
def fig4(*, s0: float = 10.0, band: float = 0.01) -> StudyResult:
    """``s(t)`` and ``ds/dt(t)`` for Eq 34, 35, 36 with the paper's parameters.

    Parameters
    ----------
    s0 : float
        ``s(0)`` (the paper does not give it; default 10).
    band : float
        Relative level for the second reaching time: the time until ``|s| = band * s0``
        (default 1 %).

    Returns
    -------
    StudyResult
        Metrics per law: parameters, exact reaching time, time to the band and the theory's
        bound, all in seconds, and the ``verdict`` (:func:`~.verdicts.fig4_verdict`); data: the trajectories ``s(t)``.
    """
    laws = paper_laws()
    level = band * s0
    times = {law.name: law.reaching_time(s0) for law in laws}
    t = np.linspace(0.0, 1.15 * max(times.values()), 1501)
    metrics: dict[str, Any] = {"s0": s0, "band": band, "level": level, "laws": {}}
    for law in laws:
        metrics["laws"][law.name] = {
            "equation": law.equation,
            "params": law.as_dict(),
            "reaching_time": times[law.name],
            "time_to_level": law.time_to(s0, level),
            "bound": law.reaching_time_bound(s0),
            "bound_formula": law.bound_formula,
        }
    metrics["verdict"] = fig4_verdict(metrics)
    return StudyResult("fig4", metrics, {"trajectories": [law.solve(s0, t) for law in laws]})
