"""The double closed-loop sliding mode controller as a deployable object.

:class:`SMCController` needs no simulator: build it from the vehicle's nominal
parameters, the gains, a reaching law, the sample rate and a reference, then call
:meth:`SMCController.step` once per sample with the measured state. It is exactly
what :func:`agvsmc.simulator.simulate` calls.

One step (continuous-time design, Eq 7-8, 15-16, 45-50, evaluated at the sample):

1. reference derivatives ``X_d .. X_d''''``, ``Y_d .. Y_d''''`` at ``t``;
2. virtual inputs ``z = u_1 + i u_2`` and their first two derivatives (Eq 7-8 along Eq 3-4);
3. ``theta_d = arg z`` (held when ``z = 0``), wrapped ``e_theta``, the direction of Eq 16;
4. ``v_d`` and its derivatives; ``s_3`` (Eq 45) and ``u'_1`` (Eq 49);
5. ``d2v/dt2`` from the model with that ``u'_1``, hence ``d3z/dt3`` and ``d3theta_d/dt3``;
6. ``s_4`` (Eq 46) and ``u'_2`` (Eq 50); wheel voltages, clipped at ``u_max``.

With ``feedforward=False`` every derivative of ``v_d`` and ``theta_d`` is taken as 0
(the naive reading of the paper). The feedforward is exact while no voltage is clipped:
``d2v/dt2`` in step 5 comes from the unclipped ``u'_1`` (while clipped, the surfaces do not
follow the reaching law anyway).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

from .errors import NumericalError, ParameterError
from .frames import wrap_angle_scalar
from .inner_loop import (attitude_surface, attitude_voltage, discrete_attitude_voltage,
                         discrete_reaching_target, discrete_speed_voltage, saturate,
                         speed_surface, speed_voltage, taylor_step, wheel_voltages)
from .outer_loop import (desired_heading, heading_jerk, heading_phasor, heading_rates,
                         position_jerk, position_rates, speed_profile, travel_direction,
                         virtual_input)
from .reaching import ImprovedLaw, ReachingLaw, rate_by_code
from .validation import POSITIVE, Validated, check_real, param
from .vehicle import STATE_NAMES, DiscretePlant, VehicleParams, linear_model

__all__ = ["Gains", "Setpoint", "ControlSample", "SMCController", "control_law",
           "MIN_RATE_HZ", "MAX_RATE_HZ", "CONTROLLER_MODES"]

MIN_RATE_HZ = 10.0
MAX_RATE_HZ = 100_000.0
CONTROLLER_MODES = ("discrete", "continuous")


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


@dataclass(frozen=True)
class Setpoint:
    """Constant targets for the inner loop alone (no outer loop), as in Fig 5.

    Attributes
    ----------
    v_d : float
        Desired speed, m/s.
    theta_d : float
        Desired heading, rad.
    """

    v_d: float = 1.0
    theta_d: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "v_d", check_real(self.v_d, "v_d", owner="setpoint"))
        object.__setattr__(self, "theta_d", check_real(self.theta_d, "theta_d", owner="setpoint"))


class ControlSample(NamedTuple):
    """Everything one controller step computed (SI units)."""

    u_left: float
    u_right: float
    x_d: float
    y_d: float
    theta_d: float
    v_d: float
    e_x: float
    e_y: float
    e_theta: float
    e_v: float
    s3: float
    s4: float


def _show(state) -> str:
    return ", ".join(f"{n}={x:.6g}" for n, x in zip(STATE_NAMES, state))


def _check_state(state: Sequence[float]) -> tuple[float, ...]:
    try:
        n = len(state)
    except TypeError:
        raise ParameterError(f"state must be a sequence of 7 numbers "
                             f"({', '.join(STATE_NAMES)}), got {state!r}") from None
    if n != 7:
        raise ParameterError(f"state must have 7 entries ({', '.join(STATE_NAMES)}), got {n}")
    out = []
    for name, value in zip(STATE_NAMES, state):
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"state entry {name} must be a number, got {value!r}") from None
        if not math.isfinite(x):
            raise ParameterError(f"state entry {name} must be finite, got {x!r}")
        out.append(x)
    return tuple(out)


class SMCController:
    """Double closed-loop SMC of a differential-drive AGV (outer Eq 7-16, inner Eq 45-50).

    Parameters
    ----------
    reference : Trajectory or Setpoint
        A path ``(X_d(t), Y_d(t))`` (outer and inner loop) or constant ``v_d``,
        ``theta_d`` (inner loop only).
    law : ReachingLaw, optional
        Reaching law of both surfaces (default: the paper's improved law, Eq 36).
    vehicle : VehicleParams, optional
        Nominal parameters the controller is designed with.
    gains : Gains, optional
    rate_hz : float
        Sample rate, 10 Hz to 100 kHz.
    feedforward : bool
        Use the exact derivatives of ``v_d`` and ``theta_d`` (default) or take them as 0.
    controller : {"discrete", "continuous"}
        ``discrete`` (default, at every rate): the voltages that make the sliding
        variables of the exact zero-order-hold model follow ``s_{k+1} = s_k + T R(s_k)``
        (docs/discrete.md). ``continuous``: the paper's Eq 49-50 evaluated at each sample
        (emulation); its error grows with the sample period (sampling study: 20 times the
        discrete design's late error even at 10 kHz).

    Notes
    -----
    :meth:`step` takes the state ``(X, Y, theta, v, dv/dt, omega, domega/dt)`` as plain
    floats and returns ``(u_left, u_right)`` in volts, clipped to ``+-u_max``. The only
    memory between steps is the last desired heading (held while ``u_1 = u_2 = 0``);
    :meth:`reset` clears it.
    """

    def __init__(self, reference, *, law: ReachingLaw | None = None,
                 vehicle: VehicleParams | None = None, gains: Gains | None = None,
                 rate_hz: float = 1000.0, feedforward: bool = True,
                 controller: str = "discrete"):
        self.reference = reference
        self.law = ImprovedLaw() if law is None else law
        self.vehicle = VehicleParams() if vehicle is None else vehicle
        self.gains = Gains() if gains is None else gains
        if not isinstance(self.law, ReachingLaw):
            raise ParameterError(f"law must be a ReachingLaw, got {self.law!r}")
        self.rate_hz = check_real(rate_hz, "rate_hz")
        if not MIN_RATE_HZ <= self.rate_hz <= MAX_RATE_HZ:
            raise ParameterError(f"rate_hz must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}], "
                                 f"got {self.rate_hz:g}")
        self.feedforward = bool(feedforward)
        if controller not in CONTROLLER_MODES:
            raise ParameterError(f"unknown controller {controller!r}; choose from "
                                 f"{', '.join(CONTROLLER_MODES)}")
        self.mode = controller
        self._discrete = controller == "discrete"
        self._setpoint = isinstance(reference, Setpoint)
        if not self._setpoint and not hasattr(reference, "derivatives"):
            raise ParameterError(f"reference must be a Trajectory or a Setpoint, got {reference!r}")
        # plain floats for the hot path
        p = self.vehicle
        A, B = linear_model(p)
        self._ddv_coef = (float(A[1, 0]), float(A[1, 1]), float(B[1, 0]))
        self._motor = (p.S_v, p.S_theta, p.k_T, p.k_R, p.k_e, p.l, p.r, p.u_max)
        g = self.gains
        self._g = (g.kx, g.ky, g.c0, g.c1, g.c2)
        self._law_code = self.law.code
        self._law_params = self.law.kernel_params
        self._sp = ((reference.v_d, reference.theta_d) if self._setpoint else (0.0, 0.0))
        self._T = 1.0 / self.rate_hz
        self._phi_v, self._gam_v, self._phi_a, self._gam_a = _ZERO2, (0.0, 0.0), _ZERO3, (0.0, 0.0, 0.0)
        #: The exact ZOH model of the nominal vehicle the discrete design uses (None when
        #: continuous); the simulator reuses it for a nominal plant instead of recomputing it.
        self.design_plant: DiscretePlant | None = None
        if self._discrete:
            dp = self.design_plant = DiscretePlant.from_params(p, self._T)
            self._phi_v, self._gam_v = dp.phi_v, dp.gam_v
            self._phi_a, self._gam_a = dp.phi_a, dp.gam_a
        self.reset()

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz

    def reset(self) -> None:
        """Forget the held desired heading (call before a new run)."""
        self._theta_d_prev: float | None = None

    def step(self, t: float, state: Sequence[float]) -> tuple[float, float]:
        """Voltages ``(u_left, u_right)`` (V) for the measured ``state`` at time ``t`` (s).

        Raises
        ------
        ParameterError
            If ``state`` does not have 7 finite entries (the message names the entry).
        """
        d = self.step_detail(t, state)
        return d.u_left, d.u_right

    def step_detail(self, t: float, state: Sequence[float]) -> ControlSample:
        """As :meth:`step`, returning every intermediate signal as a :class:`ControlSample`.

        Raises
        ------
        ParameterError
            Bad ``state``.
        NumericalError
            If the control law overflows or yields non-finite voltages for this state.
        """
        state = _check_state(state)
        try:
            d = self._compute(t, *state)
        except (OverflowError, ZeroDivisionError):
            raise NumericalError(f"controller: the control law overflows float64 at "
                                 f"t = {t:g} s for state {_show(state)}") from None
        if not math.isfinite(d[0] + d[1]):
            raise NumericalError(f"controller: non-finite voltages at t = {t:g} s "
                                 f"for state {_show(state)}")
        return d

    def _compute(self, t, X, Y, th, v, dv, w, dw) -> ControlSample:
        if self._setpoint:
            xd = yd = _NO_REFERENCE
            has_prev, prev = True, 0.0
        else:
            xd, yd = self.reference.derivatives(t)
            has_prev = self._theta_d_prev is not None
            prev = self._theta_d_prev if has_prev else 0.0
        out = control_law(X, Y, th, v, dv, w, dw, xd, yd, has_prev, prev, self._setpoint,
                          self._sp, self.feedforward, self._discrete, self._T, self._g,
                          self._motor, self._ddv_coef, self._law_code, self._law_params,
                          self._phi_v, self._gam_v, self._phi_a, self._gam_a)
        if not self._setpoint:
            self._theta_d_prev = out[4]
        return ControlSample(*out)


_NO_REFERENCE = (0.0, 0.0, 0.0, 0.0, 0.0)
_ZERO2 = ((0.0, 0.0), (0.0, 0.0))
_ZERO3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def control_law(X, Y, th, v, dv, w, dw, xd, yd, has_prev, theta_d_prev, setpoint, sp,
                ff, discrete, T, gains, motor, ddv_coef, law_code, law_params,
                phi_v, gam_v, phi_a, gam_a):
    """One step of the double closed-loop SMC as a pure function of plain numbers.

    The single implementation behind :meth:`SMCController.step` and the compiled batch
    kernel. Arguments: the state; the reference derivatives ``xd, yd`` (5 each, ignored
    for a setpoint); the held desired heading (``has_prev``, ``theta_d_prev``);
    ``setpoint`` and ``sp = (v_d, theta_d)``; the flags ``ff`` (feedforward) and
    ``discrete``; the sample period ``T``; ``gains = (kx, ky, c0, c1, c2)``;
    ``motor = (S_v, S_theta, k_T, k_R, k_e, l, r, u_max)``; ``ddv_coef`` (Eq 31 as
    ``d2v/dt2 = a10 v + a11 dv/dt + b1 u'_1``); the law's code and 6 parameters
    (:func:`agvsmc.reaching.rate_by_code`); the discrete model (zeros when continuous).

    Returns
    -------
    tuple of 12 floats
        The fields of :class:`ControlSample`, in order.
    """
    kx, ky, c0, c1, c2 = gains
    S_v, S_th, k_T, k_R, k_e, l, r, u_max = motor

    if setpoint:
        x_d = y_d = e_x = e_y = math.nan
        theta_d = sp[1]
        e_th = wrap_angle_scalar(th - theta_d)
        v_d, dv_d, ddv_d = sp[0], 0.0, 0.0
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
        theta_d = desired_heading(z, theta_d_prev if has_prev else th)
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
    R3 = rate_by_code(law_code, law_params, s3)
    if discrete:
        inc, dv_d_next, _ = taylor_step(v_d, dv_d, ddv_d, 0.0, T)
        u1 = discrete_speed_voltage(phi_v, gam_v, c0, discrete_reaching_target(s3, T, R3),
                                    v, dv, v_d + inc, dv_d_next)
    else:
        u1 = speed_voltage(S_v, k_T, k_R, k_e, r, c0, R3, v, dv, dv_d, ddv_d)

    # d3theta_d/dt3 needs d2v/dt2, which this step's u'_1 determines (model, Eq 31)
    if ff and not setpoint:
        ddv = ddv_coef[0] * v + ddv_coef[1] * dv + ddv_coef[2] * u1
        dddP = position_jerk(rot, v, dv, ddv, w, dw)
        dddz = complex(virtual_input(kx, dddP.real, xd[3], xd[4]),
                       virtual_input(ky, dddP.imag, yd[3], yd[4]))
        dddth_d = heading_jerk(z, ddz, dddz, wz, dwz)

    # attitude channel (Eq 46, 50 or its discrete counterpart)
    s4 = attitude_surface(c1, c2, e_th, w - dth_d, dw - ddth_d)
    R4 = rate_by_code(law_code, law_params, s4)
    if discrete:
        inc, dth_next, ddth_next = taylor_step(theta_d, dth_d, ddth_d, dddth_d, T)
        u2 = discrete_attitude_voltage(phi_a, gam_a, c1, c2,
                                       discrete_reaching_target(s4, T, R4),
                                       e_th, w, dw, inc, dth_next, ddth_next)
    else:
        u2 = attitude_voltage(S_th, k_T, k_R, k_e, l, r, c1, c2, R4, w, dw,
                              dth_d, ddth_d, dddth_d)
    u_l, u_r = wheel_voltages(u1, u2)
    return (saturate(u_l, u_max), saturate(u_r, u_max), x_d, y_d, theta_d, v_d,
            e_x, e_y, e_th, e_v, s3, s4)
