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
    a = abs(s)
    return (power_rate(s, 2.0 * k1 * logistic(c1 * (a - 1.0)), alpha)
            + power_rate(s, 2.0 * k2 * logistic(-c2 * (a - 1.0)), beta))


# --------------------------------------------------------------------------------------
# Law objects
# --------------------------------------------------------------------------------------

# Integration tolerances: the quadrature is asked for 1e-12 and must report an error
# estimate below 1e-10 (the promise is 1e-9); the ODE solver for `solve` is run near
# the limit of double precision.
_QUAD_EPSREL = 1e-12
_QUAD_ACCEPT = 1e-10
_ODE_RTOL = 1e-13
_TINY = 1e-300  # |s| below this is treated as this when dividing by |s|^beta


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

    def _reduced(self, a: float) -> float:
        """``|R(a)| / a^b`` with ``b = zero_order``: finite and positive at ``a -> 0``."""
        a = max(a, _TINY)
        return self._magnitude(a) / a ** self.zero_order

    # --- reaching times ---------------------------------------------------------------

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

        The part below ``|s| = 1`` is integrated in ``u = a^(1-b)``, which removes the
        ``a^-b`` singularity at 0; the part above 1 in ``x = ln a``, which keeps the
        integrand smooth up to ``|s| = 1e12`` and beyond.
        """
        from scipy.integrate import IntegrationWarning, quad

        total, error = 0.0, 0.0
        p = 1.0 - self.zero_order
        pieces = []
        if min(a_hi, 1.0) > a_lo:
            pieces.append((lambda u: 1.0 / (p * self._reduced(u ** (1.0 / p))),
                           a_lo ** p, min(a_hi, 1.0) ** p))
        if a_hi > max(a_lo, 1.0):
            pieces.append((lambda x: math.exp(x) / self._magnitude(math.exp(x)),
                           math.log(max(a_lo, 1.0)), math.log(a_hi)))
        for integrand, lo, hi in pieces:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", IntegrationWarning)
                value, err = quad(integrand, lo, hi, epsabs=0.0, epsrel=_QUAD_EPSREL,
                                  limit=500)
            total += value
            error += err
        if not error <= _QUAD_ACCEPT * total:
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
        """``|s(t)|`` from ``du/dt = -(1-b) |R(a)| / a^b``, ``a = u^(1/(1-b))``.

        In ``u`` the equation is regular at the surface (``u`` crosses 0 with
        non-zero speed), so a high-order explicit solver stays accurate up to the
        reaching time.
        """
        from scipy.integrate import solve_ivp

        p = 1.0 - self.zero_order
        u0 = a0 ** p
        if t[-1] == 0.0:
            return np.full_like(t, a0)

        def rhs(_t, y):
            return [-p * self._reduced(abs(y[0]) ** (1.0 / p))]

        sol = solve_ivp(rhs, (0.0, float(t[-1])), [u0], method="DOP853", t_eval=t,
                        rtol=_ODE_RTOL, atol=1e-16 * max(1.0, u0))
        if not sol.success:  # pragma: no cover - DOP853 on a smooth scalar ODE
            raise NumericalError(f"{self.name}: ODE solver failed: {sol.message}")
        return np.maximum(sol.y[0], 0.0) ** (1.0 / p)


def _as_float_array(value: Any, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be real numbers, got {value!r}") from None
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
        # integral da / (epsilon + k a) = ln((epsilon + k a_hi) / (epsilon + k a_lo)) / k
        return math.log1p(self.k * (a_hi - a_lo) / (self.epsilon + self.k * a_lo)) / self.k

    def _magnitude_at(self, a0, t):
        return ((self.epsilon + self.k * a0) * np.exp(-self.k * t) - self.epsilon) / self.k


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
        return (a_hi ** p - a_lo ** p) / (self.k * p)

    def _magnitude_at(self, a0, t):
        p = 1.0 - self.beta
        return np.maximum(a0 ** p - self.k * p * t, 0.0) ** (1.0 / p)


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
        u_hi, u_lo = a_hi ** p, a_lo ** p
        return math.log1p(self.k2 * (u_hi - u_lo) / (self.k1 + self.k2 * u_lo)) / (self.k2 * p)

    def _magnitude_at(self, a0, t):
        p = 1.0 - self.beta
        u = ((self.k1 + self.k2 * a0 ** p) * np.exp(-self.k2 * p * t) - self.k1) / self.k2
        return np.maximum(u, 0.0) ** (1.0 / p)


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
            far = (1.0 - a0 ** (1.0 - self.alpha)) / (self.k1 * (self.alpha - 1.0))
        return far + 1.0 / (self.k2 * (1.0 - self.beta))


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
