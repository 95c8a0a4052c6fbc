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

__all__ = ["VehicleParams", "linear_model", "state_derivative", "DiscretePlant",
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
        return 2.0 * self.J / self.r + 2.0 * self.m * self.r + self.r * self.M

    @property
    def S_theta(self) -> float:
        """``S_theta = J l/r + r m l + 2 r J_z / l`` (kg m^2): derived sign."""
        return self.J * self.l / self.r + self.r * self.m * self.l + 2.0 * self.r * self.J_z / self.l

    @property
    def electrical_time_constant(self) -> float:
        """``k_T / k_R``, s."""
        return self.k_T / self.k_R


def linear_model(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Eq 33 (with the derived signs of ``S_v``, ``S_theta``) as matrices.

    ``d/dt [v, dv/dt, theta, omega, domega/dt] = A [...] + B [u_L, u_R]``.

    Returns
    -------
    A : ndarray, shape (5, 5)
    B : ndarray, shape (5, 2)
    """
    b = p.k_R / p.k_T
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 0] = -2.0 * p.k_e / (p.r * p.k_T * p.S_v)
    A[1, 1] = -b
    A[2, 3] = 1.0
    A[3, 4] = 1.0
    A[4, 3] = -p.k_e * p.l / (p.r * p.k_T * p.S_theta)
    A[4, 4] = -b
    B = np.zeros((5, 2))
    B[1, :] = 1.0 / (p.k_T * p.S_v)
    B[4, 0] = -1.0 / (p.k_T * p.S_theta)
    B[4, 1] = 1.0 / (p.k_T * p.S_theta)
    return A, B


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
_FIRST_SUBSTEP_TAU = 0.5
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
        from scipy.linalg import expm

        A, B = linear_model(p)
        Bs = np.array([[0.0], [B[1, 0]]])              # speed channel, input u'_1
        Ba = np.array([[0.0], [0.0], [B[4, 1]]])       # attitude channel, input u'_2
        Av, Aa = A[:2, :2], A[2:, 2:]

        def zoh(Ach, Bch, tau):
            n = Ach.shape[0]
            aug = np.zeros((n + 1, n + 1))
            aug[:n, :n] = Ach * tau
            aug[:n, n:] = Bch * tau
            e = expm(aug)
            return e[:n, :n], e[:n, n]

        phi_v, gam_v = zoh(Av, Bs, dt)
        phi_a, gam_a = zoh(Aa, Ba, dt)
        tau_fast = 1.0 / float(np.max(np.abs(np.linalg.eigvals(A))))
        x, w = np.polynomial.legendre.leggauss(_GL_NODES)
        nodes = []
        for start, h in _substeps(dt, tau_fast):
            for xj, wj in zip(x, w):
                tau = start + 0.5 * h * (xj + 1.0)
                pv, gv = zoh(Av, Bs, tau)
                pa, ga = zoh(Aa, Ba, tau)
                nodes.append((0.5 * h * wj, pv[0, 0], pv[0, 1], gv[0],
                              pa[0, 0], pa[0, 1], pa[0, 2], ga[0]))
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
    for j in range(len(nodes)):
        nd = nodes[j]
        vj = nd[1] * v + nd[2] * dv + nd[3] * u1
        thj = nd[4] * theta + nd[5] * w + nd[6] * dw + nd[7] * u2
        X += nd[0] * vj * math.cos(thj)
        Y += nd[0] * vj * math.sin(thj)
    v_new = phi_v[0][0] * v + phi_v[0][1] * dv + gam_v[0] * u1
    dv_new = phi_v[1][0] * v + phi_v[1][1] * dv + gam_v[1] * u1
    th_new = phi_a[0][0] * theta + phi_a[0][1] * w + phi_a[0][2] * dw + gam_a[0] * u2
    w_new = phi_a[1][0] * theta + phi_a[1][1] * w + phi_a[1][2] * dw + gam_a[1] * u2
    dw_new = phi_a[2][0] * theta + phi_a[2][1] * w + phi_a[2][2] * dw + gam_a[2] * u2
    return X, Y, th_new, v_new, dv_new, w_new, dw_new
