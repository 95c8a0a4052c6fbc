"""Performance metrics of a closed-loop run (SI units, plain floats; ``None`` = never).

One implementation, streaming: :func:`metrics_start`, :func:`metrics_step` once per
controller sample and :func:`metrics_result` at the end. The single-run simulator and the
compiled batch kernel both run exactly these functions (the batch needs no stored time
series), so their metrics agree to rounding. Voltages are taken as held over each sample
period (zero-order hold).

Definitions:

* position error ``e_p = hypot(e_x, e_y)``: RMS over the samples, max, final, and max and
  RMS over the second half of the run (``t >= duration / 2``; the max is the "late
  error");
* heading error: RMS and max of ``|e_theta|``;
* settling time of ``v`` and ``theta``: the sample after the last one at which the error is
  outside 2 % of its initial value (``None`` if the run ends outside; the start time if it
  never leaves the band);
* reaching time of ``s3``, ``s4``: the first sample after the peak of ``|s|`` at which
  ``|s| <= 1 %`` of that peak (normally the peak is ``s(0)``);
* chattering index: total variation ``sum |u_{k+1} - u_k|`` per second, per wheel;
* control energy ``integral (u_L^2 + u_R^2) dt``; peak voltage; time each wheel is held at
  the limit, and the time either wheel is at the limit from ``t = 1 s`` on (after the start
  from rest).

For a path that comes to rest (a route: its stops and its goal), apart, by the phase of
the reference at each sample (:func:`metrics_path`):

* **moving**: max and RMS of the position error over the samples from ``t = 2 s`` on at
  which the reference moves (``moving_error_max``, ``moving_error_rms``);
* **parked**: the samples at which the reference rests after it has moved (at a dwell or
  at the goal; not while it turns on the spot): the largest position error (the distance
  from the stop), the largest heading error against the path's heading there
  (``theta - theta_p``: the final segment's at the goal), the peak voltage, the time
  either wheel is at the limit, and the largest speed from 1 s after each stop;
* **arrival**, at the goal (the last sample, if the reference rests there after its end
  time; for a path that does not say when it ends, at its last stop): the final heading
  error against the path's heading (the position error is ``position_error_final``), and
  the settling time: from the stop at the goal to the time from which the vehicle stays
  within 5 mm and 2 degrees (0 if it never leaves the band, NaN if it ends outside). A
  run that ends during an interior stop has no arrival (NaN).

The timing faults (:data:`FAULT_METRICS`, 0 without them): ``samples_skipped``, the
controller samples a timer overrun skipped, and ``fixes_dropped``, the pose fixes the
estimator dropped (too late for its buffer, out of order, or arrived at a skipped sample).

The parked and arrival metrics are NaN for a path that never rests after moving (a sine,
a circle); there the moving error is the error from ``t = 2 s`` on.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _jit

__all__ = [
    "METRIC_NAMES",
    "ROUTE_METRICS",
    "FAULT_METRICS",
    "N_ACC",
    "metrics_start",
    "metrics_step",
    "metrics_path",
    "metrics_energy",
    "metrics_result",
    "MOVING_WINDOW_START",
    "ARRIVAL_POSITION_BAND",
    "ARRIVAL_HEADING_BAND",
    "PARKED_SPEED_DELAY",
    "metrics_dict",
    "settling_time",
    "first_time_within",
]

#: Settling band: 2 % of the initial error.
SETTLING_BAND = 0.02
#: Reaching level for s3, s4: 1 % of the peak of |s|.
REACHING_FRACTION = 0.01

#: Names of the values :func:`metrics_result` returns, in order.
METRIC_NAMES = (
    "position_error_rms",
    "position_error_max",
    "position_error_final",
    "position_error_late_max",
    "heading_error_rms",
    "heading_error_max",
    "settling_time_v",
    "settling_time_theta",
    "reaching_time_s3",
    "reaching_level_s3",
    "reaching_time_s4",
    "reaching_level_s4",
    "chattering_left",
    "chattering_right",
    "saturation_time_left",
    "saturation_time_right",
    "control_energy",
    "peak_voltage",
    "saturation_time_after_1s",
    "position_error_late_rms",
    "electrical_energy",
    "moving_error_max",
    "moving_error_rms",
    "final_heading_error",
    "arrival_settling_time",
    "parked_position_max",
    "parked_heading_max",
    "parked_peak_voltage",
    "parked_saturation_time",
    "parked_speed_max",
    "samples_skipped",
    "fixes_dropped",
)
#: The metrics of a path that comes to rest (NaN otherwise), see the module documentation.
ROUTE_METRICS = METRIC_NAMES[
    METRIC_NAMES.index("moving_error_max") : METRIC_NAMES.index("samples_skipped")
]
#: The timing faults of a run (0 without them): controller samples skipped (timer
#: overruns), pose fixes the estimator dropped (too late, out of order, or arrived at a
#: skipped sample).
FAULT_METRICS = ("samples_skipped", "fixes_dropped")

#: Start of the window of the moving error, s (after the start from rest).
MOVING_WINDOW_START = 2.0
#: The arrival settles within this distance (m) and heading error (rad) of the goal.
ARRIVAL_POSITION_BAND = 5e-3
ARRIVAL_HEADING_BAND = math.radians(2.0)
#: The parked speed counts from this long after each stop, s.
PARKED_SPEED_DELAY = 1.0

#: Start of the window of ``saturation_time_after_1s``, s.
SATURATION_WINDOW_START = 1.0

# accumulator slots
A_N = 0  # samples seen
A_T0 = 1  # first sample time
A_T = 2  # last sample time
A_DT = 3  # sample period
A_EP2 = 4  # sum (e_p / max e_p)^2: scaled, so that it cannot overflow
A_EPMAX = 5  # max e_p so far (the scale)
A_EPLAST = 6
A_EPLATE = 7
A_TLATE = 8  # start of the late window
A_ETH2 = 9
A_ETHMAX = 10
A_BANDV = 11
A_BANDTH = 12
A_OUTV = 13  # last sample index outside the band (-1: never)
A_OUTTH = 14
A_PEAK3 = 15
A_HIT3 = 16  # reaching time candidate (NaN: none yet)
A_PEAK4 = 17
A_HIT4 = 18
A_TVL = 19
A_TVR = 20
A_UL = 21  # previous voltages
A_UR = 22
A_SATL = 23  # held samples at the limit
A_SATR = 24
A_ENERGY = 25  # sum (u_L^2 + u_R^2) over held samples
A_PEAKU = 26
A_UMAX = 27
A_HASPOS = 28
A_SATLATE = 29  # held samples with either wheel at the limit from t = 1 s on
A_EP2LATE = 30  # sum (e_p / late max e_p)^2 over the late window
A_NLATE = 31  # samples in the late window
A_EUI = 32  # electrical energy int u i dt over the held samples so far, J
A_MOVN = 33  # moving samples from MOVING_WINDOW_START on
A_MOVMAX = 34  # their max position error (the scale of the sum below)
A_MOV2 = 35  # sum (e_p / max)^2 over them
A_PKN = 36  # parked samples
A_PKPOS = 37  # their max position error, max |heading error|, peak voltage
A_PKHEAD = 38
A_PKU = 39
A_PKSAT = 40  # parked samples with either wheel at the limit
A_PKV = 41  # max |v| from PARKED_SPEED_DELAY after each stop (NaN: none yet)
A_PKSTART = 42  # start of the current parked phase (NaN: not parked)
A_PKOUT = 43  # last parked sample of this phase outside the arrival band (NaN: none)
A_PKLAST = 44  # heading error of the last sample if parked at the goal (NaN: not)
A_GOALSTART = 45  # when the vehicle's stop at the goal began (NaN: not at the goal)
A_SKIPPED = 46  # controller samples skipped (set at the end of the run)
A_DROPPED = 47  # pose fixes the estimator dropped (set at the end of the run)
N_ACC = 48


@_jit.twin
def metrics_start(
    acc,
    t0: float,
    dt: float,
    t_late: float,
    e_v0: float,
    e_th0: float,
    u_max: float,
    has_position: bool,
) -> None:
    """Reset the accumulator for a run.

    Parameters
    ----------
    acc : list or array of float, length N_ACC
        The accumulator.
    t0, dt, t_late : float
        First sample time, sample period, start of the late window (s).
    e_v0, e_th0 : float
        Initial speed and heading errors (for the settling bands).
    u_max : float
        Supply limit, V.
    has_position : bool
        Whether position errors are defined (a path, not a setpoint).
    """
    for j in range(N_ACC):
        acc[j] = 0.0
    acc[A_T0] = t0
    acc[A_DT] = dt
    acc[A_TLATE] = t_late
    acc[A_BANDV] = SETTLING_BAND * abs(e_v0)
    acc[A_BANDTH] = SETTLING_BAND * abs(e_th0)
    acc[A_OUTV] = -1.0
    acc[A_OUTTH] = -1.0
    acc[A_HIT3] = math.nan
    acc[A_HIT4] = math.nan
    acc[A_UMAX] = u_max
    acc[A_HASPOS] = 1.0 if has_position else 0.0
    acc[A_PKV] = math.nan
    acc[A_PKSTART] = math.nan
    acc[A_PKOUT] = math.nan
    acc[A_PKLAST] = math.nan
    acc[A_GOALSTART] = math.nan


@_jit.twin
def _reach(acc, i_peak: int, i_hit: int, s: float, t: float) -> None:
    a = abs(s)
    if a > acc[i_peak]:
        acc[i_peak] = a
        acc[i_hit] = math.nan
    if acc[i_hit] != acc[i_hit] and a <= REACHING_FRACTION * acc[i_peak]:
        acc[i_hit] = t


@_jit.twin
def _scaled_add(acc, i_sum: int, i_max: int, x: float) -> None:
    """Add ``x >= 0`` to the sum of squares kept as ``sum (x / max)^2`` with its scale
    ``max`` (rescaled to a new maximum as LAPACK's dnrm2 does: it cannot overflow)."""
    scale = acc[i_max]
    if x > scale:
        ratio = scale / x
        acc[i_sum] = acc[i_sum] * ratio * ratio + 1.0
        acc[i_max] = x
    elif x > 0.0:
        ratio = x / scale
        acc[i_sum] += ratio * ratio


@_jit.twin
def metrics_step(
    acc,
    t: float,
    e_x: float,
    e_y: float,
    e_th: float,
    e_v: float,
    s3: float,
    s4: float,
    u_l: float,
    u_r: float,
) -> None:
    """Add one controller sample to ``acc``.

    Parameters
    ----------
    acc : list or array of float
        The accumulator.
    t : float
        Sample time, s.
    e_x, e_y, e_th, e_v : float
        Errors of the true vehicle (m, m, rad, m/s).
    s3, s4 : float
        Sliding variables.
    u_l, u_r : float
        Voltages applied from this sample on, V.
    """
    k = acc[A_N]
    if acc[A_HASPOS] != 0.0:
        ep = math.hypot(e_x, e_y)
        _scaled_add(acc, A_EP2, A_EPMAX, ep)
        acc[A_EPLAST] = ep
        if t >= acc[A_TLATE]:  # the late window: its max is the scale of its sum
            _scaled_add(acc, A_EP2LATE, A_EPLATE, ep)
            acc[A_NLATE] += 1.0
    a = abs(e_th)
    acc[A_ETH2] += a * a
    if a > acc[A_ETHMAX]:
        acc[A_ETHMAX] = a
    if abs(e_v) > acc[A_BANDV]:
        acc[A_OUTV] = k
    if a > acc[A_BANDTH]:
        acc[A_OUTTH] = k
    _reach(acc, A_PEAK3, A_HIT3, s3, t)
    _reach(acc, A_PEAK4, A_HIT4, s4, t)
    if k > 0:
        acc[A_TVL] += abs(u_l - acc[A_UL])
        acc[A_TVR] += abs(u_r - acc[A_UR])
        # the previous sample's voltages were held over one period
        acc[A_ENERGY] += (acc[A_UL] * acc[A_UL] + acc[A_UR] * acc[A_UR]) * acc[A_DT]
        if abs(acc[A_UL]) >= acc[A_UMAX]:
            acc[A_SATL] += 1.0
        if abs(acc[A_UR]) >= acc[A_UMAX]:
            acc[A_SATR] += 1.0
        if (
            acc[A_T] >= SATURATION_WINDOW_START
            and max(abs(acc[A_UL]), abs(acc[A_UR])) >= acc[A_UMAX]
        ):
            acc[A_SATLATE] += 1.0
    m = max(abs(u_l), abs(u_r))
    if m > acc[A_PEAKU]:
        acc[A_PEAKU] = m
    acc[A_UL] = u_l
    acc[A_UR] = u_r
    acc[A_T] = t
    acc[A_N] = k + 1.0


@_jit.twin
def metrics_path(
    acc,
    t: float,
    moving: bool,
    parked: bool,
    at_goal: bool,
    e_p: float,
    e_h: float,
    v: float,
    u_l: float,
    u_r: float,
) -> None:
    """Add one sample's route metrics (moving, parked, arrival) to ``acc``.

    Parameters
    ----------
    acc : list or array of float
        The accumulator.
    t : float
        Sample time, s.
    moving : bool
        The reference moves at this sample.
    parked : bool
        The reference rests at this sample after it has moved, and does not turn.
    at_goal : bool
        Parked at the goal (the route has ended; for a path that does not say when it
        ends, any stop): the arrival's samples.
    e_p : float
        Position error of the true vehicle, m.
    e_h : float
        Its heading minus the path's, wrapped, rad (used when parked).
    v : float
        Its speed, m/s.
    u_l, u_r : float
        Voltages applied from this sample on, V.
    """
    if moving and t >= MOVING_WINDOW_START:
        _scaled_add(acc, A_MOV2, A_MOVMAX, e_p)
        acc[A_MOVN] += 1.0
    if not parked:
        acc[A_PKSTART] = math.nan
        acc[A_PKOUT] = math.nan
        acc[A_PKLAST] = math.nan
        acc[A_GOALSTART] = math.nan
        return
    if acc[A_PKSTART] != acc[A_PKSTART]:  # a stop begins
        acc[A_PKSTART] = t
    acc[A_PKN] += 1.0
    a = abs(e_h)
    acc[A_PKPOS] = max(acc[A_PKPOS], e_p)
    acc[A_PKHEAD] = max(acc[A_PKHEAD], a)
    m = max(abs(u_l), abs(u_r))
    acc[A_PKU] = max(acc[A_PKU], m)
    if m >= acc[A_UMAX]:
        acc[A_PKSAT] += 1.0
    if t - acc[A_PKSTART] >= PARKED_SPEED_DELAY:
        speed = abs(v)
        if not speed <= acc[A_PKV]:  # NaN (none yet) or larger
            acc[A_PKV] = speed
    if not at_goal:
        return
    if acc[A_GOALSTART] != acc[A_GOALSTART]:  # the arrival at the goal
        acc[A_GOALSTART] = t
    if e_p > ARRIVAL_POSITION_BAND or a > ARRIVAL_HEADING_BAND:
        acc[A_PKOUT] = t
    acc[A_PKLAST] = a


@_jit.twin
def metrics_energy(acc, energy: float) -> None:
    """Add the electrical energy of one held sample (J) to ``acc``.

    Parameters
    ----------
    acc : list or array of float
        The accumulator.
    energy : float
        ``int (u_L i_L + u_R i_R) dt`` over the hold, J.
    """
    acc[A_EUI] += energy


@_jit.twin
def _settled(acc, i_out: int) -> float:
    last = acc[i_out]
    if last < 0.0:
        return acc[A_T0]
    if last >= acc[A_N] - 1.0:
        return math.nan
    return acc[A_T0] + (last + 1.0) * acc[A_DT]


@_jit.twin
def metrics_result(acc) -> tuple:
    """The metrics, in the order of :data:`METRIC_NAMES` (NaN where a value is undefined).

    Parameters
    ----------
    acc : list or array of float
        The accumulator after the last sample.

    Returns
    -------
    tuple of float
    """
    n = acc[A_N]
    duration = acc[A_T] - acc[A_T0]
    nan = math.nan
    has_pos = acc[A_HASPOS] != 0.0
    rate = 1.0 / duration if duration > 0.0 else 0.0
    return (
        acc[A_EPMAX] * math.sqrt(acc[A_EP2] / n) if has_pos else nan,
        acc[A_EPMAX] if has_pos else nan,
        acc[A_EPLAST] if has_pos else nan,
        acc[A_EPLATE] if has_pos else nan,
        math.sqrt(acc[A_ETH2] / n),
        acc[A_ETHMAX],
        _settled(acc, A_OUTV),
        _settled(acc, A_OUTTH),
        acc[A_HIT3],
        REACHING_FRACTION * acc[A_PEAK3],
        acc[A_HIT4],
        REACHING_FRACTION * acc[A_PEAK4],
        acc[A_TVL] * rate,
        acc[A_TVR] * rate,
        acc[A_SATL] * acc[A_DT],
        acc[A_SATR] * acc[A_DT],
        acc[A_ENERGY],
        acc[A_PEAKU],
        acc[A_SATLATE] * acc[A_DT],
        acc[A_EPLATE] * math.sqrt(acc[A_EP2LATE] / acc[A_NLATE])
        if has_pos and acc[A_NLATE] > 0.0
        else nan,
        acc[A_EUI],
    ) + _route_result(acc)


@_jit.twin
def _route_result(acc) -> tuple:
    nan = math.nan
    moved = acc[A_MOVN] > 0.0
    parked = acc[A_PKN] > 0.0
    arrived = acc[A_PKLAST] == acc[A_PKLAST]
    if not arrived:
        settle = nan
    elif acc[A_PKOUT] != acc[A_PKOUT]:
        settle = 0.0
    elif acc[A_PKOUT] >= acc[A_T]:
        settle = nan  # outside the band at the last sample
    else:
        settle = acc[A_PKOUT] + acc[A_DT] - acc[A_GOALSTART]
    return (
        acc[A_MOVMAX] if moved else nan,
        acc[A_MOVMAX] * math.sqrt(acc[A_MOV2] / acc[A_MOVN]) if moved else nan,
        acc[A_PKLAST],
        settle,
        acc[A_PKPOS] if parked else nan,
        acc[A_PKHEAD] if parked else nan,
        acc[A_PKU] if parked else nan,
        acc[A_PKSAT] * acc[A_DT] if parked else nan,
        acc[A_PKV],
        acc[A_SKIPPED],
        acc[A_DROPPED],
    )


def metrics_dict(values) -> dict:
    """:func:`metrics_result` values as a JSON-ready dict (NaN and inf become ``None``).

    Parameters
    ----------
    values : sequence of float
        In the order of :data:`METRIC_NAMES`.

    Returns
    -------
    dict
    """
    return {name: (float(v) if math.isfinite(v) else None) for name, v in zip(METRIC_NAMES, values)}


# --- offline helpers (for step responses and tests) -------------------------------------


def settling_time(t: np.ndarray, error: np.ndarray, band: float) -> float | None:
    """Earliest time after which ``|error| <= band`` for the rest of the run.

    Parameters
    ----------
    t, error : ndarray
        Times (s) and the error.
    band : float
        Half-width of the band.

    Returns
    -------
    float or None
        ``None`` if the error is outside the band at the last sample.
    """
    outside = np.abs(error) > band
    if not np.any(outside):
        return float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    if last == len(t) - 1:
        return None
    return float(t[last + 1])


def first_time_within(t: np.ndarray, x: np.ndarray, level: float) -> float | None:
    """First time ``|x| <= level``.

    Parameters
    ----------
    t, x : ndarray
        Times (s) and the signal.
    level : float
        The level.

    Returns
    -------
    float or None
        ``None`` if never.
    """
    hit = np.flatnonzero(np.abs(x) <= level)
    return float(t[hit[0]]) if hit.size else None
