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

__all__ = ["virtual_input", "heading_phasor", "position_rates", "position_jerk", "desired_heading",
           "travel_direction", "heading_rates", "heading_jerk", "speed_profile"]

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
def position_jerk(rot: complex, v: float, dv: float, ddv: float, omega: float,
                  domega: float) -> complex:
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
def speed_profile(direction: float, z: complex, w: complex, dw: complex) -> tuple[float, float, float]:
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
