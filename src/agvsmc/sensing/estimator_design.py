"""The estimator's design: its tuning, and the filters it runs, computed once in Python.

:class:`EstimatorTuning` is the validated tuning (process noises, initial uncertainty).
:func:`design_estimator` turns the sensors, the nominal vehicle and the rate into an
:class:`EstimatorDesign`: numbers only (the exact ZOH channel models, the steady-state
Kalman gains of the drive channels, the pose-fix noises), which the per-sample kernel
(:mod:`agvsmc.sensing.estimator_kernel`) reads. docs/estimation.md has the equations.

The measurements of each channel are listed once, in :func:`channel_measurements`: for each
one its row (:data:`YV_DISTANCE` ...), its row of ``H`` and its noise variance. A sensor's
estimator terms here are its entry there (and its flag in the design); the kernel reads
its innovation with the same row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError
from ..plant.discrete import DiscretePlant
from ..plant.vehicle import VehicleParams, model_coefficients
from ..validation import Interval, Validated, check_instance, choice, param
from .sensors import Sensors, latency_samples

__all__ = [
    "EstimatorTuning",
    "EstimatorDesign",
    "design_estimator",
    "placeholder_design",
    "channel_models",
    "channel_measurements",
    "channel_filters",
    "kalman_gain",
    "MIN_STD",
    "YV_DISTANCE",
    "YV_TORQUE",
    "YV_ROWS",
    "YA_HEADING",
    "YA_GYRO",
    "YA_TORQUE",
    "YA_ROWS",
    "NV",
    "NA",
]

_POSITIVE_STD = Interval(0.0, 1e9, low_open=True, high_open=False)
_STD = Interval(0.0, 1e9, low_open=False, high_open=False)
#: Smallest measurement standard deviation the filter assumes (an exact measurement
#: still has rounding), in the measurement's unit.
MIN_STD = 1e-9

#: Measurements of the speed channel (the rows of :attr:`EstimatorDesign.h_v`, the columns
#: of its gain ``k_v``): the encoder distance, the torque sum of the current sensors.
YV_DISTANCE, YV_TORQUE = 0, 1
YV_ROWS = 2
#: Measurements of the attitude channel (rows of ``h_a``, columns of ``k_a``): the encoder
#: heading, the gyro, the torque difference of the current sensors.
YA_HEADING, YA_GYRO, YA_TORQUE = 0, 1, 2
YA_ROWS = 3
#: States of each channel in the design. The attitude channel's fifth, the gyro bias, is a
#: state only with a gyro: without one its row of ``phi_a`` is the identity's and its
#: input and gains are zero.
NV, NA = 4, 5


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

    method: str = choice(
        "kalman",
        ("kalman", "raw"),
        "kalman: the filters; raw: no "
        "estimator (dead reckoning from the encoders, reset to each fix "
        "on arrival, rates by finite differences)",
    )
    disturbance_noise: float = param(
        0.3, _POSITIVE_STD, "random walk of the lumped disturbance, V/sqrt(s)"
    )
    bias_noise: float = param(1e-4, _POSITIVE_STD, "random walk of the gyro bias, rad/s/sqrt(s)")
    odometry_noise: float = param(1e-3, _STD, "odometry position drift, m/sqrt(m)")
    heading_noise: float = param(1e-3, _STD, "odometry heading drift, rad/sqrt(rad)")
    initial_position_std: float = param(1e-3, _STD, "initial pose position std, m")
    initial_heading_std: float = param(1e-3, _STD, "initial pose heading std, rad")
    distance_scale_std: float = param(
        0.02,
        Interval(0.0, 0.5, low_open=False, high_open=False),
        "prior std of the odometry's distance scale error (wheel radius), relative",
    )
    heading_scale_std: float = param(
        0.04,
        Interval(0.0, 0.5, low_open=False, high_open=False),
        "prior std of the odometry's heading scale error (radius / track), relative",
    )
    slip_turn: float = param(
        0.2,
        Interval(0.0, 10.0, low_open=False, high_open=False),
        "wheel-spin gate: share of the gyro's turn by which the encoders' turn in a "
        "sample may differ from it before the excess is taken as spin (0: no gate)",
    )


class EstimatorDesign(NamedTuple):
    """Everything the kernel (:func:`~agvsmc.sensing.estimator_kernel.estimator_step`)
    needs, as numbers. Matrices are tuples of rows; a measurement the sensors lack has a
    zero row in ``h`` and a zero column in ``k``."""

    T: float
    r: float  # nominal wheel radius, m
    l: float  # nominal track, m
    phi_v: tuple  # (NV, NV): speed channel [s, v, dv/dt, d_v]
    gam_v: tuple  # (NV,)
    h_v: tuple  # (YV_ROWS, NV): encoder distance, torque sum
    k_v: tuple  # (NV, YV_ROWS)
    phi_a: tuple  # (NA, NA): attitude channel [psi, omega, domega/dt, d_a, b]
    gam_a: tuple  # (NA,)
    h_a: tuple  # (YA_ROWS, NA): encoder heading, gyro, torque difference
    k_a: tuple  # (NA, YA_ROWS)
    gyro: bool
    current: bool
    plant: DiscretePlant  # the nominal plant (odometry quadrature)
    pose: bool
    q_pos: float  # m^2 per m travelled
    q_head: float  # rad^2 per rad turned
    r_pos: float  # fix position variance, m^2
    r_head: float  # fix heading variance, rad^2
    p0_pos: float
    p0_head: float
    p0_scale: float  # prior variance of the distance scale error
    p0_hscale: float  # prior variance of the heading scale error
    slots: int  # ring buffer of odometry poses
    raw: bool  # no estimator: dead reckoning and finite differences
    gate_turn: float  # wheel-spin gate on the encoders' turn: allowed excess, rad
    gate_turn_share: float  # ... plus this share of the gyro's turn (0: no gate)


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
    h = T / 2.0**m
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


def channel_measurements(sensors: Sensors, vehicle: VehicleParams, T: float):
    """What each channel measures with ``sensors``: for each measurement its row
    (:data:`YV_DISTANCE`, ... :data:`YA_TORQUE`), its row of ``H`` on the channel's
    states (the attitude channel's 5: with the gyro bias) and its noise variance.

    Parameters
    ----------
    sensors : Sensors
    vehicle : VehicleParams
        The nominal vehicle.
    T : float
        Sample period, s.

    Returns
    -------
    speed, attitude : list of (int, list of float, float)
    """
    r, l = vehicle.r, vehicle.l
    step = 2.0 * math.pi / sensors.encoder_counts
    speed = [(YV_DISTANCE, [1.0, 0.0, 0.0, 0.0], max((r * step) ** 2 / 24.0, MIN_STD**2))]
    attitude = [
        (YA_HEADING, [1.0, 0.0, 0.0, 0.0, 0.0], max((r * step) ** 2 / (6.0 * l * l), MIN_STD**2))
    ]
    if sensors.gyro:
        var_g = max((sensors.gyro_noise / math.sqrt(T)) ** 2, MIN_STD**2)
        attitude.append((YA_GYRO, [0.0, 1.0, 0.0, 0.0, 1.0], var_g))
    if sensors.current:
        var_t = 2.0 * (sensors.current_noise**2 + sensors.current_step**2 / 12.0)
        var_t = max(var_t, MIN_STD**2)
        speed.append((YV_TORQUE, [0.0, 0.0, vehicle.S_v, -1.0 / vehicle.k_R], var_t))
        attitude.append((YA_TORQUE, [0.0, 0.0, vehicle.S_theta, -1.0 / vehicle.k_R, 0.0], var_t))
    return speed, attitude


def channel_filters(
    sensors: Sensors, vehicle: VehicleParams, rate_hz: float, tuning: EstimatorTuning
):
    """The two channel filters: for each, ``(Phi, Gamma, H, K, P, Q, R)`` on the states
    and measurements the sensors have (the speed channel always 4 states; the attitude
    channel 5 with a gyro, else 4), the measurements in the order of
    :func:`channel_measurements`.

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
    speed, attitude = channel_measurements(sensors, vehicle, T)
    qd = tuning.disturbance_noise
    # speed channel
    G = np.zeros((4, 1))
    G[3, 0] = qd
    Q_v = _process_noise(A_v, G, T)
    H_v, R_v = np.array([h for _, h, _ in speed]), np.diag([var for _, _, var in speed])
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
    H_a = np.array([h[:n] for _, h, _ in attitude])
    R_a = np.diag([var for _, _, var in attitude])
    K_a, P_a = kalman_gain(ph, H_a, Q_a, R_a)
    return ((phi_v, gam_v, H_v, K_v, P_v, Q_v, R_v), (ph, gam_a[:n], H_a, K_a, P_a, Q_a, R_a))


def _rows(a) -> tuple:
    """A matrix as a tuple of rows of floats."""
    return tuple(tuple(float(x) for x in row) for row in np.asarray(a))


def _vector(a) -> tuple:
    return tuple(float(x) for x in np.asarray(a))


def design_estimator(
    sensors: Sensors, vehicle: VehicleParams, rate_hz: float, tuning: EstimatorTuning | None = None
) -> EstimatorDesign:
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
    tuning = (
        EstimatorTuning() if tuning is None else check_instance(tuning, EstimatorTuning, "tuning")
    )
    if tuning.method == "raw":  # no filters: only the geometry and the rate are used
        return placeholder_design(vehicle, rate_hz, sensors=sensors)
    T = 1.0 / rate_hz
    try:
        speed, att = channel_filters(sensors, vehicle, rate_hz, tuning)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(
            f"estimator: no steady-state Kalman filter for these sensors "
            f"and noises (disturbance_noise={tuning.disturbance_noise:g}, "
            f"bias_noise={tuning.bias_noise:g}: {exc})"
        ) from None
    rows_v, rows_a = channel_measurements(sensors, vehicle, T)
    phi_v, gam_v, H_v, K_v = speed[:4]
    ph, ga, H_a, K_a = att[:4]
    n = ph.shape[0]
    phi_a = np.eye(NA)
    phi_a[:n, :n] = ph
    gam_a = np.zeros(NA)
    gam_a[:n] = ga
    # each measurement in its row; the rows of the measurements the sensors lack are zero
    hv = np.zeros((YV_ROWS, NV))
    kv = np.zeros((NV, YV_ROWS))
    for j, (row, _, _) in enumerate(rows_v):
        hv[row] = H_v[j]
        kv[:, row] = K_v[:, j]
    ha = np.zeros((YA_ROWS, NA))
    ka = np.zeros((NA, YA_ROWS))
    for j, (row, _, _) in enumerate(rows_a):
        ha[row, :n] = H_a[j]
        ka[:n, row] = K_a[:, j]
    latency = latency_samples(sensors.fix_window, T) if sensors.pose else 0
    return EstimatorDesign(
        T=T,
        r=vehicle.r,
        l=vehicle.l,
        phi_v=_rows(phi_v),
        gam_v=_vector(gam_v),
        h_v=_rows(hv),
        k_v=_rows(kv),
        phi_a=_rows(phi_a),
        gam_a=_vector(gam_a),
        h_a=_rows(ha),
        k_a=_rows(ka),
        gyro=bool(sensors.gyro),
        current=bool(sensors.current),
        plant=DiscretePlant.from_params(vehicle, T),
        pose=bool(sensors.pose),
        q_pos=tuning.odometry_noise**2,
        q_head=tuning.heading_noise**2,
        r_pos=max(sensors.pose_position_noise, MIN_STD) ** 2,
        r_head=max(sensors.pose_heading_noise, MIN_STD) ** 2,
        p0_pos=tuning.initial_position_std**2,
        p0_head=tuning.initial_heading_std**2,
        p0_scale=tuning.distance_scale_std**2 if sensors.pose else 0.0,
        p0_hscale=tuning.heading_scale_std**2 if sensors.pose else 0.0,
        slots=latency + 2,
        raw=tuning.method == "raw",
        **spin_gates(sensors, vehicle, T, tuning),
    )


#: The wheel-spin gate's allowance (docs/estimation.md, "Wheel spin"): gyro noise in
#: standard deviations, encoder counts, and the largest yaw acceleration over a sample
#: (rad/s^2).
GATE_SIGMAS, GATE_COUNTS, GATE_YAW_ACCELERATION = 5.0, 2.0, 20.0


def spin_gates(sensors: Sensors, vehicle: VehicleParams, T: float, tuning: EstimatorTuning):
    """The wheel-spin gate's allowance per sample (the design's ``gate_*`` fields).

    The encoders' turn over a sample may differ from the gyro's by ``GATE_SIGMAS``
    standard deviations of the gyro's turn, the turn of ``GATE_COUNTS`` encoder counts,
    the gyro's reading at the sample against its mean over it at a yaw acceleration of
    ``GATE_YAW_ACCELERATION`` (``a T^2 / 2``), and ``slip_turn`` of the
    gyro's turn; the excess is wheel spin, and the encoders' heading offset moves by it
    (docs/estimation.md).

    Parameters
    ----------
    sensors : Sensors
    vehicle : VehicleParams
        The nominal vehicle.
    T : float
        Sample period, s.
    tuning : EstimatorTuning

    Returns
    -------
    dict
        ``gate_turn`` (rad) and ``gate_turn_share`` (0: no gate; without a gyro, none).
    """
    count = vehicle.r * 2.0 * math.pi / sensors.encoder_counts  # m of wheel a count
    return {
        "gate_turn": (
            GATE_SIGMAS * sensors.gyro_noise * math.sqrt(T)
            + GATE_COUNTS * count / vehicle.l
            + 0.5 * GATE_YAW_ACCELERATION * T * T
        ),
        "gate_turn_share": tuning.slip_turn if sensors.gyro else 0.0,
    }


def placeholder_design(
    vehicle: VehicleParams, rate_hz: float, *, sensors: Sensors | None = None
) -> EstimatorDesign:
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
    latency = latency_samples(sensors.fix_window, T) if pose and sensors is not None else 0
    zeros = lambda rows, cols: _rows(np.zeros((rows, cols)))  # noqa: E731
    return EstimatorDesign(
        T=T,
        r=vehicle.r,
        l=vehicle.l,
        phi_v=zeros(NV, NV),
        gam_v=(0.0,) * NV,
        h_v=zeros(YV_ROWS, NV),
        k_v=zeros(NV, YV_ROWS),
        phi_a=zeros(NA, NA),
        gam_a=(0.0,) * NA,
        h_a=zeros(YA_ROWS, NA),
        k_a=zeros(NA, YA_ROWS),
        gyro=False,
        current=False,
        plant=DiscretePlant.from_params(vehicle, T),
        pose=pose,
        q_pos=0.0,
        q_head=0.0,
        r_pos=1.0,
        r_head=1.0,
        p0_pos=0.0,
        p0_head=0.0,
        p0_scale=0.0,
        p0_hscale=0.0,
        slots=latency + 2,
        raw=True,
        gate_turn=0.0,
        gate_turn_share=0.0,
    )
