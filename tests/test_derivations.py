"""Independent derivations (sympy) of what the library computes in closed form.

1. The derivative chain of the outer loop: ``position_rates`` / ``position_jerk`` (Eq 3-4
   differentiated along the motion) and, through Eq 7-8 and 15, ``heading_rates`` /
   ``heading_jerk`` / ``speed_profile``, against sympy along a symbolic motion.
2. The model: ``S_v`` and ``S_theta`` (docs/paper-notes.md, V1) and the coefficients of
   Eq 31-32 from Lagrange's equations of the vehicle with its rolling constraints, and the
   motor equation ``u = k_T dT/dt + k_R T + k_e omega_wheel``.
3. Plant mismatch: a heavier plant under the same voltages, alone and in the closed loop.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
import sympy as sp

from agvsmc import DiscretePlant, VehicleParams, make_trajectory, simulate
from agvsmc.control.outer_loop import (
    blend_rates,
    blend_weight,
    heading_jerk,
    heading_phasor,
    heading_rates,
    phasor_rates,
    position_jerk,
    position_rates,
    projected_speed,
    speed_profile,
    virtual_input,
)
from agvsmc.control.reference import reference_motion
from agvsmc.control.smc import Gains
from agvsmc.paths import NO_HEADING
from agvsmc.plant import (
    PHYSICAL,
    State,
    attitude_inertia,
    linear_model,
    model_coefficients,
    speed_inertia,
)

t = sp.Symbol("t", real=True)

# A symbolic motion: speed v(t) and heading theta(t), smooth and non-trivial (every
# derivative up to the order used is non-zero and of order one on [0, 3]); the position
# follows dX/dt = v cos(theta), dY/dt = v sin(theta) (Eq 3-4).
V_OF_T = 1 + sp.Rational(2, 5) * t - sp.Rational(1, 10) * t**2 + sp.Rational(1, 20) * sp.sin(3 * t)
THETA_OF_T = (
    sp.Rational(3, 10)
    + sp.Rational(4, 5) * t
    - sp.Rational(1, 4) * t**2
    + sp.Rational(1, 10) * sp.cos(2 * t)
)
# A reference path (X_d, Y_d) and outer-loop gains for the heading chain.
XD_OF_T = sp.Rational(1, 2) * t + sp.Rational(1, 5) * sp.sin(sp.Rational(3, 2) * t)
YD_OF_T = sp.sin(t) + sp.Rational(1, 10) * t**2
KX, KY = 1.3, 0.7
TIMES = (0.4, 1.3, 2.1)


def _num(expr, t0: float) -> float:
    return float(sp.N(expr.subs(t, sp.Float(t0, 40)), 30))


def _cnum(expr, t0: float) -> complex:
    value = sp.N(expr.subs(t, sp.Float(t0, 40)), 30)
    re, im = value.as_real_imag()
    return complex(float(re), float(im))


def _motion_state(t0: float):
    """``(theta, v, dv, ddv, omega, domega)`` of the symbolic motion at ``t0``."""
    return (
        _num(THETA_OF_T, t0),
        _num(V_OF_T, t0),
        _num(sp.diff(V_OF_T, t), t0),
        _num(sp.diff(V_OF_T, t, 2), t0),
        _num(sp.diff(THETA_OF_T, t), t0),
        _num(sp.diff(THETA_OF_T, t, 2), t0),
    )


def _mpdiff(expr, t0: float, k: int) -> float:
    """``d^k expr / dt^k`` at ``t0`` by mpmath's numerical differentiation at 30 digits (an
    independent reference where sympy's symbolic derivative swells)."""
    with mpmath.workdps(30):
        return float(mpmath.diff(sp.lambdify(t, expr, "mpmath"), mpmath.mpf(t0), k))


def _close(actual: complex, expected: complex, rel: float) -> bool:
    """Both components within ``rel * |expected|``."""
    scale = rel * abs(expected)
    return abs(actual.real - expected.real) <= scale and abs(actual.imag - expected.imag) <= scale


# --- 1. the derivative chain ----------------------------------------------------------


@pytest.mark.parametrize("t0", TIMES)
def test_position_rates_and_jerk_against_sympy(t0):
    """dP/dt = v e^{i theta} (Eq 3-4 in complex form), and its first two derivatives
    differentiated symbolically, against ``position_rates`` / ``position_jerk``."""
    dP = V_OF_T * sp.exp(sp.I * THETA_OF_T)
    expected = [_cnum(sp.diff(dP, t, k), t0) for k in range(3)]
    theta, v, dv, ddv, w, dw = _motion_state(t0)
    rot = heading_phasor(theta)
    got_dP, got_ddP = position_rates(rot, v, dv, w)
    got_dddP = position_jerk(rot, v, dv, ddv, w, dw)
    assert _close(got_dP, expected[0], 1e-13), (got_dP, expected[0])
    assert _close(got_ddP, expected[1], 1e-13), (got_ddP, expected[1])
    assert _close(got_dddP, expected[2], 1e-13), (got_dddP, expected[2])
    # The test has the power to see the Coriolis-like term 2 dv/dt omega: dropping its
    # factor 2 moves d3P/dt3 by |dv omega|, far beyond the tolerance at every t0 here.
    assert abs(dv * w) > 1e-3 * abs(expected[2])


def _heading_chain_symbolic():
    """theta_d = atan2(u2, u1) (Eq 15) with u1, u2 of Eq 7-8 along the symbolic motion, and
    its first three time derivatives, as functions of t and of the position at t."""
    X = sp.Function("X")(t)
    Y = sp.Function("Y")(t)
    u1 = sp.diff(XD_OF_T, t) - KX * (X - XD_OF_T)
    u2 = sp.diff(YD_OF_T, t) - KY * (Y - YD_OF_T)
    dX = V_OF_T * sp.cos(THETA_OF_T)
    dY = V_OF_T * sp.sin(THETA_OF_T)
    # derivatives of the position along the motion, highest order first
    subs = []
    for order in (3, 2, 1):
        subs.append((sp.Derivative(X, (t, order)), sp.diff(dX, t, order - 1)))
        subs.append((sp.Derivative(Y, (t, order)), sp.diff(dY, t, order - 1)))
    X0, Y0 = sp.symbols("X0 Y0", real=True)

    def along(expr):
        for old, new in subs:
            expr = expr.subs(old, new)
        return expr.subs({X: X0, Y: Y0})

    theta_d = sp.atan2(u2, u1)
    mag = sp.sqrt(u1**2 + u2**2)
    z = u1 + sp.I * u2
    return (
        X0,
        Y0,
        {
            "theta_d": [along(sp.diff(theta_d, t, k)) for k in range(4)],
            "mag": [along(sp.diff(mag, t, k)) for k in range(3)],
            "z": [along(sp.diff(z, t, k)) for k in range(4)],
        },
    )


@pytest.fixture(scope="module")
def heading_chain():
    return _heading_chain_symbolic()


@pytest.mark.parametrize("t0,pos", [(0.4, (0.3, -0.2)), (1.3, (0.9, 1.4)), (2.1, (1.6, 0.2))])
def test_heading_jerk_along_the_motion_against_sympy(heading_chain, t0, pos):
    """d^k theta_d/dt^k (k = 1..3) and d^k |z|/dt^k (k = 1, 2) along the motion: sympy
    against ``heading_rates`` / ``heading_jerk`` / ``speed_profile``, with the derivatives
    of z (a) from sympy and (b) through the library's own chain (Eq 7-8 with
    ``position_rates`` and ``position_jerk``), as ``smc_step`` computes them."""
    X0, Y0, sym = heading_chain

    def at(expr):
        return expr.subs({X0: pos[0], Y0: pos[1]})

    th = [_num(at(e), t0) for e in sym["theta_d"]]
    mag = [_num(at(e), t0) for e in sym["mag"]]
    z_sym = [_cnum(at(e), t0) for e in sym["z"]]

    # (b) the library's chain from the state at t0
    theta, v, dv, ddv, w, dw = _motion_state(t0)
    xd = tuple(_num(sp.diff(XD_OF_T, t, k), t0) for k in range(5))
    yd = tuple(_num(sp.diff(YD_OF_T, t, k), t0) for k in range(5))
    rot = heading_phasor(theta)
    dP, ddP = position_rates(rot, v, dv, w)
    dddP = position_jerk(rot, v, dv, ddv, w, dw)
    z_lib = [
        complex(virtual_input(KX, pos[0], xd[0], xd[1]), virtual_input(KY, pos[1], yd[0], yd[1])),
        complex(virtual_input(KX, dP.real, xd[1], xd[2]), virtual_input(KY, dP.imag, yd[1], yd[2])),
        complex(
            virtual_input(KX, ddP.real, xd[2], xd[3]), virtual_input(KY, ddP.imag, yd[2], yd[3])
        ),
        complex(
            virtual_input(KX, dddP.real, xd[3], xd[4]), virtual_input(KY, dddP.imag, yd[3], yd[4])
        ),
    ]
    for k in range(4):
        assert _close(z_lib[k], z_sym[k], 1e-13), (k, z_lib[k], z_sym[k])

    assert math.atan2(z_sym[0].imag, z_sym[0].real) == pytest.approx(th[0], rel=1e-14)
    for z in (z_sym, z_lib):
        wz, dwz = heading_rates(z[0], z[1], z[2])
        assert wz.imag == pytest.approx(th[1], rel=1e-13)
        assert dwz.imag == pytest.approx(th[2], rel=1e-13)
        assert heading_jerk(z[0], z[2], z[3], wz, dwz) == pytest.approx(th[3], rel=1e-13)
        assert speed_profile(1.0, z[0], wz, dwz) == pytest.approx(tuple(mag), rel=1e-13)
    # d3theta_d/dt3 is of order one here (not a near-zero value compared relatively)
    assert abs(th[3]) > 1e-2


# --- 1b. near and at rest: the blend of the parking law (docs/controller.md) -------------

# a path speed below the blend speed, a path heading, and a complex virtual input, smooth
S_OF_T = sp.Rational(1, 10) + sp.Rational(1, 20) * sp.sin(t) + sp.Rational(1, 100) * t**2
V_BLEND = 0.2
THP_OF_T = sp.Rational(1, 3) + sp.Rational(1, 2) * t - sp.Rational(1, 7) * t**2
Z_OF_T = (sp.Rational(3, 10) + sp.cos(t) / 5) + sp.I * (
    sp.Rational(-1, 10) + t / 4 - sp.sin(2 * t) / 10
)
SMOOTHSTEP = (
    126 * sp.Symbol("u") ** 5
    - 420 * sp.Symbol("u") ** 6
    + 540 * sp.Symbol("u") ** 7
    - 315 * sp.Symbol("u") ** 8
    + 70 * sp.Symbol("u") ** 9
)


def _lambda_of_t():
    return SMOOTHSTEP.subs(sp.Symbol("u"), S_OF_T / sp.Float(V_BLEND, 40))


@pytest.mark.parametrize("t0", TIMES)
def test_the_blend_weight_and_its_rates_against_sympy(t0):
    """``lambda = h(v_p / v_blend)`` with the degree-9 smoothstep, and three rates through
    the chain rule on the path speed, against sympy."""
    lam = _lambda_of_t()
    speed = [_num(sp.diff(S_OF_T, t, k), t0) for k in range(4)]
    got = blend_weight(*speed, V_BLEND)
    for k in range(4):
        assert got[k] == pytest.approx(_num(sp.diff(lam, t, k), t0), rel=1e-12, abs=1e-14), k
    assert blend_weight(0.25, 1.0, 2.0, 3.0, V_BLEND) == (1.0, 0.0, 0.0, 0.0)
    # h is C^4 at both ends: its first four derivatives vanish at u = 0 and u = 1
    u = sp.Symbol("u")
    for k in range(1, 5):
        assert sp.diff(SMOOTHSTEP, u, k).subs(u, 0) == 0 == sp.diff(SMOOTHSTEP, u, k).subs(u, 1)


@pytest.mark.parametrize("t0", TIMES)
def test_the_heading_phasor_blend_and_projection_against_sympy(t0):
    """``tau = e^{i theta_p}``, ``zeta = sig lambda z + v_blend (1 - lambda) tau`` and
    ``v_d = Re(z e^{-i arg zeta})``, each with its rates, against sympy; and ``arg zeta``'s
    rates through ``heading_rates`` / ``heading_jerk`` (the chain the controller runs)."""
    lam = _lambda_of_t()
    tau = sp.exp(sp.I * THP_OF_T)
    th = [_num(sp.diff(THP_OF_T, t, k), t0) for k in range(4)]
    got_tau = phasor_rates(*th)
    for k in range(4):
        assert _close(got_tau[k], _cnum(sp.diff(tau, t, k), t0), 1e-13), k
    lam_num = tuple(_num(sp.diff(lam, t, k), t0) for k in range(4))
    zs = [_cnum(sp.diff(Z_OF_T, t, k), t0) for k in range(4)]
    for sig in (1.0, -1.0):
        zeta = sig * lam * Z_OF_T + V_BLEND * (1 - lam) * tau
        got = blend_rates(lam_num, sig, V_BLEND, got_tau, *zs)
        want = [_cnum(sp.diff(zeta, t, k), t0) for k in range(4)]
        for k in range(4):
            assert _close(got[k], want[k], 1e-12), (sig, k, got[k], want[k])
        # theta_d and v_d: their defining real-valued expressions, differentiated by
        # mpmath at 30 digits (sympy's symbolic third derivative takes minutes)
        zx, zy = sp.re(Z_OF_T), sp.im(Z_OF_T)
        zeta_x = sig * lam * zx + V_BLEND * (1 - lam) * sp.cos(THP_OF_T)
        zeta_y = sig * lam * zy + V_BLEND * (1 - lam) * sp.sin(THP_OF_T)
        theta_d = sp.atan2(zeta_y, zeta_x)
        w, dw = heading_rates(got[0], got[1], got[2])
        assert w.imag == pytest.approx(_mpdiff(theta_d, t0, 1), rel=1e-11)
        assert dw.imag == pytest.approx(_mpdiff(theta_d, t0, 2), rel=1e-11)
        assert heading_jerk(got[0], got[2], got[3], w, dw) == pytest.approx(
            _mpdiff(theta_d, t0, 3), rel=1e-10
        )
        v_d = zx * sp.cos(theta_d) + zy * sp.sin(theta_d)
        got_v = projected_speed(
            1.0, zs[0], zs[1], zs[2], math.atan2(got[0].imag, got[0].real), w.imag, dw.imag
        )
        for k in range(3):
            assert got_v[k] == pytest.approx(_mpdiff(v_d, t0, k), rel=1e-11), k


@pytest.mark.parametrize("t0", TIMES)
def test_the_reference_motion_against_sympy(t0):
    """The path's speed with three rates and its heading with three rates
    (``reference_motion``), from the path's derivatives, against sympy."""
    xd = tuple(_num(sp.diff(XD_OF_T, t, k), t0) for k in range(5))
    yd = tuple(_num(sp.diff(YD_OF_T, t, k), t0) for k in range(5))
    m = reference_motion(xd, yd, NO_HEADING, 0.0)
    speed = sp.sqrt(sp.diff(XD_OF_T, t) ** 2 + sp.diff(YD_OF_T, t) ** 2)
    heading = sp.atan2(sp.diff(YD_OF_T, t), sp.diff(XD_OF_T, t))
    for k, got in enumerate((m.v, m.dv, m.ddv, m.dddv)):
        assert got == pytest.approx(_num(sp.diff(speed, t, k), t0), rel=1e-12), k
    assert m.theta == pytest.approx(_num(heading, t0), rel=1e-14)
    for k, got in enumerate((m.omega, m.domega, m.ddomega), start=1):
        assert got == pytest.approx(_num(sp.diff(heading, t, k), t0), rel=1e-11), k
    # backwards (a heading channel facing away): the signed speed and its rates flip sign
    back = reference_motion(xd, yd, (m.theta + math.pi, m.omega, m.domega, m.ddomega, -1.0), 0.0)
    assert (back.v, back.dv, back.ddv, back.dddv) == (-m.v, -m.dv, -m.ddv, -m.dddv)


# --- 2. the model from Lagrange's equations -------------------------------------------

SYM = dict(zip(PHYSICAL, sp.symbols("r l J M m J_z k_T k_R k_e", positive=True)))


def _lagrange_wheel_torques(wheel_yaw_coupling: bool = True):
    """Wheel torques ``T_L, T_R`` that produce the accelerations ``dv/dt``,
    ``domega/dt`` of a motion obeying the rolling constraints, from Lagrange's equations.

    Coordinates ``q = (X, Y, theta, phi_L, phi_R)`` (body centre midway between the
    driven wheels, its heading, the wheel angles); kinetic energy

        T = 1/2 M |dP/dt|^2 + 1/2 J_z omega^2
            + sum over wheels (1/2 m |dP_w/dt|^2 + 1/2 J dphi_w/dt^2)

    with ``P_w`` the wheel centre at ``+-l/2`` across the body (``wheel_yaw_coupling=False``
    instead moves each wheel's mass with the body centre, ``|dP_w/dt| = |dP/dt|``: the
    wheel masses' rotation about the centre, ``m (l/2)^2 omega^2``, is then not counted).
    Constraints (Pfaffian, multipliers ``lambda_1..3``): rolling along the heading
    ``X' cos + Y' sin = r (phi_L' + phi_R')/2``, yaw ``theta' = r (phi_R' - phi_L')/l``, no
    side slip ``-X' sin + Y' cos = 0``. Generalised forces: the motor torques
    ``T_L, T_R`` on ``phi_L, phi_R`` (their reactions act on the body about the axle,
    which does no work in the plane).
    """
    r, l, J, M, m, J_z = (SYM[k] for k in ("r", "l", "J", "M", "m", "J_z"))
    q = sp.symbols("X Y theta phi_L phi_R", real=True)
    dq = sp.symbols("dX dY dtheta dphi_L dphi_R", real=True)
    ddq = sp.symbols("ddX ddY ddtheta ddphi_L ddphi_R", real=True)
    X, Y, th, pL, pR = q
    dX, dY, dth, dpL, dpR = dq
    ddX, ddY, ddth, ddpL, ddpR = ddq
    positions = sp.Matrix([X, Y])

    def velocity(p):
        return sp.Matrix([sum(sp.diff(p[i], qj) * dqj for qj, dqj in zip(q, dq)) for i in range(2)])

    across = sp.Matrix([-sp.sin(th), sp.cos(th)])  # unit vector to the left of the heading
    if wheel_yaw_coupling:
        wheel_L = velocity(positions + l / 2 * across)
        wheel_R = velocity(positions - l / 2 * across)
    else:
        wheel_L = wheel_R = velocity(positions)
    body = velocity(positions)
    T = (
        M * body.dot(body) / 2
        + J_z * dth**2 / 2
        + m * wheel_L.dot(wheel_L) / 2
        + m * wheel_R.dot(wheel_R) / 2
        + J * dpL**2 / 2
        + J * dpR**2 / 2
    )

    def ddt(expr):
        return sum(
            sp.diff(expr, qj) * dqj + sp.diff(expr, dqj) * ddqj for qj, dqj, ddqj in zip(q, dq, ddq)
        )

    lhs = [sp.expand(ddt(sp.diff(T, dqj)) - sp.diff(T, qj)) for qj, dqj in zip(q, dq)]
    A = sp.Matrix(
        [
            [sp.cos(th), sp.sin(th), 0, -r / 2, -r / 2],
            [0, 0, 1, r / l, -r / l],
            [-sp.sin(th), sp.cos(th), 0, 0, 0],
        ]
    )
    lam = sp.symbols("lambda1:4")
    T_L, T_R = sp.symbols("T_L T_R")
    Q = [0, 0, 0, T_L, T_R]
    # a motion that obeys the constraints, by its speed and yaw rate and their rates
    v, w, dv, dw = sp.symbols("v omega dv domega", real=True)
    motion = {
        dX: v * sp.cos(th),
        dY: v * sp.sin(th),
        dth: w,
        dpL: (v - w * l / 2) / r,
        dpR: (v + w * l / 2) / r,
        ddX: dv * sp.cos(th) - v * w * sp.sin(th),
        ddY: dv * sp.sin(th) + v * w * sp.cos(th),
        ddth: dw,
        ddpL: (dv - dw * l / 2) / r,
        ddpR: (dv + dw * l / 2) / r,
    }
    for j in range(3):  # the constraints hold along the motion (and so do their rates)
        assert sp.simplify(sum(A[j, i] * dq[i] for i in range(5)).subs(motion)) == 0
    eqs = [
        sp.Eq(lhs[i].subs(motion), Q[i] + sum(lam[a] * A[a, i] for a in range(3))) for i in range(5)
    ]
    sol = sp.solve(eqs, [*lam, T_L, T_R], dict=True)
    assert len(sol) == 1
    return sp.simplify(sol[0][T_L]), sp.simplify(sol[0][T_R]), (v, w, dv, dw)


@pytest.fixture(scope="module")
def lagrange():
    T_L, T_R, (v, w, dv, dw) = _lagrange_wheel_torques()
    S_v = sp.simplify((T_L + T_R) / dv)
    S_theta = sp.simplify((T_R - T_L) / dw)
    return T_L, T_R, (v, w, dv, dw), S_v, S_theta


def test_lagrange_gives_the_documented_inertias(lagrange):
    """``T_L + T_R = S_v dv/dt`` and ``T_R - T_L = S_theta d2theta/dt2`` exactly, with
    docs/paper-notes.md V1's ``S_v = 2J/r + 2mr + rM``, ``S_theta = Jl/r + rml + 2rJ_z/l``;
    the sum does not depend on the yaw motion, nor the difference on the speed."""
    T_L, T_R, (v, w, dv, dw), S_v, S_theta = lagrange
    r, l, J, M, m, J_z = (SYM[k] for k in ("r", "l", "J", "M", "m", "J_z"))
    assert sp.simplify(T_L + T_R - S_v * dv) == 0 and not (S_v.free_symbols & {v, w, dv, dw})
    assert sp.simplify(T_R - T_L - S_theta * dw) == 0 and not (
        S_theta.free_symbols & {v, w, dv, dw}
    )
    assert sp.simplify(S_v - (2 * J / r + 2 * m * r + r * M)) == 0
    assert sp.simplify(S_theta - (J * l / r + r * m * l + 2 * r * J_z / l)) == 0


def test_the_r_m_l_term_is_the_wheel_masses_turning_about_the_centre():
    """Which wheel-mass term ``r m l`` in ``S_theta`` is: with the wheel masses moved with the
    body centre instead of at +-l/2 (no ``m (l/2)^2 omega^2`` per wheel), Lagrange gives
    ``S_theta - r m l`` and the same ``S_v``."""
    T_L, T_R, (v, w, dv, dw) = _lagrange_wheel_torques(wheel_yaw_coupling=False)
    r, l, J, M, m, J_z = (SYM[k] for k in ("r", "l", "J", "M", "m", "J_z"))
    assert sp.simplify((T_L + T_R) / dv - (2 * J / r + 2 * m * r + r * M)) == 0
    assert sp.simplify((T_R - T_L) / dw - (J * l / r + 2 * r * J_z / l)) == 0


def _motor_model(S_v, S_theta):
    """Eq 29-32 from the motor equations summed and differenced: with
    ``u_w = k_T dT_w/dt + k_R T_w + k_e dphi_w/dt`` per wheel and the torques of the
    Lagrangian, ``d2v/dt2`` and ``d3theta/dt3`` as functions of the state and
    ``u'_1 = u_L + u_R``, ``u'_2 = u_R - u_L``."""
    r, l, k_T, k_R, k_e = (SYM[k] for k in ("r", "l", "k_T", "k_R", "k_e"))
    v, dv, ddv, w, dw, ddw, u1, u2 = sp.symbols("v dv ddv omega domega ddomega u1 u2")
    dpL, dpR = (v - w * l / 2) / r, (v + w * l / 2) / r
    # T_L + T_R = S_v dv, T_R - T_L = S_theta dw, differentiated once for k_T dT/dt
    T_sum, T_diff = S_v * dv, S_theta * dw
    dT_sum, dT_diff = S_v * ddv, S_theta * ddw
    speed = sp.Eq(u1, k_T * dT_sum + k_R * T_sum + k_e * (dpL + dpR))
    attitude = sp.Eq(u2, k_T * dT_diff + k_R * T_diff + k_e * (dpR - dpL))
    ddv_expr = sp.solve(speed, ddv)[0]
    ddw_expr = sp.solve(attitude, ddw)[0]
    return ddv_expr, ddw_expr, (v, dv, w, dw, u1, u2)


def _vehicles():
    rng = np.random.default_rng(20190101)
    out = [VehicleParams()]
    nominal = np.asarray(VehicleParams().physical)
    for _ in range(4):
        out.append(VehicleParams(**dict(zip(PHYSICAL, nominal * rng.uniform(0.5, 1.5, 9)))))
    return out


@pytest.mark.parametrize("p", _vehicles(), ids=lambda p: f"M={p.M:.3g}")
def test_library_model_equals_the_lagrangian_one(lagrange, p):
    """``speed_inertia``, ``attitude_inertia``, ``VehicleParams.S_v/S_theta``,
    ``model_coefficients`` and ``linear_model`` (Eq 29-33) against the Lagrangian
    derivation with the motor equations, numerically (rel 1e-14)."""
    _, _, _, S_v, S_theta = lagrange
    values = dict(zip(SYM.values(), p.physical))
    S_v_num = float(S_v.subs(values))
    S_th_num = float(S_theta.subs(values))
    assert speed_inertia(p.r, p.J, p.M, p.m) == pytest.approx(S_v_num, rel=1e-14)
    assert attitude_inertia(p.r, p.l, p.J, p.m, p.J_z) == pytest.approx(S_th_num, rel=1e-14)
    assert p.S_v == pytest.approx(S_v_num, rel=1e-14)
    assert p.S_theta == pytest.approx(S_th_num, rel=1e-14)
    assert S_v_num > 0 and S_th_num > 0

    ddv, ddw, (v, dv, w, dw, u1, u2) = _motor_model(S_v, S_theta)
    coef = {
        name: float(sp.diff(expr, x).subs(values))
        for name, expr, x in (
            ("ddv_v", ddv, v),
            ("ddv_dv", ddv, dv),
            ("ddv_u", ddv, u1),
            ("ddw_w", ddw, w),
            ("ddw_dw", ddw, dw),
            ("ddw_u", ddw, u2),
        )
    }
    # linear: nothing else enters
    assert sp.simplify(ddv - sum(sp.diff(ddv, x) * x for x in (v, dv, u1))) == 0
    assert sp.simplify(ddw - sum(sp.diff(ddw, x) * x for x in (w, dw, u2))) == 0
    assert sp.diff(ddv, w) == 0 and sp.diff(ddw, v) == 0
    a_v, b, g_v, a_a, g_a = model_coefficients(*p.physical)
    assert (-a_v, -b, g_v) == pytest.approx(
        (coef["ddv_v"], coef["ddv_dv"], coef["ddv_u"]), rel=1e-14
    )
    assert (-a_a, -b, g_a) == pytest.approx(
        (coef["ddw_w"], coef["ddw_dw"], coef["ddw_u"]), rel=1e-14
    )
    A, B = linear_model(p)  # d/dt [v, dv, theta, omega, domega] = A x + B [u_L, u_R]
    expected_A = np.zeros((5, 5))
    expected_A[0, 1] = expected_A[2, 3] = expected_A[3, 4] = 1.0
    expected_A[1, 0], expected_A[1, 1] = coef["ddv_v"], coef["ddv_dv"]
    expected_A[4, 3], expected_A[4, 4] = coef["ddw_w"], coef["ddw_dw"]
    expected_B = np.zeros((5, 2))
    expected_B[1] = coef["ddv_u"]  # u'_1 = u_L + u_R
    expected_B[4] = (-coef["ddw_u"], coef["ddw_u"])  # u'_2 = u_R - u_L
    np.testing.assert_allclose(A, expected_A, rtol=1e-14, atol=0)
    np.testing.assert_allclose(B, expected_B, rtol=1e-14, atol=0)


# --- 3. plant mismatch ----------------------------------------------------------------

HEAVY = VehicleParams(M=30.0)
PAPER = Gains(preset="paper")  # the measured numbers below are the paper's gains'


def _from_rest(p: VehicleParams, u1: float, tau: float) -> tuple[float, float]:
    """``v(tau)``, ``dv/dt(tau)`` from rest with ``u'_1`` held: the closed-form solution of
    ``k_T S_v v'' + k_R S_v v' + (2 k_e / r) v = u'_1`` (real distinct roots)."""
    a = 2.0 * p.k_e / (p.r * p.k_T * p.S_v)
    b = p.k_R / p.k_T
    g = u1 / (p.k_T * p.S_v)
    disc = math.sqrt(b * b - 4.0 * a)
    l1, l2 = (-b + disc) / 2.0, (-b - disc) / 2.0
    # v'(0) = v(0) = 0: dv/dt = g (e^{l1 tau} - e^{l2 tau}) / (l1 - l2) and, as l1 l2 = a,
    # v = g/a (1 + (l2 e^{l1 tau} - l1 e^{l2 tau}) / (l1 - l2))
    dv = g * (math.exp(l1 * tau) - math.exp(l2 * tau)) / (l1 - l2)
    v = g / a * (1.0 + (l2 * math.exp(l1 * tau) - l1 * math.exp(l2 * tau)) / (l1 - l2))
    return v, dv


def test_a_heavier_plant_accelerates_less_under_the_same_voltages():
    """From rest with the same voltages held, the speed channel of M = 30 kg responds by
    the closed-form solution of its own Eq 31; its initial acceleration rate
    ``d2v/dt2 = u'_1 / (k_T S_v)`` and hence, over a short hold, its ``dv/dt``, is smaller
    by the ratio of ``S_v`` (2.3 against 3.3 kg m); the attitude channel (no M in it) is
    unchanged."""
    nominal = VehicleParams()
    assert HEAVY.S_v / nominal.S_v == pytest.approx(3.3 / 2.3, rel=1e-15)
    rest = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    u_l, u_r = 5.0, 6.0
    for tau in (1e-3, 1e-5):
        plants = [DiscretePlant.from_params(p, tau) for p in (nominal, HEAVY)]
        after = [pl.step(rest, u_l, u_r) for pl in plants]
        for p, x in zip((nominal, HEAVY), after):
            v, dv = _from_rest(p, u_l + u_r, tau)
            assert x.v == pytest.approx(v, rel=1e-10) and x.dv_dt == pytest.approx(dv, rel=1e-10)
        ratio = after[0].dv_dt / after[1].dv_dt
        assert after[1].dv_dt < after[0].dv_dt and after[1].v < after[0].v
        # The ratio is exactly S_v_heavy/S_v_nominal only as tau -> 0: the back-EMF term
        # (a_v = 2 k_e/(r k_T S_v), itself 1/S_v) bends it by O(a_v tau^2). Measured:
        # ratio/S_v-ratio - 1 = -1.08e-4 after 1 ms, -1.10e-8 after 10 us.
        tol = 2e-4 if tau == 1e-3 else 1e-6
        assert ratio == pytest.approx(HEAVY.S_v / nominal.S_v, rel=tol)
        # M is not in the attitude channel
        assert after[1].omega == after[0].omega and after[1].domega_dt == after[0].domega_dt
        assert after[0].omega > 0.0


@pytest.fixture(scope="module")
def sine_runs():
    # the plain design (no disturbance estimation): the mismatch acts unopposed
    ref = make_trajectory("sine")
    return (
        simulate(ref, duration=3.0, controller="discrete-nominal", gains=PAPER),
        simulate(ref, duration=3.0, plant=HEAVY, controller="discrete-nominal", gains=PAPER),
    )


def test_the_heavier_vehicle_lags_in_the_closed_loop(sine_runs):
    """Closed loop on the sine, plain discrete design for the nominal 20 kg vehicle, the
    paper's gains:

    * at t = 0 both vehicles measure the same state and get the same voltages, so after
      the first sample each is where its own plant takes it from rest (closed form);
    * then the 30 kg vehicle falls behind: the design cancels ``k_R S_v dv/dt`` with the
      nominal ``S_v``, 30 % short, which acts as a drag on the acceleration that only the
      reaching law counters. Measured (3 s, 1 kHz): X(0.5 s) 0.00944 m against 0.197 m
      (ratio 0.048), v(0.5 s) 0.0395 against 0.905 m/s; late error (max over t >= 1.5 s)
      2.615 m against 0.4659 m (ratio 5.61), rms 1.719 against 0.4115 m (ratio 4.18).
    """
    nom, heavy = sine_runs
    assert nom.u_left[0] == heavy.u_left[0] and nom.u_right[0] == heavy.u_right[0]
    u1 = nom.u_left[0] + nom.u_right[0]
    for p, run in ((VehicleParams(), nom), (HEAVY, heavy)):
        v, _ = _from_rest(p, u1, 1e-3)
        assert run.v[1] == pytest.approx(v, rel=1e-9)
    assert heavy.v[1] / nom.v[1] == pytest.approx(VehicleParams().S_v / HEAVY.S_v, rel=1e-3)

    i = int(round(0.5 * 1000))
    assert nom.t[i] == pytest.approx(0.5)
    assert heavy.x[i] < 0.1 * nom.x[i]  # measured ratio 0.048
    assert heavy.v[i] < 0.1 * nom.v[i]  # measured ratio 0.044
    # the heavy vehicle is never ahead of the nominal one along the path (X_d = t)
    assert np.all(heavy.x[1 : i + 1] < nom.x[1 : i + 1])
    late = [r.metrics["position_error_late_max"] for r in (nom, heavy)]
    rms = [r.metrics["position_error_rms"] for r in (nom, heavy)]
    assert 0.3 < late[0] < 0.6  # measured 0.4659 m
    assert late[1] > 4.0 * late[0]  # measured ratio 5.61
    assert rms[1] > 3.0 * rms[0]  # measured ratio 4.18
