"""The reaching-law interface, the law registry and ``rate_by_code``.

A reaching law prescribes how the sliding variable ``s`` approaches the sliding surface
``s = 0``: ``ds/dt = R(s)``. Every law here is odd in ``s`` (``R(s) = -sgn(s) f(|s|)``
with ``f > 0`` away from 0) and reaches ``s = 0`` in finite time.

A law is two things, in one module of :mod:`agvsmc.laws` each:

* a **scalar kernel** ``rate_kernel(s, *params) -> float``: the equation, plain floats,
  :mod:`math` only, so that the controller, the single-run simulator and the compiled
  batch engine evaluate the same code;
* a **law class**: a frozen, validated parameter set (:class:`ReachingLaw`) whose fields
  are the kernel's parameters in order, with closed forms where they exist.

Writing a law: subclass :class:`ReachingLaw` as a frozen keyword-only dataclass, set
``name``, ``equation`` and ``rate_kernel``, declare the parameters with
:func:`agvsmc.validation.param`, and decorate the class with :func:`register_law`. The
decorator gives the law its integer :attr:`~ReachingLaw.code` (what a compiled kernel
receives instead of the object), marks its kernel for compilation and adds it to
:data:`LAWS`; :func:`rate_by_code` dispatches on the code, in Python and compiled.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping

import numpy as np

from .. import _jit
from ..errors import NumericalError, ParameterError
from ..validation import Validated, check_real
from . import timing

__all__ = [
    "ReachingLaw",
    "ReachingTrajectory",
    "register_law",
    "LAWS",
    "LAW_CODES",
    "make_law",
    "rate_by_code",
    "MAX_LAW_PARAMS",
    "law_as_dict",
    "law_from_dict",
]

#: Most parameters a law may have (``kernel_params`` is padded to this length).
MAX_LAW_PARAMS = 6

_TINY = 1e-300  # |s| below this is treated as this by the generic reduced magnitude

#: Registered laws by name, in registration order.
LAWS: dict[str, type["ReachingLaw"]] = {}
#: Law name to the code :func:`rate_by_code` takes.
LAW_CODES: dict[str, int] = {}
_KERNELS: list[Callable[..., float]] = []  # by code
_ADAPTERS: list[Callable[[float, tuple], float]] = []  # by code: kernel(s, p[0], ...)


def _adapter(kernel: Callable[..., float]) -> Callable[[float, tuple], float]:
    n = kernel.__code__.co_argcount - 1
    if n == 1:
        return lambda s, p: kernel(s, p[0])
    if n == 2:
        return lambda s, p: kernel(s, p[0], p[1])
    if n == 3:
        return lambda s, p: kernel(s, p[0], p[1], p[2])
    if n == 4:
        return lambda s, p: kernel(s, p[0], p[1], p[2], p[3])
    if n == 5:
        return lambda s, p: kernel(s, p[0], p[1], p[2], p[3], p[4])
    return lambda s, p: kernel(s, p[0], p[1], p[2], p[3], p[4], p[5])


def register_law(cls: type["ReachingLaw"]) -> type["ReachingLaw"]:
    """Class decorator: register a reaching law under ``cls.name``.

    Assigns the next integer code, marks ``cls.rate_kernel`` as a compiled twin and adds
    the class to :data:`LAWS`. Registering the same class again (same module and
    qualified name: a notebook cell run twice) replaces it and keeps its code; the
    compiled engine is rebuilt on its next use.

    Parameters
    ----------
    cls : type
        A concrete subclass of :class:`ReachingLaw`.

    Returns
    -------
    type
        ``cls``, unchanged.
    """
    name = cls.name
    other = LAWS.get(name)
    if other is not None and (other.__module__, other.__qualname__) != (
        cls.__module__,
        cls.__qualname__,
    ):
        raise RuntimeError(f"reaching law {name!r} registered twice")
    if len(cls.parameter_names()) > MAX_LAW_PARAMS:
        raise RuntimeError(f"{name}: at most {MAX_LAW_PARAMS} parameters")
    _jit.twin(cls.rate_kernel, dispatched=True)
    if other is None:  # a new law: the next code
        LAW_CODES[name] = len(_KERNELS)
        _KERNELS.append(cls.rate_kernel)
        _ADAPTERS.append(_adapter(cls.rate_kernel))
    else:  # the same class defined again (a notebook cell run twice): it replaces the old
        code = LAW_CODES[name]
        _KERNELS[code] = cls.rate_kernel
        _ADAPTERS[code] = _adapter(cls.rate_kernel)
    LAWS[name] = cls
    return cls


def rate_by_code(code: int, p: tuple, s: float) -> float:
    """``R(s)`` of the law with code ``code`` (:data:`LAW_CODES`) and parameters ``p``.

    Parameters
    ----------
    code : int
        The law's :attr:`ReachingLaw.code`.
    p : tuple of float
        The law's :attr:`ReachingLaw.kernel_params` (parameters in declaration order,
        padded with zeros).
    s : float
        Sliding variable.

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        For a code no law has (the compiled twin raises ``ValueError``).
    """
    if 0 <= code < len(_ADAPTERS):
        return _ADAPTERS[code](s, p)
    raise ParameterError(
        f"unknown reaching-law code {code!r}; the codes are 0 to {len(_KERNELS) - 1}"
    )


# --- the compiled rate_by_code: a chain of links, one per law, built from templates ---
# (numba cannot index a table of functions and cache the result; each link compares the
# code and calls its law's kernel with the right number of parameters, or the next link)

# template placeholders, rebound in each link's own namespace
LINK_CODE = -1
LINK_CALL = LINK_NEXT = LINK_KERNEL = None


def _rate_end(code, p, s):
    raise ValueError("rate_by_code: unknown reaching-law code")


def _rate_link(code, p, s):
    if code == LINK_CODE:
        return LINK_CALL(s, p)
    return LINK_NEXT(code, p, s)


def _call_1(s, p):
    return LINK_KERNEL(s, p[0])


def _call_2(s, p):
    return LINK_KERNEL(s, p[0], p[1])


def _call_3(s, p):
    return LINK_KERNEL(s, p[0], p[1], p[2])


def _call_4(s, p):
    return LINK_KERNEL(s, p[0], p[1], p[2], p[3])


def _call_5(s, p):
    return LINK_KERNEL(s, p[0], p[1], p[2], p[3], p[4])


def _call_6(s, p):
    return LINK_KERNEL(s, p[0], p[1], p[2], p[3], p[4], p[5])


_CALLS = {1: _call_1, 2: _call_2, 3: _call_3, 4: _call_4, 5: _call_5, 6: _call_6}


def _build_rate_dispatch(ns: Mapping[str, Any], make: Callable) -> Callable:
    head = make(_rate_end, {}, "rate_by_code__end")
    for code in range(len(_KERNELS) - 1, -1, -1):  # the first law is tested first
        kernel = _KERNELS[code]
        name = kernel.__name__
        nargs = kernel.__code__.co_argcount - 1
        call = make(_CALLS[nargs], {"LINK_KERNEL": ns[name]}, f"rate_by_code__call_{name}")
        head = make(
            _rate_link,
            {"LINK_CODE": code, "LINK_CALL": call, "LINK_NEXT": head},
            f"rate_by_code__{name}",
        )
    return head


_jit.register_dispatch(
    "rate_by_code",
    _build_rate_dispatch,
    key=lambda: ",".join(f"{k.__module__}.{k.__qualname__}" for k in _KERNELS),
)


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
    construction). Subclasses define ``name``, ``equation`` and the scalar kernel
    ``rate_kernel`` whose arguments after ``s`` are the fields in declaration order, and
    optionally closed forms by overriding :meth:`_travel_time` (time for ``|s|`` to fall
    between two levels), :meth:`_magnitude_at` (``|s(t)|``) and :meth:`_bound` (the
    theory's bound), or, for laws integrated numerically, :meth:`log_reduced` and
    :meth:`breakpoints` (see :mod:`agvsmc.laws.timing`).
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
    def kernel_params(self) -> tuple[float, ...]:
        """:attr:`kernel_args` padded with zeros to 6 entries (for :func:`rate_by_code`)."""
        args = self.kernel_args
        return args + (0.0,) * (MAX_LAW_PARAMS - len(args))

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

    # --- hooks of the numerics (agvsmc.laws.timing) ---------------------------------------

    def log_reduced(self, la: float) -> float:
        """``g = |R(a)| / a^b`` at ``a = e^la``, ``b = zero_order``.

        ``g`` is finite and positive down to ``a -> 0`` (``la -> -inf``); it may be ``inf``
        where ``|R|`` exceeds double precision. This generic version goes through
        :attr:`rate_kernel` (``a`` is held at 1e-300 where ``e^la`` underflows); laws
        integrated numerically override it with a form that is exact for every ``la``.

        Parameters
        ----------
        la : float
            ``ln |s|`` (may be ``-inf``).

        Returns
        -------
        float
        """
        a = max(timing.exp_capped(la), _TINY)
        if a == math.inf:
            return math.inf
        try:
            return -self._rate(a) / a**self.zero_order
        except NumericalError:
            return math.inf

    def breakpoints(self) -> tuple[float, ...]:
        """Values of ``ln|s|`` where :meth:`log_reduced` changes fast (quadrature breakpoints)."""
        return ()

    def _travel_time(self, a_hi: float, a_lo: float) -> float:
        """Time for ``|s|`` to fall from ``a_hi`` to ``a_lo`` (``0 <= a_lo <= a_hi``);
        closed forms override this quadrature."""
        return timing.quadrature_time(self, a_hi, a_lo)

    def travel_time(self, a_hi: float, a_lo: float) -> float:
        """Time (s) for ``|s|`` to fall from ``a_hi`` to ``a_lo`` (``0 <= a_lo <= a_hi``).

        Parameters
        ----------
        a_hi, a_lo : float
            The two levels of ``|s|``.

        Returns
        -------
        float

        Raises
        ------
        NumericalError
            If the time overflows double precision.
        """
        try:
            value = self._travel_time(a_hi, a_lo)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            raise NumericalError(
                f"{self.name}: the time from |s| = {a_hi:g} to {a_lo:g} overflows float64"
            )
        return value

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
        return _map(lambda x: self.travel_time(abs(x), 0.0), _as_float_array(s0, "s0"))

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
        s0 = check_real(s0, "s0")
        level = check_real(level, "level")
        if not 0.0 <= level <= abs(s0):
            raise ParameterError(f"level must be in [0, |s0|] = [0, {abs(s0):g}], got {level:g}")
        return self.travel_time(abs(s0), level)

    def reaching_time_bound(self, s0):
        """Upper bound on the reaching time from ``s0`` given by the theory.

        For laws with a closed-form reaching time this is that time.

        Parameters
        ----------
        s0 : float or array_like
            Initial sliding variable(s).

        Returns
        -------
        float or ndarray
            Bound(s), s.
        """
        return _map(lambda x: self._checked_bound(abs(x)), _as_float_array(s0, "s0"))

    def _bound(self, a0: float) -> float:
        return self.travel_time(a0, 0.0)

    def _checked_bound(self, a0: float) -> float:
        try:
            value = self._bound(a0)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            raise NumericalError(f"{self.name}: the reaching-time bound overflows float64")
        return value

    # --- trajectories -----------------------------------------------------------------

    def solve(self, s0: float, t) -> ReachingTrajectory:
        """Solve ``ds/dt = R(s)``, ``s(0) = s0`` on the time grid ``t``.

        ``s`` is exactly 0 from the reaching time on (no numerical chattering); before it
        the absolute error is below 1e-8 for ``|s0| <= 1e3`` (closed-form inverses where
        they exist, else a 1-D ODE in ``u = |s|^(1-b)`` solved near machine precision).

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
        s0 = check_real(s0, "s0")
        t = _as_float_array(t, "t")
        if t.ndim != 1 or t.size == 0:
            raise ParameterError(f"t must be a non-empty 1-D array, got shape {t.shape}")
        if t[0] < 0.0:
            raise ParameterError(f"t must start at >= 0, got t[0]={t[0]:g}")
        if t.size > 1 and not np.all(np.diff(t) > 0.0):
            raise ParameterError("t must be strictly increasing")
        a0 = abs(s0)
        big_t = self.travel_time(a0, 0.0)
        mag = np.zeros_like(t)
        before = t < big_t
        if np.any(before):
            mag[before] = np.maximum(self._magnitude_at(a0, t[before]), 0.0)
        mag[t == 0.0] = a0  # exactly the initial value, not its round-trip through u
        s = math.copysign(1.0, s0) * mag
        return ReachingTrajectory(
            law=self, s0=s0, t=t, s=s, ds_dt=self.rate(s), reaching_time=big_t
        )

    def _magnitude_at(self, a0: float, t: np.ndarray) -> np.ndarray:
        """``|s(t)|`` for times before the reaching time (closed form or ODE)."""
        return timing.ode_magnitude(self, a0, t)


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


def make_law(name: str, **params: float) -> ReachingLaw:
    """Build a reaching law by its name.

    Parameters
    ----------
    name : str
        One of :data:`LAWS`: ``constant, exponential, power, quick-power, double-power,
        improved`` (underscores are accepted for hyphens).
    **params : float
        Parameters to override; the others keep their defaults.

    Returns
    -------
    ReachingLaw

    Raises
    ------
    ParameterError
        Unknown law or parameter, or an invalid value.
    """
    key = str(name).strip().lower().replace("_", "-")
    if key not in LAWS:
        raise ParameterError(f"unknown reaching law {name!r}; choose from {', '.join(LAWS)}")
    cls = LAWS[key]
    known = cls.parameter_names()
    for p in params:
        if p not in known:
            raise ParameterError(
                f"{key}: unknown parameter {p!r}; its parameters are {', '.join(known)}"
            )
    return cls(**params)


def law_as_dict(law: ReachingLaw) -> dict:
    """``{"name": ..., "params": {...}}``: a law as configuration files write it.

    Parameters
    ----------
    law : ReachingLaw

    Returns
    -------
    dict
    """
    return {"name": law.name, "params": law.as_dict()}


def law_from_dict(data: Any) -> ReachingLaw:
    """The law of a ``{"name": ..., "params": {...}}`` table (:func:`law_as_dict`; the name
    defaults to ``improved``, each parameter to its default).

    Parameters
    ----------
    data : mapping

    Returns
    -------
    ReachingLaw

    Raises
    ------
    ParameterError
        A table that is not one, an unknown key, law or parameter, or an invalid value.
    """
    if not isinstance(data, Mapping):
        raise ParameterError(f"configuration: law must be a table, got {data!r}")
    extra = sorted(str(k) for k in set(data) - {"name", "params"})
    if extra:
        raise ParameterError(
            f"configuration: law: unknown key {extra[0]!r}; choose from name, params"
        )
    params = data.get("params", {})
    if not isinstance(params, Mapping):
        raise ParameterError(f"configuration: law: params must be a table, got {params!r}")
    name = data.get("name", "improved")
    if not isinstance(name, str):
        raise ParameterError(f"configuration: law: name must be a string, got {name!r}")
    return make_law(name, **params)
