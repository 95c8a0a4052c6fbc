"""Frames and angles (paper Eq 1-2).

World frame XOY; vehicle frame xoy at ``(x_c, y_c)`` rotated by ``theta``. All
functions broadcast over arrays of any shape (batch-first); lengths in metres,
angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _jit

__all__ = ["wrap_angle", "wrap_angle_scalar", "world_to_vehicle", "vehicle_to_world"]

_TWO_PI = 2.0 * math.pi


@_jit.twin
def wrap_angle_scalar(a: float) -> float:
    """Wrap one angle to ``(-pi, pi]`` (plain ``float``, no numpy).

    Parameters
    ----------
    a : float
        Angle, rad.

    Returns
    -------
    float
        ``a + 2 pi k`` in ``(-pi, pi]``.
    """
    if -math.pi < a <= math.pi:
        return a
    w = (a + math.pi) % _TWO_PI  # in [0, 2 pi), Python's (and numba's) float modulo
    if w <= 0.0:
        w += _TWO_PI
    return w - math.pi


def wrap_angle(a):
    """Wrap angles to ``(-pi, pi]``.

    Parameters
    ----------
    a : float or array_like, any shape
        Angles, rad.

    Returns
    -------
    float or ndarray
        Same shape as ``a``.
    """
    arr = np.asarray(a, dtype=float)
    w = np.mod(arr + np.pi, _TWO_PI)
    w = np.where(w <= 0.0, w + _TWO_PI, w) - np.pi
    w = np.where((arr > -np.pi) & (arr <= np.pi), arr, w)  # in range: unchanged, exactly
    return float(w) if w.ndim == 0 else w


def world_to_vehicle(X, Y, x_c, y_c, theta):
    """Eq 1: ``[x, y, 1]^T = Rot(-theta) Trans(-x_c, -y_c) [X, Y, 1]^T``.

    Parameters
    ----------
    X, Y : float or array_like
        Point in the world frame, m.
    x_c, y_c : float or array_like
        Origin of the vehicle frame in the world frame, m.
    theta : float or array_like
        Heading of the vehicle frame, rad.

    Returns
    -------
    x, y : float or ndarray
        The point in the vehicle frame, m (arrays broadcast together).
    """
    dx = np.subtract(X, x_c)
    dy = np.subtract(Y, y_c)
    c, s = np.cos(theta), np.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy


def vehicle_to_world(x, y, x_c, y_c, theta):
    """Eq 2: ``[X, Y, 1]^T = Trans(x_c, y_c) Rot(theta) [x, y, 1]^T``.

    Parameters
    ----------
    x, y : float or array_like
        Point in the vehicle frame, m.
    x_c, y_c : float or array_like
        Origin of the vehicle frame in the world frame, m.
    theta : float or array_like
        Heading of the vehicle frame, rad.

    Returns
    -------
    X, Y : float or ndarray
        The point in the world frame, m.
    """
    c, s = np.cos(theta), np.sin(theta)
    return x_c + c * np.asarray(x) - s * np.asarray(y), y_c + s * np.asarray(x) + c * np.asarray(y)
