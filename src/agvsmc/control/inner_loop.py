"""Inner speed and attitude loop: sliding surfaces and control (paper Eq 45-50), and
its discrete-time counterpart.

Plain-float functions, one per equation. ``R3``, ``R4`` are the reaching-law
rates ``R(s_3)``, ``R(s_4)`` from :mod:`agvsmc.laws`. Voltages in V.
"""

from __future__ import annotations

from .. import _jit
from ..plant.drive import VoltageLimits, limit_voltages, saturate, voltage_limits

__all__ = [
    "speed_surface",
    "attitude_surface",
    "speed_voltage",
    "attitude_voltage",
    "wheel_voltages",
    "saturate",
    "VoltageLimits",
    "voltage_limits",
    "limit_voltages",
    "discrete_reaching_target",
    "taylor_step",
    "discrete_speed_voltage",
    "discrete_attitude_voltage",
    "discrete_speed_prediction",
    "discrete_attitude_prediction",
    "speed_input_gain",
    "attitude_input_gain",
]


@_jit.twin
def speed_surface(c0: float, e_v: float, de_v: float) -> float:
    """Eq 45: ``s_3 = c_0 e_v + de_v/dt`` (m/s^2).

    Parameters
    ----------
    c0 : float
        Surface coefficient ``c_0 > 0``, 1/s.
    e_v, de_v : float
        Speed error ``v - v_d`` (m/s) and its rate (m/s^2).

    Returns
    -------
    float
    """
    return c0 * e_v + de_v


@_jit.twin
def attitude_surface(c1: float, c2: float, e: float, de: float, dde: float) -> float:
    """Eq 46: ``s_4 = c_1 e_theta + c_2 de_theta/dt + d2e_theta/dt2`` (rad/s^2).

    Parameters
    ----------
    c1, c2 : float
        Surface coefficients (1/s^2, 1/s); ``p^2 + c_2 p + c_1`` must be Hurwitz.
    e, de, dde : float
        The wrapped heading error (rad) and its first two rates.

    Returns
    -------
    float
    """
    return c1 * e + c2 * de + dde


@_jit.twin
def speed_voltage(
    S_v: float,
    k_T: float,
    k_R: float,
    k_e: float,
    r: float,
    c0: float,
    R3: float,
    v: float,
    dv: float,
    dv_d: float,
    ddv_d: float,
) -> float:
    """Eq 49: the sum ``u'_1 = u_L + u_R`` that makes ``ds_3/dt = R(s_3)`` (V).

    ``u'_1 = k_T S_v [R(s_3) - c_0 (dv/dt - dv_d/dt) + d2v_d/dt2] + k_R S_v dv/dt + (2 k_e / r) v``.

    Parameters
    ----------
    S_v, k_T, k_R, k_e, r : float
        The nominal drive (kg m, V s/(N m), V/(N m), V s/rad, m).
    c0 : float
        Surface coefficient, 1/s.
    R3 : float
        The reaching law's rate ``R(s_3)``.
    v, dv : float
        Speed (m/s) and its rate (m/s^2).
    dv_d, ddv_d : float
        First and second derivative of ``v_d``.

    Returns
    -------
    float
    """
    return k_T * S_v * (R3 - c0 * (dv - dv_d) + ddv_d) + k_R * S_v * dv + 2.0 * k_e / r * v


@_jit.twin
def attitude_voltage(
    S_theta: float,
    k_T: float,
    k_R: float,
    k_e: float,
    l: float,
    r: float,
    c1: float,
    c2: float,
    R4: float,
    omega: float,
    domega: float,
    dtheta_d: float,
    ddtheta_d: float,
    dddtheta_d: float,
) -> float:
    """Eq 50: the difference ``u'_2 = u_R - u_L`` that makes ``ds_4/dt = R(s_4)`` (V).

    ``u'_2 = k_T S_th [R(s_4) - c_1 (omega - dtheta_d/dt) - c_2 (domega/dt - d2theta_d/dt2)
    + d3theta_d/dt3] + k_R S_th domega/dt + (k_e l / r) omega`` (without the paper's stray
    ``1/r`` in the last term).

    Parameters
    ----------
    S_theta, k_T, k_R, k_e, l, r : float
        The nominal drive (kg m^2, V s/(N m), V/(N m), V s/rad, m, m).
    c1, c2 : float
        Surface coefficients.
    R4 : float
        The reaching law's rate ``R(s_4)``.
    omega, domega : float
        Yaw rate (rad/s) and its rate (rad/s^2).
    dtheta_d, ddtheta_d, dddtheta_d : float
        First three derivatives of ``theta_d``.

    Returns
    -------
    float
    """
    return (
        k_T * S_theta * (R4 - c1 * (omega - dtheta_d) - c2 * (domega - ddtheta_d) + dddtheta_d)
        + k_R * S_theta * domega
        + k_e * l / r * omega
    )


@_jit.twin
def wheel_voltages(u1: float, u2: float) -> tuple[float, float]:
    """``u_L = (u'_1 - u'_2)/2``, ``u_R = (u'_1 + u'_2)/2`` (V).

    Parameters
    ----------
    u1, u2 : float
        Sum and difference of the wheel voltages, V.

    Returns
    -------
    tuple of 2 floats
    """
    return 0.5 * (u1 - u2), 0.5 * (u1 + u2)


# --------------------------------------------------------------------------------------
# Discrete-time design (docs/discrete.md): the voltages that make the sliding variables
# of the exact zero-order-hold model follow s_{k+1} = s_k + T R(s_k).
# --------------------------------------------------------------------------------------


@_jit.twin
def discrete_reaching_target(s: float, T: float, R: float) -> float:
    """Next sliding variable of the discrete reaching law, ``s + T R(s)``, clamped at 0.

    If one step of the law would cross the surface (``T |R| >= |s|``), the target is
    exactly 0: the sliding variable lands on the surface instead of chattering around it.

    Parameters
    ----------
    s : float
        The sliding variable now.
    T : float
        Sample period, s.
    R : float
        The reaching law's rate at ``s``.

    Returns
    -------
    float
    """
    nxt = s + T * R
    if nxt * s <= 0.0:
        return 0.0
    return nxt


@_jit.twin
def taylor_step(
    x: float, dx: float, ddx: float, dddx: float, T: float
) -> tuple[float, float, float]:
    """One-sample prediction of a signal from its derivatives.

    Parameters
    ----------
    x, dx, ddx, dddx : float
        The signal and its first three derivatives now.
    T : float
        Sample period, s.

    Returns
    -------
    increment, rate, acceleration : float
        ``x(t+T) - x(t)`` to third order, ``dx/dt(t+T)`` to second order and
        ``d2x/dt2(t+T)`` to first order.
    """
    return (
        T * (dx + T * (0.5 * ddx + T * dddx / 6.0)),
        dx + T * (ddx + 0.5 * T * dddx),
        ddx + T * dddx,
    )


@_jit.twin
def discrete_speed_prediction(
    phi_v, gam_v, c0: float, v: float, dv: float, u1: float, v_d_next: float, dv_d_next: float
) -> float:
    """``s_3`` of the exact ZOH speed model at the next sample for the voltage sum ``u'_1``.

    ``s_3' = c_0 (v' - v_d') + (dv/dt' - dv_d/dt')`` with ``[v, dv/dt]' = phi_v [v, dv/dt]
    + gam_v u'_1``.

    Parameters
    ----------
    phi_v, gam_v : tuple
        The exact ZOH speed channel (:class:`~agvsmc.plant.DiscretePlant`).
    c0 : float
        Surface coefficient, 1/s.
    v, dv : float
        Speed and its rate now.
    u1 : float
        ``u_L + u_R`` held over the sample, V.
    v_d_next, dv_d_next : float
        ``v_d`` and its rate at the next sample.

    Returns
    -------
    float
    """
    (p00, p01), (p10, p11) = phi_v
    g0, g1 = gam_v
    return c0 * (p00 * v + p01 * dv + g0 * u1 - v_d_next) + (
        p10 * v + p11 * dv + g1 * u1 - dv_d_next
    )


@_jit.twin
def discrete_speed_voltage(
    phi_v, gam_v, c0: float, target: float, v: float, dv: float, v_d_next: float, dv_d_next: float
) -> float:
    """``u'_1`` (V) that makes ``s_3`` of the exact ZOH speed model equal ``target`` at
    the next sample: :func:`discrete_speed_prediction` is affine in ``u'_1``, solved.

    Parameters
    ----------
    phi_v, gam_v : tuple
        The exact ZOH speed channel (:class:`~agvsmc.plant.DiscretePlant`).
    c0 : float
        Surface coefficient, 1/s.
    target : float
        ``s_3`` wanted at the next sample.
    v, dv : float
        Speed and its rate now.
    v_d_next, dv_d_next : float
        ``v_d`` and its rate at the next sample.

    Returns
    -------
    float
    """
    free = discrete_speed_prediction(phi_v, gam_v, c0, v, dv, 0.0, v_d_next, dv_d_next)
    return (target - free) / speed_input_gain(gam_v, c0)


@_jit.twin
def speed_input_gain(gam_v, c0: float) -> float:
    """``ds_3'/du'_1``: how much the next sample's ``s_3`` of the exact ZOH speed model
    (:func:`discrete_speed_prediction`) moves per volt of ``u'_1``, ``c_0 gam_v[0] +
    gam_v[1]``.

    Parameters
    ----------
    gam_v : tuple
        The exact ZOH speed channel's input vector.
    c0 : float
        Surface coefficient, 1/s.

    Returns
    -------
    float
    """
    return c0 * gam_v[0] + gam_v[1]


@_jit.twin
def attitude_input_gain(gam_a, c1: float, c2: float) -> float:
    """``ds_4'/du'_2``: how much the next sample's ``s_4 = c_1 e + c_2 de + dde`` of the exact
    ZOH attitude model (:func:`discrete_attitude_prediction`) moves per volt of ``u'_2``,
    ``c_1 gam_a[0] + c_2 gam_a[1] + gam_a[2]``.

    Parameters
    ----------
    gam_a : tuple
        The exact ZOH attitude channel's input vector.
    c1, c2 : float
        Surface coefficients.

    Returns
    -------
    float
    """
    return c1 * gam_a[0] + c2 * gam_a[1] + gam_a[2]


@_jit.twin
def discrete_attitude_prediction(
    phi_a,
    gam_a,
    e_theta: float,
    omega: float,
    domega: float,
    u2: float,
    theta_d_increment: float,
    dtheta_d_next: float,
    ddtheta_d_next: float,
) -> tuple[float, float, float]:
    """The heading error and its first two rates of the exact ZOH attitude model at the next
    sample for the voltage difference ``u'_2``.

    The heading is a pure integrator, so ``theta' - theta = phi_a[0,1] omega +
    phi_a[0,2] domega/dt + gam_a[0] u'_2`` and ``e_theta' = e_theta + (theta' - theta)
    - (theta_d' - theta_d)``, which keeps the wrapped error free of ``theta``'s magnitude.

    Parameters
    ----------
    phi_a, gam_a : tuple
        The exact ZOH attitude channel (:class:`~agvsmc.plant.DiscretePlant`).
    e_theta, omega, domega : float
        Wrapped heading error, yaw rate and its rate now.
    u2 : float
        ``u_R - u_L`` held over the sample, V.
    theta_d_increment, dtheta_d_next, ddtheta_d_next : float
        ``theta_d' - theta_d`` and the first two derivatives of ``theta_d`` at the next
        sample.

    Returns
    -------
    e, de, dde : float
        ``e_theta'``, ``de_theta/dt'``, ``d2e_theta/dt2'``.
    """
    (_, a01, a02), (_, a11, a12), (_, a21, a22) = phi_a
    h0, h1, h2 = gam_a
    return (
        e_theta + a01 * omega + a02 * domega + h0 * u2 - theta_d_increment,
        a11 * omega + a12 * domega + h1 * u2 - dtheta_d_next,
        a21 * omega + a22 * domega + h2 * u2 - ddtheta_d_next,
    )


@_jit.twin
def discrete_attitude_voltage(
    phi_a,
    gam_a,
    c1: float,
    c2: float,
    target: float,
    e_theta: float,
    omega: float,
    domega: float,
    theta_d_increment: float,
    dtheta_d_next: float,
    ddtheta_d_next: float,
) -> float:
    """``u'_2`` (V) that makes ``s_4`` of the exact ZOH attitude model equal ``target`` at
    the next sample: ``s_4' = c_1 e' + c_2 de' + dde'`` of
    :func:`discrete_attitude_prediction` is affine in ``u'_2``, solved.

    Parameters
    ----------
    phi_a, gam_a : tuple
        The exact ZOH attitude channel (:class:`~agvsmc.plant.DiscretePlant`).
    c1, c2 : float
        Surface coefficients.
    target : float
        ``s_4`` wanted at the next sample.
    e_theta, omega, domega : float
        Wrapped heading error, yaw rate and its rate now.
    theta_d_increment, dtheta_d_next, ddtheta_d_next : float
        ``theta_d' - theta_d`` and the first two derivatives of ``theta_d`` at the next
        sample.

    Returns
    -------
    float
    """
    e, de, dde = discrete_attitude_prediction(
        phi_a, gam_a, e_theta, omega, domega, 0.0, theta_d_increment, dtheta_d_next, ddtheta_d_next
    )
    return (target - (c1 * e + c2 * de + dde)) / attitude_input_gain(gam_a, c1, c2)
