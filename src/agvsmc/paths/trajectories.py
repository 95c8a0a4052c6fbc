"""Reference trajectories ``(X_d(t), Y_d(t))`` with derivatives up to order 4.

The paper's three (Eq 53 ``line``, Eq 54 ``sine``, Eq 55 ``function``), a ``circle`` and
a ``figure-eight``, and any user pair of expressions in ``t``. A user's expressions are
parsed by :mod:`agvsmc.paths.expressions`, differentiated symbolically by sympy (the
``expressions`` extra: ``pip install 'agvsmc[expressions]'``), compiled to plain-``math``
code for the controller (one call per sample) and to numpy code for whole time grids. The
built-in five are written out with their derivatives here (:data:`BUILTIN_DERIVATIVES`,
the expressions sympy gives for them, term for term; a test derives them again with
sympy), so they need no sympy. Positions in m, time in s. A :class:`Trajectory` follows
the reference protocol of :mod:`agvsmc.paths.base`.

Preparing a pair of expressions (parsing, four derivatives each, code generation) is
bounded by the cost limits of :mod:`agvsmc.paths.expressions` (structure of the
expression, size of the derivatives, a time budget): anything accepted is prepared in
well under 2 s, and anything beyond them is refused with an
:class:`~agvsmc.paths.expressions.ExpressionError` naming ``--x`` or ``--y``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from ..errors import ParameterError
from .base import ORDER
from .waypoints import ROUTES, from_waypoints, make_route

__all__ = ["Trajectory", "TRAJECTORIES", "BUILTIN_DERIVATIVES", "make_trajectory", "ORDER"]

#: Built-in references: name -> (X_d(t), Y_d(t), description).
TRAJECTORIES: Mapping[str, tuple[str, str, str]] = {
    "line": ("t + 1", "t", "Eq 53: straight line x = t + 1, y = t (1.41 m/s)"),
    "sine": ("t", "sin(t)", "Eq 54: sine x = t, y = sin t"),
    "function": ("t", "sin(0.5*t) + 0.5*t + 1", "Eq 55: x = t, y = sin(0.5 t) + 0.5 t + 1"),
    "circle": (
        "2*sin(0.5*t)",
        "2 - 2*cos(0.5*t)",
        "circle of radius 2 m through the origin, 1 m/s, counter-clockwise",
    ),
    "figure-eight": (
        "2*sin(0.5*t)",
        "sin(t)",
        "lemniscate of Gerono, 4 m by 2 m, through the origin, period 4 pi s",
    ),
}


def _line(t, m):
    return [t + 1, 1, 0, 0, 0, t, 1, 0, 0, 0]


def _sine(t, m):
    return [t, 1, 0, 0, 0, m.sin(t), m.cos(t), -m.sin(t), -m.cos(t), m.sin(t)]


def _function(t, m):
    return [
        t,
        1,
        0,
        0,
        0,
        0.5 * t + m.sin(0.5 * t) + 1,
        0.5 * m.cos(0.5 * t) + 0.5,
        -0.25 * m.sin(0.5 * t),
        -0.125 * m.cos(0.5 * t),
        0.0625 * m.sin(0.5 * t),
    ]


def _circle(t, m):
    return [
        2 * m.sin(0.5 * t),
        1.0 * m.cos(0.5 * t),
        -0.5 * m.sin(0.5 * t),
        -0.25 * m.cos(0.5 * t),
        0.125 * m.sin(0.5 * t),
        2 - 2 * m.cos(0.5 * t),
        1.0 * m.sin(0.5 * t),
        0.5 * m.cos(0.5 * t),
        -0.25 * m.sin(0.5 * t),
        -0.125 * m.cos(0.5 * t),
    ]


def _figure_eight(t, m):
    return [
        2 * m.sin(0.5 * t),
        1.0 * m.cos(0.5 * t),
        -0.5 * m.sin(0.5 * t),
        -0.25 * m.cos(0.5 * t),
        0.125 * m.sin(0.5 * t),
        m.sin(t),
        m.cos(t),
        -m.sin(t),
        -m.cos(t),
        m.sin(t),
    ]


#: The built-in references with their derivatives written out: name -> ``f(t, m)``, the
#: list ``[X_d, X_d', ..., X_d, Y_d, ..., Y_d]`` with ``m`` the module of the
#: functions (:mod:`math` for a float, :mod:`numpy` for an array).
BUILTIN_DERIVATIVES: Mapping[str, Callable] = {
    "line": _line,
    "sine": _sine,
    "function": _function,
    "circle": _circle,
    "figure-eight": _figure_eight,
}


@dataclass(frozen=True)
class Trajectory:
    """A reference path with its derivatives.

    Build with :func:`make_trajectory` or :meth:`from_expressions`.

    Attributes
    ----------
    name : str
    x, y : str
        The expressions of ``X_d(t)``, ``Y_d(t)`` as given.
    """

    name: str
    x: str
    y: str
    _scalar: Callable = field(repr=False, compare=False)
    _vector: Callable = field(repr=False, compare=False)

    @classmethod
    def from_expressions(cls, x: str, y: str, *, name: str = "custom") -> "Trajectory":
        """Compile a reference from expressions in ``t``.

        Parameters
        ----------
        x, y : str
            ``X_d(t)`` and ``Y_d(t)`` (m), e.g. ``"t"`` and ``"sin(0.5*t) + 0.5*t + 1"``.
        name : str
            Name in reports and error messages.

        Returns
        -------
        Trajectory

        Raises
        ------
        ExpressionError
            If an expression is malformed, not on the whitelist, or over a cost limit
            (too costly to differentiate); the message names ``--x`` or ``--y`` and
            the offending token or the limit.
        MissingExtraError
            If sympy (the ``expressions`` extra) is not installed.
        """
        return _compile(x, y, name)

    @staticmethod
    def from_waypoints(points, **options):
        """A route through waypoints, from rest to rest, C^4 in time: see
        :func:`agvsmc.paths.waypoints.from_waypoints` (the same parameters: ``v_max``,
        ``a_max``, ``j_max``, ``corner_tolerance``, ``dwell``, ``direction``,
        ``omega_max``, ``alpha_max``, ``name``).

        Parameters
        ----------
        points : array_like, shape (n, 2)
            Waypoints, m.
        **options
            As for :func:`agvsmc.paths.waypoints.from_waypoints`.

        Returns
        -------
        WaypointPath
        """
        return from_waypoints(points, **options)

    def __reduce__(self):
        # the compiled functions are rebuilt (pickling, processes): a built-in by name
        if self.name in TRAJECTORIES and (self.x, self.y) == TRAJECTORIES[self.name][:2]:
            return (_builtin, (self.name,))
        return (_compile, (self.x, self.y, self.name))

    def describe(self) -> dict:
        """``{"name": ..., "x": ..., "y": ...}`` (JSON-ready)."""
        return {"name": self.name, "x": self.x, "y": self.y}

    def derivatives(self, t: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``((X_d, X_d', ..., X_d''''), (Y_d, ..., Y_d''''))`` at time ``t`` (plain floats).

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        tuple of two tuples of 5 floats

        Raises
        ------
        ParameterError
            If the reference is not defined at ``t``.
        """
        try:
            v = self._scalar(t)
        except (ValueError, OverflowError, ZeroDivisionError, TypeError) as exc:
            raise ParameterError(
                f"trajectory {self.name}: not defined at t = {t:g} s ({exc})"
            ) from None
        try:
            return tuple(map(float, v[: ORDER + 1])), tuple(map(float, v[ORDER + 1 :]))
        except TypeError:  # a complex value, e.g. (t - 5)**0.5 at t = 1
            raise ParameterError(
                f"trajectory {self.name}: not defined at t = {t:g} s (not a real number)"
            ) from None

    def evaluate(self, t) -> np.ndarray:
        """All derivatives on a time grid.

        Parameters
        ----------
        t : array_like, shape (n,)
            Times, s.

        Returns
        -------
        ndarray, shape (2, ORDER + 1, n)
            ``[axis (X, Y), derivative order, time]``; non-finite where the
            reference is undefined.
        """
        t = np.asarray(t, dtype=float)
        with np.errstate(all="ignore"):
            rows = [np.broadcast_to(np.asarray(v, dtype=float), t.shape) for v in self._vector(t)]
        return np.stack(rows).reshape(2, ORDER + 1, *t.shape)


def _compile(x: str, y: str, name: str) -> Trajectory:
    from .._extras import require
    from .expressions import derivatives, parse_expression

    sp = require("sympy", "expressions", "a path given by expressions (--x, --y)")
    nx, ny = ("--x", "--y") if name == "custom" else (f"{name}.x", f"{name}.y")
    ex = parse_expression(x, name=nx)
    ey = parse_expression(y, name=ny)
    t = sp.Symbol("t", real=True)
    derivs = []
    for e, n in ((ex, nx), (ey, ny)):
        # bounded in size (and time): see the cost limits of agvsmc.paths.expressions
        for d in derivatives(e, ORDER, name=n):
            derivs.append(d.replace(sp.DiracDelta, lambda *a: sp.Integer(0)))
    scalar = sp.lambdify(t, derivs, modules="math")
    vector = sp.lambdify(t, derivs, modules="numpy")
    return Trajectory(name=name, x=x, y=y, _scalar=scalar, _vector=vector)


@functools.cache
def _builtin(name: str) -> Trajectory:
    x, y, _ = TRAJECTORIES[name]
    written = BUILTIN_DERIVATIVES[name]
    return Trajectory(
        name=name,
        x=x,
        y=y,
        _scalar=functools.partial(written, m=math),
        _vector=functools.partial(written, m=np),
    )


def make_trajectory(name: str, **limits):
    """A built-in reference by name: one of :data:`TRAJECTORIES` or a route of
    :data:`~agvsmc.paths.waypoints.ROUTES`.

    Parameters
    ----------
    name : str
        ``line``, ``sine``, ``function``, ``circle``, ``figure-eight``, or a route:
        ``l-turn``, ``lane-change``, ``warehouse-loop``.
    **limits
        For a route only: ``v_max``, ``a_max``, ``j_max``, ``corner_tolerance``,
        ``omega_max``, ``alpha_max``
        (:func:`~agvsmc.paths.waypoints.from_waypoints`).

    Returns
    -------
    Trajectory or WaypointPath

    Raises
    ------
    ParameterError
        For an unknown name, or limits given for an expression path.
    """
    if isinstance(name, str) and name in ROUTES:
        return make_route(name, **limits)
    if not isinstance(name, str) or name not in TRAJECTORIES:
        raise ParameterError(
            f"unknown trajectory {name!r}; choose from {', '.join([*TRAJECTORIES, *ROUTES])}"
        )
    if limits:
        raise ParameterError(
            f"trajectory {name}: {', '.join(limits)} apply to waypoint routes only"
        )
    return _builtin(name)
