"""The differential-drive AGV with DC motors (paper Eq 3-4, 17-33).

State vector, everywhere in agvsmc: ``(X, Y, theta, v, dv/dt, omega, domega/dt)``
in m, m, rad, m/s, m/s^2, rad/s, rad/s^2. Inputs: armature voltages
``(u_L, u_R)`` in V. The dynamic part (Eq 33) is linear and splits into a speed
channel ``[v, dv/dt]`` driven by ``u'_1 = u_L + u_R`` and an attitude channel
``[theta, omega, domega/dt]`` driven by ``u'_2 = u_R - u_L``; only the position
``(X, Y)`` (Eq 3-4) is nonlinear.

:class:`DiscretePlant` propagates the plant exactly over a zero-order-hold
interval: the linear channels by their matrix exponentials, the position by
Gauss-Legendre quadrature of ``v cos(theta)``, ``v sin(theta)`` with ``v`` and
``theta`` evaluated exactly at the nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .validation import POSITIVE, Validated, param

__all__ = ["VehicleParams", "PHYSICAL", "speed_inertia", "attitude_inertia",
           "model_coefficients", "linear_model", "state_derivative", "DiscretePlant",
           "expm_small", "plant_coefficients", "quadrature_nodes",
           "zoh_step", "zoh_advance", "STATE_NAMES"]

STATE_NAMES = ("X", "Y", "theta", "v", "dv_dt", "omega", "domega_dt")


@dataclass(frozen=True, kw_only=True)
class VehicleParams(Validated):
    """Physical parameters of the AGV (Sec IV-B) and its motors.

    The body and wheel values are the paper's. The paper gives no motor constants
    or voltage limit; the defaults are ours (DIGEST.md section 4): an electrical
    time constant ``k_T / k_R = 1 ms``, and 5 V per wheel for 1 m/s.

    The motor model is ``u = k_T dT/dt + k_R T + k_e omega_wheel`` (Eq 25-26); for
    an armature ``u = L di/dt + R i + K_e omega``, ``T = K_t i``:
    ``k_T = L/K_t``, ``k_R = R/K_t``, ``k_e = K_e``.
    """

    label = "vehicle"

    r: float = param(0.1, POSITIVE, "wheel radius, m")
    l: float = param(0.8, POSITIVE, "track: distance between the driven wheels, m")
    J: float = param(0.005, POSITIVE, "wheel moment of inertia, kg m^2")
    M: float = param(20.0, POSITIVE, "body mass, kg")
    m: float = param(1.0, POSITIVE, "wheel mass, kg")
    J_z: float = param(6.4, POSITIVE, "body yaw moment of inertia, kg m^2")
    k_T: float = param(0.002, POSITIVE, "motor constant k_T = L/K_t, V s/(N m)")
    k_R: float = param(2.0, POSITIVE, "motor constant k_R = R/K_t, V/(N m)")
    k_e: float = param(0.5, POSITIVE, "back-EMF constant, V s/rad")
    u_max: float = param(24.0, POSITIVE, "supply limit on each armature voltage, V")

    @property
    def S_v(self) -> float:
        """``S_v = 2 J/r + 2 m r + r M`` (kg m): derived sign, see docs/paper-notes.md."""
        return speed_inertia(self.r, self.J, self.M, self.m)

    @property
    def S_theta(self) -> float:
        """``S_theta = J l/r + r m l + 2 r J_z / l`` (kg m^2): derived sign."""
        return attitude_inertia(self.r, self.l, self.J, self.m, self.J_z)

    @property
    def physical(self) -> tuple[float, ...]:
        """``(r, l, J, M, m, J_z, k_T, k_R, k_e)``: the arguments of :func:`model_coefficients`."""
        return (self.r, self.l, self.J, self.M, self.m, self.J_z, self.k_T, self.k_R, self.k_e)

    @property
    def electrical_time_constant(self) -> float:
        """``k_T / k_R``, s."""
        return self.k_T / self.k_R


#: Names of :attr:`VehicleParams.physical`, in order.
PHYSICAL = ("r", "l", "J", "M", "m", "J_z", "k_T", "k_R", "k_e")


def speed_inertia(r: float, J: float, M: float, m: float) -> float:
    """``S_v = 2 J/r + 2 m r + r M`` (Eq 29 with the derived sign), kg m."""
    return 2.0 * J / r + 2.0 * m * r + r * M


def attitude_inertia(r: float, l: float, J: float, m: float, J_z: float) -> float:
    """``S_theta = J l/r + r m l + 2 r J_z / l`` (Eq 30 with the derived sign), kg m^2."""
    return J * l / r + r * m * l + 2.0 * r * J_z / l


def model_coefficients(r, l, J, M, m, J_z, k_T, k_R, k_e) -> tuple[float, ...]:
    """Coefficients of Eq 31-32: ``(a_v, b, g_v, a_a, g_a)`` with

    ``d2v/dt2 = -a_v v - b dv/dt + g_v u'_1`` and
    ``d3theta/dt3 = -a_a omega - b domega/dt + g_a u'_2``.
    """
    S_v = speed_inertia(r, J, M, m)
    S_th = attitude_inertia(r, l, J, m, J_z)
    return (2.0 * k_e / (r * k_T * S_v), k_R / k_T, 1.0 / (k_T * S_v),
            k_e * l / (r * k_T * S_th), 1.0 / (k_T * S_th))


def linear_model(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Eq 33 (with the derived signs of ``S_v``, ``S_theta``) as matrices.

    ``d/dt [v, dv/dt, theta, omega, domega/dt] = A [...] + B [u_L, u_R]``.

    Returns
    -------
    A : ndarray, shape (5, 5)
    B : ndarray, shape (5, 2)
    """
    a_v, b, g_v, a_a, g_a = model_coefficients(*p.physical)
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 0] = -a_v
    A[1, 1] = -b
    A[2, 3] = 1.0
    A[3, 4] = 1.0
    A[4, 3] = -a_a
    A[4, 4] = -b
    B = np.zeros((5, 2))
    B[1, :] = g_v
    B[4, 0] = -g_a
    B[4, 1] = g_a
    return A, B


def _matmul(a, b):
    n, k, m = a.shape[0], a.shape[1], b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for q in range(k):
                acc += a[i, q] * b[q, j]
            out[i, j] = acc
    return out


def expm_small(a):
    """Matrix exponential of a small square matrix (scaling and squaring, Taylor order 18).

    Plain loops, so that it compiles with numba and runs per vehicle in the batch kernel.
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
    x = a * (0.5 ** squarings)
    result = np.eye(n)
    term = np.eye(n)
    for k in range(1, 19):
        term = _matmul(term, x) / k
        result = result + term
    for _ in range(squarings):
        result = _matmul(result, result)
    return result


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


def plant_coefficients(coef, dt, node_tau, node_weight):
    """Exact ZOH coefficients of the plant with model coefficients ``coef``
    (:func:`model_coefficients`) for the hold ``dt`` and the quadrature nodes
    ``node_tau`` (s, within ``[0, dt]``) with weights ``node_weight`` (s).

    Returns
    -------
    phi_v (2, 2), gam_v (2,), phi_a (3, 3), gam_a (3,), nodes (len(node_tau), 8) : ndarray
        As the attributes of :class:`DiscretePlant`.
    """
    a_v, b, g_v, a_a, g_a = coef[0], coef[1], coef[2], coef[3], coef[4]
    Av = np.zeros((2, 2))
    Av[0, 1] = 1.0
    Av[1, 0] = -a_v
    Av[1, 1] = -b
    Aa = np.zeros((3, 3))
    Aa[0, 1] = 1.0
    Aa[1, 2] = 1.0
    Aa[2, 1] = -a_a
    Aa[2, 2] = -b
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


def quadrature_nodes(p: VehicleParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Node times (s) and weights (s) of the position quadrature over one hold ``dt``,
    graded on the fastest time constant of ``p`` (see :data:`_GL_NODES`)."""
    A, _ = linear_model(p)
    tau_fast = 1.0 / float(np.max(np.abs(np.linalg.eigvals(A))))
    x, w = np.polynomial.legendre.leggauss(_GL_NODES)
    taus, weights = [], []
    for start, h in _substeps(dt, tau_fast):
        taus += [start + 0.5 * h * (xj + 1.0) for xj in x]
        weights += [0.5 * h * wj for wj in w]
    return np.array(taus), np.array(weights)


def state_derivative(p: VehicleParams, state, u_left: float, u_right: float) -> np.ndarray:
    """The full plant: Eq 3-4 and Eq 33.

    Parameters
    ----------
    p : VehicleParams
    state : array_like, shape (7,)
        ``(X, Y, theta, v, dv/dt, omega, domega/dt)``.
    u_left, u_right : float
        Armature voltages, V (taken as given: no saturation here).

    Returns
    -------
    ndarray, shape (7,)
        d(state)/dt.
    """
    X, Y, theta, v, dv, w, dw = state
    A, B = linear_model(p)
    lin = A @ np.array([v, dv, theta, w, dw]) + B @ np.array([u_left, u_right])
    return np.array([v * math.cos(theta), v * math.sin(theta), lin[2], lin[0], lin[1],
                     lin[3], lin[4]])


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


@dataclass(frozen=True)
class DiscretePlant:
    """Exact zero-order-hold propagation of the plant over one sample period.

    Built by :meth:`from_params`. All coefficients are plain tuples of floats so
    that :func:`zoh_step` runs fast in pure Python and compiles unchanged.

    Attributes
    ----------
    dt : float
        Hold interval, s.
    phi_v : tuple, shape (2, 2); gam_v : tuple, shape (2,)
        ``[v, dv/dt]_{k+1} = phi_v [v, dv/dt]_k + gam_v u'_1``.
    phi_a : tuple, shape (3, 3); gam_a : tuple, shape (3,)
        ``[theta, omega, domega/dt]_{k+1} = phi_a [...]_k + gam_a u'_2``.
    nodes : tuple of tuples, shape (n, 7)
        Per quadrature node ``tau_j``: ``(weight, cv0, cv1, gv, ca0, ca1, ca2, ga)`` --
        ``v(tau_j) = cv0 v + cv1 dv/dt + gv u'_1``,
        ``theta(tau_j) = ca0 theta + ca1 omega + ca2 domega/dt + ga u'_2`` and the
        weight (s) of ``v cos(theta)`` in ``X_{k+1} - X_k``.
    """

    dt: float
    phi_v: tuple
    gam_v: tuple
    phi_a: tuple
    gam_a: tuple
    nodes: tuple

    @classmethod
    def from_params(cls, p: VehicleParams, dt: float) -> "DiscretePlant":
        """Discretise the plant of ``p`` for the hold interval ``dt`` (s)."""
        taus, weights = quadrature_nodes(p, dt)
        phi_v, gam_v, phi_a, gam_a, nodes = plant_coefficients(
            model_coefficients(*p.physical), float(dt), taus, weights)
        as_tuple = lambda a: tuple(map(float, a)) if a.ndim == 1 else tuple(  # noqa: E731
            tuple(map(float, row)) for row in a)
        return cls(dt=float(dt), phi_v=as_tuple(phi_v), gam_v=as_tuple(gam_v),
                   phi_a=as_tuple(phi_a), gam_a=as_tuple(gam_a),
                   nodes=tuple(tuple(map(float, nd)) for nd in nodes))

    def step(self, state, u_left: float, u_right: float) -> tuple[float, ...]:
        """Propagate ``state`` (7 floats) over ``dt`` with the voltages held."""
        return zoh_step(self, *state, u_left, u_right)


def zoh_step(plant: DiscretePlant, X: float, Y: float, theta: float, v: float, dv: float,
             w: float, dw: float, u_left: float, u_right: float) -> tuple[float, ...]:
    """One exact zero-order-hold step of the plant (see :class:`DiscretePlant`).

    Returns
    -------
    tuple of 7 floats
        The state after ``plant.dt``.
    """
    return zoh_advance(plant.phi_v, plant.gam_v, plant.phi_a, plant.gam_a, plant.nodes,
                       X, Y, theta, v, dv, w, dw, u_left, u_right)


def zoh_advance(phi_v, gam_v, phi_a, gam_a, nodes, X: float, Y: float, theta: float,
                v: float, dv: float, w: float, dw: float, u_left: float,
                u_right: float) -> tuple[float, ...]:
    """:func:`zoh_step` on the bare coefficients (tuples, or arrays in a compiled kernel)."""
    u1 = u_left + u_right
    u2 = u_right - u_left
    c0 = math.cos(theta)
    s0 = math.sin(theta)
    for j in range(len(nodes)):
        nd = nodes[j]
        vj = nd[1] * v + nd[2] * dv + nd[3] * u1
        # heading at the node relative to the start of the hold (the heading is a pure
        # integrator: nd[4] = 1), then cos/sin by angle addition; within a millisecond the
        # increment is tiny and its 7th-order series is exact to rounding
        d = (nd[4] - 1.0) * theta + nd[5] * w + nd[6] * dw + nd[7] * u2
        if abs(d) < 1e-2:
            d2 = d * d
            cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 / 720.0))
            sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0)))
        else:
            cd = math.cos(d)
            sd = math.sin(d)
        X += nd[0] * vj * (c0 * cd - s0 * sd)
        Y += nd[0] * vj * (s0 * cd + c0 * sd)
    v_new = phi_v[0][0] * v + phi_v[0][1] * dv + gam_v[0] * u1
    dv_new = phi_v[1][0] * v + phi_v[1][1] * dv + gam_v[1] * u1
    th_new = phi_a[0][0] * theta + phi_a[0][1] * w + phi_a[0][2] * dw + gam_a[0] * u2
    w_new = phi_a[1][0] * theta + phi_a[1][1] * w + phi_a[1][2] * dw + gam_a[1] * u2
    dw_new = phi_a[2][0] * theta + phi_a[2][1] * w + phi_a[2][2] * dw + gam_a[2] * u2
    return X, Y, th_new, v_new, dv_new, w_new, dw_new
