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

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _jit
from ..errors import ParameterError
from ..laws.base import ReachingLaw, law_as_dict, law_from_dict, rate_by_code
from ..laws.improved import ImprovedLaw
from ..plant.discrete import DiscretePlant, motion_step, nodes_step
from ..plant.effects import MAX_DELAY
from ..plant.frames import wrap_angle_scalar
from ..plant.vehicle import State, VehicleParams, linear_model
from ..validation import (
    POSITIVE,
    Interval,
    Validated,
    check_flag,
    check_instance,
    check_real,
    choice,
    converted,
    flag,
    param,
    record,
)
from .base import ControlOutput, Controller, around, register_controller
from .inner_loop import (
    attitude_input_gain,
    attitude_surface,
    attitude_voltage,
    discrete_attitude_prediction,
    discrete_attitude_voltage,
    discrete_reaching_target,
    discrete_speed_prediction,
    discrete_speed_voltage,
    VoltageLimits,
    limit_voltages,
    speed_input_gain,
    speed_surface,
    speed_voltage,
    taylor_step,
    voltage_limits,
    wheel_voltages,
)
from .robust import (
    RobustTuning,
    bounded_estimate,
    delay_prediction,
    eso_gains,
    eso_update,
    estimate_bound,
    estimate_filter_gain,
    switching_term,
)
from .reference import reference_motion
from .outer_loop import (
    blend_rates,
    blend_weight,
    desired_heading,
    heading_jerk,
    heading_phasor,
    heading_rates,
    phasor_rates,
    position_jerk,
    position_rates,
    projected_speed,
    speed_profile,
    travel_direction,
    virtual_input,
)

__all__ = [
    "PAPER_GAINS",
    "Gains",
    "SMCController",
    "SMCDesign",
    "NominalDrive",
    "ZOHModel",
    "SMCMemory",
    "smc_step",
    "smc_delayed_step",
    "SMCDelayMemory",
    "SMCDelayDesign",
    "SMC_MODES",
    "ESTIMATORS",
    "SWITCHING",
    "SMCOptions",
]

#: The two designs of :class:`SMCController`.
SMC_MODES = ("discrete", "continuous")
#: Estimators of the lumped disturbance: none, the one-sample-delayed estimate of the
#: discrete design, the extended state observer of the continuous design.
ESTIMATORS = ("none", "delay", "eso")
#: Switching term added to the reaching law: none, ``-K sgn(s)``, ``-K sat(s / phi)``.
SWITCHING = ("none", "sign", "boundary")
_NONE, _DELAY, _ESO = 0, 1, 2


@dataclass(frozen=True, kw_only=True)
class Gains(Validated):
    """Surface and outer-loop gains.

    ``kx, ky`` (outer loop, Eq 7-8) set the position-error decay ``e^{-k t}``; ``c0``
    (Eq 45) the speed-error decay on the surface; ``c1, c2`` (Eq 46) the heading-error
    dynamics ``p^2 + c2 p + c1`` on the surface; ``v_blend``: below this path speed the
    outer loop blends from Eq 15-16 into the parking law, which holds the path's heading at
    rest (docs/controller.md, "Parking"). The paper gives no gains: a gain left out (None)
    comes from ``preset``, ``"paper"`` (the values agvsmc has always used, ``kx = ky = 1``,
    ``c0 = 3``, a double pole at -5 1/s: :data:`PAPER_GAINS`) or ``"rule"`` (the design rule
    of docs/design-rule.md, from the rate and the drive: :meth:`from_rule`), and
    :meth:`resolved` gives the numbers the controller runs with.
    """

    label = "gains"

    preset: str = choice(
        "rule",
        ("rule", "paper"),
        "where the gains left out come from: paper (kx = ky = 1, c0 = 3, c1 = 25, c2 = 10) "
        "or rule (from the rate and the drive, docs/design-rule.md)",
    )
    kx: float | None = param(
        None, POSITIVE, "outer-loop gain on e_X, 1/s (default: the preset's)", optional=True
    )
    ky: float | None = param(
        None, POSITIVE, "outer-loop gain on e_Y, 1/s (default: the preset's)", optional=True
    )
    c0: float | None = param(
        None, POSITIVE, "speed surface coefficient c_0, 1/s (default: the preset's)", optional=True
    )
    c1: float | None = param(
        None,
        POSITIVE,
        "attitude surface coefficient c_1, 1/s^2 (default: the preset's)",
        optional=True,
    )
    c2: float | None = param(
        None,
        POSITIVE,
        "attitude surface coefficient c_2, 1/s (default: the preset's)",
        optional=True,
    )
    v_blend: float = param(
        0.2,
        Interval(1e-3, 100.0, low_open=False, high_open=False),
        "path speed below which the outer loop blends from Eq 15-16 into the parking law, m/s",
    )

    def __eq__(self, other: object) -> bool:
        """Equal to gains that run the same: with the ``paper`` preset a gain left out is
        its paper value (``Gains() == Gains(c0=3.0)``); the rule's depend on the rate, so
        with ``rule`` the gains given must be the same."""
        if not isinstance(other, Gains):
            return NotImplemented
        if self.preset == other.preset == "paper":
            return self.resolved(1000.0).as_dict() == other.resolved(1000.0).as_dict()
        return self.as_dict() == other.as_dict()

    def __hash__(self) -> int:
        same = self.resolved(1000.0) if self.preset == "paper" else self
        return hash(tuple(same.as_dict().items()))

    def resolved(
        self,
        rate_hz: float,
        vehicle: VehicleParams | None = None,
        sensors=None,
        *,
        emulated: bool = False,
    ) -> "Gains":
        """These gains with each one left out taken from :attr:`preset` (the rule's for
        ``rate_hz``, ``vehicle`` and ``sensors``).

        Parameters
        ----------
        rate_hz : float
            Controller rate, Hz.
        vehicle : VehicleParams, optional
            The nominal vehicle of the design (default: the paper's).
        sensors : Sensors, optional
            What the controller is given (default: the exact state).
        emulated : bool, optional
            For a continuous design (default False; the rule's ``emulated``).

        Returns
        -------
        Gains
            Every gain a number.
        """
        if self.preset == "paper":
            base = PAPER_GAINS
        else:
            from .design_rule import rule_gains

            base = rule_gains(rate_hz, vehicle, sensors, emulated=emulated)
        given = {k: getattr(self, k) for k in base if getattr(self, k) is not None}
        return dataclasses.replace(self, **{**base, **given})

    @classmethod
    def from_rule(
        cls,
        rate_hz: float,
        vehicle: VehicleParams | None = None,
        sensors=None,
        *,
        emulated: bool = False,
        **given,
    ) -> "Gains":
        """The gains of the design rule (:func:`agvsmc.control.design_rule.rule_gains`,
        docs/design-rule.md) for a rate, a nominal vehicle and sensors, as numbers.

        Parameters
        ----------
        rate_hz : float
            Controller rate, Hz.
        vehicle : VehicleParams, optional
            The nominal vehicle of the design (default: the paper's).
        sensors : Sensors, optional
            What the controller is given (default: the exact state).
        emulated : bool, optional
            For a continuous design (default False; the rule's ``emulated``).
        **given
            Gains that take precedence (e.g. ``v_blend``).

        Returns
        -------
        Gains
        """
        rule = cls(**{**given, "preset": "rule"})
        return rule.resolved(rate_hz, vehicle, sensors, emulated=emulated)


#: The gains of the ``paper`` preset (:class:`Gains`): the outer loop at 1 1/s, the speed
#: surface at 3 1/s, the attitude surface a double pole at -5 1/s.
PAPER_GAINS = {"kx": 1.0, "ky": 1.0, "c0": 3.0, "c1": 25.0, "c2": 10.0}


@dataclass(frozen=True, kw_only=True)
class SMCOptions(Validated):
    """The SMC's own options (every SMC registration: ``discrete``, ``continuous-eso``,
    ``smc-sign`` ...): ``[controller.options]`` of a configuration file."""

    label = "controller.options"

    law: ReachingLaw = converted(
        ImprovedLaw,
        ReachingLaw,
        "reaching law of both surfaces (name and params)",
        to_dict=law_as_dict,
        from_dict=law_from_dict,
        cli={"flag": "--law", "params": ("-p", "--param")},
    )
    gains: Gains = record(Gains, "surface and outer-loop gains", cli="gain")
    robust: RobustTuning = record(RobustTuning, "tuning of the robust designs", cli="robust")
    feedforward: bool = flag(
        True, "exact derivatives of v_d and theta_d (false: taken as 0, the naive reading)"
    )
    delay: float | None = param(
        None,
        Interval(0.0, MAX_DELAY, low_open=False, high_open=False),
        "input delay the discrete design predicts over, samples (default: the run's, "
        "effects.delay; 0: none)",
        optional=True,
    )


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
    limits: VoltageLimits  # the supply and the motor driver's limits


class ZOHModel(NamedTuple):
    """The exact zero-order-hold model of the nominal drive the discrete design uses
    (zeros for the continuous design): as :class:`~agvsmc.plant.DiscretePlant`."""

    phi_v: tuple
    gam_v: tuple
    phi_a: tuple
    gam_a: tuple


class DelayModel(NamedTuple):
    """The known input delay of the discrete design (docs/discrete.md, "A known input
    delay"): the nominal vehicle over a whole hold and over the delay's fraction, and the
    surfaces' input gains that turn the delayed estimates into voltages."""

    whole: int  # whole samples n of the delay
    fraction: float  # its fraction f of a sample
    tau: float  # the delay (n + f) T, s (0: none, the plain design)
    # the plants have no nodes (()): their quadrature is SMCDelayDesign.nodes (nodes_step)
    full: DiscretePlant  # the nominal vehicle over T (linear channels)
    part: DiscretePlant  # over f T (the full hold when f = 0)
    rest: DiscretePlant  # over (1 - f) T (the full hold when f = 0)
    n_part: int  # rows of the fraction's quadrature nodes in SMCDelayDesign.nodes (0: f = 0)
    g3: float  # ds3/du'_1 over one hold (the inverted gain)
    g4: float  # ds4/du'_2


_DELAYS = Interval(0.0, MAX_DELAY, low_open=False, high_open=False)
#: Commands the history keeps: this sample's, the whole samples of :data:`MAX_DELAY`
#: and one more (the one under way with a fraction).
COMMANDS = int(MAX_DELAY) + 2
assert COMMANDS == 7  # (smc_kernel shifts the history by hand)


class SMCDesign(NamedTuple):
    """Everything :func:`smc_step` needs, as numbers (the controller's :attr:`design`)."""

    discrete: bool
    feedforward: bool
    setpoint: bool
    v_d: float  # setpoint speed, m/s (setpoint only)
    theta_d: float  # setpoint heading, rad (setpoint only)
    T: float  # sample period, s
    kx: float
    ky: float
    c0: float
    c1: float
    c2: float
    v_blend: float  # path speed below which the outer loop blends into parking, m/s
    drive: NominalDrive
    law_code: int
    law_params: tuple
    zoh: ZOHModel
    estimator: int  # 0 none, 1 delayed estimate (discrete), 2 observer (continuous)
    alpha: float  # per-sample gain of the estimate's low-pass (1: none)
    l1: float  # observer gains (continuous)
    l2: float
    K3: float  # switching gains (0: none) and boundary layers (0: sign)
    K4: float
    phi3: float
    phi4: float
    bound3: float  # the largest delayed estimates the voltage can cancel (bounded_estimate)
    bound4: float


class SMCMemory(NamedTuple):
    """The SMC's memory between samples."""

    held: bool  # a desired heading is held (Eq 15 when u_1 = u_2 = 0)
    theta_d: float  # the last desired heading, rad
    theta_p: float  # the last heading of the path (held where it rests), rad
    predicted: bool  # the predictions below are those of the last sample
    s3_pred: float  # delayed estimate: the nominal model's s3, e_theta, de, dde now
    e_pred: float
    de_pred: float
    dde_pred: float
    n_est: int  # delayed estimates made so far
    f3: float  # the last two filtered estimates of each channel
    f3b: float
    f4: float
    f4b: float
    z3: float  # observer: estimates of s3 and D3, and the nominal ds3/dt
    w3: float
    r3: float
    z4: float
    w4: float
    r4: float


_START = SMCMemory(
    False,
    0.0,
    0.0,
    False,
    0.0,
    0.0,
    0.0,
    0.0,
    0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
)


class SMCDelayDesign(NamedTuple):
    """The design of the SMC with a known input delay: the SMC's and the delay's model,
    and the position quadrature's nodes of the delay's fraction (``delay.n_part`` rows)
    and of a whole hold, as :attr:`~agvsmc.plant.DiscretePlant.nodes`, in one array: the
    design's only array, read once a sample (numba counts the references to the arrays
    of a record each time the record is read, atomically: more than the prediction
    costs)."""

    base: SMCDesign
    delay: DelayModel
    nodes: np.ndarray

    def __eq__(self, other: object) -> bool:
        """Field by field, the nodes by value."""
        if not isinstance(other, SMCDelayDesign):
            return NotImplemented
        return (
            self.base == other.base
            and self.delay == other.delay
            and np.array_equal(self.nodes, other.nodes)
        )

    def __ne__(self, other: object) -> bool:
        return not self == other

    def __hash__(self) -> int:
        return hash((self.base, self.delay))


class SMCDelayMemory(NamedTuple):
    """The memory of the SMC with a known input delay: the SMC's, the commands on their
    way and the nominal model's prediction of the state now."""

    inner: SMCMemory
    history: tuple  # the last COMMANDS commands, newest first: u_L, u_R of k-1, of k-2 ...
    plant_next: tuple  # the nominal (v, dv, theta, omega, domega) predicted for now


_START_DELAYED = SMCDelayMemory(_START, (0.0,) * (2 * COMMANDS), (0.0,) * 5)


_ZERO_ZOH = ZOHModel(
    ((0.0, 0.0), (0.0, 0.0)),
    (0.0, 0.0),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    (0.0, 0.0, 0.0),
)


@_jit.inlined_twin
def smc_step(d, memory, t, x, xd, yd, hd):
    """One step of the double closed-loop SMC as a pure function of plain numbers
    (:func:`smc_core` with the delayed estimate measured on the surfaces).

    Parameters
    ----------
    d, memory, t, x, xd, yd, hd
        As :func:`smc_core`.

    Returns
    -------
    ControlOutput, SMCMemory
    """
    return smc_core(d, memory, t, x, xd, yd, hd, False, 0.0, 0.0)


@_jit.inlined_twin
def smc_core(d, memory, t, x, xd, yd, hd, measured, delta3_given, delta4_given):
    """One step of the double closed-loop SMC as a pure function of plain numbers.

    Parameters
    ----------
    d : SMCDesign
        The design.
    memory : SMCMemory
        The held desired heading and the disturbance estimator's state.
    t : float
        Time, s (unused: the reference is already evaluated).
    x : State
        The measured state.
    xd, yd, hd : tuple of 5 floats
        ``X_d .. X_d''''``, ``Y_d .. Y_d''''`` and the heading channel at ``t`` (ignored
        for a setpoint).
    measured : bool
        Whether the disturbances of the last hold are given (``delta3_given``,
        ``delta4_given``, in the units of ``s3`` and ``s4``: with a known input delay,
        :func:`smc_kernel`) instead of measured on the surfaces against the last
        prediction.
    delta3_given, delta4_given : float
        Those disturbances.

    Returns
    -------
    ControlOutput, SMCMemory
        The step's signals and the memory for the next step.
    """
    X, Y, th, v, dv, w, dw = x  # State, in its field order
    kx, ky, c0, c1, c2 = d.kx, d.ky, d.c0, d.c1, d.c2
    dr = d.drive
    T = d.T
    ff = d.feedforward

    # the outer loop: Eq 7-8 for z; zeta = z for the heading (Eq 15-16) while the path
    # moves faster than v_blend (forwards), the parking law at rest, a blend in between
    paper = True
    lam = (1.0, 0.0, 0.0, 0.0)
    tau = (0j, 0j, 0j, 0j)
    sig = 1.0
    z = dz = ddz = zeta = dzeta = ddzeta = 0j
    theta_p = memory.theta_p
    if d.setpoint:
        x_d = y_d = e_x = e_y = math.nan
        theta_d = d.theta_d
        e_th = wrap_angle_scalar(th - theta_d)
        v_d, dv_d, ddv_d = d.v_d, 0.0, 0.0
        dth_d = ddth_d = dddth_d = 0.0
        wz = dwz = 0j
        rot = 1.0 + 0j
    else:
        x_d, y_d = xd[0], yd[0]
        e_x, e_y = X - x_d, Y - y_d
        rot = heading_phasor(th)
        dP, ddP = position_rates(rot, v, dv, w)
        z = complex(virtual_input(kx, X, xd[0], xd[1]), virtual_input(ky, Y, yd[0], yd[1]))
        dz = complex(
            virtual_input(kx, dP.real, xd[1], xd[2]), virtual_input(ky, dP.imag, yd[1], yd[2])
        )
        ddz = complex(
            virtual_input(kx, ddP.real, xd[2], xd[3]), virtual_input(ky, ddP.imag, yd[2], yd[3])
        )
        if hd[4] == 1.0 and xd[1] * xd[1] + yd[1] * yd[1] >= d.v_blend * d.v_blend:
            # forwards at v_blend or faster: lambda = 1, Eq 15-16 (what reference_motion
            # and blend_weight give there, without their cost on every sample)
            theta_p = hd[0] if hd[0] == hd[0] else math.atan2(yd[1], xd[1])
            zeta, dzeta, ddzeta = z, dz, ddz
        else:
            ref = reference_motion(xd, yd, hd, memory.theta_p if memory.held else th)
            theta_p = ref.theta
            sig = ref.direction
            lam = blend_weight(sig * ref.v, sig * ref.dv, sig * ref.ddv, sig * ref.dddv, d.v_blend)
            if lam[0] == 1.0 and sig == 1.0:
                zeta, dzeta, ddzeta = z, dz, ddz
            else:
                paper = False
                tau = phasor_rates(ref.theta, ref.omega, ref.domega, ref.ddomega)
                zeta, dzeta, ddzeta, _ = blend_rates(lam, sig, d.v_blend, tau, z, dz, ddz, 0j)
        theta_d = desired_heading(zeta, memory.theta_d if memory.held else th)
        e_th = wrap_angle_scalar(th - theta_d)
        if ff:
            wz, dwz = heading_rates(zeta, dzeta, ddzeta)
        else:
            wz, dwz = 0j, 0j
        dth_d, ddth_d = wz.imag, dwz.imag
        if paper:
            v_d, dv_d, ddv_d = speed_profile(travel_direction(e_th), z, wz, dwz)
        else:
            v_d, dv_d, ddv_d = projected_speed(
                travel_direction(e_th), z, dz, ddz, theta_d, dth_d, ddth_d
            )
            if not ff:
                dv_d = ddv_d = 0.0
        dddth_d = 0.0

    est = d.estimator
    held, theta_held = memory.held, memory.theta_d
    if not d.setpoint:
        held, theta_held = True, theta_d

    # speed channel (Eq 45, 49 or its discrete counterpart)
    e_v = v - v_d
    s3 = speed_surface(c0, e_v, dv - dv_d)
    R3 = rate_by_code(d.law_code, d.law_params, s3) + switching_term(s3, d.K3, d.phi3)
    p3 = f3 = 0.0
    z3 = w3 = 0.0
    if est == _DELAY and memory.predicted:
        delta3 = delta3_given if measured else s3 - memory.s3_pred
        p3, f3 = delay_prediction(delta3, memory.f3, memory.f3b, memory.n_est, d.alpha)
        p3, f3 = bounded_estimate(p3, d.bound3), bounded_estimate(f3, d.bound3)
    elif est == _ESO:
        z3, w3 = eso_update(memory.predicted, memory.z3, memory.w3, memory.r3, s3, d.l1, d.l2, T)
        R3 = R3 - w3
    if d.discrete:
        inc, dv_d_next, _ = taylor_step(v_d, dv_d, ddv_d, 0.0, T)
        u1 = discrete_speed_voltage(
            d.zoh.phi_v,
            d.zoh.gam_v,
            c0,
            discrete_reaching_target(s3, T, R3) - p3,
            v,
            dv,
            v_d + inc,
            dv_d_next,
        )
    else:
        inc = dv_d_next = 0.0
        u1 = speed_voltage(dr.S_v, dr.k_T, dr.k_R, dr.k_e, dr.r, c0, R3, v, dv, dv_d, ddv_d)

    # d3theta_d/dt3 needs d2v/dt2, which this step's u'_1 determines (model, Eq 31)
    if ff and not d.setpoint:
        ddv = dr.ddv_v * v + dr.ddv_dv * dv + dr.ddv_u * u1
        dddP = position_jerk(rot, v, dv, ddv, w, dw)
        dddz = complex(
            virtual_input(kx, dddP.real, xd[3], xd[4]), virtual_input(ky, dddP.imag, yd[3], yd[4])
        )
        if paper:
            dddzeta = dddz
        else:
            dddzeta = blend_rates(lam, sig, d.v_blend, tau, z, dz, ddz, dddz)[3]
        dddth_d = heading_jerk(zeta, ddzeta, dddzeta, wz, dwz)

    # attitude channel (Eq 46, 50 or its discrete counterpart)
    de_th, dde_th = w - dth_d, dw - ddth_d
    s4 = attitude_surface(c1, c2, e_th, de_th, dde_th)
    R4 = rate_by_code(d.law_code, d.law_params, s4) + switching_term(s4, d.K4, d.phi4)
    p4 = f4 = 0.0
    z4 = w4 = 0.0
    if est == _DELAY and memory.predicted:
        # the heading error is compared wrapped: a turn through +-pi is not a disturbance
        delta4 = delta4_given
        if not measured:
            delta4 = (
                c1 * wrap_angle_scalar(e_th - memory.e_pred)
                + c2 * (de_th - memory.de_pred)
                + (dde_th - memory.dde_pred)
            )
        p4, f4 = delay_prediction(delta4, memory.f4, memory.f4b, memory.n_est, d.alpha)
        p4, f4 = bounded_estimate(p4, d.bound4), bounded_estimate(f4, d.bound4)
    elif est == _ESO:
        z4, w4 = eso_update(memory.predicted, memory.z4, memory.w4, memory.r4, s4, d.l1, d.l2, T)
        R4 = R4 - w4
    if d.discrete:
        inc4, dth_next, ddth_next = taylor_step(theta_d, dth_d, ddth_d, dddth_d, T)
        u2 = discrete_attitude_voltage(
            d.zoh.phi_a,
            d.zoh.gam_a,
            c1,
            c2,
            discrete_reaching_target(s4, T, R4) - p4,
            e_th,
            w,
            dw,
            inc4,
            dth_next,
            ddth_next,
        )
    else:
        inc4 = dth_next = ddth_next = 0.0
        u2 = attitude_voltage(
            dr.S_theta,
            dr.k_T,
            dr.k_R,
            dr.k_e,
            dr.l,
            dr.r,
            c1,
            c2,
            R4,
            w,
            dw,
            dth_d,
            ddth_d,
            dddth_d,
        )
    u_l, u_r = wheel_voltages(u1, u2)
    u_l, u_r = limit_voltages(dr.limits, u_l, u_r, x)
    out = ControlOutput(u_l, u_r, x_d, y_d, theta_d, v_d, e_x, e_y, e_th, e_v, s3, s4)
    if est == _NONE:
        return out, SMCMemory(
            held,
            theta_held,
            theta_p,
            False,
            0.0,
            0.0,
            0.0,
            0.0,
            0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )
    # what the nominal model makes of the voltages actually applied (clipped)
    u1a, u2a = u_l + u_r, u_r - u_l
    if est == _DELAY:
        s3_next = discrete_speed_prediction(
            d.zoh.phi_v, d.zoh.gam_v, c0, v, dv, u1a, v_d + inc, dv_d_next
        )
        e_next, de_next, dde_next = discrete_attitude_prediction(
            d.zoh.phi_a, d.zoh.gam_a, e_th, w, dw, u2a, inc4, dth_next, ddth_next
        )
        n_est = memory.n_est + 1 if memory.predicted else 0
        return out, SMCMemory(
            held,
            theta_held,
            theta_p,
            True,
            s3_next,
            e_next,
            de_next,
            dde_next,
            n_est,
            f3,
            memory.f3,
            f4,
            memory.f4,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )
    # observer: the rate asked for, corrected for clipping (du'/dR = k_T S, Eq 49-50)
    r3 = R3 + (u1a - u1) / (dr.k_T * dr.S_v)
    r4 = R4 + (u2a - u2) / (dr.k_T * dr.S_theta)
    return out, SMCMemory(
        held,
        theta_held,
        theta_p,
        True,
        0.0,
        0.0,
        0.0,
        0.0,
        0,
        0.0,
        0.0,
        0.0,
        0.0,
        z3,
        w3,
        r3,
        z4,
        w4,
        r4,
    )


def delay_filter_bandwidth(delay: float, T: float) -> float:
    """The delayed estimate's low-pass with a known input delay of ``delay`` samples,
    rad/s: its time constant the loop's whole lag, the delay and the estimate's own
    sample, ``(delay + 1) T`` (docs/discrete.md, "A known input delay").

    Parameters
    ----------
    delay : float
        Samples.
    T : float
        Sample period, s.

    Returns
    -------
    float
    """
    return 1.0 / ((delay + 1.0) * T)


@_jit.twin
def shifted_signal(a, tau: float):
    """A signal and its first four derivatives ``a`` (``a[j]`` the j-th) ``tau`` later,
    by their Taylor series (exact for a polynomial of degree 4).

    Parameters
    ----------
    a : tuple of 5 floats
    tau : float
        s.

    Returns
    -------
    tuple of 5 floats
    """
    t2 = tau * tau / 2.0
    t3 = t2 * tau / 3.0
    t4 = t3 * tau / 4.0
    return (
        a[0] + tau * a[1] + t2 * a[2] + t3 * a[3] + t4 * a[4],
        a[1] + tau * a[2] + t2 * a[3] + t3 * a[4],
        a[2] + tau * a[3] + t2 * a[4],
        a[3] + tau * a[4],
        a[4],
    )


@_jit.inlined_twin
def delayed_state(d, memory, x):
    """The state when the command computed now reaches the motors: ``x`` propagated over
    the known delay by the nominal model with the commands already on their way (and the
    delayed estimates of the disturbance as voltages; none for ``discrete-nominal``).

    Parameters
    ----------
    d : SMCDelayDesign
    memory : SMCDelayMemory
        Its ``history`` of commands; ``inner.f3``, ``inner.f4`` the filtered estimates.
    x : State
        The measured state now.

    Returns
    -------
    State
        At ``t + tau``.
    """
    dl = d.delay
    h = memory.history
    du1 = 0.0
    du2 = 0.0
    if d.base.estimator == _DELAY:
        du1 = memory.inner.f3 / dl.g3
        du2 = memory.inner.f4 / dl.g4
    add_l = 0.5 * (du1 - du2)
    add_r = 0.5 * (du1 + du2)
    n = dl.whole
    xs = x
    nodes = d.nodes
    first = dl.n_part
    count = len(nodes) - first
    if dl.fraction > 0.0:  # the rest of the hold under way: the command of k - n - 1
        xs = nodes_step(dl.part, nodes, 0, first, xs, h[2 * n] + add_l, h[2 * n + 1] + add_r)
    for m in range(n, 0, -1):  # then the commands of k - n .. k - 1, a hold each
        xs = nodes_step(
            dl.full, nodes, first, count, xs, h[2 * m - 2] + add_l, h[2 * m - 1] + add_r
        )
    return xs


@_jit.inlined_twin
def applied_prediction(dl, history, x):
    """The nominal model's state one hold after ``x`` under the voltages the motors get
    over that hold with the known delay (``history`` newest first, this sample's command
    included): what the next sample's measured state is compared with. Only the linear
    channels (:func:`~agvsmc.plant.discrete.motion_step`): the disturbance is measured
    on the speed and attitude, not the position.

    Parameters
    ----------
    dl : DelayModel
    history : tuple
        The commands, newest first (``u_L, u_R`` of k, of k-1, ...).
    x : State
        The measured state now.

    Returns
    -------
    v, dv_dt, theta, omega, domega_dt : float
        At the next sample.
    """
    n = dl.whole
    if dl.fraction > 0.0:
        xs = motion_step(dl.part, x, history[2 * n + 2], history[2 * n + 3])
        return motion_step(
            dl.rest,
            State(0.0, 0.0, xs[2], xs[0], xs[1], xs[3], xs[4]),
            history[2 * n],
            history[2 * n + 1],
        )
    return motion_step(dl.full, x, history[2 * n], history[2 * n + 1])


@_jit.inlined_twin
def smc_delayed_step(d, memory, t, x, xd, yd, hd):
    """The step with a known input delay ``tau``: :func:`smc_core` at ``t + tau`` on the
    predicted state (:func:`delayed_state`) and the reference ``tau`` ahead
    (:func:`shifted_signal`), the last hold's disturbance measured against
    :func:`applied_prediction`; its position errors are reported against the reference
    now.

    Parameters
    ----------
    d : SMCDelayDesign
    memory : SMCDelayMemory
    t, x, xd, yd, hd
        As :func:`smc_step`.

    Returns
    -------
    ControlOutput, SMCDelayMemory
    """
    dl = d.delay
    tau = dl.tau
    b = d.base
    inner = memory.inner
    xs = delayed_state(d, memory, x)
    # the disturbance of the last hold: the measured state against the nominal model's
    # prediction of it under the voltages the motors had
    nx = memory.plant_next
    delta3 = b.c0 * (x.v - nx[0]) + (x.dv_dt - nx[1])
    delta4 = (
        b.c1 * wrap_angle_scalar(x.theta - nx[2]) + b.c2 * (x.omega - nx[3]) + (x.domega_dt - nx[4])
    )
    if b.setpoint:
        out, mem = smc_core(b, inner, t + tau, xs, xd, yd, hd, True, delta3, delta4)
    else:
        hds = (hd[0], hd[1], hd[2], hd[3], hd[4])
        if hd[0] == hd[0]:
            sh = shifted_signal((hd[0], hd[1], hd[2], hd[3], 0.0), tau)
            hds = (sh[0], sh[1], sh[2], sh[3], hd[4])
        out, mem = smc_core(
            b,
            inner,
            t + tau,
            xs,
            shifted_signal(xd, tau),
            shifted_signal(yd, tau),
            hds,
            True,
            delta3,
            delta4,
        )
    return _delayed_output(dl, b.setpoint, memory, mem, out, x, xd, yd)


@_jit.inlined_twin
def _delayed_output(dl, setpoint, memory, mem, out, x, xd, yd):
    """With a known delay: the step's output with the position errors against the
    reference now, and the memory with this command in the history and the nominal
    prediction of the next sample's state."""
    h = memory.history
    history = (
        out.u_left,
        out.u_right,
        h[0],
        h[1],
        h[2],
        h[3],
        h[4],
        h[5],
        h[6],
        h[7],
        h[8],
        h[9],
        h[10],
        h[11],
    )
    nxt = applied_prediction(dl, history, x)
    x_d, y_d, e_x, e_y = out.x_d, out.y_d, out.e_x, out.e_y
    if not setpoint:
        x_d, y_d = xd[0], yd[0]
        e_x, e_y = x.X - x_d, x.Y - y_d
    return ControlOutput(
        out.u_left,
        out.u_right,
        x_d,
        y_d,
        out.theta_d,
        out.v_d,
        e_x,
        e_y,
        out.e_theta,
        out.e_v,
        out.s3,
        out.s4,
    ), SMCDelayMemory(mem, history, nxt)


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
    estimator : {"delay", "eso", "none"}, optional
        Estimate of the lumped disturbance, subtracted (docs/robust.md): ``delay``, the
        one-sample-delayed estimate from the exact nominal ZOH model, predicted one sample
        ahead (discrete design only; its default); ``eso``, an extended state observer of
        each sliding variable (continuous design only); ``none`` (the continuous design's
        default: the paper's law as printed).
    switching : {"none", "sign", "boundary"}
        A switching term added to the reaching law: ``-K sgn(s)`` or, with a boundary
        layer, ``-K sat(s / phi)`` (gains and layer from ``robust``).
    robust : RobustTuning, optional
        Switching gains, boundary layer, the estimate's filter and the observer's bandwidth.
    sensors : Sensors, optional
        What the controller is given (default None: the exact state). With the ``rule``
        preset the gains follow it (docs/design-rule.md: a measured state caps the
        surfaces at 0.3 x the pose-fix rate); a real-time loop that feeds the estimator's
        estimate passes the same sensors as its simulation.
    delay : float, optional
        The input delay the discrete designs predict over, samples, 0 to 5 (default
        None: ``drive_delay``; docs/discrete.md, "A known input delay").
    drive_delay : float
        The run's input delay, samples (``effects.delay``; a run passes its own), which
        the discrete designs know unless ``delay`` is given.

    Notes
    -----
    :meth:`step` takes the state ``(X, Y, theta, v, dv/dt, omega, domega/dt)`` as plain
    floats and returns ``(u_left, u_right)`` in volts, clipped to ``+-u_max``. The memory
    between steps (:class:`SMCMemory`) is the last desired heading (held while
    ``u_1 = u_2 = 0``) and the disturbance estimator's state; :meth:`reset` clears it.
    """

    kernel_step = staticmethod(smc_step)
    supports_setpoint = True
    Options = SMCOptions
    takes_sensors = True
    takes_delay = True

    def __init__(
        self,
        reference,
        *,
        law: ReachingLaw | None = None,
        vehicle: VehicleParams | None = None,
        gains: Gains | None = None,
        rate_hz: float = 1000.0,
        feedforward: bool = True,
        mode: str = "discrete",
        estimator: str | None = None,
        switching: str = "none",
        robust: RobustTuning | None = None,
        sensors=None,
        delay: float | None = None,
        drive_delay: float = 0.0,
    ):
        super().__init__(reference, vehicle=vehicle, rate_hz=rate_hz)
        self.law = ImprovedLaw() if law is None else check_instance(law, ReachingLaw, "law")
        gains = Gains() if gains is None else check_instance(gains, Gains, "gains")
        #: What it is given (None: the exact state); the ``rule`` preset's gains follow it.
        self.sensors = sensors
        self.feedforward = check_flag(feedforward, "feedforward")
        self.robust = (
            RobustTuning() if robust is None else check_instance(robust, RobustTuning, "robust")
        )
        if mode not in SMC_MODES:
            raise _unknown_mode(mode)
        #: The gains it runs with (:meth:`Gains.resolved`: none left out).
        self.gains = gains.resolved(
            self.rate_hz, self.vehicle, sensors, emulated=mode == "continuous"
        )
        if estimator is None:
            estimator = "delay" if mode == "discrete" else "none"
        if estimator not in ESTIMATORS:
            raise ParameterError(
                f"unknown estimator {estimator!r}; choose from {', '.join(ESTIMATORS)}"
            )
        if switching not in SWITCHING:
            raise ParameterError(
                f"unknown switching {switching!r}; choose from {', '.join(SWITCHING)}"
            )
        if estimator == "delay" and mode != "discrete":
            raise ParameterError(
                "estimator 'delay' needs the discrete design (it predicts "
                "with the exact zero-order-hold model)"
            )
        if estimator == "eso" and mode != "continuous":
            raise ParameterError(
                "estimator 'eso' is the continuous design's observer; the "
                "discrete design uses 'delay'"
            )
        self.mode, self.estimator, self.switching = mode, estimator, switching
        T = self.dt
        tune = self.robust
        #: The input delay the design predicts over, samples (0: none).
        self.delay = self._known_delay(delay, drive_delay, mode)
        #: The low-pass of the delayed estimate, rad/s (0: none): the tuning's, or with a
        #: known delay and none given, ``1 / ((delay + 1) T)`` (delay_filter_bandwidth).
        self.estimate_bandwidth = tune.estimate_bandwidth
        if self.estimate_bandwidth == 0.0 and self.delay > 0.0:
            self.estimate_bandwidth = delay_filter_bandwidth(self.delay, T)
        alpha = estimate_filter_gain(self.estimate_bandwidth, T)
        l1 = l2 = 0.0
        if estimator == "eso":
            l1, l2 = eso_gains(tune.observer_bandwidth, T)
        K3 = K4 = phi3 = phi4 = 0.0
        if switching != "none":
            K3, K4 = tune.K_speed, tune.K_attitude
            if switching == "boundary":
                phi3, phi4 = tune.boundary_layer * K3 * T, tune.boundary_layer * K4 * T
        p = self.vehicle
        A, B = linear_model(p)
        drive = NominalDrive(
            p.S_v,
            p.S_theta,
            p.k_T,
            p.k_R,
            p.k_e,
            p.l,
            p.r,
            p.u_max,
            float(A[1, 0]),
            float(A[1, 1]),
            float(B[1, 0]),
            voltage_limits(p),
        )
        #: The exact ZOH model of the nominal vehicle the discrete design uses (None when
        #: continuous); the simulator reuses it for a nominal plant instead of recomputing it.
        self.design_plant: DiscretePlant | None = None
        zoh = _ZERO_ZOH
        g = self.gains
        assert None not in (g.kx, g.ky, g.c0, g.c1, g.c2)  # (resolved above)
        bound3 = bound4 = math.inf
        if mode == "discrete":
            dp = self.design_plant = DiscretePlant.from_params(p, T)
            # the input gains it inverts: the nominal model's, scaled with the delayed
            # estimate (which makes up what the scale withholds; RobustTuning)
            k3 = k4 = 1.0
            if estimator == "delay":
                k3, k4 = tune.input_gain_speed, tune.input_gain_attitude
            zoh = ZOHModel(
                dp.phi_v, tuple(k3 * x for x in dp.gam_v), dp.phi_a, tuple(k4 * x for x in dp.gam_a)
            )
            bound3 = estimate_bound(speed_input_gain(zoh.gam_v, g.c0), p.u_max)
            bound4 = estimate_bound(attitude_input_gain(zoh.gam_a, g.c1, g.c2), p.u_max)
        sp = (reference.v_d, reference.theta_d) if self._setpoint else (0.0, 0.0)
        self._design = SMCDesign(
            discrete=mode == "discrete",
            feedforward=self.feedforward,
            setpoint=self._setpoint,
            v_d=sp[0],
            theta_d=sp[1],
            T=T,
            kx=float(g.kx),  # type: ignore[arg-type]
            ky=float(g.ky),  # type: ignore[arg-type]
            c0=float(g.c0),  # type: ignore[arg-type]
            c1=float(g.c1),  # type: ignore[arg-type]
            c2=float(g.c2),  # type: ignore[arg-type]
            v_blend=g.v_blend,
            drive=drive,
            law_code=self.law.code,
            law_params=self.law.kernel_params,
            zoh=zoh,
            estimator=ESTIMATORS.index(estimator),
            alpha=alpha,
            l1=l1,
            l2=l2,
            K3=K3,
            K4=K4,
            phi3=phi3,
            phi4=phi4,
            bound3=bound3,
            bound4=bound4,
        )
        if self.delay > 0.0:  # its own design, kernel and memory: the step without a delay
            # stays as it was (a delay model in SMCDesign slows every step by a quarter)
            delay_model, nodes = self._delay_model(zoh, g, mode)
            self._design = SMCDelayDesign(  # type: ignore[assignment]
                self._design, delay_model, nodes
            )
            setattr(self, "kernel_step", smc_delayed_step)  # (an instance's own kernel)
        self.reset()

    @staticmethod
    def _known_delay(delay, drive_delay, mode: str) -> float:
        """The delay the design knows: given, or the run's (discrete designs only)."""
        if delay is None:
            drive = check_real(drive_delay, "drive_delay", _DELAYS, owner="controller")
            return drive if mode == "discrete" else 0.0
        delay = check_real(delay, "delay", _DELAYS, owner="controller.options")
        if delay > 0.0 and mode != "discrete":
            raise ParameterError(
                "controller.options: delay: only the discrete designs predict over an "
                "input delay (they know their model exactly)"
            )
        return delay

    def _delay_model(self, zoh: ZOHModel, g: Gains, mode: str) -> tuple[DelayModel, np.ndarray]:
        """The known delay's model: the nominal vehicle over a hold and over the delay's
        fraction and its rest, with the input gains the design inverts (scaled as the ZOH
        model's: ``RobustTuning.input_gain_*``), and the position quadrature's nodes of
        the fraction and of the hold in one array (:class:`SMCDelayDesign`)."""
        T = self.dt
        scale3 = zoh.gam_v[0] / self.design_plant.gam_v[0] if self.design_plant else 1.0
        scale4 = zoh.gam_a[2] / self.design_plant.gam_a[2] if self.design_plant else 1.0
        whole = int(math.floor(self.delay))
        f = self.delay - whole
        full, nodes = _scaled_plant(self.vehicle, T, scale3, scale4)
        part = rest = full
        n_part = 0
        if f > 0.0:
            part, part_nodes = _scaled_plant(self.vehicle, f * T, scale3, scale4)
            rest, _ = _scaled_plant(self.vehicle, T - f * T, scale3, scale4)
            n_part = len(part_nodes)
            nodes = np.concatenate([part_nodes, nodes])
        g3 = g4 = 1.0
        if mode == "discrete":
            g3 = speed_input_gain(zoh.gam_v, g.c0)
            g4 = attitude_input_gain(zoh.gam_a, g.c1, g.c2)
        return DelayModel(
            whole, float(f), self.delay * T, full, part, rest, n_part, float(g3), float(g4)
        ), nodes

    @property
    def design(self) -> SMCDesign:
        """The design record :func:`smc_step` takes."""
        return self._design

    def initial_memory(self) -> SMCMemory | SMCDelayMemory:
        """No held heading and no estimate yet (the first step holds the vehicle's own
        heading if ``z = 0``)."""
        return _START_DELAYED if self.delay > 0.0 else _START

    def tuning_space(self) -> dict[str, tuple[float, float]]:
        """The surfaces and the outer loop (``gains.kx``, ``ky``, ``c0``, ``c1``, ``c2``),
        each within :data:`~agvsmc.control.base.TUNING_FACTOR` of the value it runs with
        (:meth:`Gains.resolved`)."""
        within = {f.name: f.metadata.get("constraint") for f in Gains.declared_fields()}
        return {
            f"gains.{k}": around(getattr(self.gains, k), within=within[k])
            for k in ("kx", "ky", "c0", "c1", "c2")
        }

    def describe(self) -> dict:
        """Mode, estimator, switching, law, gains, tuning, nominal vehicle, rate and
        feedforward (JSON-ready)."""
        return {
            "mode": self.mode,
            "estimator": self.estimator,
            "switching": self.switching,
            "law": {"name": self.law.name, "params": self.law.as_dict()},
            "gains": self.gains.as_dict(),
            "robust": self.robust.as_dict(),
            "vehicle": self.vehicle.as_dict(),
            "rate_hz": self.rate_hz,
            "feedforward": self.feedforward,
        }


def _scaled_plant(
    vehicle: VehicleParams, dt: float, k3: float, k4: float
) -> tuple[DiscretePlant, np.ndarray]:
    """The nominal vehicle's exact ZOH model over ``dt`` with its input columns (and the
    quadrature's) scaled by ``k3`` (speed) and ``k4`` (attitude): the linear channels
    (``nodes`` empty) and the quadrature's nodes as an array."""
    dp = DiscretePlant.from_params(vehicle, dt)
    nodes = np.array(dp.nodes, dtype=float)
    nodes[:, 3] *= k3
    nodes[:, 7] *= k4
    return dp._replace(
        gam_v=tuple(k3 * x for x in dp.gam_v), gam_a=tuple(k4 * x for x in dp.gam_a), nodes=()
    ), nodes


def _unknown_mode(mode) -> ParameterError:
    return ParameterError(f"unknown SMC mode {mode!r}; choose from {', '.join(SMC_MODES)}")


register_controller(
    "discrete",
    SMCController,
    mode="discrete",
    estimator="delay",
    label="robust discrete",
    description="SMC, discrete-time design for the exact zero-order-hold "
    "model with disturbance estimation (default)",
)
register_controller(
    "discrete-nominal",
    SMCController,
    mode="discrete",
    estimator="none",
    label="plain discrete",
    description="SMC, discrete-time design for the exact zero-order-hold "
    "model of the nominal vehicle, no estimation",
)
register_controller(
    "continuous",
    SMCController,
    mode="continuous",
    label="paper law",
    description="SMC, the paper's continuous-time Eq 49-50 evaluated once per sample",
)
register_controller(
    "continuous-switching",
    SMCController,
    mode="continuous",
    switching="sign",
    label="paper law + switching",
    description="the paper's law plus a switching gain sized from the uncertainty bound",
)
register_controller(
    "continuous-boundary",
    SMCController,
    mode="continuous",
    switching="boundary",
    label="paper law + boundary layer",
    description="the paper's law plus a switching gain with a boundary layer",
)
register_controller(
    "continuous-eso",
    SMCController,
    mode="continuous",
    estimator="eso",
    label="paper law + ESO",
    description="the paper's law plus an extended state observer of the "
    "lumped disturbance, compensated",
)
