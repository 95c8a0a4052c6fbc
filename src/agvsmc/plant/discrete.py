"""Exact zero-order-hold propagation of the plant (paper Eq 3-4, 33) over one sample.

The linear channels (Eq 33) are propagated by their matrix exponentials; the position
(Eq 3-4) by Gauss-Legendre quadrature of ``v cos(theta)``, ``v sin(theta)`` with ``v`` and
``theta`` evaluated exactly at the nodes. :class:`DiscretePlant` holds the coefficients
(plain tuples, so that :func:`plant_step` runs fast in Python and compiles unchanged; in
the batch engine ``nodes`` is an array), :func:`plant_coefficients` computes them (plain
loops, so that every vehicle of a batch is discretised inside the compiled kernel).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from .. import _jit
from ..errors import ParameterError
from .vehicle import State, VehicleParams, linear_model, model_coefficients

__all__ = [
    "DiscretePlant",
    "plant_step",
    "nodes_step",
    "small_turn",
    "motion_step",
    "distance_step",
    "nodes_distance",
    "plant_coefficients",
    "channel_matrices",
    "channel_inputs",
    "quadrature_nodes",
    "expm_small",
    "matrix2",
    "matrix3",
    "MAX_STIFFNESS",
]

#: Largest accepted ratio of the hold interval to the fastest time constant of the drive.
MAX_STIFFNESS = 1e8


class DiscretePlant(NamedTuple):
    """Exact zero-order-hold propagation of the plant over one sample period.

    Built by :meth:`from_params`.

    Attributes
    ----------
    dt : float
        Hold interval, s.
    phi_v : tuple, shape (2, 2)
        With ``gam_v``: ``[v, dv/dt]_{k+1} = phi_v [v, dv/dt]_k + gam_v u'_1``.
    gam_v : tuple, shape (2,)
        Input column of the speed channel.
    phi_a : tuple, shape (3, 3)
        With ``gam_a``: ``[theta, omega, domega/dt]_{k+1} = phi_a [...]_k + gam_a u'_2``.
    gam_a : tuple, shape (3,)
        Input column of the attitude channel.
    nodes : tuple of tuples, shape (n, 8)
        Per quadrature node ``tau_j``: ``(weight, cv0, cv1, gv, ca0, ca1, ca2, ga)``:
        ``v(tau_j) = cv0 v + cv1 dv/dt + gv u'_1``,
        ``theta(tau_j) = ca0 theta + ca1 omega + ca2 domega/dt + ga u'_2`` and the weight
        (s) of ``v cos(theta)`` in ``X_{k+1} - X_k``. (An array of that shape in the batch
        engine's estimator design; empty in the batch loop's records and in the SMC's
        ``DelayModel``, whose nodes are kept apart, :func:`nodes_step`: such a record
        propagates only through :func:`nodes_step` with those nodes.)
    """

    dt: float
    phi_v: tuple
    gam_v: tuple
    phi_a: tuple
    gam_a: tuple
    nodes: tuple | np.ndarray

    @classmethod
    def from_params(cls, p: VehicleParams, dt: float) -> "DiscretePlant":
        """Discretise the plant of ``p`` for the hold interval ``dt``.

        Parameters
        ----------
        p : VehicleParams
            The vehicle.
        dt : float
            Hold interval, s.

        Returns
        -------
        DiscretePlant

        Raises
        ------
        ParameterError
            If the drive is too stiff for ``dt`` (see :func:`quadrature_nodes`).
        """
        return _discretised(p, float(dt))

    def step(self, state, u_left: float, u_right: float) -> State:
        """Propagate ``state`` over ``dt`` with the voltages held.

        Parameters
        ----------
        state : sequence of 7 floats
            ``(X, Y, theta, v, dv/dt, omega, domega/dt)``.
        u_left, u_right : float
            The held voltages, V.

        Returns
        -------
        State
        """
        return plant_step(self, State(*state), u_left, u_right)


@functools.lru_cache(maxsize=64)
def _discretised(p: VehicleParams, dt: float) -> DiscretePlant:
    """:meth:`DiscretePlant.from_params`, remembered: the record is immutable, and the
    controller, the estimator and the simulator of a run all discretise the same vehicle."""
    taus, weights = quadrature_nodes(p, dt)
    phi_v, gam_v, phi_a, gam_a, nodes = plant_coefficients(
        model_coefficients(*p.physical), dt, taus, weights
    )
    return DiscretePlant(
        dt=dt,
        phi_v=matrix2(phi_v),
        gam_v=(float(gam_v[0]), float(gam_v[1])),
        phi_a=matrix3(phi_a),
        gam_a=(float(gam_a[0]), float(gam_a[1]), float(gam_a[2])),
        nodes=tuple(tuple(map(float, nd)) for nd in nodes),
    )


@_jit.twin
def matrix2(a):
    """A (2, 2) array as nested tuples of floats (what the scalar functions take).

    Parameters
    ----------
    a : ndarray, shape (2, 2)
        The matrix.

    Returns
    -------
    tuple of tuples
    """
    return ((float(a[0, 0]), float(a[0, 1])), (float(a[1, 0]), float(a[1, 1])))


@_jit.twin
def matrix3(a):
    """A (3, 3) array as nested tuples of floats.

    Parameters
    ----------
    a : ndarray, shape (3, 3)
        The matrix.

    Returns
    -------
    tuple of tuples
    """
    return (
        (float(a[0, 0]), float(a[0, 1]), float(a[0, 2])),
        (float(a[1, 0]), float(a[1, 1]), float(a[1, 2])),
        (float(a[2, 0]), float(a[2, 1]), float(a[2, 2])),
    )


@_jit.twin
def plant_step(plant, x, u_left: float, u_right: float):
    """One exact zero-order-hold step of the plant.

    Parameters
    ----------
    plant : DiscretePlant
        The coefficients (``nodes`` a tuple of tuples or an array).
    x : State
        The state at the start of the hold.
    u_left, u_right : float
        The voltages held over ``plant.dt``, V.

    Returns
    -------
    State
        The state after ``plant.dt``.
    """
    return nodes_step(plant, plant.nodes, 0, len(plant.nodes), x, u_left, u_right)


@_jit.inlined_twin
def nodes_step(plant, nodes, first: int, count: int, x, u_left: float, u_right: float):
    """:func:`plant_step` with the position quadrature's nodes given apart: rows ``first``
    to ``first + count`` of ``nodes`` (the layout of :attr:`DiscretePlant.nodes`), the
    linear channels from ``plant`` (whose own ``nodes`` are not read). A compiled caller
    that keeps several discretisations' nodes in one array passes no record holding an
    array from sample to sample (numba counts the references to an array in a record each
    time the record is read: atomic operations that cost more than the step).

    Parameters
    ----------
    plant : DiscretePlant
        The coefficients of the linear channels.
    nodes : array or tuple of tuples, shape (m, 8)
        Quadrature nodes, rows as :attr:`DiscretePlant.nodes`.
    first, count : int
        The rows of this hold.
    x : State
        The state at the start of the hold.
    u_left, u_right : float
        The voltages held over ``plant.dt``, V.

    Returns
    -------
    State
        The state after ``plant.dt``.
    """
    X, Y, theta, v, dv, w, dw = x  # State, in its field order
    u1 = u_left + u_right
    u2 = u_right - u_left
    c0 = math.cos(theta)
    s0 = math.sin(theta)
    for j in range(first, first + count):
        nd = nodes[j]
        vj = nd[1] * v + nd[2] * dv + nd[3] * u1
        # heading at the node relative to the start of the hold (the heading is a pure
        # integrator: nd[4] = 1), then cos/sin by angle addition; within a millisecond the
        # increment is tiny and its 7th-order series is exact to rounding
        d = (nd[4] - 1.0) * theta + nd[5] * w + nd[6] * dw + nd[7] * u2
        cd, sd = small_turn(d)
        X += nd[0] * vj * (c0 * cd - s0 * sd)
        Y += nd[0] * vj * (s0 * cd + c0 * sd)
    v_new, dv_new, th_new, w_new, dw_new = motion_step(plant, x, u_left, u_right)
    return State(X, Y, th_new, v_new, dv_new, w_new, dw_new)


@_jit.inlined_twin
def small_turn(d: float):
    """``(cos d, sin d)`` of a heading increment: within 0.01 rad by their 7th-order
    series, exact to rounding there and cheaper than the library's; beyond, by ``math``.

    Parameters
    ----------
    d : float
        The increment, rad.

    Returns
    -------
    cos, sin : float
    """
    if abs(d) < 1e-2:
        d2 = d * d
        return (
            1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 / 720.0)),
            d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0))),
        )
    return math.cos(d), math.sin(d)


@_jit.twin
def motion_step(plant, x, u_left: float, u_right: float):
    """The linear channels of :func:`plant_step` alone (Eq 33 over one hold): the speed,
    heading and yaw rate after ``plant.dt``, without the position's quadrature.

    Parameters
    ----------
    plant : DiscretePlant
    x : State
        The state at the start of the hold.
    u_left, u_right : float
        The voltages held over ``plant.dt``, V.

    Returns
    -------
    v, dv_dt, theta, omega, domega_dt : float
        After ``plant.dt`` (SI).
    """
    phi_v, gam_v, phi_a, gam_a = plant.phi_v, plant.gam_v, plant.phi_a, plant.gam_a
    u1 = u_left + u_right
    u2 = u_right - u_left
    v, dv, theta, w, dw = x.v, x.dv_dt, x.theta, x.omega, x.domega_dt
    return (
        phi_v[0][0] * v + phi_v[0][1] * dv + gam_v[0] * u1,
        phi_v[1][0] * v + phi_v[1][1] * dv + gam_v[1] * u1,
        phi_a[0][0] * theta + phi_a[0][1] * w + phi_a[0][2] * dw + gam_a[0] * u2,
        phi_a[1][0] * theta + phi_a[1][1] * w + phi_a[1][2] * dw + gam_a[1] * u2,
        phi_a[2][0] * theta + phi_a[2][1] * w + phi_a[2][2] * dw + gam_a[2] * u2,
    )


@_jit.twin
def distance_step(plant, x, u_left: float, u_right: float) -> float:
    """The distance travelled over one hold, ``integral v dt`` (m), by the position
    quadrature of :func:`plant_step` (what the wheel encoders count).

    Parameters
    ----------
    plant : DiscretePlant
    x : State
        The state at the start of the hold.
    u_left, u_right : float
        The voltages held, V.

    Returns
    -------
    float
    """
    return nodes_distance(plant.nodes, 0, len(plant.nodes), x, u_left, u_right)


@_jit.twin
def nodes_distance(nodes, first: int, count: int, x, u_left: float, u_right: float) -> float:
    """:func:`distance_step` over rows ``first`` to ``first + count`` of ``nodes`` (as
    :func:`nodes_step`).

    Parameters
    ----------
    nodes : array or tuple of tuples, shape (m, 8)
        Quadrature nodes, rows as :attr:`DiscretePlant.nodes`.
    first, count : int
        The rows of this hold.
    x : State
        The state at the start of the hold.
    u_left, u_right : float
        The voltages held, V.

    Returns
    -------
    float
    """
    u1 = u_left + u_right
    out = 0.0
    for j in range(first, first + count):
        nd = nodes[j]
        out += nd[0] * (nd[1] * x.v + nd[2] * x.dv_dt + nd[3] * u1)
    return out


@_jit.twin
def _matmul_into(a, b, out):
    """``out = a @ b`` for small square matrices (plain loops, no allocation)."""
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for q in range(n):
                acc += a[i, q] * b[q, j]
            out[i, j] = acc


@_jit.twin
def expm_small(a):
    """Matrix exponential of a small square matrix (scaling and squaring, Taylor order 18).

    Plain loops on three work arrays, so that it compiles with numba and runs per vehicle
    in the batch kernel without allocating in the loop.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        The matrix.

    Returns
    -------
    ndarray, shape (n, n)
    """
    n = a.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(a[i, j])
        norm = max(norm, col)
    squarings = 0
    if norm > 0.5:
        squarings = int(math.ceil(math.log2(norm / 0.5)))
    x = a * (0.5**squarings)
    result = np.eye(n)
    term = np.eye(n)
    work = np.empty((n, n))
    for k in range(1, 19):
        _matmul_into(term, x, work)
        for i in range(n):
            for j in range(n):
                term[i, j] = work[i, j] / k
                result[i, j] = result[i, j] + term[i, j]
    for _ in range(squarings):
        _matmul_into(result, result, work)
        for i in range(n):
            for j in range(n):
                result[i, j] = work[i, j]
    return result


@_jit.twin
def _zoh_channel(A, g, tau):
    """``(e^{A tau}, integral_0^tau e^{A s} ds [0, .., 0, g])`` for one channel."""
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    for i in range(n):
        for j in range(n):
            aug[i, j] = A[i, j] * tau
    aug[n - 1, n] = g * tau
    e = expm_small(aug)
    return e[:n, :n].copy(), e[:n, n].copy()


@_jit.twin
def channel_matrices(coef):
    """The state matrices of the speed channel, ``(v, dv/dt)``, and of the attitude
    channel, ``(theta, omega, domega/dt)``, of the plant with model coefficients ``coef``
    (:func:`~agvsmc.plant.vehicle.model_coefficients`): ``d2v/dt2 = -a_v v - b dv/dt + g_v
    u'_1`` and ``d3theta/dt3 = -a_a omega - b domega/dt + g_a u'_2``.

    Parameters
    ----------
    coef : sequence of 5 floats
        ``(a_v, b, g_v, a_a, g_a)``.

    Returns
    -------
    Av (2, 2), Aa (3, 3) : ndarray
    """
    a_v, b, a_a = coef[0], coef[1], coef[3]
    Av = np.zeros((2, 2))
    Av[0, 1] = 1.0
    Av[1, 0] = -a_v
    Av[1, 1] = -b
    Aa = np.zeros((3, 3))
    Aa[0, 1] = 1.0
    Aa[1, 2] = 1.0
    Aa[2, 1] = -a_a
    Aa[2, 2] = -b
    return Av, Aa


@_jit.twin
def channel_inputs(coef, dt):
    """The exact ZOH input vectors of the two channels for the hold ``dt``: the
    ``gam_v``, ``gam_a`` of :class:`DiscretePlant` (without its quadrature nodes).

    Parameters
    ----------
    coef : sequence of 5 floats
        ``(a_v, b, g_v, a_a, g_a)`` (:func:`~agvsmc.plant.vehicle.model_coefficients`).
    dt : float
        Hold interval, s.

    Returns
    -------
    gam_v (2,), gam_a (3,) : ndarray
    """
    Av, Aa = channel_matrices(coef)
    return _zoh_channel(Av, coef[2], dt)[1], _zoh_channel(Aa, coef[4], dt)[1]


@_jit.twin
def plant_coefficients(coef, dt, node_tau, node_weight):
    """Exact ZOH coefficients of the plant with model coefficients ``coef``
    (:func:`~agvsmc.plant.vehicle.model_coefficients`) for the hold ``dt`` and the
    quadrature nodes ``node_tau`` (s, within ``[0, dt]``) with weights ``node_weight`` (s).

    Parameters
    ----------
    coef : sequence of 5 floats
        ``(a_v, b, g_v, a_a, g_a)``.
    dt : float
        Hold interval, s.
    node_tau, node_weight : ndarray
        Quadrature nodes (:func:`quadrature_nodes`).

    Returns
    -------
    phi_v (2, 2), gam_v (2,), phi_a (3, 3), gam_a (3,), nodes (len(node_tau), 8) : ndarray
        As the attributes of :class:`DiscretePlant`.
    """
    g_v, g_a = coef[2], coef[4]
    Av, Aa = channel_matrices(coef)
    phi_v, gam_v = _zoh_channel(Av, g_v, dt)
    phi_a, gam_a = _zoh_channel(Aa, g_a, dt)
    nodes = np.zeros((len(node_tau), 8))
    for j in range(len(node_tau)):
        pv, gv = _zoh_channel(Av, g_v, node_tau[j])
        pa, ga = _zoh_channel(Aa, g_a, node_tau[j])
        nodes[j, 0] = node_weight[j]
        nodes[j, 1] = pv[0, 0]
        nodes[j, 2] = pv[0, 1]
        nodes[j, 3] = gv[0]
        nodes[j, 4] = pa[0, 0]
        nodes[j, 5] = pa[0, 1]
        nodes[j, 6] = pa[0, 2]
        nodes[j, 7] = ga[0]
    return phi_v, gam_v, phi_a, gam_a, nodes


# Position quadrature: 4 Gauss-Legendre nodes per sub-interval. The sub-intervals grade
# geometrically away from the start of the hold interval, where the fast (electrical)
# mode's transient lives: the first is half the fastest time constant, each next one
# twice the previous, none longer than _MAX_SUBSTEP. That keeps the error near 1e-13 m
# per step (tested against solve_ivp at rtol 1e-11) with O(log(dt / tau)) nodes.
_GL_NODES = 4
_FIRST_SUBSTEP_TAU = 1.0
_MAX_SUBSTEP = 2e-3


def _substeps(dt: float, tau_fast: float) -> list[tuple[float, float]]:
    """Graded sub-intervals ``(start, length)`` covering ``[0, dt]``."""
    out, start, h = [], 0.0, _FIRST_SUBSTEP_TAU * tau_fast
    while start < dt:
        length = min(h, _MAX_SUBSTEP, dt - start)
        if dt - start - length < 1e-3 * length:  # do not leave a sliver
            length = dt - start
        out.append((start, length))
        start += length
        h *= 2.0
    return out


def fastest_time_constant(p: VehicleParams) -> float:
    """``1 / max |eigenvalue|`` of the drive's linear model (Eq 33), s."""
    A, _ = linear_model(p)
    return 1.0 / float(np.max(np.abs(np.linalg.eigvals(A))))


def quadrature_nodes(p: VehicleParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Node times (s) and weights (s) of the position quadrature over one hold ``dt``,
    graded on the fastest time constant of ``p``.

    Parameters
    ----------
    p : VehicleParams
        The vehicle.
    dt : float
        Hold interval, s.

    Returns
    -------
    node_tau, node_weight : ndarray

    Raises
    ------
    ParameterError
        If ``dt`` is more than :data:`MAX_STIFFNESS` times the fastest time constant:
        the exact discretisation would not be accurate.
    """
    tau_fast = fastest_time_constant(p)
    if dt > MAX_STIFFNESS * tau_fast:
        raise ParameterError(
            f"vehicle: the fastest mode of the drive (time constant {tau_fast:g} s) is too "
            f"fast for the sample period {dt:g} s (ratio above {MAX_STIFFNESS:g})"
        )
    x, w = np.polynomial.legendre.leggauss(_GL_NODES)
    taus, weights = [], []
    for start, h in _substeps(dt, tau_fast):
        taus += [start + 0.5 * h * (xj + 1.0) for xj in x]
        weights += [0.5 * h * wj for wj in w]
    return np.array(taus), np.array(weights)
