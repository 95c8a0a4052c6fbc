"""The few lines ``agvsmc reaching``, ``simulate`` and ``montecarlo`` print."""

from __future__ import annotations

import math

import numpy as np

from ..errors import NumericalError
from ..sim.metrics import METRIC_NAMES
from .tables import fmt

__all__ = ["run_summary", "reaching_summary"]


def reaching_summary(law, s0: float, level: float | None = None) -> tuple[dict, str]:
    """A reaching law's exact reaching time from ``s(0) = s0``, the theory's bound and,
    with ``level``, the time until ``|s| = level``, as a table (``agvsmc reaching --json``)
    and as lines of text.

    Parameters
    ----------
    law : ReachingLaw
        The law.
    s0 : float
        The initial sliding variable.
    level : float, optional
        A level ``0 <= level <= |s0|``.

    Returns
    -------
    (dict, str)

    Raises
    ------
    NumericalError
        A time is not finite in double precision.
    """
    reaching_time = law.reaching_time(s0)
    bound = law.reaching_time_bound(s0)
    time_to = None if level is None else law.time_to(s0, level)
    if not all(math.isfinite(x) for x in (reaching_time, bound, time_to or 0.0)):
        raise NumericalError(f"{law.name}: a time is not finite in double precision")
    table = {
        "law": law.name,
        "params": law.as_dict(),
        "s0": s0,
        "reaching_time": reaching_time,
        "bound": bound,
        "time_to": time_to,
    }
    params = ", ".join(f"{k}={v:.12g}" for k, v in law.as_dict().items())
    lines = [
        f"law            {law.name}  ({law.equation})",
        f"parameters     {params}",
        f"s0             {s0:.12g}",
        f"reaching time  {reaching_time:.12g} s",
        f"bound          {bound:.12g} s  ({law.bound_formula})",
    ]
    if time_to is not None:
        lines.append(f"time to {level:.12g}".ljust(15) + f"{time_to:.12g} s")
    return table, "\n".join(lines) + "\n"


def run_summary(result) -> str:
    """A short plain-text summary of a result: late and final position error, peak voltage,
    time at the limit and, for a Monte Carlo, medians, 95th percentiles and failures. For a
    route (a path that comes to rest) also its end time and the route metrics: the moving
    error, the heading at the goal and its settling time, and the parked phase.

    Parameters
    ----------
    result : SimulationResult
        One run or many.

    Returns
    -------
    str
        Lines ending in a newline.
    """
    col = {name: result.metric_table[:, j] for j, name in enumerate(METRIC_NAMES)}
    at_limit = np.fmax(col["saturation_time_left"], col["saturation_time_right"])
    rows = [
        ("late error", col["position_error_late_max"], "m"),
        ("final error", col["position_error_final"], "m"),
        ("peak voltage", col["peak_voltage"], "V"),
        ("at the limit", at_limit, "s"),
    ]
    head = []
    reference = result.config.get("reference")
    end = reference.get("end_time") if isinstance(reference, dict) else None
    if isinstance(end, (int, float)):
        duration = float(result.config.get("duration") or 0.0)
        head.append(f"{'route end':<13s}{float(end):.6g} s (the run: {duration:.6g} s)")
        deg = 180.0 / math.pi
        rows += [
            ("moving error", col["moving_error_max"], "m"),
            ("heading goal", col["final_heading_error"] * deg, "deg"),
            ("settled in", col["arrival_settling_time"], "s (5 mm, 2 deg)"),
            ("parked pos", col["parked_position_max"], "m"),
            ("parked head", col["parked_heading_max"] * deg, "deg"),
            ("parked volt", col["parked_peak_voltage"], "V"),
            ("parked limit", col["parked_saturation_time"], "s"),
            ("parked speed", col["parked_speed_max"], "m/s"),
        ]
    if not result.ensemble:
        lines = head + [
            f"{name:<13s}{fmt(_value(values[0]))} {unit}" for name, values, unit in rows
        ]
        return "\n".join(lines) + "\n"
    ok = ~result.diverged
    lines = head + [f"{result.runs} vehicles, median / 95 % / max over those that did not diverge:"]
    for name, values, unit in rows:
        v = values[ok]
        v = v[np.isfinite(v)]
        q = (np.quantile(v, 0.5), np.quantile(v, 0.95), np.max(v)) if v.size else (None,) * 3
        lines.append(f"  {name:<13s}{' / '.join(fmt(_value(x)) for x in q)} {unit}")
    lost = int(np.count_nonzero(result.failed & ~result.diverged))
    lines.append(
        f"failures     {int(np.count_nonzero(result.failed))} (lost the path {lost}, "
        f"diverged {int(np.count_nonzero(result.diverged))})"
    )
    return "\n".join(lines) + "\n"


def _value(x):
    return None if x is None or not np.isfinite(x) else float(x)
