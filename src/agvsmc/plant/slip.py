"""Wheel slip: a linear-saturated tyre between each driven wheel and the floor
(docs/plant.md, "Wheel slip").

The paper's model rolls without slip: each wheel's rim moves with the floor under it, so
the wheels and the body are one rigid system (``S_v``, ``S_theta``). With slip they are
three: each wheel turns by its own dynamics, ``J dw_j/dt = T_j - r F_j``; the body is
pushed by the traction forces, ``M_t dv/dt = F_L + F_R`` and ``J_t domega/dt = (F_R -
F_L) l / 2`` (``M_t = M + 2 m``, ``J_t = J_z + m l^2 / 2``: the paper's inertias split,
so that without slip it is the paper's model). The traction of a wheel follows its slip
ratio ``kappa = (r w - v_c) / max(|r w|, |v_c|, speed)`` (``v_c`` the floor's speed under
the wheel, ``speed`` the regularisation at rest) up to the floor's friction:

``F = clip(stiffness kappa, -mu N, mu N)``             (:func:`tyre_force`)

:func:`slip_hold` integrates one hold in sub-steps of at most :data:`SUBSTEP` s: the
motor torques exactly over each (the wheel speed held), the traction implicitly (the
tyre is stiff: its time constant is tens of microseconds), the pose by the midpoint rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _jit
from ..errors import ParameterError
from ..validation import Interval, Validated, param, parse_record_list
from .discrete import small_turn
from .vehicle import State

__all__ = ["Slip", "parse_slip", "tyre_force", "slip_hold", "vehicle_floors", "SUBSTEP", "GRAVITY"]

#: Longest sub-step of :func:`slip_hold`, s.
SUBSTEP = 1e-4
#: Standard gravity, m/s^2 (the wheels' normal load by default).
GRAVITY = 9.80665
#: The slip stiffness by default, per unit of normal load (N per unit slip ratio per N).
STIFFNESS_PER_LOAD = 20.0


@dataclass(frozen=True, kw_only=True)
class Slip(Validated):
    """The tyre of each driven wheel on the floor (SI units; none by default: ``mu = 0``
    rolls without slip, the paper's model).

    ``F = clip(stiffness kappa, -mu N, mu N)``, ``kappa`` the slip ratio (module
    :mod:`agvsmc.plant.slip`).
    """

    label = "slip"

    mu: float = param(
        0.0,
        Interval(0.0, 10.0, low_open=False, high_open=False),
        "friction coefficient of the tyre on the floor (0: no slip)",
    )
    stiffness: float = param(
        0.0,
        Interval(0.0, 1e9, low_open=False, high_open=False),
        "longitudinal slip stiffness, N per unit slip ratio (0: 20 times the normal load)",
    )
    normal: float = param(
        0.0,
        Interval(0.0, 1e7, low_open=False, high_open=False),
        "normal load on each driven wheel, N (0: half the vehicle's weight, (M + 2 m) g / 2)",
    )
    speed: float = param(
        0.05,
        Interval(0.0, 10.0, low_open=True, high_open=False),
        "speed below which the slip ratio is taken against it, m/s (the regularisation)",
    )
    mu_spread: float = param(
        0.0,
        Interval(0.0, 10.0, low_open=False, high_open=False),
        "half-width of each vehicle's uniform draw of mu in a Monte Carlo (0: all mu)",
    )

    def _check(self) -> None:
        if self.mu_spread > 0.0 and not self.mu_spread < self.mu:
            raise ParameterError(
                f"slip: mu_spread {self.mu_spread:g} must be below mu {self.mu:g} (every "
                "vehicle's floor a positive friction coefficient)"
            )

    @property
    def any(self) -> bool:
        """Whether the wheels can slip."""
        return self.mu > 0.0


def parse_slip(text) -> "Slip":
    """The command-line form of :class:`Slip`: ``none`` or ``mu=..,stiffness=N,
    normal=N,speed=M_S,mu_spread=..`` (any of them; a table is read as its fields).

    Parameters
    ----------
    text : str or mapping

    Returns
    -------
    Slip
    """
    return parse_record_list(Slip, text)


def vehicle_floors(slip: Slip, seeds) -> np.ndarray:
    """Each vehicle's floor friction coefficient in a Monte Carlo: ``mu`` plus a uniform
    draw of half-width ``mu_spread``, from the vehicle's own seed (SplitMix64 of it: the
    same vehicle draws the same floor whatever else is drawn or run beside it).

    Parameters
    ----------
    slip : Slip
    seeds : array of int
        The vehicles' seeds (:func:`agvsmc.sim.draw_vehicles`).

    Returns
    -------
    ndarray
        One ``mu`` per vehicle.
    """
    seeds = np.asarray(seeds, dtype=np.int64)
    if slip.mu_spread == 0.0:
        return np.full(seeds.shape, float(slip.mu))
    with np.errstate(over="ignore"):
        z = seeds.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    u = (z >> np.uint64(11)).astype(float) / float(2**53)  # [0, 1)
    return slip.mu + slip.mu_spread * (2.0 * u - 1.0)


@_jit.twin
def tyre_force(limit: float, stiffness: float, slip: float, reference: float) -> float:
    """The traction of a linear-saturated tyre, N.

    Parameters
    ----------
    limit : float
        ``mu N``, the largest traction the floor gives, N.
    stiffness : float
        Slip stiffness, N per unit slip ratio.
    slip : float
        Slip velocity ``r w - v_c``, m/s.
    reference : float
        ``max(|r w|, |v_c|, speed)``, m/s (> 0).

    Returns
    -------
    float
        ``clip(stiffness * slip / reference, -limit, limit)``.
    """
    f = stiffness * slip / reference
    return min(max(f, -limit), limit)


@_jit.inlined_twin
def _solve_traction(limit, stiff, ref_l, ref_r, e_l, e_r, h, d, o):
    """The tractions at the end of a sub-step, implicitly: the end slips ``sigma = e - h G
    F(sigma)`` (``e = s + h a``, the slips the motors alone would give; ``G = [[d, o], [o,
    d]]`` the wheels' and body's inverse inertias), ``F = tyre_force(sigma)``. The linear
    law for both first (a 2 x 2 solve); a wheel beyond the floor's friction is then held
    at it and the other solved again (where both are beyond, each is tried with the other
    held, and one that then stays within is released)."""
    c_l = stiff / ref_l
    c_r = stiff / ref_r
    m11 = 1.0 + h * d * c_l
    m12 = h * o * c_r
    m21 = h * o * c_l
    m22 = 1.0 + h * d * c_r
    det = m11 * m22 - m12 * m21
    sg_l = (e_l * m22 - m12 * e_r) / det
    sg_r = (m11 * e_r - m21 * e_l) / det
    f_l = tyre_force(limit, stiff, sg_l, ref_l)
    f_r = tyre_force(limit, stiff, sg_r, ref_r)
    held_l = abs(c_l * sg_l) > limit
    held_r = abs(c_r * sg_r) > limit
    if held_l and held_r:  # (a spinning wheel's linear force is no guide to the other's)
        alone_l = (e_l - h * o * f_r) / (1.0 + h * d * c_l)
        alone_r = (e_r - h * o * f_l) / (1.0 + h * d * c_r)
        if abs(c_r * alone_r) <= limit:
            held_r = False
        elif abs(c_l * alone_l) <= limit:
            held_l = False
    if held_l and not held_r:
        sg_r = (e_r - h * o * f_l) / (1.0 + h * d * c_r)
        f_r = tyre_force(limit, stiff, sg_r, ref_r)
    elif held_r and not held_l:
        sg_l = (e_l - h * o * f_r) / (1.0 + h * d * c_l)
        f_l = tyre_force(limit, stiff, sg_l, ref_l)
    return f_l, f_r


@_jit.twin
def slip_hold(spec, truth, x, wheel, g_left, g_right, u_left, u_right, load_left, load_right,
              T, mu):  # fmt: skip
    """One hold of ``T`` with the wheels able to slip.

    Parameters
    ----------
    spec : EffectsSpec
        ``slip_stiffness``, ``slip_normal``, ``slip_speed``
        (:class:`Slip`; a zero normal load is half the vehicle's weight, a zero stiffness
        :data:`STIFFNESS_PER_LOAD` times the normal load).
    truth : Truth
        The true vehicle (``r, l, k_R, k_e, k_T, J, M_t, J_t``).
    x : State
        The state at the start: the body's pose, speed and yaw rate; ``dv_dt`` and
        ``domega_dt`` carry the motor torques, ``T_L + T_R = S_v dv_dt``, ``T_R - T_L =
        S_theta domega_dt`` (the body's accelerations while the wheels grip).
    wheel : array, shape (4,)
        The wheels' speeds ``w_L, w_R`` (rad/s) and angles ``phi_L, phi_R`` (rad, what the
        encoders count), advanced in place.
    g_left, g_right : float
        The effective voltages ``u - k_R T_load``, V.
    u_left, u_right, load_left, load_right : float
        The terminal voltages (V) and the loads (N m): the energy.
    T : float
        The hold, s.
    mu : float
        The floor's friction coefficient (the vehicle's in a Monte Carlo:
        :func:`vehicle_floors`).

    Returns
    -------
    new : State
    distance : float
        The distance the body travelled, m.
    energy : float
        The electrical energy of the hold, J.
    """
    n = max(1, int(math.ceil(T / SUBSTEP - 1e-9)))
    h = T / n
    r = truth.r
    hl = 0.5 * truth.l
    k_R = truth.k_R
    k_e = truth.k_e
    k_T = truth.k_T
    J = truth.J
    normal = spec.slip_normal if spec.slip_normal > 0.0 else 0.5 * truth.M_t * GRAVITY
    limit = mu * normal
    stiff = spec.slip_stiffness if spec.slip_stiffness > 0.0 else STIFFNESS_PER_LOAD * normal
    vmin = spec.slip_speed
    d = r * r / J + 1.0 / truth.M_t + hl * hl / truth.J_t
    o = 1.0 / truth.M_t - hl * hl / truth.J_t
    r_J = r / J  # (the step's divisions, once)
    h_M = h / truth.M_t
    h_J = h * hl / truth.J_t
    decay = math.exp(-h * k_R / k_T)
    gain = (1.0 - decay) * k_T / k_R  # int_0^h exp(-k_R t / k_T) dt
    t_sum = truth.S_v * x.dv_dt
    t_dif = truth.S_theta * x.domega_dt
    tq_l = 0.5 * (t_sum - t_dif)
    tq_r = 0.5 * (t_sum + t_dif)
    w_l = wheel[0]
    w_r = wheel[1]
    p_l = wheel[2]
    p_r = wheel[3]
    X = x.X
    Y = x.Y
    th = x.theta
    v = x.v
    om = x.omega
    c = math.cos(th)  # the heading's, turned on by each sub-step's increment
    s = math.sin(th)
    dist = 0.0
    charge_l = 0.0
    charge_r = 0.0
    for _ in range(n):
        # the motors, exactly with the wheel speed held
        ss_l = (g_left - k_e * w_l) / k_R
        ss_r = (g_right - k_e * w_r) / k_R
        int_l = ss_l * h + (tq_l - ss_l) * gain
        int_r = ss_r * h + (tq_r - ss_r) * gain
        tq_l = ss_l + (tq_l - ss_l) * decay
        tq_r = ss_r + (tq_r - ss_r) * decay
        charge_l += int_l
        charge_r += int_r
        # the traction at the end of the step, implicitly
        vc_l = v - hl * om
        vc_r = v + hl * om
        s_l = r * w_l - vc_l
        s_r = r * w_r - vc_r
        ref_l = max(abs(r * w_l), abs(vc_l), vmin)
        ref_r = max(abs(r * w_r), abs(vc_r), vmin)
        e_l = s_l + r_J * int_l  # (the slip the motor alone would give by the end)
        e_r = s_r + r_J * int_r
        f_l, f_r = _solve_traction(limit, stiff, ref_l, ref_r, e_l, e_r, h, d, o)
        nw_l = w_l + (int_l - h * r * f_l) / J
        nw_r = w_r + (int_r - h * r * f_r) / J
        nv = v + h_M * (f_l + f_r)
        nom = om + h_J * (f_r - f_l)
        nth = th + 0.5 * h * (om + nom)
        vm = 0.5 * (v + nv)
        # the midpoint's heading th + q by angle addition, then the next start's th + 2 q
        cq, sq = small_turn(0.25 * h * (om + nom))
        X += h * vm * (c * cq - s * sq)
        Y += h * vm * (s * cq + c * sq)
        c2 = cq * cq - sq * sq
        s2 = 2.0 * sq * cq
        c, s = c * c2 - s * s2, s * c2 + c * s2
        dist += h * vm
        p_l += 0.5 * h * (w_l + nw_l)
        p_r += 0.5 * h * (w_r + nw_r)
        w_l = nw_l
        w_r = nw_r
        v = nv
        om = nom
        th = nth
    wheel[0] = w_l
    wheel[1] = w_r
    wheel[2] = p_l
    wheel[3] = p_r
    energy = (u_left * (charge_l + T * load_left) + u_right * (charge_r + T * load_right)) / k_e
    dv = (tq_l + tq_r) / truth.S_v
    dom = (tq_r - tq_l) / truth.S_theta
    return State(X, Y, th, v, dv, om, dom), dist, energy
