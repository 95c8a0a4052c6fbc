"""The few lines ``agvsmc simulate`` and ``montecarlo`` print after a run."""

from __future__ import annotations

import math

import numpy as np

from ..sim.metrics import METRIC_NAMES
from .tables import fmt

__all__ = ["run_summary"]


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
