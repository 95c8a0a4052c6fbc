"""The paper's improved reaching law with dynamic coefficients, Eq 36, and its bound, Eq 44."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from .. import _jit
from ..validation import param
from .base import ReachingLaw, register_law
from .bounds import FAR_EXPONENT, GAIN, STEEPNESS, SURFACE_EXPONENT
from .timing import crossover_points, exp_capped

__all__ = ["logistic", "improved_rate", "ImprovedLaw"]

_EXP_MAX = 709.0


@_jit.twin
def logistic(x: float) -> float:
    """Logistic function ``1 / (1 + exp(-x))``, evaluated without overflow.

    Parameters
    ----------
    x : float
        Argument.

    Returns
    -------
    float
        In ``[0, 1]``; exactly 0 or 1 only where the true value rounds to it.
    """
    if x >= 0.0:
        return 1.0 / (1.0 + math.exp(-x))
    e = math.exp(x)
    return e / (1.0 + e)


def improved_rate(
    s: float, k1: float, k2: float, alpha: float, beta: float, c1: float, c2: float
) -> float:
    """Improved reaching law with dynamic coefficients, Eq 36.

    ``ds/dt = -2 k1 sigma(c1 (|s| - 1)) |s|^alpha sgn(s)
    - 2 k2 sigma(-c2 (|s| - 1)) |s|^beta sgn(s)``

    where ``sigma`` is the logistic function; ``2 k2 sigma(-x)`` is the paper's
    ``2 k2 exp(-x) / (1 + exp(-x))`` written so that it cannot overflow. ``c1``, ``c2``
    stand for the paper's ``c'_1``, ``c'_2``.

    Parameters
    ----------
    s : float
        Sliding variable.
    k1, k2 : float
        Gains, ``> 0``; each coefficient equals its gain at ``|s| = 1``.
    alpha, beta : float
        Exponents, ``alpha > 1``, ``0 < beta < 1``.
    c1, c2 : float
        Steepness of the dynamic coefficients, ``> 0``.

    Returns
    -------
    float
        ``ds/dt``.
    """
    if s == 0.0:
        return 0.0
    a = abs(s)
    la = math.log(a)  # one logarithm for both powers
    mag = 2.0 * (k1 * logistic(c1 * (a - 1.0))) * math.exp(alpha * la) + 2.0 * (
        k2 * logistic(-c2 * (a - 1.0))
    ) * math.exp(beta * la)
    return -mag if s > 0.0 else mag


@register_law
@dataclass(frozen=True, kw_only=True)
class ImprovedLaw(ReachingLaw):
    """The paper's improved reaching law with dynamic coefficients, Eq 36.

    The bound is Eq 44, ``(1 - |s0|^(1-alpha)) / (k1 (alpha-1)) + 1 / (k2 (1-beta))``,
    whose first term (the stage ``|s| > 1``) is absent when ``|s0| <= 1``.
    """

    name: ClassVar[str] = "improved"
    equation: ClassVar[str] = (
        "Eq 36: ds/dt = -2 k1 sigma(c1(|s|-1)) |s|^alpha sgn(s)"
        " - 2 k2 sigma(-c2(|s|-1)) |s|^beta sgn(s)"
    )
    rate_kernel = staticmethod(improved_rate)
    bound_formula: ClassVar[str] = "Eq 44"

    k1: float = param(1.5, GAIN, "gain of the alpha term")
    k2: float = param(1.2, GAIN, "gain of the beta term")
    alpha: float = param(1.02, FAR_EXPONENT, "exponent far from the surface")
    beta: float = param(0.9, SURFACE_EXPONENT, "exponent near the surface")
    c1: float = param(1.2, STEEPNESS, "steepness c'_1 of the alpha coefficient")
    c2: float = param(1.4, STEEPNESS, "steepness c'_2 of the beta coefficient")

    def _bound(self, a0):
        far = 0.0
        if a0 > 1.0:
            far = -math.expm1((1.0 - self.alpha) * math.log(a0)) / (self.k1 * (self.alpha - 1.0))
        return far + 1.0 / (self.k2 * (1.0 - self.beta))

    def log_reduced(self, la):
        # |R| / a^beta = 2 k2 sigma(-c2 (a-1)) + 2 k1 sigma(c1 (a-1)) a^(alpha - beta),
        # with a - 1 = expm1(la) exact near the surface |s| = 1
        if la > _EXP_MAX:
            s1, s2 = 1.0, 0.0
        else:
            am1 = math.expm1(la)
            s1, s2 = logistic(self.c1 * am1), logistic(-self.c2 * am1)
        return 2.0 * (self.k2 * s2) + 2.0 * (self.k1 * s1) * exp_capped(
            (self.alpha - self.beta) * la
        )

    def breakpoints(self):
        # the coefficients change over ||s| - 1| ~ 1/c around |s| = 1
        out = {0.0} | crossover_points(self.k1, self.k2, self.alpha, self.beta)
        for c in (self.c1, self.c2):
            for k in (1.0, 4.0, 16.0, 64.0):
                d = k / c
                out.add(math.log1p(d))
                if d < 1.0:
                    out.add(math.log1p(-d))
        return tuple(sorted(out))
