"""What a real drive adds to the paper's ideal one: the plant effects (docs/plant.md).

:class:`PlantEffects` is the validated record of the effects a run simulates, each off
by default (``PlantEffects()`` is the paper's drive, bit for bit):

* ``delay`` -- the voltages reach the motors ``delay`` samples after the controller
  computes them (the computation and the PWM update take time). A whole number of
  samples shifts the held sequence; a fraction ``f`` of a sample is a transport delay
  inside the hold: over ``[kT, kT + fT)`` the motors still see the voltage before. Both
  are propagated exactly (:func:`agvsmc.plant.plant_step` over each part of the hold).
* ``friction`` -- Coulomb and viscous friction per wheel, with stiction at rest
  (:class:`Friction`), a load torque held over each hold from the wheel's speed at its
  start (first order in the hold: docs/plant.md gives the measured tolerance).
* ``overrun`` -- the probability that the control computation of a sample overruns its
  timer: the sample is skipped, the voltages of the last one stay on the motors, and the
  estimator (with sensors) propagates over it without readings.
* ``battery`` -- a supply of open-circuit voltage ``voltage`` (default the vehicle's
  ``u_max``) and internal ``resistance``: it sags with the current drawn, and the
  voltage the drive can apply to each motor follows it (:class:`Battery`,
  :func:`supply_voltage`).
* ``slip`` -- the wheels slip on the floor: a linear-saturated tyre (:class:`Slip`,
  :mod:`agvsmc.plant.slip`); the encoders count the wheels' rotation, not the floor's.
* ``pwm_bits`` -- the drive sets each voltage as a duty cycle of the supply with this
  many bits: the voltage is a whole multiple of ``supply / (2^bits - 1)``
  (:func:`drive_voltages`).

The closed loop (:mod:`agvsmc.sim.loop`) reads them as numbers (:class:`EffectsSpec`),
the same in the single run and the batch engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .. import _jit
from ..errors import ParameterError
from .drive import saturate
from .slip import Slip, parse_slip
from ..validation import Interval, Validated, converted, integer, param, parse_record_list

__all__ = [
    "PlantEffects",
    "Friction",
    "parse_friction",
    "EffectsSpec",
    "MAX_DELAY",
    "MAX_OVERRUN",
    "delayed_voltages",
    "friction_loads",
    "Battery",
    "parse_battery",
    "supply_voltage",
    "drive_voltages",
    "MAX_PWM_BITS",
    "Slip",
]

_TORQUE = Interval(0.0, 1e4, low_open=False, high_open=False)
#: Largest input delay, samples.
MAX_DELAY = 5.0
#: Largest probability of a timer overrun per sample.
MAX_OVERRUN = 0.5
#: Slots of the loop's history of commanded voltages (more than MAX_DELAY + 1).
DELAY_SLOTS = 8
#: The PWM resolutions accepted, bits (0: no quantisation).
MIN_PWM_BITS = 2
MAX_PWM_BITS = 24


@dataclass(frozen=True, kw_only=True)
class Friction(Validated):
    """Friction in each driven wheel's bearing and gearbox (SI units; none by default).

    A turning wheel loses ``sign(omega_w) (coulomb + viscous |omega_w|)``. Within
    ``band`` of rest a wheel sticks (Karnopp's model, the regularisation): while the
    torque the motor drives it with (``(u - k_e omega_w) / k_R`` less the load) is at most
    ``static`` the friction takes it up whole, so the wheel stays stopped; above it the
    wheel breaks away against the Coulomb torque. ``static = 0`` means the Coulomb torque
    (no stiction above it).
    """

    label = "friction"

    coulomb: float = param(0.0, _TORQUE, "Coulomb friction torque per wheel, N m")
    viscous: float = param(0.0, _TORQUE, "viscous friction per wheel, N m s/rad")
    static: float = param(
        0.0, _TORQUE, "breakaway (static) torque per wheel, N m (0: the Coulomb torque)"
    )
    band: float = param(
        0.01,
        Interval(0.0, 10.0, low_open=True, high_open=False),
        "wheel speed below which a wheel can stick, rad/s",
    )

    def _check(self) -> None:
        if self.static and self.static < self.coulomb:
            raise ParameterError(
                f"friction: static {self.static:g} N m must be at least the Coulomb "
                f"torque {self.coulomb:g} N m (or 0: the Coulomb torque)"
            )

    @property
    def breakaway(self) -> float:
        """The torque that breaks a stuck wheel away, N m."""
        return self.static or self.coulomb

    @property
    def any(self) -> bool:
        """Whether there is friction."""
        return self.coulomb > 0.0 or self.viscous > 0.0 or self.static > 0.0


def parse_friction(text) -> "Friction":
    """The command-line form of :class:`Friction`: ``none`` or ``coulomb=N_M,
    viscous=N_M_S,static=N_M,band=RAD_S`` (any of them; a table is read as its fields).

    Parameters
    ----------
    text : str or mapping

    Returns
    -------
    Friction
    """
    return parse_record_list(Friction, text)


@dataclass(frozen=True, kw_only=True)
class Battery(Validated):
    """The drive's supply (SI units; an ideal source by default).

    Open-circuit voltage ``voltage`` (0: the vehicle's ``u_max``) behind an internal
    ``resistance``: the drive's current ``I`` lowers it to ``V = V_oc - R I``, and each
    motor's voltage is limited to ``V`` (:func:`supply_voltage`).
    """

    label = "battery"

    resistance: float = param(
        0.0,
        Interval(0.0, 100.0, low_open=False, high_open=False),
        "internal resistance, ohm",
    )
    voltage: float = param(
        0.0,
        Interval(0.0, 1e4, low_open=False, high_open=False),
        "open-circuit voltage, V (0: the vehicle's u_max)",
    )

    @property
    def any(self) -> bool:
        """Whether the supply is not the ideal one of the vehicle's ``u_max``."""
        return self.resistance > 0.0 or self.voltage > 0.0


def parse_battery(text) -> "Battery":
    """The command-line form of :class:`Battery`: ``none`` or ``resistance=OHM,
    voltage=V`` (any of them; a table is read as its fields).

    Parameters
    ----------
    text : str or mapping

    Returns
    -------
    Battery
    """
    return parse_record_list(Battery, text)


@dataclass(frozen=True, kw_only=True)
class PlantEffects(Validated):
    """The drive effects a run simulates (SI units; each off by default).

    Attributes
    ----------
    delay : float
        Input delay, samples, 0 to 5 (a fraction: a transport delay inside the hold).
    overrun : float
        Probability per sample that the controller misses the sample (a timer overrun),
        0 to 0.5.
    friction : Friction
        Friction per wheel (:class:`Friction`).
    battery : Battery
        The supply (:class:`Battery`; default ideal at the vehicle's ``u_max``).
    slip : Slip
        The tyres on the floor (:class:`~agvsmc.plant.slip.Slip`; default: no slip).
    pwm_bits : int
        Resolution of the drive's duty cycle, bits (0: none; else 2 to 24).
    """

    label = "effects"

    delay: float = param(
        0.0,
        Interval(0.0, MAX_DELAY, low_open=False, high_open=False),
        "input delay, samples (0 to 5; a fraction: a transport delay inside the hold)",
    )
    overrun: float = param(
        0.0,
        Interval(0.0, MAX_OVERRUN, low_open=False, high_open=False),
        "probability per sample that the controller misses the sample (timer overrun)",
    )
    friction: Friction = converted(
        Friction,
        Friction,
        "friction per wheel: Coulomb, viscous, stiction (default none)",
        to_dict=Friction.as_dict,
        from_dict=parse_friction,
    )
    battery: Battery = converted(
        Battery,
        Battery,
        "the supply: internal resistance and open-circuit voltage (default ideal, u_max)",
        to_dict=Battery.as_dict,
        from_dict=parse_battery,
    )
    slip: Slip = converted(
        Slip,
        Slip,
        "the tyres on the floor: mu, stiffness, normal load, regularisation (default no slip)",
        to_dict=Slip.as_dict,
        from_dict=parse_slip,
    )
    pwm_bits: int = integer(
        0,
        Interval(0, MAX_PWM_BITS, low_open=False, high_open=False),
        "resolution of the drive's duty cycle, bits (0: none; 2 to 24)",
    )

    def _check(self) -> None:
        if 0 < self.pwm_bits < MIN_PWM_BITS:
            raise ParameterError(
                f"effects: pwm_bits must be 0 (none) or {MIN_PWM_BITS} to {MAX_PWM_BITS}, "
                f"got {self.pwm_bits}"
            )

    @property
    def any(self) -> bool:
        """Whether any effect is on."""
        return self != PlantEffects()

    @property
    def whole_delay(self) -> int:
        """The whole samples of the delay."""
        return int(math.floor(self.delay))

    @property
    def delay_fraction(self) -> float:
        """The fraction of a sample of the delay, in ``[0, 1)``."""
        return self.delay - math.floor(self.delay)


class EffectsSpec(NamedTuple):
    """The effects as the closed loop uses them (numbers only)."""

    delay_whole: int  # whole samples of the input delay
    delay_fraction: float  # the rest, a fraction of the hold in [0, 1)
    overrun: float  # probability per sample of a skipped controller sample
    friction: bool  # any friction
    coulomb: float  # N m per wheel
    viscous: float  # N m s/rad per wheel
    breakaway: float  # N m per wheel
    band: float  # rad/s
    shaping: bool  # a battery or PWM: the drive shapes the voltages (drive_voltages)
    battery_resistance: float  # ohm
    battery_voltage: float  # V, open circuit (0: the vehicle's u_max)
    pwm_levels: float  # 2^bits - 1 steps of the supply per polarity (0: none)
    slip: bool  # the wheels can slip (plant.slip)
    slip_mu: float
    slip_stiffness: float  # N per unit slip ratio (0: STIFFNESS_PER_LOAD times the normal)
    slip_normal: float  # N per driven wheel (0: half the vehicle's weight)
    slip_speed: float  # m/s, the regularisation

    @classmethod
    def of(cls, effects: PlantEffects) -> "EffectsSpec":
        """The spec of ``effects``.

        Parameters
        ----------
        effects : PlantEffects

        Returns
        -------
        EffectsSpec
        """
        fr = effects.friction
        return cls(
            effects.whole_delay,
            float(effects.delay_fraction),
            float(effects.overrun),
            bool(fr.any),
            float(fr.coulomb),
            float(fr.viscous),
            float(fr.breakaway),
            float(fr.band),
            bool(effects.battery.any or effects.pwm_bits > 0),
            float(effects.battery.resistance),
            float(effects.battery.voltage),
            float(2**effects.pwm_bits - 1) if effects.pwm_bits else 0.0,
            bool(effects.slip.any),
            float(effects.slip.mu),
            float(effects.slip.stiffness),
            float(effects.slip.normal),
            float(effects.slip.speed),
        )


@_jit.inlined_twin
def delayed_voltages(history, k: int, whole: int, fraction: float):
    """The voltages on the motors over hold ``k`` with the input delay.

    Parameters
    ----------
    history : array, shape (DELAY_SLOTS, 2)
        The commanded voltages by sample, ``history[j % DELAY_SLOTS] = (u_left, u_right)`` of
        sample ``j`` (zero before the first: the drive starts at rest).
    k : int
        The hold (``[kT, (k+1)T)``; the command of sample ``k`` is in the history).
    whole : int
        Whole samples of the delay.
    fraction : float
        The rest, ``f`` in ``[0, 1)``.

    Returns
    -------
    first_left, first_right, left, right : float
        Over ``[kT, kT + fT)`` the command of sample ``k - whole - 1`` (its first part;
        unused with ``f = 0``), then that of sample ``k - whole``.
    """
    j = k - whole
    left = 0.0
    right = 0.0
    if j >= 0:  # (elements, not rows: a row would be a view, counted in the compiled code)
        left = history[j % DELAY_SLOTS, 0]
        right = history[j % DELAY_SLOTS, 1]
    first_left = left
    first_right = right
    if fraction > 0.0:
        first_left = 0.0
        first_right = 0.0
        if j >= 1:
            first_left = history[(j - 1) % DELAY_SLOTS, 0]
            first_right = history[(j - 1) % DELAY_SLOTS, 1]
    return first_left, first_right, left, right


@_jit.inlined_twin
def friction_loads(spec, plant, k_R, k_e, r, l, x, u_left, u_right, load_left, load_right):
    """The friction on each wheel over a hold, N m per wheel, as loads (positive opposes a
    positive wheel speed; :class:`Friction`).

    A wheel turning faster than ``band`` at the start of the hold loses the kinetic
    friction at that speed. A wheel within the band sticks if the friction can hold it:
    the load that brings its speed to exactly zero at the end of the hold (the exact ZOH
    model of the hold, with the other wheel as it goes) is at most the breakaway torque;
    otherwise it breaks away against the Coulomb torque, in the direction it is driven.

    Parameters
    ----------
    spec : EffectsSpec
    plant : DiscretePlant
        The true vehicle over the hold.
    k_R, k_e, r, l : float
        The true vehicle's motor constants, wheel radius and track.
    x : State
        The state at the start of the hold.
    u_left, u_right : float
        The terminal voltages over the hold, V.
    load_left, load_right : float
        The other loads on each wheel, N m.

    Returns
    -------
    friction_left, friction_right : float
    """
    h = 0.5 * l
    w_l = (x.v - h * x.omega) / r
    w_r = (x.v + h * x.omega) / r
    stuck_l = abs(w_l) <= spec.band
    stuck_r = abs(w_r) <= spec.band
    f_l = _kinetic(spec, w_l)
    f_r = _kinetic(spec, w_r)
    if not (stuck_l or stuck_r):
        return f_l, f_r
    # the wheels' speeds at the end of the hold are linear in the effective voltages
    # e = u - k_R (load + friction): r w_L(T) = c_l + A e_l + B e_r, r w_R(T) = c_r + B e_l + A e_r
    pv = plant.phi_v[0]
    pa = plant.phi_a[1]
    v0 = pv[0] * x.v + pv[1] * x.dv_dt
    w0 = pa[0] * x.theta + pa[1] * x.omega + pa[2] * x.domega_dt
    gv = plant.gam_v[0]
    ga = plant.gam_a[1]
    A = gv + h * ga
    B = gv - h * ga
    c_l = v0 - h * w0
    c_r = v0 + h * w0
    for _ in range(2):  # (a second pass if one of two stuck wheels breaks away)
        e_l = u_left - k_R * (load_left + f_l)
        e_r = u_right - k_R * (load_right + f_r)
        if stuck_l and stuck_r:
            det = A * A - B * B
            e_l = (-c_l * A + c_r * B) / det
            e_r = (-c_r * A + c_l * B) / det
        elif stuck_l:
            e_l = -(c_l + B * e_r) / A
        elif stuck_r:
            e_r = -(c_r + B * e_l) / A
        hold_l = (u_left - e_l) / k_R - load_left
        hold_r = (u_right - e_r) / k_R - load_right
        again = False
        if stuck_l:
            if abs(hold_l) <= spec.breakaway:
                f_l = hold_l
            else:
                stuck_l = False
                again = stuck_r
                f_l = math.copysign(spec.coulomb, (u_left - k_e * w_l) / k_R - load_left)
        if stuck_r:
            if abs(hold_r) <= spec.breakaway:
                f_r = hold_r
            else:
                stuck_r = False
                again = stuck_l
                f_r = math.copysign(spec.coulomb, (u_right - k_e * w_r) / k_R - load_right)
        if not again:
            break
    return f_l, f_r


@_jit.twin
def _kinetic(spec, w: float) -> float:
    """The kinetic friction of a wheel turning at ``w`` (rad/s): Coulomb and viscous."""
    return math.copysign(spec.coulomb + spec.viscous * abs(w), w)


@_jit.twin
def supply_voltage(
    open_circuit: float, resistance: float, u_left: float, u_right: float, i_left: float,
    i_right: float,
) -> float:  # fmt: skip
    """The supply's voltage while the drive runs the motors (:class:`Battery`).

    The drive switches each motor to the supply for the duty ``d = u / V`` of its
    command ``u`` (``+-1`` where the command is at or beyond the supply's voltage), so it
    draws ``I = d_L i_L + d_R i_R`` and ``V = V_oc - R I``. With ``a`` the currents of
    the motors at full duty (signed) and ``b`` the power of the others, ``V^2 - (V_oc -
    R a) V + R b = 0``: ``V`` is its larger root; which motors are at full duty is
    found again at that voltage (three passes at most; where the power asked is beyond
    what the supply gives, the motors reach full duty).

    Parameters
    ----------
    open_circuit : float
        Open-circuit voltage, V.
    resistance : float
        Internal resistance, ohm.
    u_left, u_right : float
        The commanded voltages, V.
    i_left, i_right : float
        The motors' currents, A (positive: drawing with a positive voltage).

    Returns
    -------
    float
        The supply's voltage, V (above ``V_oc`` while the motors feed power back).
    """
    v = open_circuit
    for _ in range(3):
        a = 0.0
        b = 0.0
        if abs(u_left) >= v:
            a += i_left if u_left > 0.0 else -i_left
        else:
            b += u_left * i_left
        if abs(u_right) >= v:
            a += i_right if u_right > 0.0 else -i_right
        else:
            b += u_right * i_right
        w = open_circuit - resistance * a
        disc = w * w - 4.0 * resistance * b
        new = 0.5 * w if disc <= 0.0 else 0.5 * (w + math.sqrt(disc))
        new = max(new, 0.0)
        if new == v:
            break
        v = new
    return v


@_jit.twin
def drive_voltages(supply: float, levels: float, u_left: float, u_right: float):
    """The voltages the drive applies: each limited to the supply's, then, with PWM of
    ``levels`` steps per polarity, the nearest whole step ``supply / levels``.

    Parameters
    ----------
    supply : float
        The supply's voltage, V.
    levels : float
        ``2^bits - 1`` (0: no quantisation).
    u_left, u_right : float
        The commanded voltages, V.

    Returns
    -------
    left, right : float
    """
    left = saturate(u_left, supply)
    right = saturate(u_right, supply)
    if levels > 0.0 and supply > 0.0:
        q = supply / levels
        left = q * math.copysign(math.floor(abs(left) / q + 0.5), left)  # (odd: the same
        right = q * math.copysign(math.floor(abs(right) / q + 0.5), right)  # both ways)
    return left, right
