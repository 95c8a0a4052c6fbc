"""Waypoint routes: from rest at the first waypoint to rest at the last, C^4 in time.

A route is built in two steps (docs/paths.md has the derivation):

* **Geometry, in arc length** ``s``. Straight segments between the waypoints; at each
  interior waypoint a symmetric corner blend whose curvature is a smooth bump,
  ``kappa(s) = (dtheta / L) b(s / L)`` with ``b(u) = 140 u^3 (1 - u)^3`` (unit area), so
  that ``kappa``, ``kappa'`` and ``kappa''`` vanish where the blend meets the straights:
  the position is C^4 in arc length. The blend length ``L`` is the largest for which the
  path passes within ``corner_tolerance`` of the waypoint and takes at most 40 % of either
  adjacent segment.
* **Timing** ``s(t)``. The speed changes only on straights, by a degree-9 smoothstep
  ``v0 + (v1 - v0) h(tau / T)`` whose derivatives up to the 4th vanish at both ends (so
  ``s(t)`` is C^5), its duration ``T`` the shortest that keeps ``|a| <= a_max`` and
  ``|j| <= j_max``; corners are driven at constant speed, slow enough that the centripetal
  acceleration ``v^2 kappa <= a_max`` and the jerk ``v^3 sqrt(kappa'^2 + kappa^4) <=
  j_max``. Forward and backward passes make every speed change fit its straight.

The time derivatives of the position are exact (Faa di Bruno on ``p(s(t))`` with the
Frenet relations ``T' = kappa N``, ``N' = -kappa T``); a blend's position is the integral
of its heading, by 24-point Gauss-Legendre quadrature (exact to rounding for these smooth
integrands). Before ``t = 0`` and after :attr:`WaypointPath.end_time` the reference rests
at the first and last waypoint.
"""

from __future__ import annotations

import csv
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Sequence

import numpy as np
from numpy.polynomial import Polynomial

from .. import _jit
from ..errors import ParameterError
from ..validation import check_input_file, echo
from .base import ORDER, _short

__all__ = [
    "WaypointPath",
    "WaypointError",
    "from_waypoints",
    "read_waypoints",
    "route_from_csv",
    "ROUTES",
    "make_route",
    "MAX_WAYPOINTS",
    "MAX_TURN_DEG",
]

#: Most waypoints a route (or a CSV file) may have.
MAX_WAYPOINTS = 100_000
#: Largest waypoint file read, bytes.
MAX_CSV_BYTES = 20_000_000
#: Sharpest turn a corner blend can round, degrees (a U-turn has no symmetric blend).
MAX_TURN_DEG = 170.0
#: Share of a segment one corner blend may take (the rest is straight, for speed changes).
_CORNER_SHARE = 0.4
#: Shortest segment, m: consecutive waypoints closer than this are "repeated".
_MIN_SEGMENT = 1e-6
#: The limits are planned to this relative margin below a_max and j_max (the peaks of the
#: corner bump are found on a grid).
_MARGIN = 1e-6

# curvature bump b (unit area), its derivatives and integral B; smoothstep h and H = int h
_B = Polynomial([0, 0, 0, 1, -3, 3, -1]) * 140.0  # 140 u^3 (1 - u)^3
_DB, _DDB = _B.deriv(), _B.deriv(2)
_BI = _B.integ()  # B(0) = 0, B(1) = 1
_DH = Polynomial([0, 0, 0, 0, 1, -4, 6, -4, 1]) * 630.0  # h' = 630 u^4 (1 - u)^4
_H = _DH.integ()  # h(0) = 0, h(1) = 1
_HI = _H.integ()  # H(1) = 1/2
_DDH, _DDDH = _DH.deriv(), _DH.deriv(2)
_GRID = np.linspace(0.0, 1.0, 4001)
_H1 = float(np.max(np.abs(_DH(_GRID))))  # max h' = 630/256
_H2 = float(np.max(np.abs(_DDH(_GRID))))  # max h''
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
_GL_X, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W  # on [0, 1]

#: Built-in routes: name -> (waypoints in m, description).
ROUTES = {
    "l-turn": (
        ((0.0, 0.0), (10.0, 0.0), (10.0, 8.0)),
        "10 m straight, a 90 degree left corner, 8 m",
    ),
    "lane-change": (
        ((0.0, 0.0), (10.0, 0.0), (20.0, 3.5), (30.0, 3.5)),
        "10 m, a 3.5 m lane change over 10 m, 10 m",
    ),
    "warehouse-loop": (
        (
            (0.0, 0.0),
            (20.0, 0.0),
            (20.0, 4.0),
            (2.0, 4.0),
            (2.0, 8.0),
            (20.0, 8.0),
            (20.0, 12.0),
            (0.0, 12.0),
            (0.0, 0.0),
        ),
        "a closed loop of aisles 20 m long and 4 m apart, back at the start",
    ),
    "dock": (
        ((0.0, 0.0), (10.0, 0.0), (10.0, 4.0), (14.0, 4.0), (14.0, 1.0)),
        "10 m, two corners, a 5 s stop, a turn on the spot, and 3 m backwards into a dock",
    ),
}
#: The built-in routes' stops and directions (the keywords of :func:`from_waypoints`).
ROUTE_OPTIONS: dict[str, dict[str, Any]] = {
    "dock": {
        "dwell": (0.0, 0.0, 0.0, 5.0, 0.0),
        "direction": ("forward", "forward", "forward", "reverse"),
    }
}


class WaypointError(ParameterError):
    """A route that cannot be built, or a waypoint file that cannot be read."""


def _blend_shape(turn: float) -> tuple[float, float, float, float]:
    """For a blend of unit length turning by ``turn`` (rad): the tangent distance (from the
    waypoint to where the blend starts), the distance of its midpoint from the waypoint,
    the largest curvature and the largest ``sqrt(kappa'^2 + kappa^4)``."""
    a = abs(turn)
    # chord along the bisector: int_0^1 cos(turn (B(u) - 1/2)) du; tangent distance d
    chord = float(np.sum(_GL_W * np.cos(a * (_BI(_GL_X) - 0.5))))
    d = chord / (2.0 * math.cos(0.5 * a))
    # midpoint of the blend, frame: start at (-d, 0) heading +x, turning left
    u = 0.5 * _GL_X
    th = a * _BI(u)
    mx = -d + 0.5 * float(np.sum(_GL_W * np.cos(th)))
    my = 0.5 * float(np.sum(_GL_W * np.sin(th)))
    k = a * _B(_GRID)
    dk = a * _DB(_GRID)
    return d, math.hypot(mx, my), float(np.max(k)), float(np.max(np.sqrt(dk**2 + k**4)))


def _transition_time(v0: float, v1: float, a_max: float, j_max: float) -> float:
    dv = abs(v1 - v0)
    return max(dv * _H1 / a_max, math.sqrt(dv * _H2 / j_max))


def _transition_length(v0: float, v1: float, a_max: float, j_max: float) -> float:
    return _transition_time(v0, v1, a_max, j_max) * 0.5 * (v0 + v1)


def _reach(v0: float, cap: float, length: float, a_max: float, j_max: float) -> float:
    """The highest speed ``<= cap`` that a speed change from ``v0`` reaches within
    ``length``."""
    if cap <= v0 or _transition_length(v0, cap, a_max, j_max) <= length:
        return cap  # (slowing down is the other pass's business)
    lo, hi = v0, cap
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if _transition_length(v0, mid, a_max, j_max) <= length:
            lo = mid
        else:
            hi = mid
    return lo


def _cruise(
    v_in: float, v_out: float, cap: float, length: float, a_max: float, j_max: float
) -> float:
    """The highest speed ``<= cap`` with both speed changes within ``length``."""

    def fits(v):
        return (
            _transition_length(v_in, v, a_max, j_max) + _transition_length(v, v_out, a_max, j_max)
        ) <= length

    lo = max(v_in, v_out)
    if fits(cap):
        return cap
    hi = cap
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if fits(mid):
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True, eq=False)
class WaypointPath:
    """A route through waypoints, timed from rest to rest (build with
    :func:`from_waypoints`, ``Trajectory.from_waypoints`` or :func:`make_route`).

    Attributes
    ----------
    name : str
    points : ndarray, shape (n, 2)
        The waypoints, m.
    v_max, a_max, j_max : float
        The limits the timing respects: speed (m/s; the largest of the segments' limits),
        acceleration (m/s^2, tangential and centripetal) and jerk (m/s^3).
    corner_tolerance : float
        The path passes within this distance of each interior waypoint where it does not
        stop, m.
    dwell : tuple of float
        Time at rest at each waypoint, s (the last is 0: the route ends there).
    direction : tuple of int
        Per segment, ``+1`` (driven forwards) or ``-1`` (backwards, e.g. into a dock).
    omega_max, alpha_max : float
        The limits of a turn on the spot at a stop: yaw rate (rad/s) and yaw acceleration
        (rad/s^2).
    """

    name: str
    points: np.ndarray
    v_max: float
    a_max: float
    j_max: float
    corner_tolerance: float
    segment_v_max: tuple = field(repr=False)
    dwell: tuple = field(repr=False)
    direction: tuple = field(repr=False)
    omega_max: float = field(repr=False)
    alpha_max: float = field(repr=False)
    # geometry pieces (arc length): start s, length, start x, y, heading, turn (0: straight)
    _ps: np.ndarray = field(repr=False)
    _pl: np.ndarray = field(repr=False)
    _px: np.ndarray = field(repr=False)
    _py: np.ndarray = field(repr=False)
    _pth: np.ndarray = field(repr=False)
    _pturn: np.ndarray = field(repr=False)
    # timing phases: start t, duration, start s, start speed, speed change; and kind
    # (MOVE, DWELL or TURN), direction (+1/-1: of the motion, or of the next one at rest),
    # the vehicle's heading at the start of a rest phase and the turn of a TURN phase
    _tt: np.ndarray = field(repr=False)
    _td: np.ndarray = field(repr=False)
    _ts: np.ndarray = field(repr=False)
    _tv: np.ndarray = field(repr=False)
    _tdv: np.ndarray = field(repr=False)
    _tkind: np.ndarray = field(repr=False)
    _tdir: np.ndarray = field(repr=False)
    _th0: np.ndarray = field(repr=False)
    _tdth: np.ndarray = field(repr=False)
    # the first and last geometry piece of each phase's leg (a cusp between legs must not
    # be crossed by rounding)
    _tp0: np.ndarray = field(repr=False)
    _tp1: np.ndarray = field(repr=False)
    _stops: tuple = field(repr=False)
    # the vehicle's heading at rest before t = 0 and after the end
    _start_heading: float = field(repr=False)
    _end_heading: float = field(repr=False)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_last_table", None)  # a sampled grid is not part of the route
        state.pop("_record", None)  # rebuilt on use
        return state

    def record(self) -> RouteRecord:
        """The route's tables as one record of arrays and floats, what the scalar path
        reads (built once).

        Returns
        -------
        RouteRecord
        """
        rec = self.__dict__.get("_record")
        if rec is None:

            def f(a):
                return np.ascontiguousarray(a, dtype=np.float64)

            def i(a):
                return np.ascontiguousarray(a, dtype=np.int64)

            (x0, y0), (x1, y1) = self.points[0], self.points[-1]
            rec = RouteRecord(
                ps=f(self._ps),
                pl=f(self._pl),
                px=f(self._px),
                py=f(self._py),
                pth=f(self._pth),
                pturn=f(self._pturn),
                tt=f(self._tt),
                td=f(self._td),
                ts=f(self._ts),
                tv=f(self._tv),
                tdv=f(self._tdv),
                tkind=i(self._tkind),
                tdir=f(self._tdir),
                th0=f(self._th0),
                tdth=f(self._tdth),
                tp0=i(self._tp0),
                tp1=i(self._tp1),
                length=self.length,
                end_time=self.end_time,
                x0=float(x0),
                y0=float(y0),
                x1=float(x1),
                y1=float(y1),
                start_heading=float(self._start_heading),
                end_heading=float(self._end_heading),
            )
            object.__setattr__(self, "_record", rec)
        return rec

    @property
    def length(self) -> float:
        """Arc length of the route, m."""
        return float(self._ps[-1] + self._pl[-1])

    @property
    def end_time(self) -> float:
        """When the reference comes to rest at the last waypoint, s."""
        return float(self._tt[-1] + self._td[-1])

    @property
    def end_pose(self) -> tuple[float, float, float]:
        """``(X, Y, heading)`` at rest at the end: the last waypoint and the vehicle's
        heading along the last segment (its direction, plus ``pi`` if it is driven
        backwards: the dock heading), m, m, rad."""
        x1, y1 = self.points[-1]
        return float(x1), float(y1), self._end_heading

    @property
    def stops(self) -> tuple[tuple[float, float, float, float, float], ...]:
        """The stops between the start and the end: ``(arrival, departure, X, Y,
        heading on arrival)`` for each waypoint where the route comes to rest (a dwell,
        a change of direction), s, s, m, m, rad."""
        return self._stops

    def describe(self) -> dict:
        """JSON-ready: name, waypoints, limits, dwells and directions, and the vehicle's
        heading at the start and the end time (computed, for reading)."""
        out = {
            "name": self.name,
            "waypoints": self.points.tolist(),
            "v_max": list(self.segment_v_max),
            "a_max": self.a_max,
            "j_max": self.j_max,
            "corner_tolerance": self.corner_tolerance,
        }
        if any(self.dwell):
            out["dwell"] = list(self.dwell)
        if any(d < 0 for d in self.direction):
            out["direction"] = [DIRECTIONS[d] for d in self.direction]
        if (
            any(self.dwell)
            or any(d < 0 for d in self.direction)
            or self.omega_max != DEFAULT_OMEGA_MAX
            or self.alpha_max != DEFAULT_ALPHA_MAX
        ):
            out["omega_max"], out["alpha_max"] = self.omega_max, self.alpha_max
        out["start_heading"], out["end_time"] = self._start_heading, self.end_time
        return out

    def derivatives(self, t: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``((X_d, ..., X_d''''), (Y_d, ..., Y_d''''))`` at time ``t`` (plain floats).

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        tuple of two tuples of 5 floats

        Raises
        ------
        WaypointError
            If ``t`` is not a finite number.
        """
        return _scalar_derivatives(self, self._time(t))

    def heading(self, t: float) -> tuple[float, float, float, float, float]:
        """The vehicle's heading along the route at ``t`` and its three rates, and the
        direction of travel (the path protocol's heading channel, docs/paths.md).

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        tuple of 5 floats
            ``(theta_p, theta_p', theta_p'', theta_p''', direction)``: rad, rad/s,
            rad/s^2, rad/s^3 and ``+1`` (forwards) or ``-1`` (backwards).

        Raises
        ------
        WaypointError
            If ``t`` is not a finite number.
        """
        return _scalar_heading(self, self._time(t))

    def _time(self, t) -> float:
        t = float(t)
        if not math.isfinite(t):
            raise WaypointError(f"{self.name}: the time must be finite, got {t:g}")
        return t

    def evaluate(self, t) -> np.ndarray:
        """All derivatives on a time grid.

        Parameters
        ----------
        t : array_like, shape (n,)
            Times, s.

        Returns
        -------
        ndarray, shape (2, 5, n)
            ``[axis (X, Y), derivative order, time]``.
        """
        table = self._table(self._grid(t))
        return table[: 2 * (ORDER + 1)].reshape(2, ORDER + 1, -1).copy()

    def evaluate_heading(self, t) -> np.ndarray:
        """:meth:`heading` on a time grid.

        Parameters
        ----------
        t : array_like, shape (n,)
            Times, s.

        Returns
        -------
        ndarray, shape (5, n)
        """
        return self._table(self._grid(t))[2 * (ORDER + 1) :].copy()

    def _table(self, t: np.ndarray) -> np.ndarray:
        """The derivatives and the heading channel at the times ``t``, shape ``(15, n)``,
        by the scalar path (one implementation; compiled, :func:`route_samples`). Where
        the route rests (before the start, in a dwell, after the end) the scalar path
        gives one value, filled at once; the last grid is kept (a Monte Carlo samples the
        same grid for every chunk)."""
        cached = self.__dict__.get("_last_table")
        if cached is not None and cached[0].shape == t.shape and np.array_equal(cached[0], t):
            return cached[1]
        width = 2 * (ORDER + 1)
        out = np.empty((width + 5, t.size))
        rest = np.zeros(t.size, dtype=bool)
        spans = [(-math.inf, 0.0), (self.end_time, math.inf)]
        spans += [
            (float(a), float(a + d))
            for a, d, k in zip(self._tt, self._td, self._tkind)
            if k == DWELL
        ]
        for lo, hi in spans:  # [lo, hi) as the scalar path reads it; t <= 0 rests too
            mask = (t >= lo) & (t < hi) if lo > -math.inf else (t <= hi)
            if np.any(mask):
                t0 = float(t[mask][0])
                xd, yd = _scalar_derivatives(self, t0)
                out[:, mask] = np.array([*xd, *yd, *_scalar_heading(self, t0)])[:, None]
                rest |= mask
        moving = np.flatnonzero(~rest)
        if moving.size:
            grid = np.ascontiguousarray(t, dtype=np.float64)
            _jit.compiled_twin(route_samples)(self.record(), grid, moving, out)
            out[width, moving] = [_wrap(a) for a in out[width, moving].tolist()]
        object.__setattr__(self, "_last_table", (t.copy(), out))
        return out

    def _grid(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ParameterError(f"{self.name}: evaluate needs times of shape (n,), got {t.shape}")
        return t


#: Kinds of timing phase: moving, at rest, turning on the spot at rest.
MOVE, DWELL, TURN = 0, 1, 2
#: Names of the directions of a segment (CSV column ``direction``, ``describe()``).
DIRECTIONS = {1: "forward", -1: "reverse"}
#: Default limits of a turn on the spot: yaw rate (rad/s) and yaw acceleration (rad/s^2).
DEFAULT_OMEGA_MAX = 1.0
DEFAULT_ALPHA_MAX = 1.0
#: Longest dwell at a waypoint, s.
MAX_DWELL = 1e6


class RouteRecord(NamedTuple):
    """A route's tables as plain arrays and floats: what the scalar path reads, in Python
    and compiled (:func:`route_derivatives`, :func:`route_heading`; one implementation).
    Built once per route (:meth:`WaypointPath.record`)."""

    ps: np.ndarray  # geometry pieces: start s, length, start x, y, heading, turn (m, rad)
    pl: np.ndarray
    px: np.ndarray
    py: np.ndarray
    pth: np.ndarray
    pturn: np.ndarray
    tt: np.ndarray  # timing phases: start t, duration, start s, speed, speed change
    td: np.ndarray
    ts: np.ndarray
    tv: np.ndarray
    tdv: np.ndarray
    tkind: np.ndarray  # MOVE, DWELL, TURN (int64)
    tdir: np.ndarray  # +1 / -1 (float)
    th0: np.ndarray
    tdth: np.ndarray
    tp0: np.ndarray  # first and last piece of each phase's leg (int64)
    tp1: np.ndarray
    length: float  # m
    end_time: float  # s
    x0: float  # first and last waypoint, m
    y0: float
    x1: float
    y1: float
    start_heading: float  # rad
    end_heading: float


# the polynomials as plain tuples, highest degree first (for the scalar path)
(
    _ROUTE_B,
    _ROUTE_DB,
    _ROUTE_DDB,
    _ROUTE_BI,
    _ROUTE_H,
    _ROUTE_DH,
    _ROUTE_HI,
    _ROUTE_DDH,
    _ROUTE_DDDH,
) = (
    tuple(float(c) for c in poly.coef[::-1])
    for poly in (_B, _DB, _DDB, _BI, _H, _DH, _HI, _DDH, _DDDH)
)
_ROUTE_NODES = tuple(zip(map(float, _GL_X), map(float, _GL_W)))
_ROUTE_DWELL, _ROUTE_TURN = DWELL, TURN  # (the twins' own names in their shared namespace)


@_jit.twin
def route_horner(coef, u: float) -> float:
    """The polynomial of coefficients ``coef`` (highest degree first) at ``u``."""
    acc = 0.0
    for c in coef:
        acc = acc * u + c
    return acc


@_jit.twin
def route_bisect(a, x: float, lo: int, hi: int) -> int:
    """:func:`bisect.bisect_right` of ``x`` in ``a[lo:hi]`` (sorted)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if x < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@_jit.twin
def route_timing(rec, t: float):
    """The phase at ``t`` (``0 < t < end_time``) and ``s(t)`` with four derivatives."""
    tt = rec.tt
    n = len(tt)
    j = min(max(route_bisect(tt, t, 0, n) - 1, 0), n - 1)
    D, v0, dv = float(rec.td[j]), float(rec.tv[j]), float(rec.tdv[j])
    u = min(max((t - float(tt[j])) / D, 0.0), 1.0)
    s = float(rec.ts[j]) + v0 * u * D + dv * D * route_horner(_ROUTE_HI, u)
    s1 = v0 + dv * route_horner(_ROUTE_H, u)
    s2 = dv * route_horner(_ROUTE_DH, u) / D
    s3 = dv * route_horner(_ROUTE_DDH, u) / (D * D)
    s4 = dv * route_horner(_ROUTE_DDDH, u) / (D * D * D)
    return j, u, min(max(s, 0.0), rec.length), s1, s2, s3, s4


@_jit.twin
def route_piece(rec, s: float, j: int):
    """The geometry piece at arc length ``s`` within the leg of phase ``j``: its index,
    the offset into it, and the tangent heading, curvature and its two derivatives."""
    ps = rec.ps
    lo, hi = int(rec.tp0[j]), int(rec.tp1[j])
    i = min(max(route_bisect(ps, s, lo, hi + 1) - 1, lo), hi)
    sig = min(max(s - float(ps[i]), 0.0), float(rec.pl[i]))
    L, th0, turn = float(rec.pl[i]), float(rec.pth[i]), float(rec.pturn[i])
    if turn == 0.0:
        return i, sig, th0, 0.0, 0.0, 0.0
    u = sig / L
    return (
        i,
        sig,
        th0 + turn * route_horner(_ROUTE_BI, u),
        turn / L * route_horner(_ROUTE_B, u),
        turn / (L * L) * route_horner(_ROUTE_DB, u),
        turn / (L * L * L) * route_horner(_ROUTE_DDB, u),
    )


@_jit.twin
def route_piece_position(rec, i: int, sig: float):
    """The position at ``sig`` into piece ``i`` (a blend: by quadrature of its heading)."""
    th0, turn = float(rec.pth[i]), float(rec.pturn[i])
    if turn == 0.0:
        return float(rec.px[i]) + sig * math.cos(th0), float(rec.py[i]) + sig * math.sin(th0)
    u = sig / float(rec.pl[i])
    cx = 0.0
    cy = 0.0
    for xg, wg in _ROUTE_NODES:
        a = th0 + turn * route_horner(_ROUTE_BI, u * xg)
        cx += wg * math.cos(a)
        cy += wg * math.sin(a)
    return float(rec.px[i]) + sig * cx, float(rec.py[i]) + sig * cy


@_jit.twin
def route_derivatives(rec, t: float):
    """:meth:`WaypointPath.derivatives` in plain floats, also behind
    :meth:`WaypointPath.evaluate` (compiled; one implementation: a single run and the
    batch engine see the same numbers).

    ``s(t)`` and its derivatives from the timing phase (zero in a rest phase); the
    geometry at ``s`` (heading, curvature and its two derivatives; the position by
    quadrature); then Faa di Bruno with
    ``p' = T, p'' = k N, p''' = k' N - k^2 T, p'''' = (k'' - k^3) N - 3 k k' T``:
    ``x' = p' s'``, ``x'' = p'' s'^2 + p' s''``,
    ``x''' = p''' s'^3 + 3 p'' s' s'' + p' s'''``,
    ``x'''' = p'''' s'^4 + 6 p''' s'^2 s'' + p'' (3 s''^2 + 4 s' s''') + p' s''''``.
    """
    if t <= 0.0:
        return (rec.x0, 0.0, 0.0, 0.0, 0.0), (rec.y0, 0.0, 0.0, 0.0, 0.0)
    if t >= rec.end_time:
        return (rec.x1, 0.0, 0.0, 0.0, 0.0), (rec.y1, 0.0, 0.0, 0.0, 0.0)
    j, _, s, s1, s2, s3, s4 = route_timing(rec, t)
    i, sig, th, k, dk, ddk = route_piece(rec, s, j)
    x, y = route_piece_position(rec, i, sig)
    tx = math.cos(th)
    ty = math.sin(th)
    p2x = k * -ty
    p3x = dk * -ty - k * k * tx
    p4x = (ddk - (k * k * k)) * -ty - 3.0 * k * dk * tx
    p2y = k * tx
    p3y = dk * tx - k * k * ty
    p4y = (ddk - (k * k * k)) * tx - 3.0 * k * dk * ty
    return (
        (
            x,
            tx * s1,
            p2x * (s1 * s1) + tx * s2,
            p3x * (s1 * s1 * s1) + 3.0 * p2x * s1 * s2 + tx * s3,
            p4x * (s1 * s1 * s1 * s1)
            + 6.0 * p3x * (s1 * s1) * s2
            + p2x * (3.0 * (s2 * s2) + 4.0 * s1 * s3)
            + tx * s4,
        ),
        (
            y,
            ty * s1,
            p2y * (s1 * s1) + ty * s2,
            p3y * (s1 * s1 * s1) + 3.0 * p2y * s1 * s2 + ty * s3,
            p4y * (s1 * s1 * s1 * s1)
            + 6.0 * p3y * (s1 * s1) * s2
            + p2y * (3.0 * (s2 * s2) + 4.0 * s1 * s3)
            + ty * s4,
        ),
    )


@_jit.twin
def route_heading(rec, t: float):
    """:meth:`WaypointPath.heading` in plain floats, the heading not yet wrapped (the
    wrap, :func:`_wrap`, is Python's ``math.remainder``, which numba lacks).

    Moving: the tangent's heading ``th`` (plus ``pi`` backwards) and its rates along the
    motion, ``th' = k s'``, ``th'' = k' s'^2 + k s''``, ``th''' = k'' s'^3 + 3 k' s' s''
    + k s'''``. At rest: the heading held (the last motion's, the first segment's before
    the start); turning on the spot: ``th0 + dth h(u)`` with ``u`` the phase's share.
    """
    if t <= 0.0:
        return rec.start_heading, 0.0, 0.0, 0.0, float(rec.tdir[0])
    if t >= rec.end_time:
        return rec.end_heading, 0.0, 0.0, 0.0, float(rec.tdir[len(rec.tdir) - 1])
    j, u, s, s1, s2, s3, _ = route_timing(rec, t)
    kind, direction = int(rec.tkind[j]), float(rec.tdir[j])
    if kind == _ROUTE_DWELL:
        return float(rec.th0[j]), 0.0, 0.0, 0.0, direction
    if kind == _ROUTE_TURN:
        D, dth = float(rec.td[j]), float(rec.tdth[j])
        return (
            float(rec.th0[j]) + dth * route_horner(_ROUTE_H, u),
            dth * route_horner(_ROUTE_DH, u) / D,
            dth * route_horner(_ROUTE_DDH, u) / (D * D),
            dth * route_horner(_ROUTE_DDDH, u) / (D * D * D),
            direction,
        )
    _, _, th, k, dk, ddk = route_piece(rec, s, j)
    if direction < 0.0:
        th += math.pi
    return (
        th,
        k * s1,
        dk * s1 * s1 + k * s2,
        ddk * (s1 * s1 * s1) + 3.0 * dk * s1 * s2 + k * s3,
        direction,
    )


@_jit.twin
def route_samples(rec, t, index, out) -> None:
    """:func:`route_derivatives` and :func:`route_heading` at the times ``t[index]`` into
    the columns ``index`` of ``out`` (15 rows: X and its 4 derivatives, Y and its, the
    heading unwrapped, its 3 rates and the direction)."""
    for n in range(len(index)):
        k = index[n]
        xd, yd = route_derivatives(rec, t[k])
        out[0, k], out[1, k], out[2, k], out[3, k], out[4, k] = xd
        out[5, k], out[6, k], out[7, k], out[8, k], out[9, k] = yd
        out[10, k], out[11, k], out[12, k], out[13, k], out[14, k] = route_heading(rec, t[k])


def _scalar_derivatives(path: WaypointPath, t: float):
    """:func:`route_derivatives` of ``path``."""
    return route_derivatives(path.record(), t)


def _scalar_heading(path: WaypointPath, t: float):
    """:func:`route_heading` of ``path``, the heading wrapped to ``(-pi, pi]``."""
    th, d1, d2, d3, direction = route_heading(path.record(), t)
    return _wrap(th), d1, d2, d3, direction


def _wrap(a: float) -> float:
    """``a`` wrapped to ``(-pi, pi]``."""
    r = math.remainder(a, 2.0 * math.pi)
    return math.pi if r == -math.pi else r


#: Admissible limits (the planner's numbers stay well inside floating point there).
LIMIT_RANGES = {
    "v_max": (1e-3, 100.0),
    "a_max": (1e-3, 1e3),
    "j_max": (1e-3, 1e4),
    "corner_tolerance": (1e-6, 1e3),
    "omega_max": (1e-3, 100.0),
    "alpha_max": (1e-3, 1e4),
}
#: Largest waypoint coordinate, m.
MAX_COORDINATE = 1e7


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise WaypointError(f"{name} must be a number, got {_short(value)}")
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise WaypointError(f"{name} must be positive and finite, got {value:g}")
    low, high = LIMIT_RANGES[name.split(" ")[0]]
    if not low <= value <= high:
        raise WaypointError(f"{name} must be in [{low:g}, {high:g}], got {value:g}")
    return value


def _dwells(dwell, n: int, where: str) -> np.ndarray:
    """Per-waypoint dwell times, checked (a number: every interior waypoint)."""
    if dwell is None:
        return np.zeros(n)
    if np.ndim(dwell) == 0:
        value = _dwell_value(dwell, "dwell")
        out = np.full(n, value)
        out[0] = out[-1] = 0.0
        return out
    values = list(dwell)
    if len(values) != n:
        raise WaypointError(f"{where}: dwell needs one value per waypoint ({n}), got {len(values)}")
    out = np.array([_dwell_value(v, f"dwell of waypoint {i + 1}") for i, v in enumerate(values)])
    if out[-1] != 0.0:
        raise WaypointError(
            f"{where}: dwell of the last waypoint must be 0 (the route ends "
            f"there at rest; the run's duration sets how long it holds), got "
            f"{out[-1]:g}"
        )
    return out


def _dwell_value(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise WaypointError(f"{name} must be a number of seconds, got {_short(value)}")
    value = float(value)
    if not (math.isfinite(value) and 0.0 <= value <= MAX_DWELL):
        raise WaypointError(f"{name} must be in [0, {MAX_DWELL:g}] s, got {value:g}")
    return value


def _directions(direction, m: int, where: str) -> np.ndarray:
    """Per-segment directions as +1/-1 (``"forward"``/``"reverse"``; one for all)."""

    def code(value, name):
        if isinstance(value, str) and value.strip().lower() in ("forward", "reverse"):
            return 1 if value.strip().lower() == "forward" else -1
        raise WaypointError(f"{name} must be 'forward' or 'reverse', got {_short(value)}")

    if isinstance(direction, str):
        return np.full(m, code(direction, "direction"), dtype=int)
    if isinstance(direction, (bytes, bytearray)) or not isinstance(direction, Sequence):
        raise WaypointError(
            f"direction must be 'forward', 'reverse' or one of them per "
            f"segment, got {_short(direction)}"
        )
    values = list(direction)
    if len(values) != m:
        raise WaypointError(
            f"{where}: direction needs one value per segment ({m}), got {len(values)}"
        )
    return np.array(
        [code(v, f"direction of segment {i + 1}") for i, v in enumerate(values)], dtype=int
    )


class _Plan:
    """The pieces and phases of a route being built (appended leg by leg)."""

    def __init__(self):
        self.tt, self.td, self.ts, self.tv, self.tdv = [], [], [], [], []
        self.kind, self.dir, self.th0, self.dth = [], [], [], []
        self.ps, self.pl, self.px, self.py, self.pth, self.pturn = [], [], [], [], [], []
        self.p0, self.p1 = [], []  # each phase's leg: its first and last piece
        self.stops = []
        self.t = self.s = 0.0
        self._leg = (0, 0)

    def leg(self):
        """Start a leg: the phases from here on (its stop before it included) belong to
        the pieces added until :meth:`close`."""
        self._leg = (len(self.tt), len(self.ps))

    def close(self):
        phases, pieces = self._leg
        for _ in range(phases, len(self.tt)):
            self.p0.append(pieces)
            self.p1.append(len(self.ps) - 1)

    def phase(self, duration, v0, v1, kind=MOVE, direction=1, th0=0.0, dth=0.0):
        if duration <= 0.0:
            return
        self.tt.append(self.t), self.td.append(duration), self.ts.append(self.s)
        self.tv.append(v0), self.tdv.append(v1 - v0), self.kind.append(kind)
        self.dir.append(direction), self.th0.append(th0), self.dth.append(dth)
        self.t += duration
        self.s += duration * 0.5 * (v0 + v1)

    def piece(self, length, x, y, heading, turn):
        self.ps.append(self.s), self.pl.append(length), self.px.append(x)
        self.py.append(y), self.pth.append(heading), self.pturn.append(turn)


def _plan_leg(
    plan: _Plan,
    pts,
    caps,
    lengths,
    seg,
    heading,
    first: int,
    direction: int,
    a_plan: float,
    j_plan: float,
    tol: float,
    where: str,
) -> None:
    """Plan one leg (from rest at ``pts[0]`` to rest at ``pts[-1]``, one direction, no
    stop inside): corner blends, speeds and their timing; ``first`` is the global index of
    its first waypoint (for messages)."""
    n = len(pts)
    m = n - 2
    turn = np.zeros(m)
    d_tan = np.zeros(m)
    L_blend = np.zeros(m)
    v_corner = np.zeros(m)
    for c in range(m):
        a = math.remainder(heading[c + 1] - heading[c], 2.0 * math.pi)
        if abs(a) < 1e-12:
            continue
        if math.degrees(abs(a)) > MAX_TURN_DEG:
            raise WaypointError(
                f"{where}: the corner at waypoint {first + c + 2} turns "
                f"{math.degrees(abs(a)):.1f} degrees, more than {MAX_TURN_DEG:g}: a symmetric "
                f"corner blend cannot round it (split the turn with a waypoint in between, "
                f"or stop there with a dwell to turn on the spot)"
            )
        d1, e1, k1, j1 = _blend_shape(a)
        room = _CORNER_SHARE * min(lengths[c], lengths[c + 1])
        L = min(tol / e1, room / d1)
        turn[c], L_blend[c], d_tan[c] = a, L, d1 * L
        v_corner[c] = min(
            caps[c], caps[c + 1], math.sqrt(a_plan * L / k1), (j_plan * L**2 / j1) ** (1.0 / 3.0)
        )
    for c in range(m):  # a straight (collinear) waypoint: no blend, the slower cap
        if turn[c] == 0.0:
            v_corner[c] = min(caps[c], caps[c + 1])

    # straights between corners, and the speeds at their ends
    start_cut = np.concatenate([[0.0], d_tan])
    end_cut = np.concatenate([d_tan, [0.0]])
    straight = lengths - start_cut - end_cut
    v_in = np.concatenate([[0.0], v_corner])
    v_out = np.concatenate([v_corner, [0.0]])
    for i in range(n - 1):  # forward: reachable from the speed before
        v_out[i] = min(v_out[i], _reach(v_in[i], v_out[i], straight[i], a_plan, j_plan))
        if i + 1 < n - 1:
            v_in[i + 1] = v_out[i]
    for i in range(n - 2, -1, -1):  # backward: able to slow down to the speed after
        v_in[i] = min(v_in[i], _reach(v_out[i], v_in[i], straight[i], a_plan, j_plan))
        if i > 0:
            v_out[i - 1] = v_in[i]
    v_corner = v_in[1:]

    def move(length, v0, v1):
        if length <= 0.0:
            return
        if v0 == v1:
            if v0 <= 0.0:
                raise WaypointError(f"{where}: cannot move {length:g} m at zero speed")
            plan.phase(length / v0, v0, v0, direction=direction)
        else:
            plan.phase(_transition_time(v0, v1, a_plan, j_plan), v0, v1, direction=direction)

    for i in range(n - 1):
        x0, y0 = pts[i] + start_cut[i] * seg[i] / lengths[i]
        plan.piece(straight[i], x0, y0, heading[i], 0.0)
        vc = _cruise(v_in[i], v_out[i], caps[i], straight[i], a_plan, j_plan)
        up = _transition_length(v_in[i], vc, a_plan, j_plan)
        down = _transition_length(vc, v_out[i], a_plan, j_plan)
        s_end = plan.s + straight[i]
        move(up, v_in[i], vc)
        move(max(straight[i] - up - down, 0.0), vc, vc)
        move(down, vc, v_out[i])
        plan.s = s_end  # rounding of the sums above: the geometry is the reference
        if i < m and turn[i] != 0.0:
            xc, yc = pts[i + 1] - d_tan[i] * seg[i] / lengths[i]
            plan.piece(L_blend[i], xc, yc, heading[i], turn[i])
            move(L_blend[i], v_corner[i], v_corner[i])


def from_waypoints(
    points,
    *,
    v_max=1.0,
    a_max: float = 0.5,
    j_max: float = 1.0,
    corner_tolerance: float = 0.1,
    dwell=None,
    direction="forward",
    omega_max: float = DEFAULT_OMEGA_MAX,
    alpha_max: float = DEFAULT_ALPHA_MAX,
    name: str = "waypoints",
    source: str | None = None,
) -> WaypointPath:
    """A route through ``points`` from rest to rest (see the module documentation).

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Waypoints ``(x, y)``, m; at least 2, at most :data:`MAX_WAYPOINTS`, no two
        consecutive ones equal.
    v_max : float or sequence of float, optional
        Speed limit, m/s: one for the route, or one per segment (``n - 1``). Default 1.
    a_max : float, optional
        Acceleration limit (tangential and centripetal), m/s^2. Default 0.5.
    j_max : float, optional
        Jerk limit, m/s^3. Default 1.
    corner_tolerance : float, optional
        Largest distance of the path from an interior waypoint where it does not stop, m.
        Default 0.1.
    dwell : float or sequence of float, optional
        Time at rest at a waypoint, s: one per waypoint (the last must be 0), or one for
        every interior waypoint. The route stops there (no corner blend), waits, turns on
        the spot to the next segment's heading if it differs, and departs. Default none.
    direction : str or sequence of str, optional
        ``"forward"`` or ``"reverse"``: for the route, or one per segment. A segment driven
        in reverse is followed with the vehicle facing away from its direction of travel;
        the route stops where the direction changes. Default ``"forward"``.
    omega_max, alpha_max : float, optional
        Yaw rate (rad/s) and yaw acceleration (rad/s^2) of a turn on the spot. Default 1.
    name : str, optional
        Name in reports and error messages.
    source : str, optional
        Where the points come from (a file name), for error messages.

    Returns
    -------
    WaypointPath

    Raises
    ------
    WaypointError
        Fewer than 2 or more than :data:`MAX_WAYPOINTS` points, a non-finite value, a
        repeated consecutive point, a turn sharper than :data:`MAX_TURN_DEG` where the
        route does not stop, a limit that is not positive and finite, a dwell that is
        negative or on the last waypoint, or a direction other than forward and reverse.
    """
    where = echo(source or name, quote=False)
    try:
        pts = np.array(points, dtype=float)
    except (TypeError, ValueError):
        raise WaypointError(f"{where}: waypoints must be pairs of numbers (x, y)") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise WaypointError(
            f"{where}: waypoints must be pairs of numbers (x, y), got shape {pts.shape}"
        )
    n = len(pts)
    if n < 2:
        raise WaypointError(f"{where}: a route needs at least 2 waypoints, got {n}")
    if n > MAX_WAYPOINTS:
        raise WaypointError(f"{where}: at most {MAX_WAYPOINTS} waypoints, got {n}")
    bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
    if bad.size:
        x, y = pts[bad[0]]
        raise WaypointError(f"{where}: waypoint {bad[0] + 1} is not finite: ({x:g}, {y:g})")
    far = np.flatnonzero((np.abs(pts) > MAX_COORDINATE).any(axis=1))
    if far.size:
        x, y = pts[far[0]]
        raise WaypointError(
            f"{where}: waypoint {far[0] + 1} is beyond {MAX_COORDINATE:g} m: ({x:g}, {y:g})"
        )
    a_max = _positive("a_max", a_max)
    j_max = _positive("j_max", j_max)
    a_plan, j_plan = a_max * (1.0 - _MARGIN), j_max * (1.0 - _MARGIN)
    tol = _positive("corner_tolerance", corner_tolerance)
    omega_max = _positive("omega_max", omega_max)
    alpha_max = _positive("alpha_max", alpha_max)
    if np.ndim(v_max) == 0:
        caps = np.full(n - 1, _positive("v_max", v_max))
    else:
        caps = np.array([_positive(f"v_max of segment {i + 1}", v) for i, v in enumerate(v_max)])
        if len(caps) != n - 1:
            raise WaypointError(
                f"{where}: v_max needs one value per segment ({n - 1}), got {len(caps)}"
            )
    dwells = _dwells(dwell, n, where)
    dirs = _directions(direction, n - 1, where)
    seg = np.diff(pts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    short = np.flatnonzero(lengths < _MIN_SEGMENT)
    if short.size:
        i = short[0]
        raise WaypointError(
            f"{where}: waypoint {i + 2} repeats waypoint {i + 1} ({pts[i, 0]:g}, {pts[i, 1]:g})"
        )
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    vehicle_heading = [_wrap(float(h) + (math.pi if d < 0 else 0.0)) for h, d in zip(heading, dirs)]

    # legs between the stops: where the route dwells or changes direction
    stops = (
        [0] + [w for w in range(1, n - 1) if dwells[w] > 0.0 or dirs[w - 1] != dirs[w]] + [n - 1]
    )
    plan = _Plan()
    for a, b in zip(stops, stops[1:]):
        plan.leg()
        if a == 0:
            plan.phase(dwells[0], 0.0, 0.0, DWELL, int(dirs[0]), vehicle_heading[0])
        else:  # the stop at waypoint a: dwell, then turn on the spot
            arrive, depart = vehicle_heading[a - 1], vehicle_heading[a]
            t_arrive = plan.t
            plan.phase(dwells[a], 0.0, 0.0, DWELL, int(dirs[a]), arrive)
            dth = math.remainder(depart - arrive, 2.0 * math.pi)
            if abs(dth) > 1e-12:
                plan.phase(
                    _transition_time(0.0, abs(dth), omega_max, alpha_max),
                    0.0,
                    0.0,
                    TURN,
                    int(dirs[a]),
                    arrive,
                    dth,
                )
            plan.stops.append(
                (float(t_arrive), float(plan.t), float(pts[a, 0]), float(pts[a, 1]), arrive)
            )
        _plan_leg(
            plan,
            pts[a : b + 1],
            caps[a:b],
            lengths[a:b],
            seg[a:b],
            heading[a:b],
            a,
            int(dirs[a]),
            a_plan,
            j_plan,
            tol,
            where,
        )
        plan.close()
    if not any(k == MOVE for k in plan.kind):
        raise WaypointError(f"{where}: the route has no length")
    arr = np.asarray
    keep = arr(plan.pl) > 0.0
    index = np.cumsum(keep) - 1  # a piece's index once the empty ones are dropped
    p0 = index[arr(plan.p0)] + ~keep[arr(plan.p0)]  # an empty first piece: the next one
    p1 = index[arr(plan.p1)]
    return WaypointPath(
        name=name,
        points=pts,
        v_max=float(np.max(caps)),
        a_max=a_max,
        j_max=j_max,
        corner_tolerance=tol,
        segment_v_max=tuple(map(float, caps)),
        dwell=tuple(map(float, dwells)),
        direction=tuple(int(d) for d in dirs),
        omega_max=omega_max,
        alpha_max=alpha_max,
        _ps=arr(plan.ps)[keep],
        _pl=arr(plan.pl)[keep],
        _px=arr(plan.px)[keep],
        _py=arr(plan.py)[keep],
        _pth=arr(plan.pth)[keep],
        _pturn=arr(plan.pturn)[keep],
        _tt=arr(plan.tt),
        _td=arr(plan.td),
        _ts=arr(plan.ts),
        _tv=arr(plan.tv),
        _tdv=arr(plan.tdv),
        _tkind=arr(plan.kind, dtype=int),
        _tdir=arr(plan.dir, dtype=int),
        _th0=arr(plan.th0),
        _tdth=arr(plan.dth),
        _tp0=p0,
        _tp1=p1,
        _stops=tuple(plan.stops),
        _start_heading=vehicle_heading[0],
        _end_heading=vehicle_heading[-1],
    )


def read_waypoints(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray | None]:
    """Waypoints from a CSV file (format in docs/paths.md).

    A header row names the columns: ``x`` and ``y`` (m), optional ``v_max`` (m/s, the
    limit of the segment that starts at that row; empty: none given, the last row's is
    not used), ``dwell`` (s at rest at that waypoint; empty: 0) and ``direction``
    (``forward`` or ``reverse``, of the segment that starts at that row; empty: forward).
    Blank lines and lines starting with ``#`` are skipped.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    points : ndarray, shape (n, 2)
    v_max : ndarray, shape (n - 1,), or None
        Per segment, NaN where the file gives none; None without a ``v_max`` column.
        (:func:`route_from_csv` also reads ``dwell`` and ``direction``.)

    Raises
    ------
    WaypointError
        One line naming the file, the line and the column: unreadable file, missing
        column, non-numeric or non-finite value, fewer than 2 or more than
        :data:`MAX_WAYPOINTS` rows.
    """
    table = _read_rows(os.fspath(path))
    return table.points, table.v_max


class _Table(NamedTuple):
    points: np.ndarray
    v_max: np.ndarray | None  # per segment, NaN: not given; None: no column
    dwell: np.ndarray  # per waypoint, s
    direction: list  # per segment, "forward" / "reverse"
    lines: tuple  # the file line of each waypoint


_COLUMNS = ("x", "y", "v_max", "dwell", "direction")


def _read_rows(name: str) -> _Table:
    """The columns of a waypoint file, checked, with the file line of each waypoint."""
    check_input_file(
        name, limit=MAX_CSV_BYTES, error=WaypointError, empty="waypoints: the file name is empty"
    )
    shown = echo(name, quote=False)  # in messages: escaped, cut
    try:
        handle = open(name, newline="", encoding="utf-8-sig")  # a BOM (Excel) is fine
    except OSError as exc:
        raise WaypointError(f"{shown}: cannot read ({exc.strerror or exc})") from None
    rows: list[tuple[float, float, int]] = []  # x, y, file line
    speeds, dwells, dirs = [], [], []
    with handle:
        reader = csv.reader(handle)
        header = None
        try:
            for record in reader:
                line = reader.line_num
                if not record or not "".join(record).strip() or record[0].lstrip().startswith("#"):
                    continue
                if header is None:
                    header = [h.strip().lower() for h in record]
                    for col in _COLUMNS:
                        if header.count(col) > 1:
                            raise WaypointError(
                                f"{shown}: line {line}: column {col!r} appears twice"
                            )
                    for col in ("x", "y"):
                        if col not in header:
                            hint = next(
                                (
                                    f"; the columns must be separated by commas, not {sep!r}"
                                    for sep in (";", "\t", "|")
                                    if len(header) == 1 and sep in header[0]
                                ),
                                "",
                            )
                            raise WaypointError(
                                f"{shown}: line {line}: missing column {col!r} "
                                f"(the header must name x and y{hint})"
                            )
                    unknown = [h for h in header if h and h not in _COLUMNS]
                    if unknown:
                        raise WaypointError(
                            f"{shown}: line {line}: unknown column "
                            f"{_short(unknown[0])}; the columns are "
                            f"{', '.join(_COLUMNS)}"
                        )
                    where = {col: header.index(col) if col in header else None for col in _COLUMNS}
                    continue
                if len(rows) >= MAX_WAYPOINTS:
                    raise WaypointError(f"{shown}: more than {MAX_WAYPOINTS} waypoints")
                if len(record) > len(header):
                    raise WaypointError(
                        f"{shown}: line {line}: {len(record)} fields, the header has {len(header)}"
                    )
                values = {}
                for col, j in where.items():
                    if j is None:
                        continue
                    text = record[j].strip() if j < len(record) else ""
                    values[col] = _cell(shown, line, col, text)
                rows.append((values["x"], values["y"], line))
                speeds.append(values.get("v_max", math.nan))
                dwells.append(values.get("dwell", 0.0))
                dirs.append(values.get("direction", "forward"))
        except csv.Error as exc:
            raise WaypointError(f"{shown}: line {reader.line_num}: {exc}") from None
        except UnicodeDecodeError:
            raise WaypointError(f"{shown}: not a UTF-8 text file") from None
    if header is None:
        raise WaypointError(f"{shown}: empty (a header x,y and at least 2 waypoints)")
    if len(rows) < 2:
        raise WaypointError(f"{shown}: a route needs at least 2 waypoints, got {len(rows)}")
    for (xa, ya, _), (xb, yb, line) in zip(rows, rows[1:]):
        if math.hypot(xb - xa, yb - ya) < _MIN_SEGMENT:
            raise WaypointError(
                f"{shown}: line {line}: repeats the waypoint before it ({xb:g}, {yb:g})"
            )
    if dwells[-1] != 0.0:
        raise WaypointError(
            f"{shown}: line {rows[-1][2]}, column dwell: the last waypoint "
            f"ends the route at rest (the run's duration sets how long it "
            f"holds), so its dwell must be 0 or empty, got {dwells[-1]:g}"
        )
    points = np.array([(x, y) for x, y, _ in rows])
    return _Table(
        points,
        np.array(speeds[:-1]) if where["v_max"] is not None else None,
        np.array(dwells),
        dirs[:-1],
        tuple(line for _, _, line in rows),
    )


def _cell(name: str, line: int, col: str, text: str):
    """One cell of a waypoint file, checked (empty optional cells: their default)."""
    if col == "direction":
        word = text.lower()
        if word in ("", "forward", "reverse"):
            return word or "forward"
        raise WaypointError(
            f"{name}: line {line}, column direction: must be forward or reverse, got {_short(text)}"
        )
    if col in ("v_max", "dwell") and text == "":
        return math.nan if col == "v_max" else 0.0
    try:
        if not text.isascii() or "_" in text:
            raise ValueError
        value = float(text)
    except ValueError:
        raise WaypointError(
            f"{name}: line {line}, column {col}: not a number: {_short(text)}"
        ) from None
    if col in ("x", "y"):
        if math.isfinite(value) and abs(value) > MAX_COORDINATE:
            raise WaypointError(
                f"{name}: line {line}, column {col}: beyond "
                f"{MAX_COORDINATE:g} m, got {_short(text)}"
            )
        if not math.isfinite(value):
            raise WaypointError(
                f"{name}: line {line}, column {col}: must be finite, got {_short(text)}"
            )
    elif col == "v_max":
        if not math.isfinite(value) or value <= 0.0:
            raise WaypointError(
                f"{name}: line {line}, column v_max: must be positive and "
                f"finite, got {_short(text)}"
            )
        low, high = LIMIT_RANGES["v_max"]
        if not low <= value <= high:
            raise WaypointError(
                f"{name}: line {line}, column v_max: must be in "
                f"[{low:g}, {high:g}], got {_short(text)}"
            )
    elif not (math.isfinite(value) and 0.0 <= value <= MAX_DWELL):
        raise WaypointError(
            f"{name}: line {line}, column dwell: must be in "
            f"[0, {MAX_DWELL:g}] s, got {_short(text)}"
        )
    return value


def route_from_csv(
    path: str | os.PathLike,
    *,
    v_max: float = 1.0,
    a_max: float = 0.5,
    j_max: float = 1.0,
    corner_tolerance: float = 0.1,
    omega_max: float = DEFAULT_OMEGA_MAX,
    alpha_max: float = DEFAULT_ALPHA_MAX,
) -> WaypointPath:
    """:func:`read_waypoints` (with the ``dwell`` and ``direction`` columns) then
    :func:`from_waypoints`; a segment without its own ``v_max`` in the file gets
    ``v_max``.

    Parameters
    ----------
    path : str or path-like
        The CSV file.
    v_max, a_max, j_max, corner_tolerance, omega_max, alpha_max : float, optional
        As for :func:`from_waypoints` (``v_max``: where the file gives none).

    Returns
    -------
    WaypointPath

    Raises
    ------
    WaypointError
        As :func:`read_waypoints` and :func:`from_waypoints`, naming the file.
    """
    table = _read_rows(os.fspath(path))
    cap = _positive("v_max", v_max)
    caps = cap if table.v_max is None else np.where(np.isnan(table.v_max), cap, table.v_max)
    name = os.path.splitext(os.path.basename(os.fspath(path)))[0] or "waypoints"
    lines = table.lines
    try:
        return from_waypoints(
            table.points,
            v_max=caps,
            a_max=a_max,
            j_max=j_max,
            corner_tolerance=corner_tolerance,
            dwell=table.dwell,
            direction=table.direction,
            omega_max=omega_max,
            alpha_max=alpha_max,
            name=name,
            source=os.fspath(path),
        )
    except WaypointError as exc:  # name the file's line of the corner that cannot be rounded
        found = re.match(r"^(.*?): (the corner at waypoint (\d+) .*)$", str(exc))
        if found is None or int(found.group(3)) > len(lines):
            raise
        raise WaypointError(
            f"{found.group(1)}: line {lines[int(found.group(3)) - 1]}: {found.group(2)}"
        ) from None


def make_route(name: str, **limits) -> WaypointPath:
    """A built-in route of :data:`ROUTES` (``l-turn``, ``lane-change``, ``warehouse-loop``,
    ``dock``).

    Parameters
    ----------
    name : str
        The route.
    **limits
        ``v_max``, ``a_max``, ``j_max``, ``corner_tolerance``, ``omega_max``, ``alpha_max``
        as for :func:`from_waypoints`.

    Returns
    -------
    WaypointPath

    Raises
    ------
    ParameterError
        For an unknown name.
    """
    if name not in ROUTES:
        raise ParameterError(f"unknown route {name!r}; choose from {', '.join(ROUTES)}")
    return from_waypoints(ROUTES[name][0], name=name, **ROUTE_OPTIONS.get(name, {}), **limits)
