"""The few lines ``agvsmc simulate`` and ``montecarlo`` print after a run."""

from __future__ import annotations

import numpy as np

from ..sim.metrics import METRIC_NAMES
from .tables import fmt

__all__ = ["run_summary"]


def run_summary(result) -> str:
    """A short plain-text summary of a result: late and final position error, peak voltage,
    time at the limit and, for a Monte Carlo, medians, 95th percentiles and failures.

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
    rows = (("late error", col["position_error_late_max"], "m"),
            ("final error", col["position_error_final"], "m"),
            ("peak voltage", col["peak_voltage"], "V"),
            ("at the limit", at_limit, "s"))
    if not result.ensemble:
        lines = [f"{name:<13s}{fmt(_value(values[0]))} {unit}" for name, values, unit in rows]
        return "\n".join(lines) + "\n"
    ok = ~result.diverged
    lines = [f"{result.runs} vehicles, median / 95 % / max over those that did not diverge:"]
    for name, values, unit in rows:
        v = values[ok]
        v = v[np.isfinite(v)]
        q = (np.quantile(v, 0.5), np.quantile(v, 0.95), np.max(v)) if v.size else (None,) * 3
        lines.append(f"  {name:<13s}{' / '.join(fmt(_value(x)) for x in q)} {unit}")
    lost = int(np.count_nonzero(result.failed & ~result.diverged))
    lines.append(f"failures     {int(np.count_nonzero(result.failed))} (lost the path {lost}, "
                 f"diverged {int(np.count_nonzero(result.diverged))})")
    return "\n".join(lines) + "\n"


def _value(x):
    return None if x is None or not np.isfinite(x) else float(x)
