"""Reaching times and trajectories of ``ds/dt = R(s)`` by numerics (paper Eq 37-44).

The exact reaching time from ``s0`` is ``T = integral_0^|s0| ds / |R(s)|``; a law with a
closed form overrides the generic quadrature here, the others (double power, Eq 35;
improved, Eq 36) use it. Both work with the law's *reduced magnitude*
``g(ln a) = |R(a)| / a^b`` (``b`` the law's exponent at the surface), which is finite and
smooth down to ``a -> 0``. The formulas and the accuracy they are tested to are in
docs/reaching-laws.md.
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING

import numpy as np

from ..errors import NumericalError

if TYPE_CHECKING:  # pragma: no cover
    from .base import ReachingLaw

__all__ = [
    "quadrature_time",
    "ode_magnitude",
    "exp_capped",
    "logaddexp",
    "log0",
    "power_difference",
    "log_ratio",
    "crossover_points",
]

# Integration tolerances: the quadrature is asked for 1e-12 and must report an error
# estimate below 1e-10 (the promise is 1e-9); the ODE solver for `solve` is run near
# the limit of double precision.
_QUAD_EPSREL = 1e-12
_QUAD_ACCEPT = 1e-10
_ODE_RTOL = 1e-13
_A_SWITCH = 1e-12  # solve(): below this |s| the ODE in ln|s| hands over to the one in u
_EXP_MAX = 709.0  # math.exp overflows just above 709.78
_LOG_GRID = frozenset({-64.0, -16.0, -4.0, -1.0, 1.0, 4.0, 16.0, 64.0})


def exp_capped(x: float) -> float:
    """``exp(x)``, ``inf`` instead of OverflowError.

    Parameters
    ----------
    x : float
        Exponent.

    Returns
    -------
    float
    """
    return math.exp(x) if x < _EXP_MAX else math.inf


def logaddexp(x: float, y: float) -> float:
    """``ln(e^x + e^y)`` without overflow (either may be ``-inf``).

    Parameters
    ----------
    x, y : float
        Logarithms.

    Returns
    -------
    float
    """
    hi, lo = (x, y) if x >= y else (y, x)
    if lo == -math.inf:
        return hi
    return hi + math.log1p(math.exp(lo - hi))


def log0(x: float) -> float:
    """``ln x``, ``-inf`` at ``x = 0``.

    Parameters
    ----------
    x : float
        A number ``>= 0``.

    Returns
    -------
    float
    """
    return math.log(x) if x > 0.0 else -math.inf


def crossover_points(k1: float, k2: float, alpha: float, beta: float) -> set:
    """``ln|s|`` around where ``k1 |s|^alpha`` overtakes ``k2 |s|^beta``; the crossover
    sharpens like ``1/(alpha - beta)`` (quadrature breakpoints).

    Parameters
    ----------
    k1, k2, alpha, beta : float
        The two terms' gains and exponents.

    Returns
    -------
    set of float
    """
    gap = alpha - beta
    center = (math.log(k2) - math.log(k1)) / gap
    return {
        center + k / gap
        for k in (-16.0, -4.0, -1.0, 0.0, 1.0, 4.0, 16.0)
        if abs(center + k / gap) < 1e300
    }


def power_difference(hi: float, lo: float, p: float) -> float:
    """``hi^p - lo^p`` for ``0 <= lo <= hi`` without cancellation.

    Parameters
    ----------
    hi, lo, p : float
        The two bases and the exponent.

    Returns
    -------
    float
    """
    if lo <= 0.0:
        return hi**p
    ln_ratio = math.log1p((lo - hi) / hi) if lo > 0.5 * hi else math.log(lo) - math.log(hi)
    return -(hi**p) * math.expm1(p * ln_ratio)


def log_ratio(ln_d: float, hi: float, lo: float, delta: float) -> float:
    """``ln((d + hi) / (d + lo))`` with ``d = e^ln_d``, ``delta = hi - lo >= 0`` given
    accurately; exact to rounding whether the ratio is near 1 or astronomically large.

    Parameters
    ----------
    ln_d : float
        ``ln d``.
    hi, lo, delta : float
        The two values and their difference.

    Returns
    -------
    float
    """
    ln_lo = logaddexp(ln_d, log0(lo))
    ln_x = log0(delta) - ln_lo  # ln(delta / (d + lo))
    if ln_x <= 0.0:
        return math.log1p(math.exp(ln_x)) if ln_x > -math.inf else 0.0
    return logaddexp(ln_lo, log0(delta)) - ln_lo


def quadrature_time(law: "ReachingLaw", a_hi: float, a_lo: float) -> float:
    """``integral_{a_lo}^{a_hi} da / |R(a)|`` by adaptive quadrature (s).

    With ``la = ln a`` the integrand is ``e^{p la} / g(la)``, ``p = 1 - b``: smooth and
    free of the ``a^-b`` singularity. Below ``|s| = 1`` it is integrated in ``y = p la``
    (down to ``-inf``; the tail decays like ``e^y`` whatever ``b``), above 1 in ``la``,
    and a narrow interval (``a_lo > a_hi / 2``) directly in ``a``, so that its width is
    not lost to rounding. Breakpoints mark where the law's coefficients change fast.

    Parameters
    ----------
    law : ReachingLaw
        The law (its :meth:`~ReachingLaw.log_reduced` and :meth:`~ReachingLaw.breakpoints`).
    a_hi, a_lo : float
        The two levels of ``|s|``.

    Returns
    -------
    float

    Raises
    ------
    NumericalError
        If the quadrature cannot reach a relative error of 1e-10.
    """
    from scipy.integrate import IntegrationWarning, quad

    if a_hi <= a_lo:
        return 0.0
    b = law.zero_order
    p = 1.0 - b
    g = law.log_reduced
    # |s| = e^-64 ... e^64: the scale on which a = e^la itself bends, plus the law's own
    bps = tuple(sorted(set(law.breakpoints()) | _LOG_GRID))
    pieces = []  # (integrand, lo, hi, breakpoints)
    if a_lo > 0.5 * a_hi:
        ln_lo, ln_hi = math.log(a_lo), math.log(a_hi)
        pieces.append(
            (
                lambda a: 1.0 / (g(math.log(a)) * a**b),
                a_lo,
                a_hi,
                [math.exp(x) for x in bps if ln_lo < x < ln_hi],
            )
        )
    else:
        ln_lo, ln_hi = log0(a_lo), math.log(a_hi)
        if ln_lo < 0.0:
            y_lo, y_hi = p * ln_lo, p * min(ln_hi, 0.0)
            f_low = lambda y: math.exp(y) / (p * g(y / p))  # noqa: E731
            if y_lo == -math.inf:
                y_cut = min(y_hi, -1.0, *(p * x for x in bps))
                pieces.append((f_low, -math.inf, y_cut, []))
                y_lo = y_cut
            pieces.append((f_low, y_lo, y_hi, [p * x for x in bps]))
        if ln_hi > 0.0:
            pieces.append(
                (lambda la: exp_capped(p * la) / g(la), max(ln_lo, 0.0), ln_hi, list(bps))
            )
    total, error = 0.0, 0.0
    for integrand, lo, hi, points in pieces:
        if not hi > lo:
            continue
        inner = sorted({x for x in points if lo < x < hi})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IntegrationWarning)
            value, err = quad(
                integrand, lo, hi, epsabs=0.0, epsrel=_QUAD_EPSREL, limit=1000, points=inner or None
            )
        total += value
        error += err
    if not (total > 0.0 and error <= _QUAD_ACCEPT * total):
        raise NumericalError(
            f"{law.name}: reaching-time quadrature did not converge "
            f"(estimate {total:g}, error {error:g})"
        )
    return total


def ode_magnitude(law: "ReachingLaw", a0: float, t: np.ndarray) -> np.ndarray:
    """``|s(t)|`` for ``0 <= t < T`` (sorted) by integrating the law numerically.

    Down to ``|s| = 1e-12`` in ``la = ln|s|`` (``dla/dt = -g e^{-p la}``), which holds the
    relative error of ``|s|`` near 1e-13 whatever the exponent; from there in
    ``u = |s|^p`` (``du/dt = -p g``), which is regular at the surface (``u`` crosses 0
    with finite speed). The hand-over time comes from the quadrature of the tail, so the
    two phases share the exact reaching time.

    Parameters
    ----------
    law : ReachingLaw
        The law.
    a0 : float
        ``|s(0)|``.
    t : ndarray
        Sorted times before the reaching time, s.

    Returns
    -------
    ndarray
    """
    from scipy.integrate import solve_ivp

    p = 1.0 - law.zero_order
    g = law.log_reduced
    out = np.empty_like(t)
    t_switch = 0.0
    if a0 > _A_SWITCH:
        t_switch = law.travel_time(a0, 0.0) - law.travel_time(_A_SWITCH, 0.0)
        first = t < t_switch
        if np.any(first):

            def rhs_log(_t, y):
                la = float(y[0])
                return [-g(la) * exp_capped(-p * la)]

            sol = solve_ivp(
                rhs_log,
                (0.0, float(t[first][-1])),
                [math.log(a0)],
                method="DOP853",
                t_eval=t[first],
                rtol=_ODE_RTOL,
                atol=1e-13,
            )
            _ode_ok(sol, law.name)
            out[first] = np.exp(sol.y[0])
    else:
        a0 = max(a0, 0.0)
    rest = t >= t_switch
    if np.any(rest):
        u0 = min(a0, _A_SWITCH) ** p

        def rhs_u(_t, y):
            u = float(y[0])
            return [-p * g(math.log(u) / p if u > 0.0 else -math.inf)]

        tr = t[rest] - t_switch
        if tr[-1] > 0.0:
            sol = solve_ivp(
                rhs_u,
                (0.0, float(tr[-1])),
                [u0],
                method="DOP853",
                t_eval=tr,
                rtol=_ODE_RTOL,
                atol=1e-16 * max(u0, 1e-300),
            )
            _ode_ok(sol, law.name)
            u = np.maximum(sol.y[0], 0.0)
        else:
            u = np.full_like(tr, u0)
        with np.errstate(under="ignore"):
            out[rest] = u ** (1.0 / p)
    return out


def _ode_ok(sol, name: str) -> None:
    if not sol.success:  # pragma: no cover - DOP853 on a smooth scalar ODE
        raise NumericalError(f"{name}: ODE solver failed: {sol.message}")
