"""The estimator's kernel: one sample, in plain floats, compiled for the batch engine.

Three parts, one design (docs/estimation.md; the numbers: :mod:`.estimator_design`):

* **Drive channels** -- a Kalman filter on the exact zero-order-hold model of the nominal
  drive (Eq 31-33) for each channel: speed ``[s, v, dv/dt, d_v]`` (``s`` the distance the
  encoders count, ``d_v`` the lumped disturbance as a voltage on ``u'_1``) and attitude
  ``[psi, omega, domega/dt, d_a, b]`` (``psi`` the encoder heading, ``d_a`` the disturbance
  on ``u'_2``, ``b`` the gyro bias). Inputs: the voltages the controller applied.
  Measurements: encoder distance and heading, the gyro, the motor torques (current
  sensors); the encoders' turn beyond the gyro's and an allowance is wheel spin, kept
  out (:func:`.estimator_design.spin_gates`). Steady-state gains. Accelerations come from the model, never from
  differences.
* **Odometry** -- the position integrated over each hold with the same quadrature as the
  plant (:func:`agvsmc.plant.plant_step`) from the estimated channels, and moved with each
  correction of ``s``.
* **Pose fixes** -- the world pose is the odometry pose under a correction transform
  ``(dX, dY, dtheta)`` (map -> odometry) and two scale errors, estimated by an extended
  Kalman filter from the fixes. A fix taken ``L`` samples ago is compared with the
  odometry pose of that sample (kept in a ring buffer) and its covariance then; the
  odometry since does not depend on the correction, so the update is exactly the one an
  undelayed fix would have made, replayed forward.

The state between samples is named, not laid out by hand: an :class:`EstimatorState`
(the channel states, the pose correction and its covariance ``P`` as a matrix, the
odometry, the scratch of a fix) and a ring of :class:`RingSlot` (the odometry of each of the
last ``slots`` samples), together an :class:`EstimatorMemory`. Their fields and shapes are
listed once (:data:`STATE_FIELDS`, :data:`SLOT_FIELDS`); the entries of the state vectors
are named by the constants below (``xv[XV_V]``, ``c[C_EPS_S]``, ``q[Q_HEAD]``), and every
matrix entry is read as ``P[i][j]``.

Two forms of the same memory, read by the same code: :func:`estimator_memory` makes numpy
structured arrays (records; the compiled loop's: a record is passed by a pointer, with no
reference count), :func:`estimator_memory_lists` named tuples of Python lists (the
:class:`~.estimator.Estimator` object's and the single run's: plain floats are fastest in
Python). ``memory.state`` is a one-element array (list) of the state, so that the record
read from it lives as long as the array.

:func:`estimator_start` starts at the known pose, :func:`estimator_step` does one sample.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from .. import _jit
from ..plant.discrete import plant_step
from ..plant.vehicle import State
from .sensors import Measurements
from .estimator_design import NA, NV, YA_GYRO, YA_HEADING, YA_TORQUE, YV_DISTANCE, YV_TORQUE

__all__ = [
    "EstimatorState",
    "RingSlot",
    "EstimatorMemory",
    "STATE_FIELDS",
    "SLOT_FIELDS",
    "STATE_DTYPE",
    "SLOT_DTYPE",
    "estimator_memory",
    "estimator_memory_lists",
    "estimator_start",
    "estimator_step",
    "XV_S",
    "XV_V",
    "XV_DV",
    "XV_D",
    "XA_PSI",
    "XA_OMEGA",
    "XA_DOMEGA",
    "XA_D",
    "XA_B",
    "C_DX",
    "C_DY",
    "C_DTHETA",
    "C_EPS_S",
    "C_EPS_THETA",
    "NC",
    "Q_POS",
    "Q_HEAD",
    "Q_M00",
    "Q_M01",
    "Q_M11",
    "Q_N0",
    "Q_N1",
    "NQ",
    "F_DROPPED",
    "F_COASTED",
    "F_LAST_FIX",
    "NF",
    "estimator_coast",
    "fix_usable",
]

#: Entries of the speed channel's state ``xv``: distance (m), speed, acceleration, the
#: disturbance (V on ``u'_1``).
XV_S, XV_V, XV_DV, XV_D = 0, 1, 2, 3
#: Entries of the attitude channel's state ``xa``: encoder heading (rad), yaw rate, yaw
#: acceleration, the disturbance (V on ``u'_2``), the gyro bias (rad/s).
XA_PSI, XA_OMEGA, XA_DOMEGA, XA_D, XA_B = 0, 1, 2, 3, 4
#: Entries of the pose correction ``c`` (and the rows and columns of its covariance ``P``):
#: translation (m), rotation (rad), distance-scale and heading-scale errors.
C_DX, C_DY, C_DTHETA, C_EPS_S, C_EPS_THETA = 0, 1, 2, 3, 4
NC = 5
#: Entries of the cumulative process noise ``q``: position (m^2), heading (rad^2), and the
#: heading drift's moment arms ``M`` (``M00, M01, M11``, m^2 rad^2) and ``n`` (m rad^2).
Q_POS, Q_HEAD, Q_M00, Q_M01, Q_M11, Q_N0, Q_N1 = 0, 1, 2, 3, 4, 5, 6
NQ = 7
#: Entries of the fault counters ``faults``: pose fixes dropped (too old for the ring, out
#: of order, or from the future), samples propagated without measurements (a skipped
#: sample), and the sample index of the last fix fused (-1: none yet).
F_DROPPED, F_COASTED, F_LAST_FIX = 0, 1, 2
NF = 3


#: The fields of :class:`EstimatorState` and their shapes.
STATE_FIELDS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("xv", (NV,)),
    ("xa", (NA,)),
    ("c", (NC,)),
    ("P", (NC, NC)),
    ("cs", (2,)),
    ("odo", (2,)),
    ("offset", (2,)),
    ("encoder_heading", (1,)),
    ("start", (3,)),
    ("ab", (4,)),
    ("q", (NQ,)),
    ("q_fix", (NQ,)),
    ("H", (3, NC)),
    ("PH", (NC, 3)),
    ("S", (3, 3)),
    ("S_inv", (3, 3)),
    ("G", (NC, 3)),
    ("faults", (NF,)),
)
#: The fields of :class:`RingSlot` and their shapes.
SLOT_FIELDS: tuple[tuple[str, tuple[int, ...]], ...] = (("pose", (3,)), ("ab", (4,)), ("q", (NQ,)))


class EstimatorState(NamedTuple):
    """The estimator's state between samples (SI units), as named lists (Python) or as a
    record of :data:`STATE_DTYPE` with the same fields (compiled).

    The vectors' entries are named by the module's constants; ``P`` and the scratch are
    matrices (rows).
    """

    xv: Any  # (NV,) speed channel: s, v, dv/dt, d_v (XV_*)
    xa: Any  # (NA,) attitude channel: psi, omega, domega/dt, d_a, b (XA_*)
    c: Any  # (NC,) pose correction: dX, dY, dtheta, eps_s, eps_theta (C_*)
    P: Any  # (NC, NC) its covariance (at the last fix)
    cs: Any  # (2,) cos and sin of dtheta (it changes only at a fix)
    odo: Any  # (2,) odometry position X_o, Y_o
    offset: Any  # (2,) the encoder distance and heading at the start (and the spin cut)
    encoder_heading: Any  # (1,) the encoders' heading at the last sample (the spin gate's)
    start: Any  # (3,) the start pose X_0, Y_0, theta_0
    ab: Any  # (4,) the displacement's heading-scale sensitivities A_x, A_y, B_x, B_y
    q: Any  # (NQ,) cumulative process noise of the correction (Q_*)
    q_fix: Any  # (NQ,) ``q`` at the time of ``P``
    H: Any  # (3, NC) scratch of a fix: the Jacobian (rows: X, Y, theta)
    PH: Any  # (NC, 3) P H^T
    S: Any  # (3, 3) the innovation's covariance
    S_inv: Any  # (3, 3) its inverse
    G: Any  # (NC, 3) the gain
    faults: Any  # (NF,) fixes dropped, samples coasted, the last fix fused (F_*)


class RingSlot(NamedTuple):
    """The odometry of one sample, kept for a pose fix taken then (slot ``k % slots``)."""

    pose: Any  # (3,) X_o, Y_o, psi
    ab: Any  # (4,) the state's ``ab``
    q: Any  # (NQ,) the state's ``q``


class EstimatorMemory(NamedTuple):
    """Everything the estimator keeps between samples."""

    state: Any  # one EstimatorState (a one-element array or list)
    ring: Any  # ``slots`` RingSlot


assert EstimatorState._fields == tuple(name for name, _ in STATE_FIELDS)
assert RingSlot._fields == tuple(name for name, _ in SLOT_FIELDS)
#: :class:`EstimatorState` and :class:`RingSlot` as numpy records (the compiled form).
STATE_DTYPE = np.dtype([(name, np.float64, shape) for name, shape in STATE_FIELDS])
SLOT_DTYPE = np.dtype([(name, np.float64, shape) for name, shape in SLOT_FIELDS])


@_jit.twin
def estimator_memory(slots: int):
    """A zeroed memory of numpy records, with a ring of ``slots`` samples
    (:attr:`~.estimator_design.EstimatorDesign.slots`): the compiled loop's.

    Parameters
    ----------
    slots : int

    Returns
    -------
    EstimatorMemory
        ``state``: shape (1,) of :data:`STATE_DTYPE`; ``ring``: shape (slots,) of
        :data:`SLOT_DTYPE`.
    """
    return EstimatorMemory(np.zeros(1, dtype=STATE_DTYPE), np.zeros(slots, dtype=SLOT_DTYPE))


def estimator_memory_lists(slots: int) -> EstimatorMemory:
    """:func:`estimator_memory` as named tuples of Python lists of floats (matrices: lists
    of rows), for the kernel run as Python.

    Parameters
    ----------
    slots : int

    Returns
    -------
    EstimatorMemory
    """

    def zeros(fields):
        return [np.zeros(shape).tolist() for _, shape in fields]

    return EstimatorMemory(
        [EstimatorState(*zeros(STATE_FIELDS))],
        [RingSlot(*zeros(SLOT_FIELDS)) for _ in range(slots)],
    )


@_jit.twin
def _zero_vector(a) -> None:
    """Every entry of the vector ``a`` to zero."""
    for i in range(len(a)):
        a[i] = 0.0


@_jit.twin
def _zero_matrix(a) -> None:
    """Every entry of the matrix ``a`` (rows) to zero."""
    for i in range(len(a)):
        _zero_vector(a[i])


@_jit.twin
def _clear(st, ring) -> None:
    """Every entry of the state ``st`` and of the ring to zero."""
    _zero_vector(st.xv)
    _zero_vector(st.xa)
    _zero_vector(st.c)
    _zero_matrix(st.P)
    _zero_vector(st.cs)
    _zero_vector(st.odo)
    _zero_vector(st.offset)
    _zero_vector(st.encoder_heading)
    _zero_vector(st.start)
    _zero_vector(st.ab)
    _zero_vector(st.q)
    _zero_vector(st.q_fix)
    _zero_matrix(st.H)
    _zero_matrix(st.PH)
    _zero_matrix(st.S)
    _zero_matrix(st.S_inv)
    _zero_matrix(st.G)
    _zero_vector(st.faults)
    for i in range(len(ring)):
        slot = ring[i]
        _zero_vector(slot.pose)
        _zero_vector(slot.ab)
        _zero_vector(slot.q)


@_jit.twin
def _encoder_readings(design, st, m):
    """Encoder distance (from the start) and heading (from the start heading), m, rad."""
    s = 0.5 * design.r * (m.phi_left + m.phi_right) - st.offset[0]
    psi = design.r * (m.phi_right - m.phi_left) / design.l - st.offset[1]
    return s, psi


@_jit.twin
def _corrected(st, x: float, y: float, ax: float, ay: float, bx: float, by: float):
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
    e = st.c[C_EPS_THETA]
    vx = x + e * (ax + e * bx)
    vy = y + e * (ay + e * by)
    c = st.cs[0]
    s = st.cs[1]
    k = 1.0 + st.c[C_EPS_S]
    return k * (c * vx - s * vy), k * (s * vx + c * vy), vx, vy, c, s, k


@_jit.twin
def _world_pose(st):
    """The odometry pose under the correction: ``X_w = X_0 + dX + W`` (:func:`_corrected`),
    ``theta_w = psi + dtheta + eps_theta (psi - theta_0)``."""
    start = st.start
    ab = st.ab
    wx, wy, _, _, _, _, _ = _corrected(
        st, st.odo[0] - start[0], st.odo[1] - start[1], ab[0], ab[1], ab[2], ab[3]
    )
    c = st.c
    psi = st.xa[XA_PSI]
    th = psi + c[C_DTHETA] + c[C_EPS_THETA] * (psi - start[2])
    return start[0] + c[C_DX] + wx, start[1] + c[C_DY] + wy, th


@_jit.twin
def _output(st):
    """The estimate in world units: the rates scaled by the estimated scale errors."""
    X, Y, th = _world_pose(st)
    ks = 1.0 + st.c[C_EPS_S]
    kh = 1.0 + st.c[C_EPS_THETA]
    return State(
        X, Y, th, ks * st.xv[XV_V], ks * st.xv[XV_DV], kh * st.xa[XA_OMEGA], kh * st.xa[XA_DOMEGA]
    )


@_jit.twin
def _store(design, st, ring, k: int) -> None:
    """Keep sample ``k``'s odometry in its slot of the ring."""
    slot = ring[k % design.slots]
    pose = slot.pose
    pose[0] = st.odo[0]
    pose[1] = st.odo[1]
    pose[2] = st.xa[XA_PSI]
    ab = slot.ab
    for i in range(4):
        ab[i] = st.ab[i]
    q = slot.q
    for i in range(NQ):
        q[i] = st.q[i]


@_jit.twin
def estimator_start(design, memory, X0: float, Y0: float, theta0: float, m):
    """Start at the known pose ``(X0, Y0, theta0)`` at rest with the first measurements.

    Parameters
    ----------
    design : EstimatorDesign
    memory : EstimatorMemory
        Overwritten (:func:`estimator_memory` or :func:`estimator_memory_lists` of
        ``design.slots``).
    X0, Y0, theta0 : float
        The start pose, m, m, rad.
    m : Measurements
        The measurements at the start (the encoders count from here).

    Returns
    -------
    State
    """
    st = memory.state[0]
    ring = memory.ring
    _clear(st, ring)
    st.offset[0] = 0.5 * design.r * (m.phi_left + m.phi_right)
    st.offset[1] = design.r * (m.phi_right - m.phi_left) / design.l - theta0
    st.xa[XA_PSI] = theta0
    st.encoder_heading[0] = theta0
    st.odo[0] = X0
    st.odo[1] = Y0
    st.start[0] = X0
    st.start[1] = Y0
    st.start[2] = theta0
    st.cs[0] = 1.0
    P = st.P
    P[C_DX][C_DX] = design.p0_pos
    P[C_DY][C_DY] = design.p0_pos
    P[C_DTHETA][C_DTHETA] = design.p0_head
    P[C_EPS_S][C_EPS_S] = design.p0_scale
    P[C_EPS_THETA][C_EPS_THETA] = design.p0_hscale
    st.faults[F_LAST_FIX] = -1.0
    _store(design, st, ring, 0)
    use_fix = _fix_check(design, st, 0, m)
    if design.raw:
        return State(X0, Y0, theta0, 0.0, 0.0, 0.0, 0.0)
    if use_fix:
        _fix_update(design, st, ring, m)
    return _output(st)


@_jit.twin
def estimator_step(design, memory, k: int, m, u_left: float, u_right: float):
    """One sample of the estimator.

    Predict from the last sample with the voltages applied over the hold (and the
    estimated disturbances), correct with the measurements, fuse a pose fix if one
    arrives and is usable (:func:`fix_usable`; one that is not is dropped and counted in
    ``faults[F_DROPPED]``).

    Parameters
    ----------
    design : EstimatorDesign
    memory : EstimatorMemory
        The memory (:func:`estimator_start` first).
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
    st = memory.state[0]
    ring = memory.ring
    use_fix = _fix_check(design, st, k, m)
    if design.raw:
        return _raw_step(design, st, m, use_fix)
    _advance(design, st, ring, k, m, u_left, u_right, True)
    if use_fix:
        _fix_update(design, st, ring, m)
    return _output(st)


@_jit.twin
def estimator_coast(design, memory, k: int, u_left: float, u_right: float):
    """Sample ``k`` without measurements (a skipped sample: the control computation
    overran its timer, or the readings did not come): the prediction alone, with the
    voltages applied over the last hold, counted in ``faults[F_COASTED]``.

    Parameters
    ----------
    design : EstimatorDesign
    memory : EstimatorMemory
        The memory (:func:`estimator_start` first).
    k : int
        The skipped sample's index (the last one plus one).
    u_left, u_right : float
        The voltages applied over the last hold, V.

    Returns
    -------
    State
        The predicted state at sample ``k``.
    """
    st = memory.state[0]
    ring = memory.ring
    st.faults[F_COASTED] += 1.0
    if design.raw:
        return _raw_coast(design, st)
    nothing = Measurements(0.0, 0.0, math.nan, math.nan, math.nan, False, 0, 0.0, 0.0, 0.0)
    _advance(design, st, ring, k, nothing, u_left, u_right, False)
    return _output(st)


@_jit.twin
def fix_usable(design, st, k: int, fix_k: int) -> bool:
    """Whether a pose fix taken at sample ``fix_k`` can be fused at sample ``k``: not from
    the future, within the ring (taken at most ``slots - 1`` samples ago: the latency the
    design covers) and after the last fix fused.

    Parameters
    ----------
    design : EstimatorDesign
    st : EstimatorState
    k, fix_k : int
        This sample's index and the fix's.

    Returns
    -------
    bool
    """
    return k - design.slots < fix_k <= k and fix_k > st.faults[F_LAST_FIX]


@_jit.twin
def _fix_check(design, st, k: int, m) -> bool:
    """Whether sample ``k`` fuses the fix of ``m``: there is one, the sensors have pose
    fixes and it is usable (:func:`fix_usable`; then it is the last fix fused). A fix that
    is not usable is counted dropped."""
    if not m.fix or not design.pose:
        return False
    if fix_usable(design, st, k, m.fix_k):
        st.faults[F_LAST_FIX] = float(m.fix_k)
        return True
    st.faults[F_DROPPED] += 1.0
    return False


@_jit.twin
def _advance(design, st, ring, k: int, m, u_left: float, u_right: float, measured: bool):
    """Predict sample ``k`` from the last one and, if ``measured``, correct it with the
    readings of ``m`` (the pose fix apart: :func:`_fix_check`, :func:`_fix_update`)."""
    u1 = u_left + u_right
    u2 = u_right - u_left
    xv = st.xv
    xa = st.xa
    s_old = xv[XV_S]
    psi_old = xa[XA_PSI]
    # odometry over the hold: the plant's quadrature from the estimated channels
    dv = xv[XV_D]
    da = xa[XA_D]
    x = State(st.odo[0], st.odo[1], xa[XA_PSI], xv[XV_V], xv[XV_DV], xa[XA_OMEGA], xa[XA_DOMEGA])
    nxt = plant_step(design.plant, x, u_left + 0.5 * (dv - da), u_right + 0.5 * (dv + da))
    # speed channel: predict and correct (with the innovation of each measurement, zero
    # for one the sensors lack)
    p = design.phi_v
    g = design.gam_v
    x0 = xv[0]
    x1 = xv[1]
    x2 = xv[2]
    x3 = xv[3]
    rv = p[0]
    y0 = rv[0] * x0 + rv[1] * x1 + rv[2] * x2 + rv[3] * x3 + g[0] * u1
    rv = p[1]
    y1 = rv[0] * x0 + rv[1] * x1 + rv[2] * x2 + rv[3] * x3 + g[1] * u1
    rv = p[2]
    y2 = rv[0] * x0 + rv[1] * x1 + rv[2] * x2 + rv[3] * x3 + g[2] * u1
    rv = p[3]
    y3 = rv[0] * x0 + rv[1] * x1 + rv[2] * x2 + rv[3] * x3 + g[3] * u1
    s_meas, psi_meas = _encoder_readings(design, st, m)
    if measured and design.gate_turn_share > 0.0:
        # wheel spin: the encoders' turn over the sample beyond the gyro's and the
        # sample's allowance is the wheels', not the body's; the encoders' heading
        # offset takes that excess (docs/estimation.md, "Wheel spin")
        turn_gyro = design.T * (m.gyro - xa[XA_B])
        excess = (psi_meas - st.encoder_heading[0]) - turn_gyro
        allowed = design.gate_turn + design.gate_turn_share * abs(turn_gyro)
        if abs(excess) > allowed:
            cut = excess - math.copysign(allowed, excess)
            st.offset[1] += cut
            psi_meas -= cut
    hv = design.h_v[YV_DISTANCE]
    e_dist = 0.0
    if measured:
        e_dist = s_meas - (hv[0] * y0 + hv[1] * y1 + hv[2] * y2 + hv[3] * y3)
    e_torque = 0.0
    if measured and design.current:
        hv = design.h_v[YV_TORQUE]
        e_torque = (m.torque_left + m.torque_right) - (
            hv[0] * y0 + hv[1] * y1 + hv[2] * y2 + hv[3] * y3
        )
    Kv = design.k_v
    xv[0] = y0 + Kv[0][YV_DISTANCE] * e_dist + Kv[0][YV_TORQUE] * e_torque
    xv[1] = y1 + Kv[1][YV_DISTANCE] * e_dist + Kv[1][YV_TORQUE] * e_torque
    xv[2] = y2 + Kv[2][YV_DISTANCE] * e_dist + Kv[2][YV_TORQUE] * e_torque
    xv[3] = y3 + Kv[3][YV_DISTANCE] * e_dist + Kv[3][YV_TORQUE] * e_torque
    # attitude channel
    p = design.phi_a
    g = design.gam_a
    a0 = xa[0]
    a1 = xa[1]
    a2 = xa[2]
    a3 = xa[3]
    a4 = xa[4]
    ra = p[0]
    pred0 = ra[0] * a0 + ra[1] * a1 + ra[2] * a2 + ra[3] * a3 + ra[4] * a4 + g[0] * u2
    ra = p[1]
    pred1 = ra[0] * a0 + ra[1] * a1 + ra[2] * a2 + ra[3] * a3 + ra[4] * a4 + g[1] * u2
    ra = p[2]
    pred2 = ra[0] * a0 + ra[1] * a1 + ra[2] * a2 + ra[3] * a3 + ra[4] * a4 + g[2] * u2
    ra = p[3]
    pred3 = ra[0] * a0 + ra[1] * a1 + ra[2] * a2 + ra[3] * a3 + ra[4] * a4 + g[3] * u2
    ra = p[4]
    pred4 = ra[0] * a0 + ra[1] * a1 + ra[2] * a2 + ra[3] * a3 + ra[4] * a4 + g[4] * u2
    ha = design.h_a[YA_HEADING]
    f_head = 0.0
    if measured:
        f_head = psi_meas - (
            ha[0] * pred0 + ha[1] * pred1 + ha[2] * pred2 + ha[3] * pred3 + ha[4] * pred4
        )
    f_gyro = 0.0
    f_torque = 0.0
    if measured and design.gyro:
        ha = design.h_a[YA_GYRO]
        f_gyro = m.gyro - (
            ha[0] * pred0 + ha[1] * pred1 + ha[2] * pred2 + ha[3] * pred3 + ha[4] * pred4
        )
    if measured and design.current:
        ha = design.h_a[YA_TORQUE]
        f_torque = (m.torque_right - m.torque_left) - (
            ha[0] * pred0 + ha[1] * pred1 + ha[2] * pred2 + ha[3] * pred3 + ha[4] * pred4
        )
    Ka = design.k_a
    ka = Ka[0]
    xa[0] = pred0 + ka[YA_HEADING] * f_head + ka[YA_GYRO] * f_gyro + ka[YA_TORQUE] * f_torque
    ka = Ka[1]
    xa[1] = pred1 + ka[YA_HEADING] * f_head + ka[YA_GYRO] * f_gyro + ka[YA_TORQUE] * f_torque
    ka = Ka[2]
    xa[2] = pred2 + ka[YA_HEADING] * f_head + ka[YA_GYRO] * f_gyro + ka[YA_TORQUE] * f_torque
    ka = Ka[3]
    xa[3] = pred3 + ka[YA_HEADING] * f_head + ka[YA_GYRO] * f_gyro + ka[YA_TORQUE] * f_torque
    ka = Ka[4]
    xa[4] = pred4 + ka[YA_HEADING] * f_head + ka[YA_GYRO] * f_gyro + ka[YA_TORQUE] * f_torque
    # the spin gate's last reading (a sample without one: as the estimate turned)
    st.encoder_heading[0] = psi_meas if measured else st.encoder_heading[0] + xa[XA_PSI] - psi_old
    # odometry: the quadrature's position, moved along the (midpoint) heading by the
    # correction of s
    ds = xv[XV_S] - y0
    psi = xa[XA_PSI]
    mid = 0.5 * (psi + psi_old)
    cm = math.cos(mid)
    sm = math.sin(mid)
    odo = st.odo
    odo[0] = nxt.X + ds * cm
    odo[1] = nxt.Y + ds * sm
    # drift of the odometry from the world: process noise of the correction. A heading
    # drift turns the path about where the vehicle is, not about the start: in the
    # correction's terms a turn dtheta with the translation (D_y, -D_x) dtheta, D the
    # odometry displacement from the start (rotated to the world at the next fix)
    step = xv[XV_S] - s_old
    qh = design.q_head * abs(psi - psi_old)
    start = st.start
    dx = odo[0] - start[0]
    dy = odo[1] - start[1]
    q = st.q
    q[Q_POS] += design.q_pos * abs(step)
    q[Q_HEAD] += qh
    q[Q_M00] += qh * dy * dy
    q[Q_M01] -= qh * dx * dy
    q[Q_M11] += qh * dx * dx
    q[Q_N0] += qh * dy
    q[Q_N1] -= qh * dx
    # the displacement's sensitivity to the heading scale (midpoint heading)
    e = mid - start[2]
    ab = st.ab
    ab[0] -= step * e * sm
    ab[1] += step * e * cm
    half = 0.5 * step * e * e
    ab[2] -= half * cm
    ab[3] -= half * sm
    _store(design, st, ring, k)


@_jit.twin
def _raw_step(design, st, m, use_fix: bool):
    """No estimator: the pose by dead reckoning from the encoder increments (midpoint
    heading), replaced by each fix as it arrives (its latency ignored); speeds and
    accelerations by finite differences of the encoder readings."""
    T = design.T
    xv = st.xv
    xa = st.xa
    odo = st.odo
    s, psi = _encoder_readings(design, st, m)
    ds = s - xv[XV_S]
    dpsi = psi - xa[XA_PSI]
    v = ds / T
    w = dpsi / T
    heading = xa[XA_PSI] + st.c[C_DTHETA] + 0.5 * dpsi
    odo[0] += ds * math.cos(heading)
    odo[1] += ds * math.sin(heading)
    xv[XV_DV] = (v - xv[XV_V]) / T
    xa[XA_DOMEGA] = (w - xa[XA_OMEGA]) / T
    xv[XV_S] = s
    xv[XV_V] = v
    xa[XA_PSI] = psi
    xa[XA_OMEGA] = w
    if use_fix:
        odo[0] = m.fix_x
        odo[1] = m.fix_y
        st.c[C_DTHETA] = m.fix_theta - psi
    return State(odo[0], odo[1], psi + st.c[C_DTHETA], v, xv[XV_DV], w, xa[XA_DOMEGA])


@_jit.twin
def _raw_coast(design, st):
    """No estimator, a skipped sample: the last speeds held over one sample (the next
    differences are then taken from this prediction)."""
    T = design.T
    xv = st.xv
    xa = st.xa
    odo = st.odo
    ds = xv[XV_V] * T
    dpsi = xa[XA_OMEGA] * T
    heading = xa[XA_PSI] + st.c[C_DTHETA] + 0.5 * dpsi
    odo[0] += ds * math.cos(heading)
    odo[1] += ds * math.sin(heading)
    xv[XV_S] += ds
    xa[XA_PSI] += dpsi
    return State(
        odo[0],
        odo[1],
        xa[XA_PSI] + st.c[C_DTHETA],
        xv[XV_V],
        xv[XV_DV],
        xa[XA_OMEGA],
        xa[XA_DOMEGA],
    )


@_jit.twin
def _fix_update(design, st, ring, m) -> None:
    """Fuse the pose fix ``m`` taken at sample ``m.fix_k`` (within the ring buffer and
    not older than the last fix fused): one extended-Kalman update of the correction
    ``(dX, dY, dtheta, eps_s, eps_theta)`` against the odometry pose of that sample."""
    if not design.pose:
        return
    slot = ring[m.fix_k % design.slots]
    pose = slot.pose
    ab = slot.ab
    start = st.start
    wx, wy, vx, vy, c, s, k = _corrected(
        st, pose[0] - start[0], pose[1] - start[1], ab[0], ab[1], ab[2], ab[3]
    )
    # the covariance at the fix's sample: the last one plus the drift since, the heading's
    # moment arms rotated and scaled to the world by the correction now
    qs = slot.q  # the cumulative process noise at the fix's sample
    qb = st.q_fix
    dq_p = qs[Q_POS] - qb[Q_POS]
    dq_h = qs[Q_HEAD] - qb[Q_HEAD]
    m00 = qs[Q_M00] - qb[Q_M00]
    m01 = qs[Q_M01] - qb[Q_M01]
    m11 = qs[Q_M11] - qb[Q_M11]
    n0 = qs[Q_N0] - qb[Q_N0]
    n1 = qs[Q_N1] - qb[Q_N1]
    # R M R^T (k^2) and R n (k)
    r00 = c * (c * m00 - s * m01) - s * (c * m01 - s * m11)
    r01 = c * (s * m00 + c * m01) - s * (s * m01 + c * m11)
    r11 = s * (s * m00 + c * m01) + c * (s * m01 + c * m11)
    P = st.P
    P[C_DX][C_DX] += dq_p + k * k * r00
    P[C_DX][C_DY] += k * k * r01
    P[C_DY][C_DX] += k * k * r01
    P[C_DY][C_DY] += dq_p + k * k * r11
    t0 = k * (c * n0 - s * n1)
    t1 = k * (s * n0 + c * n1)
    P[C_DX][C_DTHETA] += t0
    P[C_DTHETA][C_DX] += t0
    P[C_DY][C_DTHETA] += t1
    P[C_DTHETA][C_DY] += t1
    P[C_DTHETA][C_DTHETA] += dq_h
    cor = st.c
    dpsi = pose[2] - start[2]
    e = cor[C_EPS_THETA]
    gx = ab[0] + 2.0 * e * ab[2]  # d V / d eps_theta
    gy = ab[1] + 2.0 * e * ab[3]
    # innovation
    r0 = m.fix_x - (start[0] + cor[C_DX] + wx)
    r1 = m.fix_y - (start[1] + cor[C_DY] + wy)
    r2 = m.fix_theta - (pose[2] + cor[C_DTHETA] + e * dpsi)
    r2 = math.atan2(math.sin(r2), math.cos(r2))
    # Jacobian of the fix (rows X, Y, theta) with respect to the correction
    H = st.H
    _zero_matrix(H)
    H[0][C_DX] = 1.0
    H[0][C_DTHETA] = -wy
    H[0][C_EPS_S] = c * vx - s * vy
    H[0][C_EPS_THETA] = k * (c * gx - s * gy)
    H[1][C_DY] = 1.0
    H[1][C_DTHETA] = wx
    H[1][C_EPS_S] = s * vx + c * vy
    H[1][C_EPS_THETA] = k * (s * gx + c * gy)
    H[2][C_DTHETA] = 1.0
    H[2][C_EPS_THETA] = dpsi
    # P H^T (NC x 3) and S = H P H^T + R (3 x 3)
    PH = st.PH
    for i in range(NC):
        for j in range(3):
            acc = 0.0
            for q in range(NC):
                acc += P[i][q] * H[j][q]
            PH[i][j] = acc
    S = st.S
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for q in range(NC):
                acc += H[i][q] * PH[q][j]
            S[i][j] = acc
    S[0][0] += design.r_pos
    S[1][1] += design.r_pos
    S[2][2] += design.r_head
    # S^-1 by cofactors
    a = S[0][0]
    b = S[0][1]
    cc = S[0][2]
    d = S[1][0]
    e = S[1][1]
    f = S[1][2]
    g = S[2][0]
    h = S[2][1]
    ii = S[2][2]
    c00 = e * ii - f * h
    c01 = cc * h - b * ii
    c02 = b * f - cc * e
    det = a * c00 + d * c01 + g * c02
    SI = st.S_inv
    SI[0][0] = c00 / det
    SI[0][1] = c01 / det
    SI[0][2] = c02 / det
    SI[1][0] = (f * g - d * ii) / det
    SI[1][1] = (a * ii - cc * g) / det
    SI[1][2] = (cc * d - a * f) / det
    SI[2][0] = (d * h - e * g) / det
    SI[2][1] = (b * g - a * h) / det
    SI[2][2] = (a * e - b * d) / det
    # gain G = P H^T S^-1 (NC x 3), correction, P = P - G (P H^T)^T
    G = st.G
    for i in range(NC):
        for j in range(3):
            acc = 0.0
            for q in range(3):
                acc += PH[i][q] * SI[q][j]
            G[i][j] = acc
    for i in range(NC):
        cor[i] += G[i][0] * r0 + G[i][1] * r1 + G[i][2] * r2
    st.cs[0] = math.cos(cor[C_DTHETA])
    st.cs[1] = math.sin(cor[C_DTHETA])
    for i in range(NC):
        for j in range(NC):
            acc = 0.0
            for q in range(3):
                acc += G[i][q] * PH[j][q]
            P[i][j] -= acc
    for i in range(NC):  # keep it symmetric
        for j in range(i + 1, NC):
            mean = 0.5 * (P[i][j] + P[j][i])
            P[i][j] = mean
            P[j][i] = mean
    for i in range(NQ):
        qb[i] = qs[i]
