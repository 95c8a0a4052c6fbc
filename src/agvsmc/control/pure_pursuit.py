"""Pure pursuit with wheel-speed PI loops (a baseline).

Coulter, "Implementation of the pure pursuit path tracking algorithm", CMU-RI-TR-92-01,
1992. The vehicle steers onto the arc through a lookahead point ``(x_L, y_L)`` (vehicle
frame) at distance ``L`` ahead on the path: curvature ``kappa = 2 y_L / (x_L^2 + y_L^2)``,
``omega_c = v_c kappa``. On a time-parameterised path the speed also holds the schedule:
``v_c = v_r cos(e_theta) + K_x e_x`` (as Kanayama's). Backwards (a reverse segment,
``v_r < 0``) the lookahead point lies behind the vehicle, at arc length ``-L``. Where the
path rests (a stop, a turn on the spot) the heading is held and turned by
``omega_c = omega_r + K_x sin(e_theta)`` (:func:`.baseline.rest_yaw_rate`). The drive's PI loops
(:func:`.baseline.drive_step`) follow ``(v_c, omega_c)``.

The lookahead point is taken on the path's osculating circle at the reference point
(arc length ``L``, curvature ``omega_r / v_r``): exact on lines and circles, and it needs
only the path's derivatives at ``t`` (what every controller is given). Gains
(docs/baselines.md): ``K_x = k_p``; linearised on a line at the design speed ``v`` the
lateral error obeys ``s^2 + (2 v / L) s + 2 v^2 / L^2``, natural frequency ``k_p`` for
``L = sqrt(2) v / k_p``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .. import _jit
from .base import register_controller
from .baseline import (
    CascadeController,
    DriveDesign,
    cascade_output,
    drive_design,
    reference_motion,
    rest_yaw_rate,
    tracking_errors,
)

__all__ = ["PurePursuitController", "PurePursuitDesign", "pure_pursuit_step", "arc_point"]

#: Below this turn angle over the lookahead (rad) the arc is evaluated by its series.
_SMALL_TURN = 1e-4


class PurePursuitDesign(NamedTuple):
    """Speed gain (1/s), lookahead distance (m) and the drive loops."""

    kx: float
    lookahead: float
    drive: DriveDesign


@_jit.twin
def arc_point(length: float, curvature: float) -> tuple[float, float]:
    """The point at arc length ``length`` along a circle of ``curvature``, in the frame of
    its start (m): ``(sin(phi), 1 - cos(phi)) / kappa`` with ``phi = kappa L``.

    Parameters
    ----------
    length : float
        Arc length, m.
    curvature : float
        1/m (0: a line).

    Returns
    -------
    tuple of 2 floats
    """
    phi = curvature * length
    if abs(phi) < _SMALL_TURN:
        p2 = phi * phi
        return length * (1.0 - p2 / 6.0), length * phi * (0.5 - p2 / 24.0)
    return math.sin(phi) / curvature, (1.0 - math.cos(phi)) / curvature


@_jit.inlined_twin
def pure_pursuit_step(d, memory, t, x, xd, yd, hd):
    """One step of pure pursuit and the drive loops (the controller's ``kernel_step``).

    Parameters
    ----------
    d : PurePursuitDesign
        Gains and drive.
    memory : CascadeMemory
        Held heading and integrators.
    t : float
        Time, s (unused).
    x : State
        The measured state.
    xd, yd, hd : tuple of 5 floats
        The path's derivatives and heading channel at ``t``.

    Returns
    -------
    ControlOutput, CascadeMemory
    """
    X, Y, th = x.X, x.Y, x.theta
    ref = reference_motion(xd, yd, hd, memory.theta_r if memory.started else th)
    ex, ey, eth = tracking_errors(X, Y, th, ref.x, ref.y, ref.theta)
    v_c = ref.v * math.cos(eth) + d.kx * ex
    kappa_r = ref.omega / ref.v if ref.v != 0.0 else 0.0
    # the lookahead point lies ahead in the direction of travel (behind, in reverse)
    ax, ay = arc_point(ref.direction * d.lookahead, kappa_r)
    cr, sr = math.cos(ref.theta), math.sin(ref.theta)
    gx, gy, _ = tracking_errors(X, Y, th, ref.x + cr * ax - sr * ay, ref.y + sr * ax + cr * ay, 0.0)
    dist2 = gx * gx + gy * gy
    if not ref.moving:  # at rest no lookahead point leads anywhere: hold (turn) the heading
        w_c = rest_yaw_rate(ref, eth, d.kx)
    else:
        w_c = v_c * 2.0 * gy / dist2 if dist2 > 0.0 else 0.0
    return cascade_output(d.drive, memory, ref, x, v_c, w_c, eth)


class PurePursuitController(CascadeController):
    """Pure pursuit over PI wheel-speed loops (parameters: as
    :class:`~agvsmc.control.baseline.CascadeController`)."""

    kernel_step = staticmethod(pure_pursuit_step)

    def make_design(self) -> PurePursuitDesign:
        """``K_x = k_p``, lookahead ``L = sqrt(2) v / k_p`` and the drive."""
        k, vd = self.baseline.position_rate, self.baseline.design_speed
        return PurePursuitDesign(
            k, math.sqrt(2.0) * vd / k, drive_design(self.vehicle, self.rate_hz, self.baseline)
        )


register_controller(
    "pure-pursuit",
    PurePursuitController,
    description="pure pursuit (lookahead) over PI wheel-speed loops (baseline)",
)
