"""Double power reaching law, paper Eq 35."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..validation import param
from .base import ReachingLaw, register_law
from .bounds import FAR_EXPONENT, GAIN, SURFACE_EXPONENT
from .classic import power_rate
from .timing import crossover_points, exp_capped

__all__ = ["double_power_rate", "DoublePowerLaw"]


def double_power_rate(s: float, k1: float, k2: float, alpha: float, beta: float) -> float:
    """Double power reaching law, Eq 35.

    ``ds/dt = -k1 |s|^alpha sgn(s) - k2 |s|^beta sgn(s)``, ``alpha > 1``, ``0 < beta < 1``.

    Parameters
    ----------
    s : float
        Sliding variable.
    k1, k2 : float
        Gains of the alpha and the beta term, ``> 0``.
    alpha, beta : float
        Exponents far from and near the surface.

    Returns
    -------
    float
        ``ds/dt``.
    """
    return power_rate(s, k1, alpha) + power_rate(s, k2, beta)


@register_law
@dataclass(frozen=True, kw_only=True)
class DoublePowerLaw(ReachingLaw):
    """Double power reaching law, Eq 35.

    ``ds/dt = -k1 |s|^alpha sgn(s) - k2 |s|^beta sgn(s)``. The reaching time has no
    elementary closed form; the bound is ``1/(k1 (alpha-1)) + 1/(k2 (1-beta))``.
    """

    name: ClassVar[str] = "double-power"
    equation: ClassVar[str] = "Eq 35: ds/dt = -k1 |s|^alpha sgn(s) - k2 |s|^beta sgn(s)"
    rate_kernel = staticmethod(double_power_rate)
    bound_formula: ClassVar[str] = "1/(k1 (alpha-1)) + 1/(k2 (1-beta))"

    k1: float = param(1.5, GAIN, "gain of the alpha term")
    k2: float = param(1.2, GAIN, "gain of the beta term")
    alpha: float = param(1.02, FAR_EXPONENT, "exponent far from the surface")
    beta: float = param(0.9, SURFACE_EXPONENT, "exponent near the surface")

    @property
    def far_stage_bound(self) -> float:
        """``1/(k1 (alpha-1))``, s: the bound's term for the stage ``|s| > 1`` (carried
        whatever ``s(0)``)."""
        return 1.0 / (self.k1 * (self.alpha - 1.0))

    def _bound(self, a0):
        return self.far_stage_bound + 1.0 / (self.k2 * (1.0 - self.beta))

    def log_reduced(self, la):
        # |R| / a^beta = k2 + k1 a^(alpha - beta)
        return self.k2 + self.k1 * exp_capped((self.alpha - self.beta) * la)

    def breakpoints(self):
        return tuple(sorted(crossover_points(self.k1, self.k2, self.alpha, self.beta)))
