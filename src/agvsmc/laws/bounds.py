"""Admissible ranges of the reaching-law parameters.

As wide as the numerics honour: every reaching time, time to a level and trajectory is
tested accurate (relative error <= 1e-9) over gains 1e-3 to 1e3 and up to 1e300, ``alpha``
up to 30, ``beta`` from 0.001 to 0.99999999 and steepness up to 1e4, and a time or bound
that would overflow double precision raises :class:`~agvsmc.NumericalError` instead of
returning infinity. The lower gain limit keeps the bounds of Eq 35 and Eq 44
(``1/(k (1-beta))``) finite: a gain of 1e-308 would make them infinite.
"""

from __future__ import annotations

from ..validation import Interval

__all__ = ["GAIN", "LINEAR_GAIN", "SURFACE_EXPONENT", "FAR_EXPONENT", "STEEPNESS"]

#: Gains of the |s|^p terms (unit of s per second and s^(1-p)).
GAIN = Interval(1e-100, 1e300, low_open=False, high_open=False)
#: Gain of a linear term, 1/s.
LINEAR_GAIN = GAIN
#: Exponent near the surface: 0 < beta < 1.
SURFACE_EXPONENT = Interval(0.0, 1.0)
#: Exponent far from the surface: 1 < alpha <= 100.
FAR_EXPONENT = Interval(1.0, 100.0, high_open=False)
#: Steepness c'_1, c'_2 of the dynamic coefficients of Eq 36, 1/(unit of s).
STEEPNESS = Interval(0.0, 1e6, high_open=False)
