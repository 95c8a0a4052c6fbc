"""Kanayama's tracking controller with wheel-speed PI loops (a baseline).

Kanayama, Kimura, Miyazaki, Noguchi, "A stable tracking control method for an autonomous
mobile robot", ICRA 1990. With the reference pose in the vehicle frame
``(e_x, e_y, e_theta)`` (:func:`.baseline.tracking_errors`) and the path's own speed and
yaw rate ``v_r, omega_r`` (:func:`.baseline.reference_motion`), the kinematic law is

    v_c = v_r cos(e_theta) + K_x e_x,
    omega_c = omega_r + v_r K_y e_y + |v_r| K_theta sin(e_theta),

and the drive's PI loops (:func:`.baseline.drive_step`) make the vehicle follow
``(v_c, omega_c)``. Gains (docs/baselines.md): ``K_x = k_p``, and the lateral error
linearised at the design speed ``v`` obeys ``s^2 + v K_theta s + v^2 K_y``: a double pole
at ``-k_p`` for ``K_y = (k_p / v)^2``, ``K_theta = 2 k_p / v``. Backwards (``v_r < 0``, a
reverse segment) the lateral error obeys ``s^2 + |v_r| K_theta s + v_r^2 K_y``: the heading
term takes ``|v_r|`` (Kanayama's ``v_r K_theta`` would undamp it), forwards the same law.
Where the path rests the law has no speed to steer with; the heading is then held (and
turned on the spot) by ``omega_c = omega_r + K_x sin(e_theta)``
(:func:`.baseline.rest_yaw_rate`).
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

__all__ = ["KanayamaController", "KanayamaDesign", "kanayama_step"]


class KanayamaDesign(NamedTuple):
    """Kanayama's gains (1/s, 1/m^2, 1/m) and the drive loops."""

    kx: float
    ky: float
    ktheta: float
    drive: DriveDesign


@_jit.inlined_twin
def kanayama_step(d, memory, t, x, xd, yd, hd):
    """One step of Kanayama's law and the drive loops (the controller's ``kernel_step``).

    Parameters
    ----------
    d : KanayamaDesign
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
    ref = reference_motion(xd, yd, hd, memory.theta_r if memory.started else x.theta)
    ex, ey, eth = tracking_errors(x.X, x.Y, x.theta, ref.x, ref.y, ref.theta)
    v_c = ref.v * math.cos(eth) + d.kx * ex
    if ref.moving:
        w_c = ref.omega + ref.v * d.ky * ey + abs(ref.v) * d.ktheta * math.sin(eth)
    else:  # at rest the law has no speed to steer with: hold (and turn) the heading
        w_c = rest_yaw_rate(ref, eth, d.kx)
    return cascade_output(d.drive, memory, ref, x, v_c, w_c, eth)


class KanayamaController(CascadeController):
    """Kanayama's kinematic tracking law over PI wheel-speed loops (parameters: as
    :class:`~agvsmc.control.baseline.CascadeController`)."""

    kernel_step = staticmethod(kanayama_step)

    def make_design(self) -> KanayamaDesign:
        """``K_x = k_p``, ``K_y = (k_p / v)^2``, ``K_theta = 2 k_p / v`` and the drive."""
        k, vd = self.baseline.position_rate, self.baseline.design_speed
        return KanayamaDesign(
            k, (k / vd) ** 2, 2.0 * k / vd, drive_design(self.vehicle, self.rate_hz, self.baseline)
        )


register_controller(
    "kanayama",
    KanayamaController,
    description="Kanayama's kinematic tracking law over PI wheel-speed loops (baseline)",
)
