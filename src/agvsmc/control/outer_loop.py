"""Outer position loop (paper Eq 5-16) and its exact time derivatives.

Positions are handled as complex numbers ``P = X + iY``. The virtual inputs
``z = u_1 + i u_2`` of Eq 7-8 give the desired heading ``theta_d = arg z`` (Eq 15,
with ``atan2``) and the desired speed ``v_d = +-|z|`` (Eq 16). The inner loop also
needs the derivatives of ``theta_d`` and ``v_d`` (docs/controller.md); with
``w = (dz/dt)/z``:

* ``dtheta_d/dt = Im w``, ``d|z|/dt = |z| Re w``,
* ``dw/dt = (d2z/dt2)/z - w^2``, ``d2w/dt2 = (d3z/dt3)/z - (d2z/dt2/z) w - 2 w dw/dt``,

and the derivatives of ``z`` follow from Eq 7-8 differentiated along the motion
(Eq 3-4). All functions take and return plain floats / complex numbers.
"""

from __future__ import annotations

import math

from .. import _jit

__all__ = [
    "virtual_input",
    "heading_phasor",
    "position_rates",
    "position_jerk",
    "desired_heading",
    "travel_direction",
    "heading_rates",
    "heading_jerk",
    "speed_profile",
    "blend_weight",
    "phasor_rates",
    "projected_speed",
    "blend_rates",
]

#: Below this |z| (m/s) the desired heading is undefined and is held.
Z_MIN = 1e-9
#: The test ``|z| < Z_MIN`` is made on ``|z|^2`` (no square root, a hypot, per call).
_Z_MIN2 = Z_MIN * Z_MIN


@_jit.twin
def virtual_input(k: float, position: float, reference: float, reference_rate: float) -> float:
    """Eq 7-8: ``u = dX_d/dt - k (X - X_d)`` for one axis.

    Because the law is linear, its n-th time derivative is the same formula with
    every argument replaced by its n-th derivative.

    Parameters
    ----------
    k : float
        Outer-loop gain ``kx`` or ``ky``, 1/s.
    position, reference, reference_rate : float
        ``X``, ``X_d``, ``dX_d/dt`` (or their derivatives), m, m, m/s.

    Returns
    -------
    float
        ``u_1`` (or ``u_2``), m/s.
    """
    return reference_rate - k * (position - reference)


@_jit.twin
def heading_phasor(theta: float) -> complex:
    """``e^{i theta}``: the unit vector of the heading (computed once per step).

    Parameters
    ----------
    theta : float
        Heading, rad.

    Returns
    -------
    complex
    """
    return complex(math.cos(theta), math.sin(theta))


@_jit.twin
def position_rates(rot: complex, v: float, dv: float, omega: float) -> tuple[complex, complex]:
    """Eq 3-4 and their derivative in complex form, with ``rot = e^{i theta}``.

    Parameters
    ----------
    rot : complex
        ``e^{i theta}``.
    v, dv : float
        Speed and its rate.
    omega : float
        Yaw rate, rad/s.

    Returns
    -------
    dP, d2P : complex
        ``v e^{i theta}`` and ``(dv/dt + i v omega) e^{i theta}``, m/s and m/s^2.
    """
    return v * rot, complex(dv, v * omega) * rot


@_jit.twin
def position_jerk(
    rot: complex, v: float, dv: float, ddv: float, omega: float, domega: float
) -> complex:
    """``d3P/dt3 = (d2v/dt2 - v omega^2 + i (2 dv/dt omega + v domega/dt)) e^{i theta}``, m/s^3.

    Parameters
    ----------
    rot : complex
        ``e^{i theta}``.
    v, dv, ddv : float
        Speed and its first two rates.
    omega, domega : float
        Yaw rate and its rate.

    Returns
    -------
    complex
    """
    return complex(ddv - v * omega * omega, 2.0 * dv * omega + v * domega) * rot


@_jit.twin
def desired_heading(z: complex, previous: float) -> float:
    """Eq 15 with ``atan2``: ``theta_d = arg z``; ``previous`` when ``|z| < Z_MIN``. rad.

    Parameters
    ----------
    z : complex
        Virtual inputs ``u_1 + i u_2``, m/s.
    previous : float
        The heading to hold where ``z`` has none, rad.

    Returns
    -------
    float
    """
    if z.real * z.real + z.imag * z.imag < _Z_MIN2:
        return previous
    return math.atan2(z.imag, z.real)


@_jit.twin
def travel_direction(e_theta: float) -> float:
    """Sign of ``v_d`` in Eq 16 for the wrapped heading error ``e_theta`` (rad).

    ``+1`` (forwards) if ``|e_theta| < pi/2``, ``0`` (stop and turn) if equal,
    ``-1`` (backwards) otherwise.

    Parameters
    ----------
    e_theta : float
        Wrapped heading error, rad.

    Returns
    -------
    float
    """
    a = abs(e_theta)
    half = 0.5 * math.pi
    if a < half:
        return 1.0
    if a == half:
        return 0.0
    return -1.0


@_jit.twin
def heading_rates(z: complex, dz: complex, ddz: complex) -> tuple[complex, complex]:
    """``w = (dz/dt)/z`` and ``dw/dt = (d2z/dt2)/z - w^2`` (1/s, 1/s^2); zero if ``|z| < Z_MIN``.

    Parameters
    ----------
    z, dz, ddz : complex
        Virtual inputs and their first two derivatives.

    Returns
    -------
    tuple of 2 complex
    """
    if z.real * z.real + z.imag * z.imag < _Z_MIN2:
        return 0j, 0j
    r = 1.0 / z  # one complex division for both
    w = dz * r
    return w, ddz * r - w * w


@_jit.twin
def heading_jerk(z: complex, ddz: complex, dddz: complex, w: complex, dw: complex) -> float:
    """``d3theta_d/dt3 = Im(d2w/dt2)``, rad/s^3; zero if ``|z| < Z_MIN``.

    Parameters
    ----------
    z, ddz, dddz : complex
        Virtual inputs and their second and third derivatives.
    w, dw : complex
        :func:`heading_rates`.

    Returns
    -------
    float
    """
    if z.real * z.real + z.imag * z.imag < _Z_MIN2:
        return 0.0
    ddw = (dddz - ddz * w) / z - 2.0 * w * dw
    return ddw.imag


@_jit.twin
def speed_profile(
    direction: float, z: complex, w: complex, dw: complex
) -> tuple[float, float, float]:
    """Eq 16 and its derivatives: ``v_d = direction |z|``.

    Parameters
    ----------
    direction : float
        :func:`travel_direction`.
    z : complex
        Virtual inputs.
    w, dw : complex
        :func:`heading_rates`.

    Returns
    -------
    v_d, dv_d, ddv_d : float
        ``direction |z|``, ``direction |z| Re w``, ``direction |z| ((Re w)^2 + Re dw)``;
        m/s, m/s^2, m/s^3.
    """
    mag = direction * abs(z)
    return mag, mag * w.real, mag * (w.real * w.real + dw.real)


# --------------------------------------------------------------------------------------
# Near and at rest: the low-speed blend and the parking law (docs/controller.md, "Parking")
# --------------------------------------------------------------------------------------


@_jit.twin
def blend_weight(
    speed: float, dspeed: float, ddspeed: float, dddspeed: float, v_blend: float
) -> tuple[float, float, float, float]:
    """The weight ``lambda`` of Eq 15-16 against the parking law, with three rates.

    ``lambda = h(|v_p| / v_blend)`` below ``v_blend``, 1 above, with ``h`` the degree-9
    smoothstep ``h(u) = 126 u^5 - 420 u^6 + 540 u^7 - 315 u^8 + 70 u^9`` (``h(0) = 0``,
    ``h(1) = 1``, its first four derivatives zero at both ends: ``lambda`` is C^4 in the
    path speed). The rates follow by the chain rule, with
    ``h' = 630 u^4 (1 - u)^4``, ``h'' = 2520 u^3 (1 - u)^3 (1 - 2 u)``,
    ``h''' = 2520 u^2 (1 - u)^2 (3 - 14 u + 14 u^2)``.

    Parameters
    ----------
    speed, dspeed, ddspeed, dddspeed : float
        The path speed ``|dP_d/dt|`` (m/s) and its first three rates.
    v_blend : float
        The blend speed, m/s (> 0).

    Returns
    -------
    tuple of 4 floats
        ``lambda`` and its first three time derivatives (1/s, 1/s^2, 1/s^3).
    """
    if speed >= v_blend:
        return 1.0, 0.0, 0.0, 0.0
    u = speed / v_blend
    u1, u2, u3 = dspeed / v_blend, ddspeed / v_blend, dddspeed / v_blend
    m = 1.0 - u
    h = u**5 * (126.0 + u * (-420.0 + u * (540.0 + u * (-315.0 + 70.0 * u))))
    h1 = 630.0 * (u * m) ** 4
    h2 = 2520.0 * (u * m) ** 3 * (1.0 - 2.0 * u)
    h3 = 2520.0 * (u * m) ** 2 * (3.0 - 14.0 * u + 14.0 * u * u)
    return h, h1 * u1, h2 * u1 * u1 + h1 * u2, h3 * u1 * u1 * u1 + 3.0 * h2 * u1 * u2 + h1 * u3


@_jit.twin
def phasor_rates(
    theta: float, omega: float, domega: float, ddomega: float
) -> tuple[complex, complex, complex, complex]:
    """``tau = e^{i theta}`` and its first three time derivatives.

    ``tau' = i omega tau``, ``tau'' = (i omega' - omega^2) tau``,
    ``tau''' = (i omega'' - 3 omega omega' - i omega^3) tau``.

    Parameters
    ----------
    theta, omega, domega, ddomega : float
        An angle (rad) and its first three rates.

    Returns
    -------
    tuple of 4 complex
    """
    tau = complex(math.cos(theta), math.sin(theta))
    return (
        tau,
        complex(0.0, omega) * tau,
        complex(-omega * omega, domega) * tau,
        complex(-3.0 * omega * domega, ddomega - omega * omega * omega) * tau,
    )


@_jit.twin
def projected_speed(
    direction: float,
    z: complex,
    dz: complex,
    ddz: complex,
    theta_d: float,
    dtheta_d: float,
    ddtheta_d: float,
) -> tuple[float, float, float]:
    """``v_d = direction Re(z e^{-i theta_d})`` and its two rates: the virtual input projected
    on the desired heading (Eq 16 where ``theta_d = arg z``: ``direction |z|``).

    With ``q = z e^{-i theta_d}``: ``q' = (z' - i theta_d' z) e^{-i theta_d}``,
    ``q'' = (z'' - 2 i theta_d' z' - i theta_d'' z - theta_d'^2 z) e^{-i theta_d}``.

    Parameters
    ----------
    direction : float
        :func:`travel_direction`.
    z, dz, ddz : complex
        Virtual inputs and their first two derivatives, m/s, m/s^2, m/s^3.
    theta_d, dtheta_d, ddtheta_d : float
        Desired heading and its first two rates.

    Returns
    -------
    v_d, dv_d, ddv_d : float
        m/s, m/s^2, m/s^3.
    """
    r = complex(math.cos(theta_d), -math.sin(theta_d))
    i_w = complex(0.0, dtheta_d)
    q = z * r
    q1 = (dz - i_w * z) * r
    q2 = (ddz - 2.0 * i_w * dz - complex(dtheta_d * dtheta_d, ddtheta_d) * z) * r
    return direction * q.real, direction * q1.real, direction * q2.real


@_jit.twin
def blend_rates(
    lam, sig: float, v_blend: float, tau, z: complex, dz: complex, ddz: complex, dddz: complex
) -> tuple[complex, complex, complex, complex]:
    """The heading phasor of the outer loop near rest and its first three derivatives:
    ``zeta = sig lambda z + v_blend (1 - lambda) tau`` (docs/controller.md, "Parking").

    ``theta_d = arg zeta``: Eq 15 (``zeta = z``) where ``lambda = 1`` forwards, the path's
    heading ``arg tau`` at rest (``lambda = 0``), a smooth blend in between; backwards
    (``sig = -1``) ``arg(-z)``, the heading that drives ``z`` in reverse.

    Parameters
    ----------
    lam : tuple of 4 floats
        ``lambda`` and its first three rates (:func:`blend_weight`).
    sig : float
        Direction of the path, ``+1`` or ``-1``.
    v_blend : float
        The blend speed, m/s.
    tau : tuple of 4 complex
        ``e^{i theta_p}`` and its first three rates (:func:`phasor_rates`).
    z, dz, ddz, dddz : complex
        The virtual inputs of Eq 7-8 and their first three derivatives.

    Returns
    -------
    tuple of 4 complex
        ``zeta`` and its first three time derivatives (m/s ... m/s^4).
    """
    l0, l1, l2, l3 = lam
    t0, t1, t2, t3 = tau
    m0 = 1.0 - l0
    return (
        sig * l0 * z + v_blend * m0 * t0,
        sig * (l1 * z + l0 * dz) + v_blend * (m0 * t1 - l1 * t0),
        sig * (l2 * z + 2.0 * l1 * dz + l0 * ddz) + v_blend * (m0 * t2 - 2.0 * l1 * t1 - l2 * t0),
        sig * (l3 * z + 3.0 * l2 * dz + 3.0 * l1 * ddz + l0 * dddz)
        + v_blend * (m0 * t3 - 3.0 * l1 * t2 - 3.0 * l2 * t1 - l3 * t0),
    )
