"""Reaching laws of sliding mode control (paper Eq 34-44).

A reaching law prescribes how the sliding variable ``s`` approaches the sliding
surface ``s = 0``: ``ds/dt = R(s)``. Every law here is odd in ``s``
(``R(s) = -sgn(s) f(|s|)`` with ``f > 0`` away from 0) and reaches ``s = 0`` in
finite time.

Two layers:

* **Scalar kernels** (:func:`constant_rate`, ..., :func:`improved_rate`): one
  function per equation, plain ``float`` in and out, written with :mod:`math`
  only so that the controller, the single-run simulator and a compiled batch
  kernel all evaluate the same code.
* **Law objects** (:class:`ConstantLaw`, ..., :class:`ImprovedLaw`): frozen,
  validated parameter sets with the common interface of :class:`ReachingLaw` --
  ``rate``, ``reaching_time``, ``time_to``, ``reaching_time_bound`` and ``solve``.

Times are in seconds when ``s`` is in its own unit and ``t`` in seconds.
"""

from __future__ import annotations

import abc
import math
import warnings
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping

import numpy as np

from .errors import NumericalError, ParameterError
from .validation import GREATER_THAN_ONE, OPEN_UNIT, POSITIVE, Validated, check_real, param

__all__ = [
    "logistic", "constant_rate", "exponential_rate", "power_rate", "quick_power_rate",
    "double_power_rate", "improved_rate",
    "ReachingLaw", "ConstantLaw", "ExponentialLaw", "PowerLaw", "QuickPowerLaw",
    "DoublePowerLaw", "ImprovedLaw", "ReachingTrajectory", "LAWS", "make_law",
    "LAW_CODES", "rate_by_code",
]

# --------------------------------------------------------------------------------------
# Scalar kernels: one function per equation (math only, no Python objects).
# --------------------------------------------------------------------------------------


def logistic(x: float) -> float:
    """Logistic function ``1 / (1 + exp(-x))``, evaluated without overflow.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        In ``[0, 1]``; exactly 0 or 1 only where the true value rounds to it.
    """
    if x >= 0.0:
        return 1.0 / (1.0 + math.exp(-x))
    e = math.exp(x)
    return e / (1.0 + e)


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
    """
    return constant_rate(s, epsilon) - k * s


def power_rate(s: float, k: float, beta: float) -> float:
    """Power reaching law: ``ds/dt = -k |s|^beta sgn(s)``, ``0 < beta < 1``."""
    a = abs(s)
    if s > 0.0:
        return -k * a ** beta
    if s < 0.0:
        return k * a ** beta
    return 0.0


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
    """
    return power_rate(s, k1, beta) - k2 * s


def double_power_rate(s: float, k1: float, k2: float, alpha: float, beta: float) -> float:
    """Double power reaching law, Eq 35.

    ``ds/dt = -k1 |s|^alpha sgn(s) - k2 |s|^beta sgn(s)``, ``alpha > 1``, ``0 < beta < 1``.
    """
    return power_rate(s, k1, alpha) + power_rate(s, k2, beta)


def improved_rate(s: float, k1: float, k2: float, alpha: float, beta: float,
                  c1: float, c2: float) -> float:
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
    """
    if s == 0.0:
        return 0.0
    a = abs(s)
    la = math.log(a)  # one logarithm for both powers
    mag = (2.0 * (k1 * logistic(c1 * (a - 1.0))) * math.exp(alpha * la)
           + 2.0 * (k2 * logistic(-c2 * (a - 1.0))) * math.exp(beta * la))
    return -mag if s > 0.0 else mag


#: Law codes for :func:`rate_by_code` (compiled kernels cannot take a Python object).
LAW_CODES = {"constant": 0, "exponential": 1, "power": 2, "quick-power": 3,
             "double-power": 4, "improved": 5}


def rate_by_code(code: int, p: tuple, s: float) -> float:
    """``R(s)`` of the law with code ``code`` (:data:`LAW_CODES`) and parameters ``p``.

    ``p`` holds the law's parameters in declaration order, padded to 6 entries
    (:attr:`ReachingLaw.kernel_params`).
    """
    if code == 5:
        return improved_rate(s, p[0], p[1], p[2], p[3], p[4], p[5])
    if code == 4:
        return double_power_rate(s, p[0], p[1], p[2], p[3])
    if code == 3:
        return quick_power_rate(s, p[0], p[1], p[2])
    if code == 2:
        return power_rate(s, p[0], p[1])
    if code == 1:
        return exponential_rate(s, p[0], p[1])
    return constant_rate(s, p[0])


# --------------------------------------------------------------------------------------
# Law objects
# --------------------------------------------------------------------------------------

# Integration tolerances: the quadrature is asked for 1e-12 and must report an error
# estimate below 1e-10 (the promise is 1e-9); the ODE solver for `solve` is run near
# the limit of double precision.
_QUAD_EPSREL = 1e-12
_QUAD_ACCEPT = 1e-10
_ODE_RTOL = 1e-13
_TINY = 1e-300     # |s| below this is treated as this by the generic reduced magnitude
_A_SWITCH = 1e-12  # solve(): below this |s| the ODE in ln|s| hands over to the one in u
_EXP_MAX = 709.0   # math.exp overflows just above 709.78
_LOG_GRID = frozenset({-64.0, -16.0, -4.0, -1.0, 1.0, 4.0, 16.0, 64.0})


def _exp(x: float) -> float:
    """``exp(x)``, ``inf`` instead of OverflowError."""
    return math.exp(x) if x < _EXP_MAX else math.inf


def _logaddexp(x: float, y: float) -> float:
    """``ln(e^x + e^y)`` without overflow (either may be ``-inf``)."""
    hi, lo = (x, y) if x >= y else (y, x)
    if lo == -math.inf:
        return hi
    return hi + math.log1p(math.exp(lo - hi))


def _crossover_points(k1: float, k2: float, alpha: float, beta: float) -> set:
    """``ln|s|`` around where ``k1 |s|^alpha`` overtakes ``k2 |s|^beta``; the crossover
    sharpens like ``1/(alpha - beta)`` (quadrature breakpoints)."""
    gap = alpha - beta
    center = (math.log(k2) - math.log(k1)) / gap
    return {center + k / gap for k in (-16.0, -4.0, -1.0, 0.0, 1.0, 4.0, 16.0)
            if abs(center + k / gap) < 1e300}


def _log(x: float) -> float:
    return math.log(x) if x > 0.0 else -math.inf


def _power_difference(hi: float, lo: float, p: float) -> float:
    """``hi^p - lo^p`` for ``0 <= lo <= hi`` without cancellation."""
    if lo <= 0.0:
        return hi ** p
    ln_ratio = math.log1p((lo - hi) / hi) if lo > 0.5 * hi else math.log(lo) - math.log(hi)
    return -(hi ** p) * math.expm1(p * ln_ratio)


def _log_ratio(ln_d: float, hi: float, lo: float, delta: float) -> float:
    """``ln((d + hi) / (d + lo))`` with ``d = e^ln_d``, ``delta = hi - lo >= 0`` given
    accurately; exact to rounding whether the ratio is near 1 or astronomically large."""
    ln_lo = _logaddexp(ln_d, _log(lo))
    ln_x = _log(delta) - ln_lo          # ln(delta / (d + lo))
    if ln_x <= 0.0:
        return math.log1p(math.exp(ln_x)) if ln_x > -math.inf else 0.0
    return _logaddexp(ln_lo, _log(delta)) - ln_lo


def _check_s(value: Any, name: str = "s0") -> float:
    return check_real(value, name)


@dataclass(frozen=True)
class ReachingTrajectory:
    """The solution ``s(t)`` of ``ds/dt = R(s)`` on a time grid.

    Attributes
    ----------
    law : ReachingLaw
        The law that was solved.
    s0 : float
        Initial value ``s(0)``.
    t : ndarray, shape (n,)
        Times, s.
    s : ndarray, shape (n,)
        Sliding variable; exactly 0 from ``reaching_time`` on.
    ds_dt : ndarray, shape (n,)
        ``R(s(t))``, unit of s per second.
    reaching_time : float
        Exact time at which ``s`` reaches 0, s.
    """

    law: "ReachingLaw"
    s0: float
    t: np.ndarray
    s: np.ndarray
    ds_dt: np.ndarray
    reaching_time: float

    def to_frame(self):
        """The time series as a :class:`pandas.DataFrame` with columns ``t, s, ds_dt``."""
        import pandas as pd

        return pd.DataFrame({"t": self.t, "s": self.s, "ds_dt": self.ds_dt})

    def plot(self):
        """Plot ``s(t)`` and ``ds/dt(t)``; returns a :class:`matplotlib.figure.Figure`."""
        from .plots import plot_reaching

        return plot_reaching([self])


class ReachingLaw(Validated, abc.ABC):
    """Common interface of the reaching laws.

    A law is a frozen dataclass of its parameters (keyword-only, validated on
    construction). Subclasses define ``name``, the scalar kernel ``rate_kernel``
    whose arguments after ``s`` are the fields in declaration order, and
    optionally closed forms.
    """

    name: ClassVar[str]
    equation: ClassVar[str]
    rate_kernel: ClassVar[Callable[..., float]]
    #: Formula of :meth:`reaching_time_bound`, for reports.
    bound_formula: ClassVar[str] = "exact (closed form)"

    @property
    def label(self) -> str:  # type: ignore[override]
        return self.name

    @property
    def kernel_args(self) -> tuple[float, ...]:
        """Arguments after ``s`` of :attr:`rate_kernel`, in order."""
        return tuple(getattr(self, name) for name in self.parameter_names())

    @property
    def code(self) -> int:
        """This law's code for :func:`rate_by_code`."""
        return LAW_CODES[self.name]

    @property
    def kernel_params(self) -> tuple[float, float, float, float, float, float]:
        """:attr:`kernel_args` padded with zeros to 6 entries (for :func:`rate_by_code`)."""
        args = self.kernel_args
        return args + (0.0,) * (6 - len(args))

    @property
    def zero_order(self) -> float:
        """Exponent ``b`` with ``|R(s)| ~ const |s|^b`` as ``s -> 0`` (``beta``, or 0)."""
        return getattr(self, "beta", 0.0)

    # --- the law --------------------------------------------------------------------

    def _rate(self, s: float) -> float:
        try:
            return type(self).rate_kernel(s, *self.kernel_args)
        except OverflowError:
            raise NumericalError(f"{self.name}: ds/dt overflows float64 at s={s:g}") from None

    def rate(self, s):
        """``ds/dt = R(s)``.

        Parameters
        ----------
        s : float or array_like, any shape
            Sliding variable(s); must be finite.

        Returns
        -------
        float or ndarray
            A float for a scalar ``s``, else an array of the shape of ``s``.
        """
        if type(s) is float and math.isfinite(s):  # fast path for the common case
            return self._rate(s)
        arr = _as_float_array(s, "s")
        if arr.ndim == 0:
            return self._rate(float(arr))
        flat = [self._rate(x) for x in arr.ravel().tolist()]
        return np.asarray(flat, dtype=float).reshape(arr.shape)

    def _magnitude(self, a: float) -> float:
        """``|R|`` at ``|s| = a > 0``."""
        return -self._rate(a)

    def _log_reduced(self, la: float) -> float:
        """``g = |R(a)| / a^b`` at ``a = e^la``, ``b = zero_order``.

        ``g`` is finite and positive down to ``a -> 0`` (``la -> -inf``); it may be
        ``inf`` where ``|R|`` exceeds double precision. This generic version goes
        through :attr:`rate_kernel` (``a`` is held at 1e-300 where ``e^la``
        underflows); laws integrated numerically override it with a form that is
        exact for every ``la``.
        """
        a = max(_exp(la), _TINY)
        if a == math.inf:
            return math.inf
        try:
            return self._magnitude(a) / a ** self.zero_order
        except NumericalError:
            return math.inf

    def _breakpoints(self) -> tuple[float, ...]:
        """Values of ``ln|s|`` where ``g`` changes fast (quadrature breakpoints)."""
        return ()

    def _travel_time(self, a_hi: float, a_lo: float) -> float:
        """Time for ``|s|`` to fall from ``a_hi`` to ``a_lo`` (``0 <= a_lo <= a_hi``)."""
        return self._quadrature_time(a_hi, a_lo)

    def _checked_time(self, a_hi: float, a_lo: float) -> float:
        try:
            value = self._travel_time(a_hi, a_lo)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            raise NumericalError(
                f"{self.name}: the time from |s| = {a_hi:g} to {a_lo:g} overflows float64")
        return value

    def _quadrature_time(self, a_hi: float, a_lo: float) -> float:
        """``integral_{a_lo}^{a_hi} da / |R(a)|`` by adaptive quadrature.

        With ``la = ln a`` the integrand is ``e^{p la} / g(la)``, ``p = 1 - b``: smooth
        and free of the ``a^-b`` singularity. Below ``|s| = 1`` it is integrated in
        ``y = p la`` (down to ``-inf``; the tail decays like ``e^y`` whatever ``b``),
        above 1 in ``la``, and a narrow interval (``a_lo > a_hi / 2``) directly in
        ``a``, so that its width is not lost to rounding. Breakpoints mark where the
        law's coefficients change fast.
        """
        from scipy.integrate import IntegrationWarning, quad

        if a_hi <= a_lo:
            return 0.0
        p = 1.0 - self.zero_order
        g = self._log_reduced
        # |s| = e^-64 ... e^64: the scale on which a = e^la itself bends, plus the law's own
        bps = tuple(sorted(set(self._breakpoints()) | _LOG_GRID))
        pieces = []  # (integrand, lo, hi, breakpoints)
        if a_lo > 0.5 * a_hi:
            ln_lo, ln_hi = math.log(a_lo), math.log(a_hi)
            pieces.append((lambda a: 1.0 / (g(math.log(a)) * a ** self.zero_order),
                           a_lo, a_hi, [math.exp(x) for x in bps if ln_lo < x < ln_hi]))
        else:
            ln_lo, ln_hi = _log(a_lo), math.log(a_hi)
            if ln_lo < 0.0:
                y_lo, y_hi = p * ln_lo, p * min(ln_hi, 0.0)
                f_low = lambda y: math.exp(y) / (p * g(y / p))  # noqa: E731
                if y_lo == -math.inf:
                    y_cut = min(y_hi, -1.0, *(p * x for x in bps))
                    pieces.append((f_low, -math.inf, y_cut, []))
                    y_lo = y_cut
                pieces.append((f_low, y_lo, y_hi, [p * x for x in bps]))
            if ln_hi > 0.0:
                pieces.append((lambda la: _exp(p * la) / g(la), max(ln_lo, 0.0), ln_hi,
                               list(bps)))
        total, error = 0.0, 0.0
        for integrand, lo, hi, points in pieces:
            if not hi > lo:
                continue
            inner = sorted({x for x in points if lo < x < hi})
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", IntegrationWarning)
                value, err = quad(integrand, lo, hi, epsabs=0.0, epsrel=_QUAD_EPSREL,
                                  limit=1000, points=inner or None)
            total += value
            error += err
        if not (total > 0.0 and error <= _QUAD_ACCEPT * total):
            raise NumericalError(
                f"{self.name}: reaching-time quadrature did not converge "
                f"(estimate {total:g}, error {error:g})")
        return total

    def reaching_time(self, s0):
        """Exact time to reach ``s = 0`` from ``s0``: ``integral_0^|s0| ds / |R(s)|``.

        Closed form where one exists, otherwise adaptive quadrature with a relative
        error below 1e-9.

        Parameters
        ----------
        s0 : float or array_like
            Initial sliding variable(s).

        Returns
        -------
        float or ndarray
            Time(s), s.
        """
        return _map(lambda x: self._checked_time(abs(x), 0.0), _as_float_array(s0, "s0"))

    def time_to(self, s0: float, level: float) -> float:
        """Time from ``s0`` until ``|s|`` first equals ``level``.

        Parameters
        ----------
        s0 : float
            Initial sliding variable.
        level : float
            Target magnitude, ``0 <= level <= |s0|``; ``level = 0`` gives
            :meth:`reaching_time`.

        Returns
        -------
        float
            Time, s.
        """
        s0 = _check_s(s0)
        level = _check_s(level, "level")
        if not 0.0 <= level <= abs(s0):
            raise ParameterError(
                f"level must be in [0, |s0|] = [0, {abs(s0):g}], got {level:g}")
        return self._checked_time(abs(s0), level)

    def reaching_time_bound(self, s0):
        """Upper bound on the reaching time from ``s0`` given by the theory.

        For laws with a closed-form reaching time this is that time.

        Parameters
        ----------
        s0 : float or array_like

        Returns
        -------
        float or ndarray
            Bound(s), s.
        """
        return _map(lambda x: self._bound(abs(x)), _as_float_array(s0, "s0"))

    def _bound(self, a0: float) -> float:
        return self._checked_time(a0, 0.0)

    # --- trajectories -----------------------------------------------------------------

    def solve(self, s0: float, t) -> ReachingTrajectory:
        """Solve ``ds/dt = R(s)``, ``s(0) = s0`` on the time grid ``t``.

        ``s`` is exactly 0 from the reaching time on (no numerical chattering);
        before it the absolute error is below 1e-8 for ``|s0| <= 1e3``
        (closed-form inverses where they exist, else a 1-D ODE in
        ``u = |s|^(1-b)`` solved near machine precision).

        Parameters
        ----------
        s0 : float
            Initial value.
        t : array_like, shape (n,)
            Strictly increasing times, ``t[0] >= 0``, s.

        Returns
        -------
        ReachingTrajectory
        """
        s0 = _check_s(s0)
        t = _as_float_array(t, "t")
        if t.ndim != 1 or t.size == 0:
            raise ParameterError(f"t must be a non-empty 1-D array, got shape {t.shape}")
        if t[0] < 0.0:
            raise ParameterError(f"t must start at >= 0, got t[0]={t[0]:g}")
        if t.size > 1 and not np.all(np.diff(t) > 0.0):
            raise ParameterError("t must be strictly increasing")
        a0 = abs(s0)
        big_t = self._checked_time(a0, 0.0)
        mag = np.zeros_like(t)
        before = t < big_t
        if np.any(before):
            mag[before] = np.maximum(self._magnitude_at(a0, t[before]), 0.0)
        mag[t == 0.0] = a0  # exactly the initial value, not its round-trip through u
        s = math.copysign(1.0, s0) * mag
        return ReachingTrajectory(law=self, s0=s0, t=t, s=s, ds_dt=self.rate(s),
                                  reaching_time=big_t)

    def _magnitude_at(self, a0: float, t: np.ndarray) -> np.ndarray:
        """``|s(t)|`` for times before the reaching time (closed form or ODE)."""
        return self._ode_magnitude(a0, t)

    def _ode_magnitude(self, a0: float, t: np.ndarray) -> np.ndarray:
        """``|s(t)|`` for ``0 <= t < T`` (sorted) by integrating the law numerically.

        Down to ``|s| = 1e-12`` in ``la = ln|s|`` (``dla/dt = -g e^{-p la}``), which holds
        the relative error of ``|s|`` near 1e-13 whatever the exponent; from there in
        ``u = |s|^p`` (``du/dt = -p g``), which is regular at the surface (``u``
        crosses 0 with finite speed). The hand-over time comes from the quadrature
        of the tail, so the two phases share the exact reaching time.
        """
        from scipy.integrate import solve_ivp

        p = 1.0 - self.zero_order
        g = self._log_reduced
        out = np.empty_like(t)
        t_switch = 0.0
        if a0 > _A_SWITCH:
            t_switch = self._checked_time(a0, 0.0) - self._checked_time(_A_SWITCH, 0.0)
            first = t < t_switch
            if np.any(first):
                def rhs_log(_t, y):
                    la = float(y[0])
                    return [-g(la) * _exp(-p * la)]
                sol = solve_ivp(rhs_log, (0.0, float(t[first][-1])), [math.log(a0)],
                                method="DOP853", t_eval=t[first], rtol=_ODE_RTOL,
                                atol=1e-13)
                _ode_ok(sol, self.name)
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
                sol = solve_ivp(rhs_u, (0.0, float(tr[-1])), [u0], method="DOP853",
                                t_eval=tr, rtol=_ODE_RTOL, atol=1e-16 * max(u0, 1e-300))
                _ode_ok(sol, self.name)
                u = np.maximum(sol.y[0], 0.0)
            else:
                u = np.full_like(tr, u0)
            with np.errstate(under="ignore"):
                out[rest] = u ** (1.0 / p)
        return out


def _ode_ok(sol, name: str) -> None:
    if not sol.success:  # pragma: no cover - DOP853 on a smooth scalar ODE
        raise NumericalError(f"{name}: ODE solver failed: {sol.message}")


def _as_float_array(value: Any, name: str) -> np.ndarray:
    raw = np.asarray(value)
    if raw.dtype.kind not in "biuf" or raw.dtype.kind == "b":
        raise ParameterError(f"{name} must be real numbers, got {value!r}")
    arr = raw.astype(float)
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    return arr


def _map(fn: Callable[[float], float], arr: np.ndarray):
    if arr.ndim == 0:
        return fn(float(arr))
    return np.asarray([fn(x) for x in arr.ravel().tolist()], dtype=float).reshape(arr.shape)


_GAIN_DOC = "gain, unit of s per second"


@dataclass(frozen=True, kw_only=True)
class ConstantLaw(ReachingLaw):
    """Constant reaching law ``ds/dt = -k sgn(s)``."""

    name: ClassVar[str] = "constant"
    equation: ClassVar[str] = "ds/dt = -k sgn(s)"
    rate_kernel = staticmethod(constant_rate)

    k: float = param(1.5, POSITIVE, "reaching speed, unit of s per second")

    def _travel_time(self, a_hi: float, a_lo: float) -> float:
        return (a_hi - a_lo) / self.k

    def _magnitude_at(self, a0, t):
        return a0 - self.k * t


@dataclass(frozen=True, kw_only=True)
class ExponentialLaw(ReachingLaw):
    """Exponential reaching law ``ds/dt = -epsilon sgn(s) - k s``."""

    name: ClassVar[str] = "exponential"
    equation: ClassVar[str] = "ds/dt = -epsilon sgn(s) - k s"
    rate_kernel = staticmethod(exponential_rate)

    epsilon: float = param(1.5, POSITIVE, "constant term, unit of s per second")
    k: float = param(1.2, POSITIVE, "linear term, 1/s")

    def _travel_time(self, a_hi, a_lo):
        # integral da / (epsilon + k a) = ln((epsilon/k + a_hi) / (epsilon/k + a_lo)) / k
        ln_d = math.log(self.epsilon) - math.log(self.k)
        return _log_ratio(ln_d, a_hi, a_lo, a_hi - a_lo) / self.k

    def _magnitude_at(self, a0, t):
        return a0 * np.exp(-self.k * t) + (self.epsilon / self.k) * np.expm1(-self.k * t)


@dataclass(frozen=True, kw_only=True)
class PowerLaw(ReachingLaw):
    """Power reaching law ``ds/dt = -k |s|^beta sgn(s)``."""

    name: ClassVar[str] = "power"
    equation: ClassVar[str] = "ds/dt = -k |s|^beta sgn(s)"
    rate_kernel = staticmethod(power_rate)

    k: float = param(1.5, POSITIVE, "gain")
    beta: float = param(0.9, OPEN_UNIT, "exponent")

    def _travel_time(self, a_hi, a_lo):
        p = 1.0 - self.beta
        return _power_difference(a_hi, a_lo, p) / (self.k * p)

    def _magnitude_at(self, a0, t):
        # a = (a0^p - k p t)^(1/p) = a0 exp(log1p(-k p t / a0^p) / p), without cancellation
        p = 1.0 - self.beta
        with np.errstate(divide="ignore", under="ignore"):
            return a0 * np.exp(np.log1p(np.maximum(-self.k * p * t / a0 ** p, -1.0)) / p)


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

    k1: float = param(1.5, POSITIVE, "gain of the power term")
    k2: float = param(1.2, POSITIVE, "gain of the linear term, 1/s")
    beta: float = param(0.9, OPEN_UNIT, "exponent")

    def _travel_time(self, a_hi, a_lo):
        p = 1.0 - self.beta
        ln_d = math.log(self.k1) - math.log(self.k2)
        delta = _power_difference(a_hi, a_lo, p)
        return _log_ratio(ln_d, a_hi ** p, a_lo ** p, delta) / (self.k2 * p)

    def _magnitude_at(self, a0, t):
        # u/u0 = 1 + expm1(-k2 p t) (1 + k1 / (k2 u0)); a = a0 (u/u0)^(1/p)
        p = 1.0 - self.beta
        with np.errstate(divide="ignore", under="ignore", over="ignore", invalid="ignore"):
            q = np.expm1(-self.k2 * p * t) * (1.0 + self.k1 / (self.k2 * a0 ** p))
            return a0 * np.exp(np.log1p(np.maximum(q, -1.0)) / p)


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

    k1: float = param(1.5, POSITIVE, "gain of the alpha term")
    k2: float = param(1.2, POSITIVE, "gain of the beta term")
    alpha: float = param(1.02, GREATER_THAN_ONE, "exponent far from the surface")
    beta: float = param(0.9, OPEN_UNIT, "exponent near the surface")

    def _bound(self, a0):
        return 1.0 / (self.k1 * (self.alpha - 1.0)) + 1.0 / (self.k2 * (1.0 - self.beta))

    def _log_reduced(self, la):
        # |R| / a^beta = k2 + k1 a^(alpha - beta)
        return self.k2 + self.k1 * _exp((self.alpha - self.beta) * la)

    def _breakpoints(self):
        return tuple(sorted(_crossover_points(self.k1, self.k2, self.alpha, self.beta)))


@dataclass(frozen=True, kw_only=True)
class ImprovedLaw(ReachingLaw):
    """The paper's improved reaching law with dynamic coefficients, Eq 36.

    The bound is Eq 44, ``(1 - |s0|^(1-alpha)) / (k1 (alpha-1)) + 1 / (k2 (1-beta))``,
    whose first term (the stage ``|s| > 1``) is absent when ``|s0| <= 1``.
    """

    name: ClassVar[str] = "improved"
    equation: ClassVar[str] = ("Eq 36: ds/dt = -2 k1 sigma(c1(|s|-1)) |s|^alpha sgn(s)"
                               " - 2 k2 sigma(-c2(|s|-1)) |s|^beta sgn(s)")
    rate_kernel = staticmethod(improved_rate)
    bound_formula: ClassVar[str] = "Eq 44"

    k1: float = param(1.5, POSITIVE, "gain of the alpha term")
    k2: float = param(1.2, POSITIVE, "gain of the beta term")
    alpha: float = param(1.02, GREATER_THAN_ONE, "exponent far from the surface")
    beta: float = param(0.9, OPEN_UNIT, "exponent near the surface")
    c1: float = param(1.2, POSITIVE, "steepness c'_1 of the alpha coefficient")
    c2: float = param(1.4, POSITIVE, "steepness c'_2 of the beta coefficient")

    def _bound(self, a0):
        far = 0.0
        if a0 > 1.0:
            far = -math.expm1((1.0 - self.alpha) * math.log(a0)) / (self.k1 * (self.alpha - 1.0))
        return far + 1.0 / (self.k2 * (1.0 - self.beta))

    def _log_reduced(self, la):
        # |R| / a^beta = 2 k2 sigma(-c2 (a-1)) + 2 k1 sigma(c1 (a-1)) a^(alpha - beta),
        # with a - 1 = expm1(la) exact near the surface |s| = 1
        if la > _EXP_MAX:
            s1, s2 = 1.0, 0.0
        else:
            am1 = math.expm1(la)
            s1, s2 = logistic(self.c1 * am1), logistic(-self.c2 * am1)
        return 2.0 * (self.k2 * s2) + 2.0 * (self.k1 * s1) * _exp((self.alpha - self.beta) * la)

    def _breakpoints(self):
        # the coefficients change over ||s| - 1| ~ 1/c around |s| = 1
        out = {0.0} | _crossover_points(self.k1, self.k2, self.alpha, self.beta)
        for c in (self.c1, self.c2):
            for k in (1.0, 4.0, 16.0, 64.0):
                d = k / c
                out.add(math.log1p(d))
                if d < 1.0:
                    out.add(math.log1p(-d))
        return tuple(sorted(out))


LAWS: Mapping[str, type[ReachingLaw]] = {
    cls.name: cls for cls in (ConstantLaw, ExponentialLaw, PowerLaw, QuickPowerLaw,
                              DoublePowerLaw, ImprovedLaw)
}


def make_law(name: str, **params: float) -> ReachingLaw:
    """Build a reaching law by its name.

    Parameters
    ----------
    name : str
        One of ``LAWS``: ``constant, exponential, power, quick-power, double-power,
        improved`` (underscores are accepted for hyphens).
    **params : float
        Parameters to override; the others keep their defaults.

    Raises
    ------
    ParameterError
        Unknown law or parameter, or an invalid value.
    """
    key = str(name).strip().lower().replace("_", "-")
    if key not in LAWS:
        raise ParameterError(
            f"unknown reaching law {name!r}; choose from {', '.join(LAWS)}")
    cls = LAWS[key]
    known = cls.parameter_names()
    for p in params:
        if p not in known:
            raise ParameterError(
                f"{key}: unknown parameter {p!r}; its parameters are {', '.join(known)}")
    return cls(**params)
