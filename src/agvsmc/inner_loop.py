"""Inner speed and attitude loop: sliding surfaces and control (paper Eq 45-50).

Plain-float functions, one per equation. ``R3``, ``R4`` are the reaching-law
rates ``R(s_3)``, ``R(s_4)`` from :mod:`agvsmc.reaching`. Voltages in V.
"""

from __future__ import annotations

__all__ = ["speed_surface", "attitude_surface", "speed_voltage", "attitude_voltage",
           "wheel_voltages", "saturate"]


def speed_surface(c0: float, e_v: float, de_v: float) -> float:
    """Eq 45: ``s_3 = c_0 e_v + de_v/dt`` (m/s^2), ``e_v = v - v_d``, ``c_0 > 0`` (1/s)."""
    return c0 * e_v + de_v


def attitude_surface(c1: float, c2: float, e: float, de: float, dde: float) -> float:
    """Eq 46: ``s_4 = c_1 e_theta + c_2 de_theta/dt + d2e_theta/dt2`` (rad/s^2).

    ``p^2 + c_2 p + c_1`` must be Hurwitz (``c_1, c_2 > 0``); ``e`` is the wrapped
    heading error, rad.
    """
    return c1 * e + c2 * de + dde


def speed_voltage(S_v: float, k_T: float, k_R: float, k_e: float, r: float, c0: float,
                  R3: float, v: float, dv: float, dv_d: float, ddv_d: float) -> float:
    """Eq 49: the sum ``u'_1 = u_L + u_R`` that makes ``ds_3/dt = R(s_3)`` (V).

    ``u'_1 = k_T S_v [R(s_3) - c_0 (dv/dt - dv_d/dt) + d2v_d/dt2] + k_R S_v dv/dt + (2 k_e / r) v``.
    """
    return (k_T * S_v * (R3 - c0 * (dv - dv_d) + ddv_d) + k_R * S_v * dv
            + 2.0 * k_e / r * v)


def attitude_voltage(S_theta: float, k_T: float, k_R: float, k_e: float, l: float, r: float,
                     c1: float, c2: float, R4: float, omega: float, domega: float,
                     dtheta_d: float, ddtheta_d: float, dddtheta_d: float) -> float:
    """Eq 50: the difference ``u'_2 = u_R - u_L`` that makes ``ds_4/dt = R(s_4)`` (V).

    ``u'_2 = k_T S_th [R(s_4) - c_1 (omega - dtheta_d/dt) - c_2 (domega/dt - d2theta_d/dt2)
    + d3theta_d/dt3] + k_R S_th domega/dt + (k_e l / r) omega`` (without the paper's stray
    ``1/r`` in the last term).
    """
    return (k_T * S_theta * (R4 - c1 * (omega - dtheta_d) - c2 * (domega - ddtheta_d)
                             + dddtheta_d)
            + k_R * S_theta * domega + k_e * l / r * omega)


def wheel_voltages(u1: float, u2: float) -> tuple[float, float]:
    """``u_L = (u'_1 - u'_2)/2``, ``u_R = (u'_1 + u'_2)/2`` (V)."""
    return 0.5 * (u1 - u2), 0.5 * (u1 + u2)


def saturate(u: float, u_max: float) -> float:
    """Clip a voltage to ``[-u_max, u_max]``."""
    if u > u_max:
        return u_max
    if u < -u_max:
        return -u_max
    return u
