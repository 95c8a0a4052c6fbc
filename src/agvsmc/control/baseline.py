"""What the baseline controllers share: their tuning, the reference's own motion, the
tracking errors, the drive's feedforward and the wheel-speed PI loops.

The baselines (:mod:`.kanayama`, :mod:`.pure_pursuit`, :mod:`.lqr`) are what an AGV
engineer would use instead of sliding mode control; docs/baselines.md gives their sources,
equations and the one rule that sets every gain. Each is a :class:`~agvsmc.control.Controller`
like the SMC, so it runs in :func:`agvsmc.simulate`, the batch engine (compiled), with the
sensors and the estimator, and in every study.

* **The reference's motion** (:func:`.reference.reference_motion`): the heading
  ``theta_r``, signed speed ``v_r`` and yaw rate ``omega_r`` of a vehicle that follows the
  path exactly, with their derivatives, from the path's derivatives up to order 4 and its
  heading channel (backwards on a reverse segment, turning on the spot at a stop).
* **The drive's feedforward** (:func:`drive_feedforward`): Eq 31-32 inverted along a
  motion, ``u'_1 = k_T S_v d2v/dt2 + k_R S_v dv/dt + (2 k_e / r) v`` and
  ``u'_2 = k_T S_theta d2omega/dt2 + k_R S_theta domega/dt + (k_e l / r) omega``.
* **The wheel-speed loops** (:func:`drive_step`): a PI loop on the speed and one on the
  yaw rate (the sum and difference of the two wheel speeds, in which the drive decouples,
  Eq 33), each with the back-EMF and inertia feedforward, the voltages clipped at
  ``u_max`` and back-calculation anti-windup (Astrom and Hagglund, *Advanced PID
  Control*, 2006, Sec 3.5). Their gains (:func:`pi_gains`) place a double pole at the
  drive bandwidth ``omega_b`` on the mechanical model, at most
  :data:`MAX_BANDWIDTH_PER_SAMPLE` times the sample rate.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

from .. import _jit
from ..plant.frames import wrap_angle_scalar
from ..plant.vehicle import VehicleParams
from ..validation import Interval, Validated, check_instance, param, record
from .base import ControlOutput, Controller, around
from .inner_loop import VoltageLimits, limit_voltages, voltage_limits, wheel_voltages
from .reference import ReferenceMotion, reference_motion

__all__ = [
    "BaselineTuning",
    "BaselineOptions",
    "BaselineController",
    "CascadeController",
    "ReferenceMotion",
    "DriveDesign",
    "DriveMemory",
    "CascadeMemory",
    "reference_motion",
    "tracking_errors",
    "drive_feedforward",
    "drive_step",
    "cascade_output",
    "drive_design",
    "pi_gains",
    "rest_yaw_rate",
    "MAX_BANDWIDTH_PER_SAMPLE",
    "DRIVE_START",
    "CASCADE_START",
]

#: The drive loops' bandwidth is at most this times the sample rate, rad/s per Hz
#: (``omega_b T <= 0.3``: about 20 samples per period at the bandwidth, the rule of
#: thumb of Astrom and Wittenmark, *Computer-Controlled Systems*, Sec 7.2).
MAX_BANDWIDTH_PER_SAMPLE = 0.3

_RATE = Interval(1e-3, 1e3, low_open=False, high_open=False)


@dataclass(frozen=True, kw_only=True)
class BaselineTuning(Validated):
    """The one rule that sets the gains of every baseline (docs/baselines.md).

    The position-error modes of every controller decay at ``position_rate`` (the SMC's
    outer loop: ``kx = ky = 1 1/s``), linearised at ``design_speed``; the wheel-speed
    loops close at ``drive_bandwidth`` (capped at ``0.3`` times the sample rate); the LQR
    weighs the other errors by Bryson's rule from the largest acceptable errors below and
    the supply limit, and its position errors so that they decay at ``position_rate``,
    with integral action on the error along the path whose slowest mode decays at
    ``lqr_integral * position_rate`` (as fast as the other position modes by default).
    """

    label = "baseline"

    position_rate: float = param(1.0, _RATE, "rate of the position-error modes, 1/s")
    design_speed: float = param(
        1.0,
        Interval(1e-2, 1e2, low_open=False, high_open=False),
        "speed the lateral loops are designed for, m/s",
    )
    drive_bandwidth: float = param(
        100.0,
        Interval(1e-1, 1e5, low_open=False, high_open=False),
        "wheel-speed loop bandwidth, rad/s (at most 0.3 rate)",
    )
    lqr_heading: float = param(
        0.05,
        Interval(1e-6, 10.0, low_open=False, high_open=False),
        "LQR: largest acceptable heading error, rad",
    )
    lqr_speed: float = param(
        0.1,
        Interval(1e-6, 1e3, low_open=False, high_open=False),
        "LQR: largest acceptable speed error, m/s",
    )
    lqr_yaw_rate: float = param(
        0.5,
        Interval(1e-6, 1e3, low_open=False, high_open=False),
        "LQR: largest acceptable yaw-rate error, rad/s",
    )
    lqr_integral: float = param(
        1.0,
        Interval(0.0, 1e3, low_open=False, high_open=False),
        "LQR: decay rate of its integral action on the position error along the path, "
        "as a fraction of position_rate (0: none)",
    )

    def bandwidth(self, rate_hz: float) -> float:
        """The drive bandwidth used at ``rate_hz``, rad/s.

        Parameters
        ----------
        rate_hz : float
            Sample rate, Hz.

        Returns
        -------
        float
            ``min(drive_bandwidth, 0.3 rate_hz)``.
        """
        return min(self.drive_bandwidth, MAX_BANDWIDTH_PER_SAMPLE * rate_hz)


@_jit.twin
def tracking_errors(
    X: float, Y: float, theta: float, x_r: float, y_r: float, theta_r: float
) -> tuple[float, float, float]:
    """The reference pose in the vehicle frame (Kanayama's ``e_x, e_y, e_theta``).

    Parameters
    ----------
    X, Y, theta : float
        The vehicle's pose, m, m, rad.
    x_r, y_r, theta_r : float
        The reference pose, m, m, rad.

    Returns
    -------
    e_along, e_lateral, e_theta : float
        ``R(-theta) (P_r - P)`` (m, ahead and to the left are positive) and the wrapped
        ``theta_r - theta`` (rad).
    """
    c = math.cos(theta)
    s = math.sin(theta)
    dx = x_r - X
    dy = y_r - Y
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle_scalar(theta_r - theta)


@_jit.twin
def rest_yaw_rate(ref: ReferenceMotion, e_theta: float, k: float) -> float:
    """The yaw rate that holds, and turns, the heading while the path rests.

    A kinematic tracking law steers through the path's speed; at a stop (the goal, a
    dwell, a turn on the spot) there is none, and its heading would be left to drift (a
    neutral mode). There the baselines command the path's own yaw rate plus a heading
    feedback, ``omega_r + k sin(e_theta)``, with ``k`` the position rate of the gain rule.

    Parameters
    ----------
    ref : ReferenceMotion
        The path's motion (at rest: its heading and how it turns on the spot).
    e_theta : float
        The path's heading minus the vehicle's, rad.
    k : float
        Rate of the heading's decay, 1/s.

    Returns
    -------
    float
        rad/s.
    """
    return ref.omega + k * math.sin(e_theta)


class DriveDesign(NamedTuple):
    """The nominal drive and the PI loops' gains (SI units)."""

    T: float  # sample period, s
    u_max: float  # supply limit, V
    Sv_kT: float  # k_T S_v, V s^2 / m ... the feedforward's coefficients
    Sv_kR: float
    beta_v: float  # 2 k_e / r, V s / m
    Sa_kT: float  # k_T S_theta
    Sa_kR: float
    beta_a: float  # k_e l / r, V s / rad
    kp_v: float  # speed loop, V s / m and V / m
    ki_v: float
    kp_a: float  # yaw-rate loop, V s / rad and V / rad
    ki_a: float
    kt: float  # back-calculation gain, 1/s (1 / tracking time)
    limits: VoltageLimits  # the supply and the motor driver's limits


class DriveMemory(NamedTuple):
    """The integrators of the two PI loops, V."""

    i_v: float
    i_a: float


DRIVE_START = DriveMemory(0.0, 0.0)


class CascadeMemory(NamedTuple):
    """The memory of a kinematic law over the wheel-speed loops."""

    started: bool  # a path heading has been seen (else the vehicle's is held)
    theta_r: float  # the last path heading, rad (held where the path stops)
    i_v: float  # the PI integrators, V
    i_a: float


CASCADE_START = CascadeMemory(False, 0.0, 0.0, 0.0)


def pi_gains(inertia: float, k_R: float, back_emf: float, bandwidth: float) -> tuple[float, float]:
    """PI gains placing a double pole at ``-bandwidth`` on the mechanical model of a channel.

    The channel ``u = S k_R dy/dt + beta y`` (the electrical lag neglected, Eq 31-32), with
    the feedforward ``beta y_c`` and ``u = ... + k_p e + k_i int e``, has the error
    dynamics ``S k_R s^2 + (beta + k_p) s + k_i``.

    Parameters
    ----------
    inertia : float
        ``S_v`` (kg m) or ``S_theta`` (kg m^2).
    k_R : float
        Motor constant, V/(N m).
    back_emf : float
        ``beta``: ``2 k_e / r`` or ``k_e l / r``.
    bandwidth : float
        The double pole, rad/s.

    Returns
    -------
    k_p, k_i : float
        ``k_p = max(2 omega_b S k_R - beta, 0)``, ``k_i = omega_b^2 S k_R``. Below
        ``omega_b = beta / (2 S k_R)`` the back-EMF alone damps more than the double pole
        needs: ``k_p = 0`` and the poles are no longer double.
    """
    a = inertia * k_R
    return max(2.0 * bandwidth * a - back_emf, 0.0), bandwidth * bandwidth * a


def drive_design(vehicle: VehicleParams, rate_hz: float, tuning: BaselineTuning) -> DriveDesign:
    """The wheel-speed loops for ``vehicle`` at ``rate_hz`` under ``tuning``.

    Parameters
    ----------
    vehicle : VehicleParams
        The nominal vehicle.
    rate_hz : float
        Sample rate, Hz.
    tuning : BaselineTuning
        The drive bandwidth.

    Returns
    -------
    DriveDesign
    """
    p = vehicle
    wb = tuning.bandwidth(rate_hz)
    beta_v, beta_a = 2.0 * p.k_e / p.r, p.k_e * p.l / p.r
    kp_v, ki_v = pi_gains(p.S_v, p.k_R, beta_v, wb)
    kp_a, ki_a = pi_gains(p.S_theta, p.k_R, beta_a, wb)
    # back-calculation tracking time T_t = 1 / omega_b: half the integral time
    # T_i = k_p / k_i = 2 / omega_b (Astrom and Hagglund take T_t below T_i)
    return DriveDesign(
        1.0 / rate_hz,
        p.u_max,
        p.k_T * p.S_v,
        p.k_R * p.S_v,
        beta_v,
        p.k_T * p.S_theta,
        p.k_R * p.S_theta,
        beta_a,
        kp_v,
        ki_v,
        kp_a,
        ki_a,
        wb,
        voltage_limits(p),
    )


@_jit.twin
def drive_feedforward(
    d: DriveDesign, v: float, dv: float, ddv: float, omega: float, domega: float, ddomega: float
) -> tuple[float, float]:
    """The voltages ``(u'_1, u'_2)`` that drive the nominal vehicle along a motion (V).

    Parameters
    ----------
    d : DriveDesign
        The nominal drive.
    v, dv, ddv : float
        Speed and its two rates, m/s, m/s^2, m/s^3.
    omega, domega, ddomega : float
        Yaw rate and its two rates, rad/s, rad/s^2, rad/s^3.

    Returns
    -------
    tuple of 2 floats
        Sum and difference of the wheel voltages.
    """
    return (
        d.Sv_kT * ddv + d.Sv_kR * dv + d.beta_v * v,
        d.Sa_kT * ddomega + d.Sa_kR * domega + d.beta_a * omega,
    )


@_jit.twin
def drive_step(
    d: DriveDesign,
    memory: DriveMemory,
    v_c: float,
    omega_c: float,
    u1_ff: float,
    u2_ff: float,
    x,
) -> tuple[float, float, DriveMemory]:
    """The wheel-speed PI loops: voltages for the commanded speed and yaw rate.

    ``u'_1 = u1_ff + k_p,v (v_c - v) + i_v`` (and likewise ``u'_2`` for the yaw rate), the
    wheel voltages clipped at ``+-u_max`` and the motor driver's limits
    (:func:`~agvsmc.control.inner_loop.limit_voltages`); each integrator adds ``T k_i e`` and the
    back-calculation ``T k_t (u_applied - u)`` of its channel, so it does not wind up
    while a voltage is clipped.

    Parameters
    ----------
    d : DriveDesign
        Gains and limit.
    memory : DriveMemory
        The integrators.
    v_c, omega_c : float
        Commanded speed (m/s) and yaw rate (rad/s).
    u1_ff, u2_ff : float
        Feedforward of the sum and difference of the voltages (back-EMF and inertia), V.
    x : State
        The measured state (its speed and yaw rate; the wheels' speeds and torques for
        the driver's limits).

    Returns
    -------
    u_left, u_right : float
        Clipped voltages, V.
    memory : DriveMemory
        The integrators for the next sample.
    """
    e_v = v_c - x.v
    e_a = omega_c - x.omega
    u1 = u1_ff + d.kp_v * e_v + memory.i_v
    u2 = u2_ff + d.kp_a * e_a + memory.i_a
    u_l, u_r = wheel_voltages(u1, u2)
    u_l, u_r = limit_voltages(d.limits, u_l, u_r, x)
    T = d.T
    i_v = memory.i_v + T * (d.ki_v * e_v + d.kt * (u_l + u_r - u1))
    i_a = memory.i_a + T * (d.ki_a * e_a + d.kt * (u_r - u_l - u2))
    return u_l, u_r, DriveMemory(i_v, i_a)


@dataclass(frozen=True, kw_only=True)
class BaselineOptions(Validated):
    """The baselines' own options (``kanayama``, ``pure-pursuit``, ``lqr``):
    ``[controller.options.baseline]`` of a configuration file, ``--baseline`` on the
    command line."""

    label = "controller.options"

    baseline: BaselineTuning = record(
        BaselineTuning, "the gain rule of the baselines (docs/baselines.md)", cli="baseline"
    )


class BaselineController(Controller):
    """Base class of the baselines: the ``baseline`` option (the gain rule) and the design.

    A baseline supplies ``kernel_step``, :meth:`make_design` and :meth:`initial_memory`.

    Parameters
    ----------
    reference : Reference
        The path.
    vehicle : VehicleParams, optional
        Nominal vehicle (the design and the feedforward).
    rate_hz : float
        Sample rate, Hz.
    baseline : BaselineTuning, optional
        The gain rule (docs/baselines.md).
    """

    Options = BaselineOptions
    #: Whether the voltages come from the wheel-speed PI loops (else only their
    #: feedforward is used).
    uses_drive_loops: ClassVar[bool] = True

    def __init__(
        self,
        reference,
        *,
        vehicle=None,
        rate_hz: float = 1000.0,
        baseline: BaselineTuning | None = None,
    ):
        super().__init__(reference, vehicle=vehicle, rate_hz=rate_hz)
        self.baseline = (
            BaselineTuning()
            if baseline is None
            else check_instance(baseline, BaselineTuning, "baseline")
        )
        self._design: Any = self.make_design()  # a baseline's record: gains and .drive
        self.reset()

    @abc.abstractmethod
    def make_design(self) -> NamedTuple:
        """The design record from :attr:`vehicle`, :attr:`rate_hz` and :attr:`baseline`."""

    @property
    def design(self) -> NamedTuple:
        """Gains and drive loops (the record :attr:`kernel_step` takes)."""
        return self._design

    #: The fields of :class:`BaselineTuning` this baseline's design uses, besides the
    #: drive's bandwidth (a fair tuning searches them: :meth:`tuning_space`).
    tuned_fields: ClassVar[tuple[str, ...]] = ("position_rate", "design_speed")

    def tuning_space(self) -> dict[str, tuple[float, float]]:
        """The rule's inputs its design uses (:attr:`tuned_fields`), each within
        :data:`~agvsmc.control.base.TUNING_FACTOR` of its value, and, for a baseline with
        drive loops, their bandwidth from a factor below the one it runs with up to the
        cap ``0.3 rate`` (a higher value runs as the cap)."""
        b = self.baseline
        within = {f.name: f.metadata.get("constraint") for f in BaselineTuning.declared_fields()}
        space = {
            f"baseline.{k}": around(getattr(b, k), within=within[k]) for k in self.tuned_fields
        }
        if self.uses_drive_loops:
            bw, cap = b.bandwidth(self.rate_hz), MAX_BANDWIDTH_PER_SAMPLE * self.rate_hz
            lo, hi = around(bw, within=within["drive_bandwidth"])
            space["baseline.drive_bandwidth"] = (lo, min(hi, max(cap, lo)))
        return space

    def describe(self) -> dict:
        """The design's gains, the tuning, the nominal vehicle and the rate (JSON-ready)."""
        gains = {
            k: (list(v) if isinstance(v, tuple) else v)
            for k, v in self._design._asdict().items()
            if k != "drive"
        }
        if self.uses_drive_loops:
            gains["drive_bandwidth"] = self._design.drive.kt
        return {
            **gains,
            "baseline": self.baseline.as_dict(),
            "vehicle": self.vehicle.as_dict(),
            "rate_hz": self.rate_hz,
        }


@_jit.twin
def cascade_output(
    drive: DriveDesign,
    memory: CascadeMemory,
    ref: ReferenceMotion,
    x,
    v_c: float,
    omega_c: float,
    e_theta: float,
) -> tuple[ControlOutput, CascadeMemory]:
    """The drive loops for a kinematic law's ``(v_c, omega_c)``, and the step's output.

    The feedforward takes the back-EMF at ``(v_c, omega_c)`` and the inertia of the path's
    own accelerations.

    Parameters
    ----------
    drive : DriveDesign
        The drive loops.
    memory : CascadeMemory
        The integrators (and the held heading).
    ref : ReferenceMotion
        The path's motion at the sample.
    x : State
        The measured state.
    v_c, omega_c : float
        The commanded speed (m/s) and yaw rate (rad/s).
    e_theta : float
        The path heading minus the vehicle's, rad (recorded with the opposite sign, as
        the SMC's ``theta - theta_d``).

    Returns
    -------
    ControlOutput, CascadeMemory
    """
    u1_ff, u2_ff = drive_feedforward(drive, v_c, ref.dv, ref.ddv, omega_c, ref.domega, ref.ddomega)
    u_l, u_r, dm = drive_step(
        drive, DriveMemory(memory.i_v, memory.i_a), v_c, omega_c, u1_ff, u2_ff, x
    )
    out = ControlOutput(
        u_l,
        u_r,
        ref.x,
        ref.y,
        ref.theta,
        v_c,
        x.X - ref.x,
        x.Y - ref.y,
        -e_theta,
        x.v - v_c,
        math.nan,
        math.nan,
    )
    return out, CascadeMemory(True, ref.theta, dm.i_v, dm.i_a)


class CascadeController(BaselineController):
    """Base class of a kinematic law over the wheel-speed loops: its memory is the held
    path heading and the two integrators.

    Parameters
    ----------
    reference : Reference
        The path.
    vehicle : VehicleParams, optional
        Nominal vehicle (the drive loops' design and feedforward).
    rate_hz : float
        Sample rate, Hz.
    baseline : BaselineTuning, optional
        Position rate, design speed and drive bandwidth (docs/baselines.md).
    """

    def initial_memory(self) -> CascadeMemory:
        """No path heading yet, integrators at zero."""
        return CASCADE_START
