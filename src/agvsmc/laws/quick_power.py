"""Quick power reaching law, paper Eq 34."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..validation import param
from .base import ReachingLaw, register_law
from .bounds import GAIN, LINEAR_GAIN, SURFACE_EXPONENT
from .classic import power_rate
from .timing import log_ratio, power_difference

__all__ = ["quick_power_rate", "QuickPowerLaw"]


def quick_power_rate(s: float, k1: float, k2: float, beta: float) -> float:
    """Quick power reaching law, Eq 34: ``ds/dt = -k1 |s|^beta sgn(s) - k2 s``.

    Parameters
    ----------
    s : float
        Sliding variable.
    k1, k2 : float
        Gains of the power and the linear term, both ``> 0``.
    beta : float
        Exponent, ``0 < beta < 1``.

    Returns
    -------
    float
        ``ds/dt``.
    """
    return power_rate(s, k1, beta) - k2 * s


@register_law
@dataclass(frozen=True, kw_only=True)
class QuickPowerLaw(ReachingLaw):
    """Quick power reaching law, Eq 34: ``ds/dt = -k1 |s|^beta sgn(s) - k2 s``.

    Closed forms (``u = |s|^(1-beta)``, which obeys ``du/dt = -(1-beta)(k1 + k2 u)``):
    ``T(a_hi -> a_lo) = ln((k1 + k2 u_hi) / (k1 + k2 u_lo)) / (k2 (1-beta))`` and
    ``u(t) = ((k1 + k2 u0) exp(-k2 (1-beta) t) - k1) / k2``.
    """

    name: ClassVar[str] = "quick-power"
    equation: ClassVar[str] = "Eq 34: ds/dt = -k1 |s|^beta sgn(s) - k2 s"
    rate_kernel = staticmethod(quick_power_rate)

    k1: float = param(1.5, GAIN, "gain of the power term")
    k2: float = param(1.2, LINEAR_GAIN, "gain of the linear term, 1/s")
    beta: float = param(0.9, SURFACE_EXPONENT, "exponent")

    def _travel_time(self, a_hi, a_lo):
        p = 1.0 - self.beta
        ln_d = math.log(self.k1) - math.log(self.k2)
        delta = power_difference(a_hi, a_lo, p)
        return log_ratio(ln_d, a_hi**p, a_lo**p, delta) / (self.k2 * p)

    def _magnitude_at(self, a0, t):
        # u/u0 = 1 + expm1(-k2 p t) (1 + k1 / (k2 u0)); a = a0 (u/u0)^(1/p)
        p = 1.0 - self.beta
        with np.errstate(divide="ignore", under="ignore", over="ignore", invalid="ignore"):
            q = np.expm1(-self.k2 * p * t) * (1.0 + self.k1 / (self.k2 * a0**p))
            return a0 * np.exp(np.log1p(np.maximum(q, -1.0)) / p)
