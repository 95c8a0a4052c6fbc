"""The reference's own motion: where a vehicle that follows the path exactly is, which way
it faces, how fast it goes and turns, with the derivatives every controller needs.

Every controller, and the closed loop's route metrics, read the path through
:func:`reference_motion` (one implementation). With ``z = dP_d/dt`` (``P = X + iY``) and
the logarithmic rates ``w = z'/z``, ``w' = z''/z - w^2``,
``w'' = z'''/z - (z''/z) w - 2 w w'`` (:func:`log_rates`; ``arg z`` and ``ln |z|`` are the
imaginary and real parts of ``ln z``):

* the path speed ``|z|`` and its rates: ``|z|' = |z| Re w``,
  ``|z|'' = |z| ((Re w)^2 + Re w')``, ``|z|''' = |z| ((Re w)^3 + 3 Re w Re w' + Re w'')``;
* the vehicle's heading on the path ``theta_p``: the path's heading channel when it has one
  (``Reference.heading``, docs/paths.md: it faces backwards on a reverse segment, holds
  the right heading at a stop and turns on the spot there), else ``arg z`` with the rates
  ``Im w``, ``Im w'``, ``Im w''``, held where the path rests;
* the signed speed ``v_r = direction |z|`` (negative backwards).

A path is *at rest* where ``|z| < REST_SPEED`` (its speed is exactly zero at a route's
stops): no heading follows from ``z`` there, and the speed and its rates are zero.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .. import _jit

__all__ = ["ReferenceMotion", "reference_motion", "log_rates", "REST_SPEED"]

#: Below this path speed (m/s) the path is at rest (its direction is not defined).
REST_SPEED = 1e-12
_REST2 = REST_SPEED * REST_SPEED


class ReferenceMotion(NamedTuple):
    """The motion of a vehicle that follows the path exactly (SI units)."""

    x: float
    y: float
    theta: float  # the vehicle's heading on the path, rad (held where it rests)
    v: float  # signed speed and its three rates, m/s .. m/s^4 (negative backwards)
    dv: float
    ddv: float
    omega: float  # yaw rate and its two rates, rad/s, rad/s^2, rad/s^3
    domega: float
    ddomega: float
    dddv: float
    direction: float  # +1 forwards, -1 backwards
    moving: bool  # the path moves (speed at least REST_SPEED)


@_jit.twin
def log_rates(
    z: complex, dz: complex, ddz: complex, dddz: complex
) -> tuple[complex, complex, complex]:
    """``w = z'/z`` and its first two rates, for ``z != 0``.

    Parameters
    ----------
    z, dz, ddz, dddz : complex
        A complex signal and its first three derivatives.

    Returns
    -------
    w, dw, ddw : complex
        ``z'/z``, ``z''/z - w^2`` and ``z'''/z - (z''/z) w - 2 w w'``.
    """
    r = 1.0 / z
    w = dz * r
    dw = ddz * r - w * w
    return w, dw, (dddz - ddz * w) * r - 2.0 * w * dw


@_jit.twin
def reference_motion(xd, yd, hd, theta_held: float) -> ReferenceMotion:
    """The path's motion at one sample (see the module documentation).

    Parameters
    ----------
    xd, yd : tuple of 5 floats
        ``X_d .. X_d''''`` and ``Y_d .. Y_d''''``, m, m/s, ...
    hd : tuple of 5 floats
        The heading channel ``(theta_p, theta_p', theta_p'', theta_p''', direction)``, or
        a NaN heading where the path has none (``agvsmc.paths.NO_HEADING``).
    theta_held : float
        The heading to keep where a path without a heading channel rests, rad.

    Returns
    -------
    ReferenceMotion
    """
    z = complex(xd[1], yd[1])
    moving = z.real * z.real + z.imag * z.imag >= _REST2
    speed = dspeed = ddspeed = dddspeed = 0.0
    w = dw = ddw = 0j
    if moving:
        w, dw, ddw = log_rates(
            z, complex(xd[2], yd[2]), complex(xd[3], yd[3]), complex(xd[4], yd[4])
        )
        speed = abs(z)
        a, b = w.real, dw.real
        dspeed = speed * a
        ddspeed = speed * (a * a + b)
        dddspeed = speed * (a * a * a + 3.0 * a * b + ddw.real)
    if hd[0] == hd[0]:  # the path gives its heading
        theta, omega, domega, ddomega, direction = hd[0], hd[1], hd[2], hd[3], hd[4]
    else:
        direction = 1.0
        theta = math.atan2(z.imag, z.real) if moving else theta_held
        omega, domega, ddomega = w.imag, dw.imag, ddw.imag
    return ReferenceMotion(
        xd[0],
        yd[0],
        theta,
        direction * speed,
        direction * dspeed,
        direction * ddspeed,
        omega,
        domega,
        ddomega,
        direction * dddspeed,
        direction,
        moving,
    )
