"""The motor drivers: what bounds the voltage a wheel gets (docs/plant.md, "The drive's
limits").

The supply limits every voltage to ``+-u_max``; a motor driver may also limit each
motor's current and its wheel's speed. :func:`limit_voltages` is the one place these
bounds are computed: the controllers apply it to their own command (with their measured
state and nominal model: they see the limits as limits, and what they remember of their
command is that limited command), and the plant's drive applies it again to the true
state (:mod:`agvsmc.sim.loop`), before the battery's sag and the PWM, which the
controllers do not see.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .. import _jit

__all__ = ["VoltageLimits", "voltage_limits", "limit_voltages", "saturate"]


class VoltageLimits(NamedTuple):
    """What bounds a wheel's voltage (SI units): the supply, and the motor driver's
    current and wheel-speed limits (docs/plant.md, "The drive's limits")."""

    u_max: float  # supply limit, V
    torque_max: float  # the current limit as a torque, N m per wheel (inf: none)
    speed_max: float  # wheel-speed limit, rad/s (inf: none)
    k_R: float  # V/(N m)
    k_e: float  # V s/rad
    r: float  # wheel radius, m
    half_track: float  # l / 2, m


def voltage_limits(p) -> VoltageLimits:
    """The :class:`VoltageLimits` of a vehicle (:class:`~agvsmc.plant.VehicleParams`).

    Parameters
    ----------
    p : VehicleParams

    Returns
    -------
    VoltageLimits
    """
    return VoltageLimits(
        float(p.u_max), float(p.torque_max), float(p.wheel_speed_max), float(p.k_R),
        float(p.k_e), float(p.r), 0.5 * float(p.l),
    )  # fmt: skip


@_jit.twin
def limit_voltages(lim, u_left: float, u_right: float, x):
    """The wheel voltages within the supply and the motor driver's limits, at state ``x``.

    With a wheel at ``w`` (rad/s): the speed limit caps ``u`` at ``+-k_e w_max`` (an
    unloaded wheel turns at most at ``w_max``; one that carries a torque ``T`` in steady
    state at ``w_max - k_R T / k_e``), then the current limit keeps it within ``k_e w +-
    k_R T_max`` (the torque it drives in steady state at most ``T_max``; it wins over the
    speed limit), then the supply ``+-u_max``. Without the driver's limits (inf) it is
    :func:`saturate` on each wheel.

    Parameters
    ----------
    lim : VoltageLimits
    u_left, u_right : float
        The voltages, V.
    x : State
        The state (measured, for a controller; true, for the drive).

    Returns
    -------
    left, right : float
    """
    if lim.torque_max == math.inf and lim.speed_max == math.inf:
        return saturate(u_left, lim.u_max), saturate(u_right, lim.u_max)
    w_l = (x.v - lim.half_track * x.omega) / lim.r
    w_r = (x.v + lim.half_track * x.omega) / lim.r
    return _limit_wheel(lim, u_left, w_l), _limit_wheel(lim, u_right, w_r)


@_jit.twin
def _limit_wheel(lim, u: float, w: float) -> float:
    """One wheel's voltage within the speed, current and supply limits."""
    if lim.speed_max != math.inf:
        u = saturate(u, lim.k_e * lim.speed_max)
    if lim.torque_max != math.inf:
        top = lim.k_e * w + lim.k_R * lim.torque_max
        bottom = lim.k_e * w - lim.k_R * lim.torque_max
        u = min(max(u, bottom), top)
    return saturate(u, lim.u_max)


@_jit.twin
def saturate(u: float, u_max: float) -> float:
    """Clip a voltage to ``[-u_max, u_max]``.

    Parameters
    ----------
    u, u_max : float
        The voltage and the limit, V.

    Returns
    -------
    float
    """
    if u > u_max:
        return u_max
    if u < -u_max:
        return -u_max
    return u
