"""Performance metrics of a closed-loop run (SI units, plain floats; ``None`` = never).

All functions take time series sampled at the controller instants ``t`` (shape
``(n,)``); voltages are taken as held over each sample period (zero-order hold).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["settling_time", "first_time_within", "reaching_time", "rms", "total_variation_rate",
           "control_energy", "tracking_metrics"]

#: Settling band: 2 % of the largest deviation.
SETTLING_BAND = 0.02
#: Reaching level for s3, s4: 1 % of the largest |s| (normally |s(0)|).
REACHING_FRACTION = 0.01


def settling_time(t: np.ndarray, error: np.ndarray, band: float) -> float | None:
    """Earliest time after which ``|error| <= band`` for the rest of the run.

    Returns
    -------
    float or None
        s; ``None`` if the error is outside the band at the last sample.
    """
    outside = np.abs(error) > band
    if not np.any(outside):
        return float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    if last == len(t) - 1:
        return None
    return float(t[last + 1])


def first_time_within(t: np.ndarray, x: np.ndarray, level: float) -> float | None:
    """First time ``|x| <= level`` (s), ``None`` if never."""
    hit = np.flatnonzero(np.abs(x) <= level)
    return float(t[hit[0]]) if hit.size else None


def rms(x: np.ndarray) -> float:
    """Root mean square over the samples (scaled, so huge values do not overflow)."""
    scale = float(np.max(np.abs(x))) if len(x) else 0.0
    if scale == 0.0 or not math.isfinite(scale):
        return scale
    return scale * float(np.sqrt(np.mean(np.square(x / scale))))


def reaching_time(t: np.ndarray, s: np.ndarray, fraction: float) -> tuple[float | None, float]:
    """First time after the peak of ``|s|`` at which ``|s| <= fraction * max|s|``.

    Returns
    -------
    time : float or None
        s; ``None`` if ``|s|`` never comes back within the level.
    level : float
        The level used.
    """
    mag = np.abs(s)
    peak = int(np.argmax(mag))
    level = fraction * float(mag[peak])
    hit = np.flatnonzero(mag[peak:] <= level)
    return (float(t[peak + hit[0]]) if hit.size else None), level


def total_variation_rate(t: np.ndarray, u: np.ndarray) -> float:
    """Chattering index: total variation ``sum |u_{k+1} - u_k|`` per second of run (V/s)."""
    duration = float(t[-1] - t[0])
    return float(np.sum(np.abs(np.diff(u))) / duration) if duration > 0 else 0.0


def control_energy(t: np.ndarray, u_left: np.ndarray, u_right: np.ndarray) -> float:
    """``integral (u_L^2 + u_R^2) dt`` with the voltages held between samples (V^2 s)."""
    dt = np.diff(t)
    return float(np.sum((u_left[:-1] ** 2 + u_right[:-1] ** 2) * dt))


def tracking_metrics(t, e_x, e_y, e_theta, e_v, s3, s4, u_left, u_right, u_max) -> dict:
    """All metrics of a run as a JSON-ready dict.

    Position metrics are ``None`` for runs without a position reference (NaN errors).
    Settling times use a band of 2 % of the largest deviation of ``e_v`` and
    ``e_theta``; reaching times of ``s3``, ``s4`` the level 1 % of the largest ``|s|``,
    counted from when that peak occurs (normally ``t = 0``).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return _tracking_metrics(t, e_x, e_y, e_theta, e_v, s3, s4, u_left, u_right, u_max)


def _tracking_metrics(t, e_x, e_y, e_theta, e_v, s3, s4, u_left, u_right, u_max) -> dict:
    out: dict = {}
    e_p = np.hypot(e_x, e_y)
    if np.all(np.isfinite(e_p)):
        late = t >= t[0] + 0.5 * (t[-1] - t[0])
        out.update(position_error_rms=rms(e_p), position_error_max=float(np.max(e_p)),
                   position_error_final=float(e_p[-1]),
                   position_error_late_max=float(np.max(e_p[late])))
    else:
        out.update(position_error_rms=None, position_error_max=None,
                   position_error_final=None, position_error_late_max=None)
    out.update(heading_error_rms=rms(e_theta), heading_error_max=float(np.max(np.abs(e_theta))))
    for name, e in (("v", e_v), ("theta", e_theta)):
        peak = float(np.max(np.abs(e)))
        out[f"settling_time_{name}"] = settling_time(t, e, SETTLING_BAND * peak) if peak > 0 else float(t[0])
    for name, s in (("s3", s3), ("s4", s4)):
        out[f"reaching_time_{name}"], out[f"reaching_level_{name}"] = reaching_time(
            t, s, REACHING_FRACTION)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    for side, u in (("left", u_left), ("right", u_right)):
        out[f"chattering_{side}"] = total_variation_rate(t, u)
        held = np.abs(u[:-1]) >= u_max
        out[f"saturation_time_{side}"] = float(np.count_nonzero(held) * dt)
    out["control_energy"] = control_energy(t, u_left, u_right)
    out["peak_voltage"] = float(max(np.max(np.abs(u_left)), np.max(np.abs(u_right))))
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
