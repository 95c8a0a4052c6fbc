"""The classic reaching laws the paper lists (Sec III-A): constant, exponential, power.

Their parameters are not given in the paper; the defaults mirror its ``k1 = 1.5``,
``k2 = 1.2``, ``beta = 0.9`` (docs/paper-notes.md, R5). All three have closed-form
reaching times and trajectories.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import _jit
from ..validation import param
from .base import ReachingLaw, register_law
from .bounds import GAIN, LINEAR_GAIN, SURFACE_EXPONENT
from .timing import log_ratio, power_difference

__all__ = [
    "constant_rate",
    "exponential_rate",
    "power_rate",
    "ConstantLaw",
    "ExponentialLaw",
    "PowerLaw",
]


def constant_rate(s: float, k: float) -> float:
    """Constant reaching law: ``ds/dt = -k sgn(s)``.

    Parameters
    ----------
    s : float
        Sliding variable.
    k : float
        Reaching speed, ``k > 0`` (unit of s per second).

    Returns
    -------
    float
        ``ds/dt``; exactly 0 at ``s = 0``.
    """
    if s > 0.0:
        return -k
    if s < 0.0:
        return k
    return 0.0


def exponential_rate(s: float, epsilon: float, k: float) -> float:
    """Exponential reaching law: ``ds/dt = -epsilon sgn(s) - k s``.

    Parameters
    ----------
    s : float
        Sliding variable.
    epsilon : float
        Constant term, ``epsilon > 0`` (unit of s per second).
    k : float
        Linear term, ``k > 0`` (1/s).

    Returns
    -------
    float
        ``ds/dt``.
    """
    return constant_rate(s, epsilon) - k * s


@_jit.twin
def power_rate(s: float, k: float, beta: float) -> float:
    """Power reaching law: ``ds/dt = -k |s|^beta sgn(s)``, ``0 < beta < 1``.

    Parameters
    ----------
    s : float
        Sliding variable.
    k : float
        Gain, ``k > 0``.
    beta : float
        Exponent (any real: Eq 35 calls it with ``alpha > 1`` too).

    Returns
    -------
    float
        ``ds/dt``.
    """
    a = abs(s)
    if s > 0.0:
        return -k * a**beta
    if s < 0.0:
        return k * a**beta
    return 0.0


@register_law
@dataclass(frozen=True, kw_only=True)
class ConstantLaw(ReachingLaw):
    """Constant reaching law ``ds/dt = -k sgn(s)``."""

    name: ClassVar[str] = "constant"
    equation: ClassVar[str] = "ds/dt = -k sgn(s)"
    rate_kernel = staticmethod(constant_rate)

    k: float = param(1.5, GAIN, "reaching speed, unit of s per second")

    def _travel_time(self, a_hi, a_lo):
        return (a_hi - a_lo) / self.k

    def _magnitude_at(self, a0, t):
        return a0 - self.k * t


@register_law
@dataclass(frozen=True, kw_only=True)
class ExponentialLaw(ReachingLaw):
    """Exponential reaching law ``ds/dt = -epsilon sgn(s) - k s``."""

    name: ClassVar[str] = "exponential"
    equation: ClassVar[str] = "ds/dt = -epsilon sgn(s) - k s"
    rate_kernel = staticmethod(exponential_rate)

    epsilon: float = param(1.5, GAIN, "constant term, unit of s per second")
    k: float = param(1.2, LINEAR_GAIN, "linear term, 1/s")

    def _travel_time(self, a_hi, a_lo):
        # integral da / (epsilon + k a) = ln((epsilon/k + a_hi) / (epsilon/k + a_lo)) / k
        ln_d = math.log(self.epsilon) - math.log(self.k)
        return log_ratio(ln_d, a_hi, a_lo, a_hi - a_lo) / self.k

    def _magnitude_at(self, a0, t):
        return a0 * np.exp(-self.k * t) + (self.epsilon / self.k) * np.expm1(-self.k * t)


@register_law
@dataclass(frozen=True, kw_only=True)
class PowerLaw(ReachingLaw):
    """Power reaching law ``ds/dt = -k |s|^beta sgn(s)``."""

    name: ClassVar[str] = "power"
    equation: ClassVar[str] = "ds/dt = -k |s|^beta sgn(s)"
    rate_kernel = staticmethod(power_rate)

    k: float = param(1.5, GAIN, "gain")
    beta: float = param(0.9, SURFACE_EXPONENT, "exponent")

    def _travel_time(self, a_hi, a_lo):
        p = 1.0 - self.beta
        return power_difference(a_hi, a_lo, p) / (self.k * p)

    def _magnitude_at(self, a0, t):
        # a = (a0^p - k p t)^(1/p) = a0 exp(log1p(-k p t / a0^p) / p), without cancellation
        p = 1.0 - self.beta
        with np.errstate(divide="ignore", under="ignore"):
            return a0 * np.exp(np.log1p(np.maximum(-self.k * p * t / a0**p, -1.0)) / p)
