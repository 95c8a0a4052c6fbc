"""The state estimator: the controller's full state from what the sensors measure.

Three parts, one design (docs/estimation.md):

* **Drive channels** -- a Kalman filter on the exact zero-order-hold model of the nominal
  drive (Eq 31-33) for each channel: speed ``[s, v, dv/dt, d_v]`` (``s`` the distance the
  encoders count, ``d_v`` the lumped disturbance as a voltage on ``u'_1``) and attitude
  ``[psi, omega, domega/dt, d_a, b]`` (``psi`` the encoder heading, ``d_a`` the disturbance
  on ``u'_2``, ``b`` the gyro bias). Inputs: the voltages the controller applied.
  Measurements: encoder distance and heading, the gyro, the motor torques (current
  sensors). Steady-state gains from the discrete Riccati equation. Accelerations come
  from the model, never from differences.
* **Odometry** -- the position integrated over each hold with the same quadrature as the
  plant (:func:`agvsmc.plant.plant_step`) from the estimated channels, and moved with each
  correction of ``s``.
* **Pose fixes** -- the world pose is the odometry pose under a correction transform
  ``(dX, dY, dtheta)`` (map -> odometry), estimated by an extended Kalman filter from the
  fixes. A fix taken ``L`` samples ago is compared with the odometry pose of that sample
  (kept in a ring buffer) and its covariance then; the odometry since does not depend on
  the correction, so the update is exactly the one an undelayed fix would have made,
  replayed forward.

:func:`estimator_step` (plain floats, compiled for the batch engine) does one sample; its
state lives in a flat work buffer (a list in Python, an array compiled).
:class:`Estimator` is the deployable object.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from .. import _jit
from ..errors import ParameterError
from ..plant.discrete import DiscretePlant, plant_step
from ..plant.vehicle import State, VehicleParams, model_coefficients
from ..validation import (
    RATE_HZ,
    Interval,
    Validated,
    _show,
    check_flag,
    check_instance,
    check_real,
    choice,
    param,
)
from .sensors import Measurements, Sensors, latency_samples

__all__ = ["EstimatorTuning", "EstimatorDesign", "Estimator", "design_estimator",
           "estimator_start", "estimator_step", "channel_models", "buffer_size",
           "kalman_gain", "MAX_READING"]

_POSITIVE_STD = Interval(0.0, 1e9, low_open=True, high_open=False)
_STD = Interval(0.0, 1e9, low_open=False, high_open=False)
#: Smallest measurement standard deviation the filter assumes (an exact measurement
#: still has rounding), in the measurement's unit.
MIN_STD = 1e-9
#: Largest magnitude :meth:`Estimator.update` takes of a measurement, a voltage or a start
#: coordinate, in its SI unit (rad, rad/s, N m, m, V): far beyond any vehicle, and far
#: below where the filter's arithmetic overflows into NaN (about 1e150).
MAX_READING = 1e9
_READING = Interval(-MAX_READING, MAX_READING, low_open=False, high_open=False)

# layout of the work buffer
_XV = 0         # speed channel: s, v, dv/dt, d_v
_XA = 4         # attitude channel: psi, omega, domega/dt, d_a, b
_D = 9          # pose correction: dX, dY, dtheta, eps_s, eps_theta
_ND = 5
_P = 14         # its covariance, 5 x 5 row-major
_XO = 39        # odometry X, Y
_OFF = 41       # encoder offsets: s, psi
_X0 = 43        # start pose X, Y, theta
_H = 46         # scratch: H (3 x 5), P H^T (5 x 3), S and its inverse (3 x 3), K (5 x 3)
_PH = 61
_S = 76
_SI = 85
_G = 94
_AC = 109       # heading-scale sensitivities of the odometry displacement: A (2), B (2)
_QC = 113       # cumulative process noise (_NQ values, below)
_NQ = 7         # position (m^2), heading (rad^2), and the heading's moment arms M (3), m (2)
_QB = 120       # the cumulative process noise at the time of P
_CS = 127       # cos and sin of dtheta (it changes only at a fix)
_RING = 129     # per slot: X_o, Y_o, psi, A (4), the cumulative process noise (_NQ)
_SLOT = 7 + _NQ


@dataclass(frozen=True, kw_only=True)
class EstimatorTuning(Validated):
    """Process noises and initial uncertainty of the estimator (SI units).

    ``disturbance_noise`` is the random-walk density of the lumped disturbance (a voltage
    on each channel's input): how fast the filter lets it move. ``odometry_noise`` and
    ``heading_noise`` are how fast the odometry drifts from the world (per metre
    travelled, per radian turned): they set how much the pose fixes are trusted. The
    defaults: docs/estimation.md.
    """

    label = "estimator"

    method: str = choice("kalman", ("kalman", "raw"), "kalman: the filters; raw: no "
                         "estimator (dead reckoning from the encoders, reset to each fix "
                         "on arrival, rates by finite differences)")
    disturbance_noise: float = param(0.3, _POSITIVE_STD, "random walk of the lumped "
                                     "disturbance, V/sqrt(s)")
    bias_noise: float = param(1e-4, _POSITIVE_STD, "random walk of the gyro bias, "
                              "rad/s/sqrt(s)")
    odometry_noise: float = param(1e-3, _STD, "odometry position drift, m/sqrt(m)")
    heading_noise: float = param(1e-3, _STD, "odometry heading drift, rad/sqrt(rad)")
    initial_position_std: float = param(1e-3, _STD, "initial pose position std, m")
    initial_heading_std: float = param(1e-3, _STD, "initial pose heading std, rad")
    distance_scale_std: float = param(0.02, Interval(0.0, 0.5, low_open=False,
                                      high_open=False), "prior std of the odometry's "
                                      "distance scale error (wheel radius), relative")
    heading_scale_std: float = param(0.04, Interval(0.0, 0.5, low_open=False,
                                     high_open=False), "prior std of the odometry's "
                                     "heading scale error (radius / track), relative")


class EstimatorDesign(NamedTuple):
    """Everything :func:`estimator_step` needs, as numbers."""

    T: float
    r: float                # nominal wheel radius, m
    l: float                # nominal track, m
    phi_v: tuple            # (4, 4) flat, row-major
    gam_v: tuple            # (4,)
    h_v: tuple              # (2, 4) flat: encoder distance, torque sum
    k_v: tuple              # (4, 2) flat (a zero column: no such measurement)
    phi_a: tuple            # (5, 5) flat
    gam_a: tuple            # (5,)
    h_a: tuple              # (3, 5) flat: encoder heading, gyro, torque difference
    k_a: tuple              # (5, 3) flat
    gyro: bool
    current: bool
    plant: DiscretePlant    # the nominal plant (odometry quadrature)
    pose: bool
    q_pos: float            # m^2 per m travelled
    q_head: float           # rad^2 per rad turned
    r_pos: float            # fix position variance, m^2
    r_head: float           # fix heading variance, rad^2
    p0_pos: float
    p0_head: float
    p0_scale: float         # prior variance of the distance scale error
    p0_hscale: float        # prior variance of the heading scale error
    slots: int              # ring buffer of odometry poses
    raw: bool               # no estimator: dead reckoning and finite differences


def channel_models(vehicle: VehicleParams, T: float):
    """The augmented channel models, exactly discretised over ``T``.

    Speed ``[s, v, dv/dt, d_v]`` with input ``u'_1`` and attitude
    ``[psi, omega, domega/dt, d_a, b]`` with input ``u'_2``; the disturbances enter with
    the input, the gyro bias is constant.

    Parameters
    ----------
    vehicle : VehicleParams
        The (nominal) vehicle.
    T : float
        Sample period, s.

    Returns
    -------
    (A_v, B_v, Phi_v, Gamma_v), (A_a, B_a, Phi_a, Gamma_a) : ndarrays
        Continuous and discrete matrices of each channel.
    """
    from scipy.linalg import expm

    a_v, b, g_v, a_a, g_a = model_coefficients(*vehicle.physical)
    A_v = np.zeros((4, 4))
    A_v[0, 1] = A_v[1, 2] = 1.0
    A_v[2, 1], A_v[2, 2], A_v[2, 3] = -a_v, -b, g_v
    B_v = np.array([0.0, 0.0, g_v, 0.0])
    A_a = np.zeros((5, 5))
    A_a[0, 1] = A_a[1, 2] = 1.0
    A_a[2, 1], A_a[2, 2], A_a[2, 3] = -a_a, -b, g_a
    B_a = np.array([0.0, 0.0, g_a, 0.0, 0.0])
    out = []
    for A, B in ((A_v, B_v), (A_a, B_a)):
        n = len(B)
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n] = A * T
        aug[:n, n] = B * T
        e = expm(aug)
        out.append((A, B, e[:n, :n], e[:n, n]))
    return out[0], out[1]


def _process_noise(A: np.ndarray, G: np.ndarray, T: float) -> np.ndarray:
    """The covariance over ``T`` of white noise of intensity ``G G^T`` driving
    ``dx/dt = A x``: ``integral_0^T e^{A t} G G^T e^{A^T t} dt``.

    Van Loan's block exponential over a step ``h = T / 2^m`` short enough that its
    ``e^{-A h}`` block stays accurate (``||A|| h <= 1/2``; over the whole ``T`` it holds
    ``e^{+k_R T / k_T}``, which loses every digit below about 25 Hz), then doubled ``m``
    times: ``Q_{2h} = Q_h + Phi_h Q_h Phi_h^T``.
    """
    from scipy.linalg import expm

    n = A.shape[0]
    norm = float(np.max(np.sum(np.abs(A), axis=0)))
    m = max(0, int(math.ceil(math.log2(max(norm * T, 1e-300) / 0.5))))
    h = T / 2.0 ** m
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -A * h
    block[:n, n:] = G @ G.T * h
    block[n:, n:] = A.T * h
    e = expm(block)
    phi = e[n:, n:].T
    Q = phi @ e[:n, n:]
    for _ in range(m):
        Q = Q + phi @ Q @ phi.T
        phi = phi @ phi
    return 0.5 * (Q + Q.T)


def kalman_gain(phi: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray):
    """Steady-state gain and prior covariance of the Kalman filter.

    Parameters
    ----------
    phi : ndarray, shape (n, n)
        State transition.
    H : ndarray, shape (m, n)
        Measurement matrix.
    Q, R : ndarray
        Process and measurement noise covariances.

    Returns
    -------
    K : ndarray, shape (n, m)
        ``x = x^- + K (y - H x^-)``.
    P : ndarray, shape (n, n)
        The prior (predicted) covariance, the solution of the discrete algebraic Riccati
        equation ``P = phi (P - P H^T (H P H^T + R)^-1 H P) phi^T + Q``.
    """
    from scipy.linalg import solve_discrete_are

    P = solve_discrete_are(phi.T, H.T, Q, R)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    return K, P


def channel_filters(sensors: Sensors, vehicle: VehicleParams, rate_hz: float,
                    tuning: EstimatorTuning):
    """The two channel filters: for each, ``(Phi, Gamma, H, K, P, Q, R)`` on the states
    and measurements the sensors have (the speed channel always 4 states; the attitude
    channel 5 with a gyro, else 4).

    Parameters
    ----------
    sensors : Sensors
    vehicle : VehicleParams
        The nominal vehicle.
    rate_hz : float
        Sample rate, Hz.
    tuning : EstimatorTuning

    Returns
    -------
    speed, attitude : tuple of 7 ndarrays
    """
    T = 1.0 / rate_hz
    (A_v, _, phi_v, gam_v), (A_a, _, phi_a, gam_a) = channel_models(vehicle, T)
    r, l = vehicle.r, vehicle.l
    step = 2.0 * math.pi / sensors.encoder_counts
    var_s = max((r * step) ** 2 / 24.0, MIN_STD ** 2)
    var_psi = max((r * step) ** 2 / (6.0 * l * l), MIN_STD ** 2)
    var_t = 2.0 * (sensors.current_noise ** 2 + sensors.current_step ** 2 / 12.0)
    var_t = max(var_t, MIN_STD ** 2)
    var_g = max((sensors.gyro_noise / math.sqrt(T)) ** 2, MIN_STD ** 2)
    qd = tuning.disturbance_noise
    # speed channel
    G = np.zeros((4, 1))
    G[3, 0] = qd
    Q_v = _process_noise(A_v, G, T)
    h_v = [[1.0, 0.0, 0.0, 0.0]]
    r_v = [var_s]
    if sensors.current:
        h_v.append([0.0, 0.0, vehicle.S_v, -1.0 / vehicle.k_R])
        r_v.append(var_t)
    H_v, R_v = np.array(h_v), np.diag(r_v)
    K_v, P_v = kalman_gain(phi_v, H_v, Q_v, R_v)
    # attitude channel
    n = 5 if sensors.gyro else 4
    A = A_a[:n, :n]
    G = np.zeros((n, n - 3))
    G[3, 0] = qd
    if sensors.gyro:
        G[4, 1] = tuning.bias_noise
    Q_a = _process_noise(A, G, T)
    ph = phi_a[:n, :n]
    h_a = [[1.0, 0.0, 0.0, 0.0, 0.0][:n]]
    r_a = [var_psi]
    if sensors.gyro:
        h_a.append([0.0, 1.0, 0.0, 0.0, 1.0])
        r_a.append(var_g)
    if sensors.current:
        h_a.append([0.0, 0.0, vehicle.S_theta, -1.0 / vehicle.k_R, 0.0][:n])
        r_a.append(var_t)
    H_a, R_a = np.array(h_a), np.diag(r_a)
    K_a, P_a = kalman_gain(ph, H_a, Q_a, R_a)
    return ((phi_v, gam_v, H_v, K_v, P_v, Q_v, R_v),
            (ph, gam_a[:n], H_a, K_a, P_a, Q_a, R_a))


def design_estimator(sensors: Sensors, vehicle: VehicleParams, rate_hz: float,
                     tuning: EstimatorTuning | None = None) -> EstimatorDesign:
    """The estimator for ``sensors`` on the nominal ``vehicle`` at ``rate_hz``.

    Parameters
    ----------
    sensors : Sensors
        Not ``exact``.
    vehicle : VehicleParams
        Nominal vehicle (the model the filter runs).
    rate_hz : float
        Control (and estimator) rate, Hz.
    tuning : EstimatorTuning, optional
        Process noises (default: :class:`EstimatorTuning`).

    Returns
    -------
    EstimatorDesign

    Raises
    ------
    ParameterError
        ``exact`` sensors (there is nothing to estimate), or a filter that cannot be
        designed (the Riccati equation has no stabilising solution).
    """
    check_instance(sensors, Sensors, "sensors")
    if sensors.exact:
        raise ParameterError("estimator: the sensors are exact; there is nothing to estimate")
    tuning = EstimatorTuning() if tuning is None else check_instance(
        tuning, EstimatorTuning, "tuning")
    if tuning.method == "raw":  # no filters: only the geometry and the rate are used
        return placeholder_design(vehicle, rate_hz, sensors=sensors)
    T = 1.0 / rate_hz
    try:
        speed, att = channel_filters(sensors, vehicle, rate_hz, tuning)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(f"estimator: no steady-state Kalman filter for these sensors "
                             f"and noises (disturbance_noise={tuning.disturbance_noise:g}, "
                             f"bias_noise={tuning.bias_noise:g}: {exc})") from None
    phi_v, gam_v, H_v, K_v = speed[:4]
    ph, ga, H_a, K_a = att[:4]
    n = ph.shape[0]
    phi_a = np.eye(5)
    phi_a[:n, :n] = ph
    gam_a = np.zeros(5)
    gam_a[:n] = ga
    hv = np.zeros((2, 4))
    kv = np.zeros((4, 2))
    hv[0] = H_v[0]
    kv[:, 0] = K_v[:, 0]
    if sensors.current:
        hv[1] = H_v[1]
        kv[:, 1] = K_v[:, 1]
    ha = np.zeros((3, 5))
    ka = np.zeros((5, 3))
    rows = [0] + ([1] if sensors.gyro else []) + ([2] if sensors.current else [])
    for j, row in enumerate(rows):
        ha[row, :n] = H_a[j]
        ka[:n, row] = K_a[:, j]
    flat = lambda a: tuple(float(x) for x in np.ravel(a))  # noqa: E731
    latency = latency_samples(sensors.pose_latency, T) if sensors.pose else 0
    return EstimatorDesign(
        T=T, r=vehicle.r, l=vehicle.l, phi_v=flat(phi_v), gam_v=flat(gam_v), h_v=flat(hv),
        k_v=flat(kv), phi_a=flat(phi_a), gam_a=flat(gam_a), h_a=flat(ha), k_a=flat(ka),
        gyro=bool(sensors.gyro), current=bool(sensors.current),
        plant=DiscretePlant.from_params(vehicle, T), pose=bool(sensors.pose),
        q_pos=tuning.odometry_noise ** 2, q_head=tuning.heading_noise ** 2,
        r_pos=max(sensors.pose_position_noise, MIN_STD) ** 2,
        r_head=max(sensors.pose_heading_noise, MIN_STD) ** 2,
        p0_pos=tuning.initial_position_std ** 2, p0_head=tuning.initial_heading_std ** 2,
        p0_scale=tuning.distance_scale_std ** 2 if sensors.pose else 0.0,
        p0_hscale=tuning.heading_scale_std ** 2 if sensors.pose else 0.0,
        slots=latency + 2, raw=tuning.method == "raw")


def placeholder_design(vehicle: VehicleParams, rate_hz: float, *,
                       sensors: Sensors | None = None) -> EstimatorDesign:
    """An estimator design with no filters (zero gains): the ``raw`` method's, and the
    compiled loop's placeholder when the sensors are exact (its type is the same).

    Parameters
    ----------
    vehicle : VehicleParams
        Nominal vehicle (its geometry and its plant).
    rate_hz : float
        Control rate, Hz.
    sensors : Sensors, optional
        For the ``raw`` method: which sensors there are (default: none but the encoders).

    Returns
    -------
    EstimatorDesign
    """
    T = 1.0 / rate_hz
    pose = bool(sensors is not None and not sensors.exact and sensors.pose)
    latency = latency_samples(sensors.pose_latency, T) if pose and sensors is not None else 0
    return EstimatorDesign(
        T=T, r=vehicle.r, l=vehicle.l, phi_v=(0.0,) * 16, gam_v=(0.0,) * 4, h_v=(0.0,) * 8,
        k_v=(0.0,) * 8, phi_a=(0.0,) * 25, gam_a=(0.0,) * 5, h_a=(0.0,) * 15,
        k_a=(0.0,) * 15, gyro=False, current=False,
        plant=DiscretePlant.from_params(vehicle, T), pose=pose, q_pos=0.0, q_head=0.0,
        r_pos=1.0, r_head=1.0, p0_pos=0.0, p0_head=0.0, p0_scale=0.0, p0_hscale=0.0,
        slots=latency + 2, raw=True)


def buffer_size(design: EstimatorDesign) -> int:
    """Length of the work buffer of :func:`estimator_step`.

    Parameters
    ----------
    design : EstimatorDesign

    Returns
    -------
    int
    """
    return _RING + _SLOT * design.slots


@_jit.twin
def _encoder_readings(design, buf, m):
    """Encoder distance (from the start) and heading (from the start heading), m, rad."""
    s = 0.5 * design.r * (m.phi_left + m.phi_right) - buf[_OFF]
    psi = design.r * (m.phi_right - m.phi_left) / design.l - buf[_OFF + 1]
    return s, psi


@_jit.twin
def _corrected(buf, x: float, y: float, ax: float, ay: float, bx: float, by: float):
    """The odometry displacement ``(x, y)`` from the start, in the world:
    ``W = (1 + eps_s) R(dtheta) V``, ``V = D + eps_theta A + eps_theta^2 B``.

    ``A``, ``B`` are the first- and second-order sensitivities of the displacement to the
    heading-scale error (``sum ds e (-sin psi, cos psi)`` and ``sum ds e^2 / 2 (-cos psi,
    -sin psi)`` with ``e = psi - theta_0``): integrated from the odometry alone, so that the
    world pose of any past sample follows from its stored values and the correction now.

    Returns
    -------
    wx, wy, vx, vy, c, s, k : float
        ``W``, ``V``, ``cos dtheta``, ``sin dtheta`` and ``1 + eps_s``.
    """
    e = buf[_D + 4]
    vx = x + e * (ax + e * bx)
    vy = y + e * (ay + e * by)
    c = buf[_CS]
    s = buf[_CS + 1]
    k = 1.0 + buf[_D + 3]
    return k * (c * vx - s * vy), k * (s * vx + c * vy), vx, vy, c, s, k


@_jit.twin
def _world_pose(buf):
    """The odometry pose under the correction: ``X_w = X_0 + dX + W`` (:func:`_corrected`),
    ``theta_w = psi + dtheta + eps_theta (psi - theta_0)``."""
    wx, wy, _, _, _, _, _ = _corrected(buf, buf[_XO] - buf[_X0], buf[_XO + 1] - buf[_X0 + 1],
                                       buf[_AC], buf[_AC + 1], buf[_AC + 2], buf[_AC + 3])
    th = buf[_XA] + buf[_D + 2] + buf[_D + 4] * (buf[_XA] - buf[_X0 + 2])
    return buf[_X0] + buf[_D] + wx, buf[_X0 + 1] + buf[_D + 1] + wy, th


@_jit.twin
def _output(buf):
    """The estimate in world units: the rates scaled by the estimated scale errors."""
    X, Y, th = _world_pose(buf)
    ks = 1.0 + buf[_D + 3]
    kh = 1.0 + buf[_D + 4]
    return State(X, Y, th, ks * buf[_XV + 1], ks * buf[_XV + 2], kh * buf[_XA + 1],
                 kh * buf[_XA + 2])


@_jit.twin
def _store(design, buf, k: int) -> None:
    base = _RING + _SLOT * (k % design.slots)
    buf[base] = buf[_XO]
    buf[base + 1] = buf[_XO + 1]
    buf[base + 2] = buf[_XA]
    for i in range(4):
        buf[base + 3 + i] = buf[_AC + i]
    for i in range(_NQ):
        buf[base + 7 + i] = buf[_QC + i]


@_jit.twin
def estimator_start(design, buf, X0: float, Y0: float, theta0: float, m):
    """Start at the known pose ``(X0, Y0, theta0)`` at rest with the first measurements.

    Parameters
    ----------
    design : EstimatorDesign
    buf : list or array
        Work buffer of :func:`buffer_size` floats (overwritten).
    X0, Y0, theta0 : float
        The start pose, m, m, rad.
    m : Measurements
        The measurements at the start (the encoders count from here).

    Returns
    -------
    State
    """
    for i in range(len(buf)):
        buf[i] = 0.0
    buf[_OFF] = 0.5 * design.r * (m.phi_left + m.phi_right)
    buf[_OFF + 1] = design.r * (m.phi_right - m.phi_left) / design.l - theta0
    buf[_XA] = theta0
    buf[_XO] = X0
    buf[_XO + 1] = Y0
    buf[_X0] = X0
    buf[_X0 + 1] = Y0
    buf[_X0 + 2] = theta0
    buf[_CS] = 1.0
    buf[_P] = design.p0_pos
    buf[_P + 6] = design.p0_pos
    buf[_P + 12] = design.p0_head
    buf[_P + 18] = design.p0_scale
    buf[_P + 24] = design.p0_hscale
    _store(design, buf, 0)
    if design.raw:
        return State(X0, Y0, theta0, 0.0, 0.0, 0.0, 0.0)
    if m.fix:
        _fix_update(design, buf, m)
    return _output(buf)


@_jit.twin
def estimator_step(design, buf, k: int, m, u_left: float, u_right: float):
    """One sample of the estimator.

    Predict from the last sample with the voltages applied over the hold (and the
    estimated disturbances), correct with the measurements, fuse a pose fix if one
    arrives.

    Parameters
    ----------
    design : EstimatorDesign
    buf : list or array
        The work buffer (:func:`estimator_start` first).
    k : int
        This sample's index (the last one plus one).
    m : Measurements
        The measurements at sample ``k``.
    u_left, u_right : float
        The voltages applied over the last hold, V.

    Returns
    -------
    State
        The estimate at sample ``k``.
    """
    if design.raw:
        return _raw_step(design, buf, m)
    u1 = u_left + u_right
    u2 = u_right - u_left
    s_old = buf[_XV]
    psi_old = buf[_XA]
    # odometry over the hold: the plant's quadrature from the estimated channels
    dv = buf[_XV + 3]
    da = buf[_XA + 3]
    x = State(buf[_XO], buf[_XO + 1], buf[_XA], buf[_XV + 1], buf[_XV + 2], buf[_XA + 1],
              buf[_XA + 2])
    nxt = plant_step(design.plant, x, u_left + 0.5 * (dv - da), u_right + 0.5 * (dv + da))
    # speed channel: predict and correct
    p = design.phi_v
    g = design.gam_v
    x0 = buf[_XV]
    x1 = buf[_XV + 1]
    x2 = buf[_XV + 2]
    x3 = buf[_XV + 3]
    y0 = p[0] * x0 + p[1] * x1 + p[2] * x2 + p[3] * x3 + g[0] * u1
    y1 = p[4] * x0 + p[5] * x1 + p[6] * x2 + p[7] * x3 + g[1] * u1
    y2 = p[8] * x0 + p[9] * x1 + p[10] * x2 + p[11] * x3 + g[2] * u1
    y3 = p[12] * x0 + p[13] * x1 + p[14] * x2 + p[15] * x3 + g[3] * u1
    s_meas, psi_meas = _encoder_readings(design, buf, m)
    h = design.h_v
    K = design.k_v
    e0 = s_meas - (h[0] * y0 + h[1] * y1 + h[2] * y2 + h[3] * y3)
    e1 = 0.0
    if design.current:
        e1 = (m.torque_left + m.torque_right) - (h[4] * y0 + h[5] * y1 + h[6] * y2
                                                 + h[7] * y3)
    buf[_XV] = y0 + K[0] * e0 + K[1] * e1
    buf[_XV + 1] = y1 + K[2] * e0 + K[3] * e1
    buf[_XV + 2] = y2 + K[4] * e0 + K[5] * e1
    buf[_XV + 3] = y3 + K[6] * e0 + K[7] * e1
    # attitude channel
    p = design.phi_a
    g = design.gam_a
    a0 = buf[_XA]
    a1 = buf[_XA + 1]
    a2 = buf[_XA + 2]
    a3 = buf[_XA + 3]
    a4 = buf[_XA + 4]
    pred0 = p[0] * a0 + p[1] * a1 + p[2] * a2 + p[3] * a3 + p[4] * a4 + g[0] * u2
    pred1 = p[5] * a0 + p[6] * a1 + p[7] * a2 + p[8] * a3 + p[9] * a4 + g[1] * u2
    pred2 = p[10] * a0 + p[11] * a1 + p[12] * a2 + p[13] * a3 + p[14] * a4 + g[2] * u2
    pred3 = p[15] * a0 + p[16] * a1 + p[17] * a2 + p[18] * a3 + p[19] * a4 + g[3] * u2
    pred4 = p[20] * a0 + p[21] * a1 + p[22] * a2 + p[23] * a3 + p[24] * a4 + g[4] * u2
    h = design.h_a
    K = design.k_a
    f0 = psi_meas - (h[0] * pred0 + h[1] * pred1 + h[2] * pred2 + h[3] * pred3 + h[4] * pred4)
    f1 = 0.0
    f2 = 0.0
    if design.gyro:
        f1 = m.gyro - (h[5] * pred0 + h[6] * pred1 + h[7] * pred2 + h[8] * pred3
                       + h[9] * pred4)
    if design.current:
        f2 = (m.torque_right - m.torque_left) - (h[10] * pred0 + h[11] * pred1
                                                 + h[12] * pred2 + h[13] * pred3
                                                 + h[14] * pred4)
    buf[_XA] = pred0 + K[0] * f0 + K[1] * f1 + K[2] * f2
    buf[_XA + 1] = pred1 + K[3] * f0 + K[4] * f1 + K[5] * f2
    buf[_XA + 2] = pred2 + K[6] * f0 + K[7] * f1 + K[8] * f2
    buf[_XA + 3] = pred3 + K[9] * f0 + K[10] * f1 + K[11] * f2
    buf[_XA + 4] = pred4 + K[12] * f0 + K[13] * f1 + K[14] * f2
    # odometry: the quadrature's position, moved along the (midpoint) heading by the
    # correction of s
    ds = buf[_XV] - y0
    psi = buf[_XA]
    mid = 0.5 * (psi + psi_old)
    cm = math.cos(mid)
    sm = math.sin(mid)
    buf[_XO] = nxt.X + ds * cm
    buf[_XO + 1] = nxt.Y + ds * sm
    # drift of the odometry from the world: process noise of the correction. A heading
    # drift turns the path about where the vehicle is, not about the start: in the
    # correction's terms a turn dtheta with the translation (D_y, -D_x) dtheta, D the
    # odometry displacement from the start (rotated to the world at the next fix)
    step = buf[_XV] - s_old
    qh = design.q_head * abs(psi - psi_old)
    dx = buf[_XO] - buf[_X0]
    dy = buf[_XO + 1] - buf[_X0 + 1]
    buf[_QC] += design.q_pos * abs(step)
    buf[_QC + 1] += qh
    buf[_QC + 2] += qh * dy * dy
    buf[_QC + 3] -= qh * dx * dy
    buf[_QC + 4] += qh * dx * dx
    buf[_QC + 5] += qh * dy
    buf[_QC + 6] -= qh * dx
    # the displacement's sensitivity to the heading scale (midpoint heading)
    e = mid - buf[_X0 + 2]
    buf[_AC] -= step * e * sm
    buf[_AC + 1] += step * e * cm
    half = 0.5 * step * e * e
    buf[_AC + 2] -= half * cm
    buf[_AC + 3] -= half * sm
    _store(design, buf, k)
    if m.fix:
        _fix_update(design, buf, m)
    return _output(buf)


@_jit.twin
def _raw_step(design, buf, m):
    """No estimator: the pose by dead reckoning from the encoder increments (midpoint
    heading), replaced by each fix as it arrives (its latency ignored); speeds and
    accelerations by finite differences of the encoder readings."""
    T = design.T
    s, psi = _encoder_readings(design, buf, m)
    ds = s - buf[_XV]
    dpsi = psi - buf[_XA]
    v = ds / T
    w = dpsi / T
    heading = buf[_XA] + buf[_D + 2] + 0.5 * dpsi
    buf[_XO] += ds * math.cos(heading)
    buf[_XO + 1] += ds * math.sin(heading)
    buf[_XV + 2] = (v - buf[_XV + 1]) / T
    buf[_XA + 2] = (w - buf[_XA + 1]) / T
    buf[_XV] = s
    buf[_XV + 1] = v
    buf[_XA] = psi
    buf[_XA + 1] = w
    if m.fix and design.pose:
        buf[_XO] = m.fix_x
        buf[_XO + 1] = m.fix_y
        buf[_D + 2] = m.fix_theta - psi
    return State(buf[_XO], buf[_XO + 1], psi + buf[_D + 2], v, buf[_XV + 2], w,
                 buf[_XA + 2])


@_jit.twin
def _fix_update(design, buf, m) -> None:
    """Fuse the pose fix ``m`` taken at sample ``m.fix_k`` (within the ring buffer and
    not older than the last fix fused): one extended-Kalman update of the correction
    ``(dX, dY, dtheta, eps_s, eps_theta)`` against the odometry pose of that sample."""
    if not design.pose:
        return
    base = _RING + _SLOT * (m.fix_k % design.slots)
    wx, wy, vx, vy, c, s, k = _corrected(
        buf, buf[base] - buf[_X0], buf[base + 1] - buf[_X0 + 1], buf[base + 3],
        buf[base + 4], buf[base + 5], buf[base + 6])
    # the covariance at the fix's sample: the last one plus the drift since, the heading's
    # moment arms rotated and scaled to the world by the correction now
    qs = base + 7  # the slot's cumulative process noise
    dq_p = buf[qs] - buf[_QB]
    dq_h = buf[qs + 1] - buf[_QB + 1]
    m00 = buf[qs + 2] - buf[_QB + 2]
    m01 = buf[qs + 3] - buf[_QB + 3]
    m11 = buf[qs + 4] - buf[_QB + 4]
    n0 = buf[qs + 5] - buf[_QB + 5]
    n1 = buf[qs + 6] - buf[_QB + 6]
    # R M R^T (k^2) and R n (k)
    r00 = c * (c * m00 - s * m01) - s * (c * m01 - s * m11)
    r01 = c * (s * m00 + c * m01) - s * (s * m01 + c * m11)
    r11 = s * (s * m00 + c * m01) + c * (s * m01 + c * m11)
    buf[_P] += dq_p + k * k * r00
    buf[_P + 1] += k * k * r01
    buf[_P + 5] += k * k * r01
    buf[_P + 6] += dq_p + k * k * r11
    t0 = k * (c * n0 - s * n1)
    t1 = k * (s * n0 + c * n1)
    buf[_P + 2] += t0
    buf[_P + 10] += t0
    buf[_P + 7] += t1
    buf[_P + 11] += t1
    buf[_P + 12] += dq_h
    dpsi = buf[base + 2] - buf[_X0 + 2]
    e = buf[_D + 4]
    gx = buf[base + 3] + 2.0 * e * buf[base + 5]  # d V / d eps_theta
    gy = buf[base + 4] + 2.0 * e * buf[base + 6]
    # innovation
    r0 = m.fix_x - (buf[_X0] + buf[_D] + wx)
    r1 = m.fix_y - (buf[_X0 + 1] + buf[_D + 1] + wy)
    r2 = m.fix_theta - (buf[base + 2] + buf[_D + 2] + e * dpsi)
    r2 = math.atan2(math.sin(r2), math.cos(r2))
    # Jacobian of the fix with respect to the correction
    for i in range(15):
        buf[_H + i] = 0.0
    buf[_H] = 1.0
    buf[_H + 2] = -wy
    buf[_H + 3] = c * vx - s * vy
    buf[_H + 4] = k * (c * gx - s * gy)
    buf[_H + 6] = 1.0
    buf[_H + 7] = wx
    buf[_H + 8] = s * vx + c * vy
    buf[_H + 9] = k * (s * gx + c * gy)
    buf[_H + 12] = 1.0
    buf[_H + 14] = dpsi
    # P H^T (5 x 3) and S = H P H^T + R (3 x 3)
    for i in range(_ND):
        for j in range(3):
            acc = 0.0
            for q in range(_ND):
                acc += buf[_P + _ND * i + q] * buf[_H + _ND * j + q]
            buf[_PH + 3 * i + j] = acc
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for q in range(_ND):
                acc += buf[_H + _ND * i + q] * buf[_PH + 3 * q + j]
            buf[_S + 3 * i + j] = acc
    buf[_S] += design.r_pos
    buf[_S + 4] += design.r_pos
    buf[_S + 8] += design.r_head
    # S^-1 by cofactors
    a = buf[_S]
    b = buf[_S + 1]
    cc = buf[_S + 2]
    d = buf[_S + 3]
    e = buf[_S + 4]
    f = buf[_S + 5]
    g = buf[_S + 6]
    h = buf[_S + 7]
    ii = buf[_S + 8]
    c00 = e * ii - f * h
    c01 = cc * h - b * ii
    c02 = b * f - cc * e
    det = a * c00 + d * c01 + g * c02
    buf[_SI] = c00 / det
    buf[_SI + 1] = c01 / det
    buf[_SI + 2] = c02 / det
    buf[_SI + 3] = (f * g - d * ii) / det
    buf[_SI + 4] = (a * ii - cc * g) / det
    buf[_SI + 5] = (cc * d - a * f) / det
    buf[_SI + 6] = (d * h - e * g) / det
    buf[_SI + 7] = (b * g - a * h) / det
    buf[_SI + 8] = (a * e - b * d) / det
    # gain G = P H^T S^-1 (5 x 3), correction, P = P - G (P H^T)^T
    for i in range(_ND):
        for j in range(3):
            acc = 0.0
            for q in range(3):
                acc += buf[_PH + 3 * i + q] * buf[_SI + 3 * q + j]
            buf[_G + 3 * i + j] = acc
    for i in range(_ND):
        buf[_D + i] += buf[_G + 3 * i] * r0 + buf[_G + 3 * i + 1] * r1 + buf[_G + 3 * i + 2] * r2
    buf[_CS] = math.cos(buf[_D + 2])
    buf[_CS + 1] = math.sin(buf[_D + 2])
    for i in range(_ND):
        for j in range(_ND):
            acc = 0.0
            for q in range(3):
                acc += buf[_G + 3 * i + q] * buf[_PH + 3 * j + q]
            buf[_P + _ND * i + j] -= acc
    for i in range(_ND):  # keep it symmetric
        for j in range(i + 1, _ND):
            mean = 0.5 * (buf[_P + _ND * i + j] + buf[_P + _ND * j + i])
            buf[_P + _ND * i + j] = mean
            buf[_P + _ND * j + i] = mean
    for i in range(_NQ):
        buf[_QB + i] = buf[qs + i]


class Estimator:
    """The state estimator as an object, for a real-time loop (pure Python floats).

    Parameters
    ----------
    sensors : Sensors
        What the vehicle measures (not ``exact``).
    vehicle : VehicleParams, optional
        Nominal vehicle (default: the paper's).
    rate_hz : float
        Control rate, Hz: :meth:`update` is called once per sample.
    tuning : EstimatorTuning, optional
        Process noises.
    x0 : (X, Y, theta)
        The known start pose, m, m, rad (the vehicle starts at rest).

    Examples
    --------
    >>> est = Estimator(Sensors(exact=False), x0=(0.0, 0.0, 0.0))
    >>> state = est.update(0.0, Measurements(0.0, 0.0, math.nan, math.nan, math.nan,
    ...                                      False, 0, 0.0, 0.0, 0.0), (0.0, 0.0))
    >>> state.v
    0.0
    """

    def __init__(self, sensors: Sensors, *, vehicle: VehicleParams | None = None,
                 rate_hz: float = 1000.0, tuning: EstimatorTuning | None = None,
                 x0: Sequence[float] = (0.0, 0.0, 0.0)):
        self.sensors = check_instance(sensors, Sensors, "sensors")
        self.vehicle = VehicleParams() if vehicle is None else check_instance(
            vehicle, VehicleParams, "vehicle")
        self.rate_hz = check_real(rate_hz, "rate_hz", RATE_HZ,
                                  owner="estimator")
        if isinstance(x0, (str, bytes)) or not hasattr(x0, "__len__") or len(x0) != 3:
            raise ParameterError(f"estimator: x0 must be X,Y,THETA (3 numbers), got {x0!r}")
        self.x0 = tuple(check_real(v, f"x0.{n}", _READING, owner="estimator")
                        for v, n in zip(x0, ("X", "Y", "theta")))
        self.design = design_estimator(self.sensors, self.vehicle, self.rate_hz, tuning)
        self._work = [0.0] * buffer_size(self.design)
        self._k = -1
        self._t = 0.0
        self._last_fix = -1

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz

    def reset(self) -> None:
        """Start again: the next :meth:`update` is the first sample, at the start pose."""
        self._k = -1
        self._last_fix = -1

    def update(self, t: float, measurements: Measurements,
               applied_voltages: Sequence[float]) -> State:
        """The state estimate at time ``t`` from this sample's measurements.

        Parameters
        ----------
        t : float
            Time of this sample, s: one sample period after the last update (the first
            update after :meth:`reset` may be at any time).
        measurements : Measurements
            This sample's measurements; a fix's ``fix_k`` is the index of the sample it
            was taken at (0: the first update).
        applied_voltages : (u_left, u_right)
            The voltages applied over the hold just ended, V (not used at the first
            update).

        Returns
        -------
        State
            ``(X, Y, theta, v, dv/dt, omega, domega/dt)``, SI units.

        Raises
        ------
        ParameterError
            A time that is not the next sample; a measurement or voltage that is not a
            finite real of magnitude at most :data:`MAX_READING` (1e9, SI units), a fix
            flag that is not a ``bool``; a fix from the future, out of order or older
            than the buffer (the latency it was designed for). The message names the
            input, and the estimator is left as it was.
        """
        m = self._check(t, measurements)
        u_l, u_r = _voltages(applied_voltages)
        if self._k < 0:
            out = estimator_start(self.design, self._work, self.x0[0], self.x0[1],
                                  self.x0[2], m)
        else:
            out = estimator_step(self.design, self._work, self._k + 1, m, u_l, u_r)
        self._k += 1
        self._t = float(t)
        if m.fix:
            self._last_fix = m.fix_k
        return out

    def _check(self, t, m) -> Measurements:
        t = check_real(t, "t", owner="estimator")
        if self._k >= 0 and abs(t - self._t - self.dt) > 1e-6 * self.dt:
            raise ParameterError(f"estimator: t = {t:g} s is not one sample ({self.dt:g} s) "
                                 f"after the last update at {self._t:g} s")
        if not isinstance(m, Measurements):
            raise ParameterError(f"estimator: measurements must be a Measurements record, "
                                 f"got {type(m).__name__}")
        names = ["phi_left", "phi_right"]
        if self.sensors.gyro:
            names.append("gyro")
        if self.sensors.current:
            names += ["torque_left", "torque_right"]
        for name in names:
            check_real(getattr(m, name), name, _READING, owner="estimator: measurements")
        if type(m.fix) is not bool:  # numpy's bool: as a bool; "yes", 1: refused
            m = m._replace(fix=check_flag(m.fix, "fix", owner="estimator: measurements"))
        if m.fix:
            if not self.sensors.pose:
                raise ParameterError("estimator: measurements: a pose fix, but the sensors "
                                     "have no pose fixes (Sensors.pose)")
            k = self._k + 1
            try:
                j = operator.index(m.fix_k)
            except TypeError:
                raise ParameterError(f"estimator: measurements: fix_k must be an integer "
                                     f"sample index, got {m.fix_k!r}") from None
            m = m._replace(fix_k=j)
            if j > k or j < k - (self.design.slots - 1) or j <= self._last_fix:
                raise ParameterError(
                    f"estimator: measurements: fix_k = {j!r} must be a sample index after "
                    f"the last fix fused and within the last {self.design.slots - 1} samples "
                    f"(this sample is {k})")
            for name in ("fix_x", "fix_y", "fix_theta"):
                check_real(getattr(m, name), name, _READING, owner="estimator: measurements")
        return m


def _voltages(u) -> tuple[float, float]:
    """``(u_left, u_right)`` as two floats within :data:`MAX_READING` (V)."""
    try:
        if isinstance(u, (str, bytes, Mapping)):
            raise TypeError
        u = list(u)
    except TypeError:
        raise ParameterError(f"estimator: applied_voltages must be (u_left, u_right), "
                             f"got {_show(u)}") from None
    if len(u) != 2:
        raise ParameterError(f"estimator: applied_voltages must be (u_left, u_right), "
                             f"got {len(u)} values")
    return (check_real(u[0], "u_left", _READING, owner="estimator"),
            check_real(u[1], "u_right", _READING, owner="estimator"))
