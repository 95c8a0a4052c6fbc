"""The double closed-loop sliding mode controller (outer Eq 7-16, inner Eq 45-50) and its
discrete-time design.

:class:`SMCController` needs no simulator: build it from the vehicle's nominal
parameters, the gains, a reaching law, the sample rate and a reference, then call
:meth:`~agvsmc.control.base.Controller.step` once per sample with the measured state.
Exactly the same function, :func:`smc_step`, runs in the simulator and (compiled) in the
batch engine.

One step (continuous-time design, Eq 7-8, 15-16, 45-50, evaluated at the sample):

1. reference derivatives ``X_d .. X_d''''``, ``Y_d .. Y_d''''`` at ``t``;
2. virtual inputs ``z = u_1 + i u_2`` and their first two derivatives (Eq 7-8 along Eq 3-4);
3. ``theta_d = arg z`` (held when ``z = 0``), wrapped ``e_theta``, the direction of Eq 16;
4. ``v_d`` and its derivatives; ``s_3`` (Eq 45) and ``u'_1`` (Eq 49);
5. ``d2v/dt2`` from the model with that ``u'_1``, hence ``d3z/dt3`` and ``d3theta_d/dt3``;
6. ``s_4`` (Eq 46) and ``u'_2`` (Eq 50); wheel voltages, clipped at ``u_max``.

The discrete design (docs/discrete.md) replaces Eq 49-50 by the voltages that make the
sliding variables of the exact zero-order-hold model follow ``s_{k+1} = s_k + T R(s_k)``.
With ``feedforward=False`` every derivative of ``v_d`` and ``theta_d`` is taken as 0 (the
naive reading of the paper). The feedforward is exact while no voltage is clipped:
``d2v/dt2`` in step 5 comes from the unclipped ``u'_1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .. import _jit
from ..errors import ParameterError
from ..laws.base import ReachingLaw, rate_by_code
from ..laws.improved import ImprovedLaw
from ..plant.discrete import DiscretePlant
from ..plant.frames import wrap_angle_scalar
from ..plant.vehicle import VehicleParams, linear_model
from ..validation import POSITIVE, Validated, check_flag, check_instance, param
from .base import ControlOutput, Controller, register_controller
from .inner_loop import (attitude_surface, attitude_voltage, discrete_attitude_voltage,
                         discrete_reaching_target, discrete_speed_voltage, saturate,
                         speed_surface, speed_voltage, taylor_step, wheel_voltages)
from .outer_loop import (desired_heading, heading_jerk, heading_phasor, heading_rates,
                         position_jerk, position_rates, speed_profile, travel_direction,
                         virtual_input)

__all__ = ["Gains", "SMCController", "SMCDesign", "NominalDrive", "ZOHModel", "HeldHeading",
           "smc_step", "SMC_MODES"]

#: The two designs of :class:`SMCController` (the registered controllers of the same names).
SMC_MODES = ("discrete", "continuous")


@dataclass(frozen=True, kw_only=True)
class Gains(Validated):
    """Controller gains (the paper gives none; these defaults are ours).

    ``kx, ky`` (outer loop, Eq 7-8) set the position-error decay ``e^{-k t}``; ``c0``
    (Eq 45) the speed-error decay on the surface; ``c1, c2`` (Eq 46) the heading-error
    dynamics ``p^2 + c2 p + c1`` on the surface (defaults: double pole at -5 1/s).
    """

    label = "gains"

    kx: float = param(1.0, POSITIVE, "outer-loop gain on e_X, 1/s")
    ky: float = param(1.0, POSITIVE, "outer-loop gain on e_Y, 1/s")
    c0: float = param(3.0, POSITIVE, "speed surface coefficient c_0, 1/s")
    c1: float = param(25.0, POSITIVE, "attitude surface coefficient c_1, 1/s^2")
    c2: float = param(10.0, POSITIVE, "attitude surface coefficient c_2, 1/s")


class NominalDrive(NamedTuple):
    """The nominal drive the controller inverts (Eq 29-33), SI units."""

    S_v: float
    S_theta: float
    k_T: float
    k_R: float
    k_e: float
    l: float
    r: float
    u_max: float
    #: Eq 31 as ``d2v/dt2 = ddv_v v + ddv_dv dv/dt + ddv_u u'_1``
    ddv_v: float
    ddv_dv: float
    ddv_u: float


class ZOHModel(NamedTuple):
    """The exact zero-order-hold model of the nominal drive the discrete design uses
    (zeros for the continuous design): as :class:`~agvsmc.plant.DiscretePlant`."""

    phi_v: tuple
    gam_v: tuple
    phi_a: tuple
    gam_a: tuple


class SMCDesign(NamedTuple):
    """Everything :func:`smc_step` needs, as numbers (the controller's :attr:`design`)."""

    discrete: bool
    feedforward: bool
    setpoint: bool
    v_d: float          # setpoint speed, m/s (setpoint only)
    theta_d: float      # setpoint heading, rad (setpoint only)
    T: float            # sample period, s
    kx: float
    ky: float
    c0: float
    c1: float
    c2: float
    drive: NominalDrive
    law_code: int
    law_params: tuple
    zoh: ZOHModel


class HeldHeading(NamedTuple):
    """The SMC's memory: the last desired heading (held while ``u_1 = u_2 = 0``, Eq 15)."""

    valid: bool
    theta_d: float


_ZERO_ZOH = ZOHModel(((0.0, 0.0), (0.0, 0.0)), (0.0, 0.0),
                     ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), (0.0, 0.0, 0.0))


@_jit.twin
def smc_step(d, memory, t, x, xd, yd):
    """One step of the double closed-loop SMC as a pure function of plain numbers.

    Parameters
    ----------
    d : SMCDesign
        The design.
    memory : HeldHeading
        The held desired heading.
    t : float
        Time, s (unused: the reference is already evaluated).
    x : State
        The measured state.
    xd, yd : tuple of 5 floats
        ``X_d .. X_d''''`` and ``Y_d .. Y_d''''`` at ``t`` (ignored for a setpoint).

    Returns
    -------
    ControlOutput, HeldHeading
        The step's signals and the memory for the next step.
    """
    X, Y, th, v, dv, w, dw = x  # State, in its field order
    kx, ky, c0, c1, c2 = d.kx, d.ky, d.c0, d.c1, d.c2
    dr = d.drive
    T = d.T
    ff = d.feedforward

    if d.setpoint:
        x_d = y_d = e_x = e_y = math.nan
        theta_d = d.theta_d
        e_th = wrap_angle_scalar(th - theta_d)
        v_d, dv_d, ddv_d = d.v_d, 0.0, 0.0
        dth_d = ddth_d = dddth_d = 0.0
        z = ddz = 0j
        wz = dwz = 0j
        rot = 1.0 + 0j
    else:
        x_d, y_d = xd[0], yd[0]
        e_x, e_y = X - x_d, Y - y_d
        rot = heading_phasor(th)
        dP, ddP = position_rates(rot, v, dv, w)
        z = complex(virtual_input(kx, X, xd[0], xd[1]), virtual_input(ky, Y, yd[0], yd[1]))
        dz = complex(virtual_input(kx, dP.real, xd[1], xd[2]),
                     virtual_input(ky, dP.imag, yd[1], yd[2]))
        ddz = complex(virtual_input(kx, ddP.real, xd[2], xd[3]),
                      virtual_input(ky, ddP.imag, yd[2], yd[3]))
        theta_d = desired_heading(z, memory.theta_d if memory.valid else th)
        e_th = wrap_angle_scalar(th - theta_d)
        if ff:
            wz, dwz = heading_rates(z, dz, ddz)
        else:
            wz, dwz = 0j, 0j
        v_d, dv_d, ddv_d = speed_profile(travel_direction(e_th), z, wz, dwz)
        dth_d, ddth_d = wz.imag, dwz.imag
        dddth_d = 0.0

    # speed channel (Eq 45, 49 or its discrete counterpart)
    e_v = v - v_d
    s3 = speed_surface(c0, e_v, dv - dv_d)
    R3 = rate_by_code(d.law_code, d.law_params, s3)
    if d.discrete:
        inc, dv_d_next, _ = taylor_step(v_d, dv_d, ddv_d, 0.0, T)
        u1 = discrete_speed_voltage(d.zoh.phi_v, d.zoh.gam_v, c0,
                                    discrete_reaching_target(s3, T, R3),
                                    v, dv, v_d + inc, dv_d_next)
    else:
        u1 = speed_voltage(dr.S_v, dr.k_T, dr.k_R, dr.k_e, dr.r, c0, R3, v, dv, dv_d, ddv_d)

    # d3theta_d/dt3 needs d2v/dt2, which this step's u'_1 determines (model, Eq 31)
    if ff and not d.setpoint:
        ddv = dr.ddv_v * v + dr.ddv_dv * dv + dr.ddv_u * u1
        dddP = position_jerk(rot, v, dv, ddv, w, dw)
        dddz = complex(virtual_input(kx, dddP.real, xd[3], xd[4]),
                       virtual_input(ky, dddP.imag, yd[3], yd[4]))
        dddth_d = heading_jerk(z, ddz, dddz, wz, dwz)

    # attitude channel (Eq 46, 50 or its discrete counterpart)
    s4 = attitude_surface(c1, c2, e_th, w - dth_d, dw - ddth_d)
    R4 = rate_by_code(d.law_code, d.law_params, s4)
    if d.discrete:
        inc, dth_next, ddth_next = taylor_step(theta_d, dth_d, ddth_d, dddth_d, T)
        u2 = discrete_attitude_voltage(d.zoh.phi_a, d.zoh.gam_a, c1, c2,
                                       discrete_reaching_target(s4, T, R4),
                                       e_th, w, dw, inc, dth_next, ddth_next)
    else:
        u2 = attitude_voltage(dr.S_theta, dr.k_T, dr.k_R, dr.k_e, dr.l, dr.r, c1, c2, R4,
                              w, dw, dth_d, ddth_d, dddth_d)
    u_l, u_r = wheel_voltages(u1, u2)
    out = ControlOutput(saturate(u_l, dr.u_max), saturate(u_r, dr.u_max), x_d, y_d,
                        theta_d, v_d, e_x, e_y, e_th, e_v, s3, s4)
    if d.setpoint:
        return out, memory
    return out, HeldHeading(True, theta_d)


class SMCController(Controller):
    """Double closed-loop SMC of a differential-drive AGV (outer Eq 7-16, inner Eq 45-50).

    Parameters
    ----------
    reference : Reference or Setpoint
        A path ``(X_d(t), Y_d(t))`` (outer and inner loop) or constant ``v_d``,
        ``theta_d`` (inner loop only).
    law : ReachingLaw, optional
        Reaching law of both surfaces (default: the paper's improved law, Eq 36).
    vehicle : VehicleParams, optional
        Nominal parameters the controller is designed with.
    gains : Gains, optional
        Surface and outer-loop gains.
    rate_hz : float
        Sample rate, 10 Hz to 100 kHz.
    feedforward : bool
        Use the exact derivatives of ``v_d`` and ``theta_d`` (default) or take them as 0.
    mode : {"discrete", "continuous"}
        ``discrete`` (default, at every rate): the voltages that make the sliding variables
        of the exact zero-order-hold model follow ``s_{k+1} = s_k + T R(s_k)``
        (docs/discrete.md). ``continuous``: the paper's Eq 49-50 evaluated at each sample
        (emulation); its error grows with the sample period (sampling study: 20 times the
        discrete design's late error even at 10 kHz).

    Notes
    -----
    :meth:`step` takes the state ``(X, Y, theta, v, dv/dt, omega, domega/dt)`` as plain
    floats and returns ``(u_left, u_right)`` in volts, clipped to ``+-u_max``. The only
    memory between steps is the last desired heading (:class:`HeldHeading`, held while
    ``u_1 = u_2 = 0``); :meth:`reset` clears it.
    """

    kernel_step = staticmethod(smc_step)
    supports_setpoint = True
    config_options = ("law", "gains", "feedforward")

    def __init__(self, reference, *, law: ReachingLaw | None = None,
                 vehicle: VehicleParams | None = None, gains: Gains | None = None,
                 rate_hz: float = 1000.0, feedforward: bool = True, mode: str = "discrete"):
        super().__init__(reference, vehicle=vehicle, rate_hz=rate_hz)
        self.law = ImprovedLaw() if law is None else check_instance(law, ReachingLaw, "law")
        self.gains = Gains() if gains is None else check_instance(gains, Gains, "gains")
        self.feedforward = check_flag(feedforward, "feedforward")
        if mode not in SMC_MODES:
            raise _unknown_mode(mode)
        self.mode = mode
        p = self.vehicle
        A, B = linear_model(p)
        drive = NominalDrive(p.S_v, p.S_theta, p.k_T, p.k_R, p.k_e, p.l, p.r, p.u_max,
                             float(A[1, 0]), float(A[1, 1]), float(B[1, 0]))
        #: The exact ZOH model of the nominal vehicle the discrete design uses (None when
        #: continuous); the simulator reuses it for a nominal plant instead of recomputing it.
        self.design_plant: DiscretePlant | None = None
        zoh = _ZERO_ZOH
        if mode == "discrete":
            dp = self.design_plant = DiscretePlant.from_params(p, self.dt)
            zoh = ZOHModel(dp.phi_v, dp.gam_v, dp.phi_a, dp.gam_a)
        sp = (reference.v_d, reference.theta_d) if self._setpoint else (0.0, 0.0)
        g = self.gains
        self._design = SMCDesign(mode == "discrete", self.feedforward, self._setpoint,
                                 sp[0], sp[1], 1.0 / self.rate_hz, g.kx, g.ky, g.c0, g.c1,
                                 g.c2, drive, self.law.code, self.law.kernel_params, zoh)
        self.reset()

    @property
    def design(self) -> SMCDesign:
        """The design record :func:`smc_step` takes."""
        return self._design

    def initial_memory(self) -> HeldHeading:
        """No held heading yet (the first step holds the vehicle's own heading if ``z = 0``)."""
        return HeldHeading(False, 0.0)

    def describe(self) -> dict:
        """Mode, law, gains, nominal vehicle, rate and feedforward (JSON-ready)."""
        return {"controller": self.mode, "law": {"name": self.law.name,
                                                 "params": self.law.as_dict()},
                "gains": self.gains.as_dict(), "vehicle": self.vehicle.as_dict(),
                "rate_hz": self.rate_hz, "feedforward": self.feedforward}


def _unknown_mode(mode) -> ParameterError:
    return ParameterError(f"unknown SMC mode {mode!r}; choose from {', '.join(SMC_MODES)}")


register_controller("discrete", SMCController, mode="discrete",
                    description="SMC, discrete-time design for the exact zero-order-hold "
                                "model (default)")
register_controller("continuous", SMCController, mode="continuous",
                    description="SMC, the paper's continuous-time Eq 49-50 evaluated once "
                                "per sample")
