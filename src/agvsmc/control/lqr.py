"""Linear state feedback: LQR on the linearised tracking-error dynamics of the full model,
with the drive's feedforward (a baseline).

The errors of the vehicle relative to the reference, in the path's frame
(``e_a`` along, ``e_l`` across, ``e_theta``) and of the drive (``e_v = v - v_r``,
``de_v``, ``e_omega = omega - omega_r``, ``de_omega``), linearised on a line at the design
speed ``v`` (Eq 3-4 and Eq 33), split into two channels:

* along the path, ``[e_a, e_v, de_v]``: ``de_a/dt = e_v`` and the speed channel of
  Eq 31 driven by ``delta u'_1``;
* across, ``[e_l, e_theta, e_omega, de_omega]``: ``de_l/dt = v e_theta``,
  ``de_theta/dt = e_omega`` and the attitude channel of Eq 32 driven by ``delta u'_2``.

Backwards (a reverse segment) ``de_l/dt = -v e_theta``, which is the same model for
``-e_l``: the gain on ``e_l`` takes the sign of the direction. Each channel is discretised
exactly (zero-order hold at the sample rate) and closed by the discrete LQR gain (Riccati
equation, :func:`scipy.linalg.solve_discrete_are`). The weights follow the gain rule of
:class:`~agvsmc.control.baseline.BaselineTuning`: Bryson's ``1 / e_max^2`` on the heading,
speed and yaw-rate errors (the accelerations unweighted) and ``R = 1 / (2 u_max)^2`` (the
range of ``u'_1``, ``u'_2``); the weight on the position error is the one that makes the
channel's slowest mode decay at the position rate, as every controller's position-error
modes do. The voltages are the feedforward along the path
(:func:`.baseline.drive_feedforward`) plus ``-K e``; by default the along channel also
sums its position error, ``z_{k+1} = z_k + T e_a`` (integral action, its slowest mode at
``lqr_integral`` times the position rate, :func:`lqi_gains`), with ``-K_z z`` in the
voltages and the sum held while the drive is at a limit.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from .. import _jit
from ..errors import ParameterError
from ..plant.frames import wrap_angle_scalar
from ..plant.vehicle import model_coefficients
from .base import ControlOutput, register_controller
from .baseline import (
    BaselineController,
    BaselineTuning,
    DriveDesign,
    drive_design,
    drive_feedforward,
    reference_motion,
)
from .inner_loop import limit_voltages, wheel_voltages

__all__ = [
    "LQRController",
    "LQRDesign",
    "LQRMemory",
    "lqr_step",
    "lqr_gains",
    "lqi_gains",
    "lqr_weights",
    "error_model",
    "slowest_rate",
]


class LQRDesign(NamedTuple):
    """The two channels' gains and the drive (feedforward); with integral action the
    gains on the integrals of the position errors."""

    k_along: tuple  # on (e_a, e_v, de_v): V/m, V s/m, V s^2/m
    k_across: tuple  # on (e_l, e_theta, e_omega, de_omega)
    drive: DriveDesign
    ki_along: float  # on z_a = sum T e_a, V/(m s) (0: no integral action)
    T: float  # sample period, s


class LQRMemory(NamedTuple):
    """The held path heading and the integral of the position error along the path."""

    started: bool
    theta_r: float
    z_along: float  # m s


def error_model(vehicle, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linearised error dynamics of both channels (continuous time).

    Parameters
    ----------
    vehicle : VehicleParams
        The nominal vehicle.
    speed : float
        Design speed, m/s.

    Returns
    -------
    A_along, B_along, A_across, B_across : ndarray
        Shapes (3, 3), (3, 1), (4, 4), (4, 1).
    """
    a_v, b, g_v, a_a, g_a = model_coefficients(*vehicle.physical)
    A1 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -a_v, -b]])
    B1 = np.array([[0.0], [0.0], [g_v]])
    A2 = np.array(
        [[0.0, speed, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -a_a, -b]]
    )
    B2 = np.array([[0.0], [0.0], [0.0], [g_a]])
    return A1, B1, A2, B2


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import expm

    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A * T, B * T
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def _dlqr(A, B, Q, R) -> np.ndarray:
    from scipy.linalg import solve_discrete_are

    P = solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def slowest_rate(A: np.ndarray, B: np.ndarray, K: np.ndarray, T: float) -> float:
    """The decay rate of the slowest mode of the sampled loop ``x+ = (A_d - B_d K) x``, 1/s.

    Parameters
    ----------
    A, B : ndarray
        A channel's discrete model (:func:`error_model` after the zero-order hold).
    K : ndarray, shape (1, n)
        Its gain.
    T : float
        Sample period, s.

    Returns
    -------
    float
        ``min(-ln |z|) / T`` over the closed-loop eigenvalues ``z``.
    """
    z = np.abs(np.linalg.eigvals(A - B @ K))
    return float(-np.log(np.max(z)) / T) if np.all(z > 0) else math.inf


def _position_weight(A, B, Q, r, T: float, rate: float) -> float:
    """The smallest position weight that puts the slowest mode at ``rate``: the first
    crossing on a grid of its logarithm (the rate is not monotonic in it at low sample
    rates), refined as a root; without a crossing, the weight of the fastest mode found."""
    from scipy.optimize import brentq

    def excess(log_q):
        Qq = Q.copy()
        Qq[0, 0] = 10.0**log_q
        return slowest_rate(A, B, _dlqr(A, B, Qq, r), T) - rate

    grid = np.arange(-12.0, 16.0 + 1e-9, 0.5)
    values = [excess(g) for g in grid]
    if values[0] >= 0.0:
        return 10.0 ** grid[0]
    for j in range(1, len(grid)):
        if values[j] >= 0.0:
            return 10.0 ** brentq(excess, grid[j - 1], grid[j], xtol=1e-9, rtol=1e-12)
    return 10.0 ** grid[int(np.argmax(values))]


@functools.lru_cache(maxsize=64)
def lqr_weights(
    vehicle, rate_hz: float, tuning: BaselineTuning
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The LQR weights of both channels, by the gain rule.

    Bryson's ``1 / e_max^2`` on the heading, speed and yaw-rate errors (the accelerations
    unweighted) and ``1 / (2 u_max)^2`` on the voltage; the weight on each channel's
    position error is the one that makes its slowest closed-loop mode decay at
    ``tuning.position_rate`` (the rate of every controller's position-error modes): the
    smallest such weight, found on a grid of its logarithm (1e-12 to 1e16) and refined.
    If no weight reaches the rate, the one of the fastest slowest mode on the grid.

    Parameters
    ----------
    vehicle : VehicleParams
        The nominal vehicle.
    rate_hz : float
        Sample rate, Hz.
    tuning : BaselineTuning
        Position rate, design speed and the largest acceptable errors.

    Returns
    -------
    Q_along, Q_across, R : ndarray
        Shapes (3, 3), (4, 4), (1, 1) (memoised: do not modify).

    Raises
    ------
    ParameterError
        If the supply limit is zero, or no position weight reaches the position rate.
    """
    T = 1.0 / rate_hz
    A1, B1, A2, B2 = error_model(vehicle, tuning.design_speed)
    if not vehicle.u_max > 0:
        raise ParameterError(
            "lqr: the vehicle's u_max must be positive (Bryson's weight "
            "on the voltages is 1 / (2 u_max)^2)"
        )
    r = np.array([[1.0 / (2.0 * vehicle.u_max) ** 2]])
    Q1 = np.diag([0.0, tuning.lqr_speed**-2, 0.0])
    Q2 = np.diag([0.0, tuning.lqr_heading**-2, tuning.lqr_yaw_rate**-2, 0.0])
    try:
        Q1[0, 0] = _position_weight(*_zoh(A1, B1, T), Q1, r, T, tuning.position_rate)
        Q2[0, 0] = _position_weight(*_zoh(A2, B2, T), Q2, r, T, tuning.position_rate)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(
            f"lqr: no stabilising Riccati solution at {rate_hz:g} Hz with these weights ({exc})"
        ) from None
    return Q1, Q2, r


def lqr_gains(vehicle, rate_hz: float, tuning: BaselineTuning) -> tuple[tuple, tuple]:
    """The discrete LQR gains of both channels for :func:`lqr_weights`.

    Parameters
    ----------
    vehicle : VehicleParams
        The nominal vehicle.
    rate_hz : float
        Sample rate, Hz.
    tuning : BaselineTuning
        Position rate, design speed and the largest acceptable errors.

    Returns
    -------
    k_along, k_across : tuple of float
        3 and 4 gains (V per unit of each error).

    Raises
    ------
    ParameterError
        As :func:`lqr_weights`.
    """
    T = 1.0 / rate_hz
    A1, B1, A2, B2 = error_model(vehicle, tuning.design_speed)
    Q1, Q2, r = lqr_weights(vehicle, rate_hz, tuning)
    K1 = _dlqr(*_zoh(A1, B1, T), Q1, r)
    K2 = _dlqr(*_zoh(A2, B2, T), Q2, r)
    return tuple(float(k) for k in K1[0]), tuple(float(k) for k in K2[0])


def _integral_model(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """A channel's sampled model (after the zero-order hold) with the integral of its
    position error as a first state, as the kernel sums it: ``z_{k+1} = z_k + T e_k``."""
    n = A.shape[0]
    Ai = np.zeros((n + 1, n + 1))
    Ai[0, 0], Ai[0, 1] = 1.0, T
    Ai[1:, 1:] = A
    Bi = np.vstack([np.zeros((1, B.shape[1])), B])
    return Ai, Bi


@functools.lru_cache(maxsize=64)
def lqi_gains(vehicle, rate_hz: float, tuning: BaselineTuning) -> tuple[tuple, tuple, float]:
    """The LQR gains with integral action on the position error along the path
    (``tuning.lqr_integral > 0``; docs/baselines.md, "Integral action").

    The along channel's sampled model gains the sum ``z_{k+1} = z_k + T e_a,k`` of the
    position error as a state; the weights of :func:`lqr_weights` stay, and the weight on
    ``z`` is the smallest that makes the channel's slowest closed-loop mode decay at
    ``tuning.lqr_integral * tuning.position_rate`` (found as the position weight is). The
    across channel keeps
    its gains: at rest the vehicle cannot move sideways, and an integral of the lateral
    error would only turn it on the spot.

    Parameters
    ----------
    vehicle : VehicleParams
        The nominal vehicle.
    rate_hz : float
        Sample rate, Hz.
    tuning : BaselineTuning
        As for :func:`lqr_gains`, with ``lqr_integral`` > 0.

    Returns
    -------
    k_along, k_across : tuple of float
        3 and 4 gains on the errors (as :func:`lqr_gains`; ``k_across`` is its).
    ki_along : float
        The gain on the integral, V/(m s).

    Raises
    ------
    ParameterError
        As :func:`lqr_weights`; without integral action asked for; or a rate no weight
        reaches at this sample rate (the message gives the fastest reached).
    """
    if not tuning.lqr_integral > 0.0:
        raise ParameterError("lqr: lqi_gains needs baseline.lqr_integral > 0")
    rate = tuning.lqr_integral * tuning.position_rate
    T = 1.0 / rate_hz
    A1, B1, A2, B2 = error_model(vehicle, tuning.design_speed)
    Q1, Q2, r = lqr_weights(vehicle, rate_hz, tuning)
    try:
        Ai, Bi = _integral_model(*_zoh(A1, B1, T), T)
        Qi = np.zeros((4, 4))
        Qi[1:, 1:] = Q1
        Qi[0, 0] = _position_weight(Ai, Bi, Qi, r, T, rate)
        K1 = _dlqr(Ai, Bi, Qi, r)[0]
        reached = slowest_rate(Ai, Bi, K1[None, :], T)
        K2 = _dlqr(*_zoh(A2, B2, T), Q2, r)[0]
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(
            f"lqr: no stabilising Riccati solution at {rate_hz:g} Hz with integral action ({exc})"
        ) from None
    if reached < rate * (1.0 - 1e-6):
        raise ParameterError(
            f"baseline.lqr_integral: no weight makes the along channel's slowest mode decay "
            f"at {tuning.lqr_integral:g} x position_rate = {rate:g} 1/s at {rate_hz:g} Hz "
            f"(the fastest: {reached:.4g} 1/s; lower lqr_integral, or 0 for none)"
        )
    return tuple(float(k) for k in K1[1:]), tuple(float(k) for k in K2), float(K1[0])


@_jit.inlined_twin
def lqr_step(d, memory, t, x, xd, yd, hd):
    """One step of the LQR tracker (the controller's ``kernel_step``).

    Parameters
    ----------
    d : LQRDesign
        Gains and drive.
    memory : LQRMemory
        Held heading.
    t : float
        Time, s (unused).
    x : State
        The measured state.
    xd, yd, hd : tuple of 5 floats
        The path's derivatives and heading channel at ``t``.

    Returns
    -------
    ControlOutput, LQRMemory
    """
    X, Y, th, v, dv, w, dw = x
    ref = reference_motion(xd, yd, hd, memory.theta_r if memory.started else th)
    c, s = math.cos(ref.theta), math.sin(ref.theta)
    dx, dy = X - ref.x, Y - ref.y
    e_a = c * dx + s * dy
    e_l = -s * dx + c * dy
    e_th = wrap_angle_scalar(th - ref.theta)
    ka, kl = d.k_along, d.k_across
    u1_ff, u2_ff = drive_feedforward(
        d.drive, ref.v, ref.dv, ref.ddv, ref.omega, ref.domega, ref.ddomega
    )
    z_a = memory.z_along
    u1 = u1_ff - (ka[0] * e_a + ka[1] * (v - ref.v) + ka[2] * (dv - ref.dv))
    # backwards, de_l/dt = v e_theta with v < 0: the model holds for the mirrored e_l
    u2 = u2_ff - (
        kl[0] * ref.direction * e_l
        + kl[1] * e_th
        + kl[2] * (w - ref.omega)
        + kl[3] * (dw - ref.domega)
    )
    integral = d.ki_along != 0.0
    if integral:
        u1 -= d.ki_along * z_a
    c_l, c_r = wheel_voltages(u1, u2)
    u_l, u_r = limit_voltages(d.drive.limits, c_l, c_r, x)
    if integral and u_l == c_l and u_r == c_r:  # conditional integration: none at a limit
        z_a += d.T * e_a
    out = ControlOutput(
        u_l, u_r, ref.x, ref.y, ref.theta, ref.v, dx, dy, e_th, v - ref.v, math.nan, math.nan
    )
    return out, LQRMemory(True, ref.theta, z_a)


class LQRController(BaselineController):
    """LQR on the linearised tracking errors of kinematics and drive, with feedforward
    and (by default) integral action on the error along the path.

    Parameters
    ----------
    reference : Reference
        The path.
    vehicle : VehicleParams, optional
        Nominal vehicle (model, feedforward and supply limit).
    rate_hz : float
        Sample rate, Hz (the design is discrete at this rate).
    baseline : BaselineTuning, optional
        Design speed and Bryson's largest errors (docs/baselines.md).
    """

    kernel_step = staticmethod(lqr_step)
    uses_drive_loops = False
    tuned_fields = ("position_rate", "design_speed", "lqr_heading", "lqr_speed", "lqr_yaw_rate")

    def make_design(self) -> LQRDesign:
        """The discrete LQR gains of both channels (:func:`lqr_gains`; with
        ``baseline.lqr_integral``, :func:`lqi_gains`) and the drive."""
        drive = drive_design(self.vehicle, self.rate_hz, self.baseline)
        T = 1.0 / self.rate_hz
        if self.baseline.lqr_integral > 0.0:
            k1, k2, ki = lqi_gains(self.vehicle, self.rate_hz, self.baseline)
            return LQRDesign(k1, k2, drive, ki, T)
        k1, k2 = lqr_gains(self.vehicle, self.rate_hz, self.baseline)
        return LQRDesign(k1, k2, drive, 0.0, T)

    def describe(self) -> dict:
        """As the baselines' (the gains, tuning, vehicle, rate); the integral's gain only
        with integral action."""
        out = super().describe()
        out.pop("T", None)
        if not self._design.ki_along:
            out.pop("ki_along", None)
        return out

    def initial_memory(self) -> LQRMemory:
        """No path heading yet; the integral at zero."""
        return LQRMemory(False, 0.0, 0.0)


register_controller(
    "lqr",
    LQRController,
    description="LQR on the linearised tracking errors of kinematics and "
    "drive, with feedforward and integral action (baseline)",
)
