"""What a real AGV measures: wheel encoders, a gyro, motor currents and pose fixes.

:class:`Sensors` is the validated description of the sensors (SI units; documented
defaults). ``Sensors()`` is ``exact``: the controller sees the true state, as before
sensors existed. ``Sensors.default()`` is a typical vehicle: 4096-count encoders, a gyro,
pose fixes at 20 Hz. :func:`parse_sensors` reads the command-line form.

The measurement model is :func:`measure` (plain floats, compiled for the batch engine
like every equation), called by the closed loop (:mod:`agvsmc.sim.loop`) at each control
sample; :func:`fix_taken` says at which samples a pose fix is taken. docs/estimation.md
has the models and how to set the parameters from data sheets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _jit
from ..errors import ParameterError
from ..validation import (
    Interval,
    Validated,
    converted,
    flag,
    param,
    parse_number,
    parse_record_list,
)

__all__ = [
    "Sensors",
    "FixTiming",
    "parse_fix_timing",
    "SensorSpec",
    "Measurements",
    "parse_sensors",
    "sensor_forms",
    "measure",
    "fix_taken",
    "fix_slots",
    "fix_queue_reset",
    "SENSOR_NAMES",
    "NO_MEASUREMENTS",
]

SENSOR_NAMES = ("encoders", "gyro", "current", "pose")
_COUNTS = Interval(1.0, math.inf, low_open=False, high_open=False)
_STD = Interval(0.0, 1e6, low_open=False, high_open=False)
_RATE = Interval(0.0, 1e6, low_open=True, high_open=False)
#: Longest pose latency, s (the estimator keeps one odometry pose per sample of it).
MAX_LATENCY = 1.0
_LATENCY = Interval(0.0, MAX_LATENCY, low_open=False, high_open=False)
#: Largest mean extra latency of a fix (jitter), s.
MAX_JITTER = 0.25
#: The estimator keeps the odometry of the latency plus this many mean jitters (a fix
#: later than that, about 2 % of them with an exponential jitter, is dropped and counted).
FIX_WINDOW_JITTERS = 4.0
#: A fix later than the latency plus this many mean jitters never arrives (lost on the
#: link; about 5e-5 of them).
TRANSIT_JITTERS = 10.0


@dataclass(frozen=True, kw_only=True)
class FixTiming(Validated):
    """Timing faults of the pose fixes (SI units; none by default).

    Each fix is late by the latency plus an exponentially distributed extra latency of
    mean ``jitter`` (rounded to whole samples), so fixes can arrive out of order; the
    link delivers at most one per control sample, the earliest arrived first. Fixes are
    lost with the probability ``drop``, in runs of mean length ``burst`` fixes (a
    two-state Markov chain: a fix after a lost one is lost with ``1 - 1 / burst``; 0,
    the default, loses each independently).
    """

    label = "fix_timing"

    jitter: float = param(
        0.0,
        Interval(0.0, MAX_JITTER, low_open=False, high_open=False),
        "mean extra latency of a fix (exponential), s",
    )
    drop: float = param(
        0.0,
        Interval(0.0, 0.95, low_open=False, high_open=False),
        "probability that a fix is lost",
    )
    burst: float = param(
        0.0,
        Interval(0.0, 1e6, low_open=False, high_open=False),
        "mean length of a run of lost fixes, fixes (0: independent losses)",
    )

    def _check(self) -> None:
        if self.burst == 0.0:
            return
        if self.drop == 0.0:
            raise ParameterError("fix_timing: burst needs a drop probability above 0")
        least = max(1.0, self.drop / (1.0 - self.drop))
        if self.burst < least:
            raise ParameterError(
                f"fix_timing: burst must be 0 or at least {least:g} fixes with drop "
                f"{self.drop:g}, got {self.burst:g}"
            )

    @property
    def any(self) -> bool:
        """Whether any timing fault is on."""
        return self.jitter > 0.0 or self.drop > 0.0

    @property
    def loss_chain(self) -> tuple[float, float]:
        """The probabilities that a fix is lost after one that arrived and after a lost one."""
        if self.burst == 0.0:
            return self.drop, self.drop
        return self.drop / (self.burst * (1.0 - self.drop)), 1.0 - 1.0 / self.burst

    def describe(self) -> str:
        """The command-line form (``jitter=...,drop=...,burst=...``; ``none``)."""
        if self == FixTiming():
            return "none"
        return f"jitter={self.jitter:g},drop={self.drop:g},burst={self.burst:g}"


def parse_fix_timing(text) -> FixTiming:
    """The command-line form of :class:`FixTiming`: ``none`` or a comma-separated list of
    ``jitter=S``, ``drop=P``, ``burst=N`` (a table is read as its fields).

    Parameters
    ----------
    text : str or mapping
        The specification.

    Returns
    -------
    FixTiming

    Raises
    ------
    ParameterError
        Malformed text, an unknown or repeated key, or an invalid value (named).
    """
    return parse_record_list(FixTiming, text)


@dataclass(frozen=True, kw_only=True)
class Sensors(Validated):
    """The vehicle's sensors and their errors (SI units).

    With ``exact = True`` (the default) the controller is given the true state and the
    other fields are not used. Otherwise the wheel encoders are always there (the
    estimator needs them), the gyro, the current sensors and the pose fixes each when
    their flag is set. The pose fix heading noise is in rad here; the command line takes
    degrees (:func:`parse_sensors`).
    """

    label = "sensors"

    exact: bool = flag(True, "the controller sees the true state (no sensors, no estimator)")
    encoder_counts: float = param(
        4096.0, _COUNTS, "encoder counts per wheel revolution (inf: no quantisation)"
    )
    gyro: bool = flag(False, "a yaw-rate gyro")
    gyro_noise: float = param(0.005, _STD, "gyro white-noise density, rad/s/sqrt(Hz)")
    gyro_bias: float = param(
        0.0, Interval(-10.0, 10.0, low_open=False, high_open=False), "gyro constant bias, rad/s"
    )
    current: bool = flag(False, "armature-current sensors, read as wheel torque")
    current_noise: float = param(
        0.01, _STD, "torque-equivalent current noise per wheel (std per sample), N m"
    )
    current_step: float = param(0.0, _STD, "torque-equivalent quantisation step, N m (0: none)")
    pose: bool = flag(False, "pose fixes (X, Y, theta) from a localisation system")
    pose_rate: float = param(20.0, _RATE, "pose fix rate, Hz")
    pose_position_noise: float = param(0.01, _STD, "pose fix position noise (each axis), m")
    pose_heading_noise: float = param(math.radians(0.5), _STD, "pose fix heading noise, rad")
    pose_latency: float = param(0.02, _LATENCY, "pose fix latency, s")
    fix_timing: FixTiming = converted(
        FixTiming,
        FixTiming,
        "timing faults of the pose fixes: jitter, losses, bursts (default none)",
        to_dict=FixTiming.as_dict,
        from_dict=parse_fix_timing,
    )

    def _check(self) -> None:
        if self.fix_timing != FixTiming() and (self.exact or not self.pose):
            raise ParameterError(
                "sensors: fix_timing: timing faults of the pose fixes need sensors "
                "with pose fixes (pose=...)"
            )

    @property
    def fix_window(self) -> float:
        """How old a fix the estimator can still fuse, s: the latency plus
        :data:`FIX_WINDOW_JITTERS` mean jitters."""
        return self.pose_latency + FIX_WINDOW_JITTERS * self.fix_timing.jitter

    @classmethod
    def default(cls) -> "Sensors":
        """Encoders (4096 counts), a gyro (0.005 rad/s/sqrt(Hz)) and pose fixes (20 Hz,
        10 mm, 0.5 degree, 20 ms): the ``default`` of ``--sensors``."""
        return cls(exact=False, gyro=True, pose=True)

    def check_run(self, rate_hz: float, duration: float) -> None:
        """Checks that need the run: the fix rate and latency against the control rate
        and the run's length.

        Parameters
        ----------
        rate_hz : float
            Control rate, Hz.
        duration : float
            Length of the run, s.

        Raises
        ------
        ParameterError
            A fix rate above the control rate, or a latency not shorter than the run.
        """
        if self.exact or not self.pose:
            return
        if self.pose_rate > rate_hz:
            raise ParameterError(
                f"sensors: pose_rate {self.pose_rate:g} Hz must be at most "
                f"the control rate {rate_hz:g} Hz"
            )
        if self.pose_latency >= duration:
            raise ParameterError(
                f"sensors: pose_latency {self.pose_latency:g} s must be "
                f"shorter than the run ({duration:g} s)"
            )

    def describe(self) -> str:
        """The command-line form (``exact`` or ``encoders=...,gyro=...``)."""
        if self.exact:
            return "exact"
        parts = [f"encoders={self.encoder_counts:g}"]
        if self.gyro:
            parts.append(f"gyro={self.gyro_noise:g}:{self.gyro_bias:g}")
        if self.current:
            parts.append(f"current={self.current_noise:g}:{self.current_step:g}")
        if self.pose:
            parts.append(
                f"pose={self.pose_rate:g}:{self.pose_position_noise:g}:"
                f"{math.degrees(self.pose_heading_noise):g}:{self.pose_latency:g}"
            )
        return ",".join(parts)

    @property
    def readings(self) -> tuple[str, ...]:
        """The :class:`Measurements` fields these sensors read at every sample (those of a
        pose fix only when one arrives), which the estimator object checks."""
        if self.exact:
            return ()
        names: tuple[str, ...] = ("phi_left", "phi_right")
        if self.gyro:
            names += ("gyro",)
        if self.current:
            names += ("torque_left", "torque_right")
        return names

    @property
    def noisy(self) -> bool:
        """Whether the sensors draw random numbers."""
        return not self.exact and (
            (self.gyro and self.gyro_noise > 0)
            or (self.current and self.current_noise > 0)
            or (self.pose and (self.pose_position_noise > 0 or self.pose_heading_noise > 0))
            or (self.pose and self.fix_timing.any)
        )


#: The command-line form of each sensor: its text, the fields it sets (in order) and their
#: units (for --help, :func:`sensor_forms`).
_FORMS = {
    "encoders": (
        "COUNTS",
        ("encoder_counts",),
        "per wheel revolution, inf: no quantisation; always there",
    ),
    "gyro": ("NOISE[:BIAS]", ("gyro_noise", "gyro_bias"), "rad/s/sqrt(Hz), rad/s"),
    "current": ("NOISE[:STEP]", ("current_noise", "current_step"), "N m per wheel"),
    "pose": (
        "RATE[:POSITION[:HEADING_DEG[:LATENCY]]]",
        ("pose_rate", "pose_position_noise", "pose_heading_noise", "pose_latency"),
        "Hz, m, degrees, s",
    ),
}


def sensor_forms() -> str:
    """The command-line forms of the sensors with their units, comma-separated (the
    command line's --help).

    Returns
    -------
    str
    """
    return ", ".join(f"{name}={form} ({units})" for name, (form, _, units) in _FORMS.items())


def parse_sensors(text: str) -> Sensors:
    """The command-line form of :class:`Sensors`.

    ``exact`` (the true state), ``default`` (:meth:`Sensors.default`), or a comma-separated
    list of ``encoders=COUNTS``, ``gyro=NOISE[:BIAS]`` (rad/s/sqrt(Hz), rad/s),
    ``current=NOISE[:STEP]`` (N m), ``pose=RATE[:POSITION[:HEADING_DEG[:LATENCY]]]`` (Hz, m,
    degrees, s); values left out take their defaults, and the encoders are always there.

    Parameters
    ----------
    text : str
        The specification.

    Returns
    -------
    Sensors

    Raises
    ------
    ParameterError
        Malformed text, an unknown or repeated sensor, or an invalid value (named).
    """
    text = text.strip()
    if text == "exact":
        return Sensors()
    if text == "default":
        return Sensors.default()
    values: dict = {"exact": False}
    seen = set()
    for part in text.split(","):
        name, sep, rest = part.partition("=")
        name = name.strip()
        if name in ("exact", "default") and not sep:
            raise ParameterError(f"sensors: {name} stands alone, not in a list; got {text!r}")
        if not sep or name not in _FORMS:
            raise ParameterError(
                f"sensors: expected exact, default or a list of "
                f"{', '.join(f'{n}={f[0]}' for n, f in _FORMS.items())}; "
                f"got {part.strip()!r}"
            )
        if name in seen:
            raise ParameterError(f"sensors: {name} given twice")
        seen.add(name)
        form, fields, _ = _FORMS[name]
        items = rest.split(":")
        if len(items) > len(fields) or not rest.strip():
            raise ParameterError(f"sensors: {name}: expected {name}={form}, got {part.strip()!r}")
        for field, item in zip(fields, items):
            x = parse_number(item)
            if x is None:
                raise ParameterError(f"sensors: {name}: expected a number, got {item.strip()!r}")
            if math.isinf(x) and item.strip().lower().lstrip("+") not in ("inf", "infinity"):
                raise ParameterError(
                    f"sensors: {name}: {item.strip()} is beyond the range of "
                    f"a float (write inf for no quantisation)"
                )
            if field == "pose_heading_noise":
                if not 0.0 <= x <= 1e6:
                    raise ParameterError(
                        f"sensors: pose: the heading noise must be in [0, 1e+06] degrees, got {x:g}"
                    )
                x = math.radians(x)
            values[field] = x
        if name != "encoders":
            values[name] = True
    return Sensors(**values)


class SensorSpec(NamedTuple):
    """The sensors as the closed loop uses them (numbers only)."""

    exact: bool
    counts: float  # per revolution (inf: no quantisation)
    gyro: bool
    gyro_std: float  # per sample, rad/s (noise density / sqrt(T))
    gyro_bias: float  # rad/s
    current: bool
    current_std: float  # N m per wheel
    current_step: float  # N m (0: none)
    pose: bool
    pose_every: float  # fixes per sample (pose_rate T)
    pose_std: float  # m
    heading_std: float  # rad
    latency: int  # samples
    timing: bool  # timing faults: fixes queued by arrival (FixTiming)
    jitter: float  # mean extra latency, samples
    lose_after_ok: float  # probability a fix is lost after one that arrived
    lose_after_lost: float  # ... after a lost one
    transit: int  # longest extra latency, samples (later: lost)

    @classmethod
    def of(cls, sensors: Sensors, T: float) -> "SensorSpec":
        """The spec of ``sensors`` at the sample period ``T``.

        Parameters
        ----------
        sensors : Sensors
        T : float
            Sample period, s.

        Returns
        -------
        SensorSpec
        """
        timing = sensors.fix_timing
        lose_ok, lose_lost = timing.loss_chain
        return cls(
            bool(sensors.exact),
            float(sensors.encoder_counts),
            bool(sensors.gyro),
            float(sensors.gyro_noise / math.sqrt(T)),
            float(sensors.gyro_bias),
            bool(sensors.current),
            float(sensors.current_noise),
            float(sensors.current_step),
            bool(sensors.pose),
            float(sensors.pose_rate * T),
            float(sensors.pose_position_noise),
            float(sensors.pose_heading_noise),
            latency_samples(sensors.pose_latency, T),
            bool(sensors.pose and timing.any),
            float(timing.jitter / T),
            float(lose_ok),
            float(lose_lost),
            int(math.ceil(TRANSIT_JITTERS * timing.jitter / T)),
        )


def latency_samples(latency: float, T: float) -> int:
    """A latency (s) in whole samples (rounded)."""
    return int(round(latency / T))


class Measurements(NamedTuple):
    """What the sensors report at one control sample (SI units).

    ``phi_left, phi_right``: the wheel angles the encoders count (rad, quantised, zero at
    the start of the run); ``gyro``: yaw rate (rad/s, NaN without a gyro);
    ``torque_left, torque_right``: the wheel torques the current sensors read (N m, NaN
    without them); ``fix``: whether a pose fix arrives now, taken at sample ``fix_k``
    (``fix_x, fix_y, fix_theta``: m, m, rad).
    """

    phi_left: float
    phi_right: float
    gyro: float
    torque_left: float
    torque_right: float
    fix: bool
    fix_k: int
    fix_x: float
    fix_y: float
    fix_theta: float


NO_MEASUREMENTS = Measurements(0.0, 0.0, math.nan, math.nan, math.nan, False, 0, 0.0, 0.0, 0.0)


@_jit.twin
def fix_taken(k: int, every: float) -> bool:
    """Whether a pose fix is taken at sample ``k``: at ``k = 0`` and where ``k every``
    passes a whole number.

    Parameters
    ----------
    k : int
        Sample index.
    every : float
        Fixes per sample (fix rate times sample period, at most 1).

    Returns
    -------
    bool
    """
    if k == 0:
        return True
    return math.floor(k * every + 1e-9) > math.floor((k - 1) * every + 1e-9)


#: Above this (2**52) a float is a whole number already: ``floor`` would change nothing.
_WHOLE = 4503599627370496.0


@_jit.twin
def _quantise(x: float, step: float) -> float:
    """``x`` rounded to a multiple of ``step`` (unchanged for a step of 0 or inf).

    The count ``x / step`` is rounded as a float: a whole-number count beyond 2**52 is
    kept as it is, and one beyond the float range (a step below ``x``'s resolution)
    leaves ``x`` unquantised, so that the Python run and the compiled batch (whose
    ``floor`` is an int64) give the same bits for any count.
    """
    if step > 0.0 and step < math.inf:
        q = x / step + 0.5
        if abs(q) < _WHOLE:
            return step * math.floor(q)
        if abs(q) < math.inf:
            return step * q
    return x


@_jit.twin
def measure(
    spec,
    k: int,
    x,
    theta0: float,
    s: float,
    r: float,
    l: float,
    S_v: float,
    S_th: float,
    load_left: float,
    load_right: float,
    pending,
    n_pending: int,
    read: bool,
):
    """The measurements at sample ``k`` of the true state ``x``.

    Parameters
    ----------
    spec : SensorSpec
    k : int
        Sample index.
    x : State
        True state.
    theta0 : float
        True heading at the start (the encoders count from there).
    s : float
        True distance travelled since the start (integral of v), m.
    r, l, S_v, S_th : float
        The true vehicle's wheel radius, track and inertias (:class:`VehicleParams`).
    load_left, load_right : float
        Load torque on each wheel over the last hold, N m (the current sensors read the
        motor torque, which carries it).
    pending : array, shape (slots + 1, 5)
        Fixes taken and not yet delivered: ``(k_taken, X, Y, theta, k_arrival)``, a ring
        by fix (see :func:`fix_slots`); with timing faults ``k_taken = -1`` marks a free
        slot, and the last row holds the link's state (``[0]``: the last fix was lost).
    n_pending : int
        Slots of the ring (``slots``).
    read : bool
        Whether the controller reads this sample (not at a skipped one): with timing
        faults a fix that has arrived waits for the next sample read.

    Returns
    -------
    Measurements
        The random draws, in this order: gyro, torque left, torque right, then when a
        fix is taken: whether it is lost (with ``drop``), its (X, Y, theta), its extra
        latency (with ``jitter``).
    """
    half = 0.5 * l * (x.theta - theta0)
    step = 2.0 * math.pi / spec.counts
    phi_l = _quantise((s - half) / r, step)
    phi_r = _quantise((s + half) / r, step)
    gyro = math.nan
    if spec.gyro:
        gyro = x.omega + spec.gyro_bias
        if spec.gyro_std > 0.0:
            gyro += spec.gyro_std * np.random.standard_normal()
    tl = math.nan
    tr = math.nan
    if spec.current:
        t_sum = S_v * x.dv_dt
        t_diff = S_th * x.domega_dt
        tl = 0.5 * (t_sum - t_diff) + load_left
        tr = 0.5 * (t_sum + t_diff) + load_right
        if spec.current_std > 0.0:
            tl += spec.current_std * np.random.standard_normal()
            tr += spec.current_std * np.random.standard_normal()
        tl = _quantise(tl, spec.current_step)
        tr = _quantise(tr, spec.current_step)
    fix = False
    fix_k = 0
    fx = 0.0
    fy = 0.0
    fth = 0.0
    if spec.pose and spec.timing:
        return _queued_fix(spec, k, x, pending, n_pending, read, phi_l, phi_r, gyro, tl, tr)
    if spec.pose:
        if fix_taken(k, spec.pose_every):
            slot = pending[int(math.floor(k * spec.pose_every + 1e-9)) % n_pending]
            slot[0] = k
            slot[1] = x.X + (
                spec.pose_std * np.random.standard_normal() if spec.pose_std > 0.0 else 0.0
            )
            slot[2] = x.Y + (
                spec.pose_std * np.random.standard_normal() if spec.pose_std > 0.0 else 0.0
            )
            th = x.theta + (
                spec.heading_std * np.random.standard_normal() if spec.heading_std > 0.0 else 0.0
            )
            slot[3] = math.atan2(math.sin(th), math.cos(th))
        j = k - spec.latency
        if j >= 0 and fix_taken(j, spec.pose_every):
            slot = pending[int(math.floor(j * spec.pose_every + 1e-9)) % n_pending]
            fix = True
            fix_k = j
            fx = slot[1]
            fy = slot[2]
            fth = slot[3]
    return Measurements(phi_l, phi_r, gyro, tl, tr, fix, fix_k, fx, fy, fth)


@_jit.twin
def _queued_fix(spec, k: int, x, pending, n_pending: int, read: bool, phi_l, phi_r, gyro, tl, tr):
    """:func:`measure`'s pose fix with timing faults: a fix taken now is lost or queued
    with its arrival sample; the earliest arrived is delivered (if this sample is read)."""
    if fix_taken(k, spec.pose_every):
        link = pending[n_pending]
        lost = False
        if spec.lose_after_ok > 0.0 or spec.lose_after_lost > 0.0:
            p = spec.lose_after_lost if link[0] != 0.0 else spec.lose_after_ok
            lost = np.random.random_sample() < p
            link[0] = 1.0 if lost else 0.0
        fx = x.X + (spec.pose_std * np.random.standard_normal() if spec.pose_std > 0.0 else 0.0)
        fy = x.Y + (spec.pose_std * np.random.standard_normal() if spec.pose_std > 0.0 else 0.0)
        th = x.theta + (
            spec.heading_std * np.random.standard_normal() if spec.heading_std > 0.0 else 0.0
        )
        extra = 0
        if spec.jitter > 0.0:
            extra = int(math.floor(spec.jitter * np.random.standard_exponential() + 0.5))
        if not lost and extra <= spec.transit:
            slot = pending[int(math.floor(k * spec.pose_every + 1e-9)) % n_pending]
            slot[0] = k
            slot[1] = fx
            slot[2] = fy
            slot[3] = math.atan2(math.sin(th), math.cos(th))
            slot[4] = k + spec.latency + extra
    fix = False
    fix_k = 0
    fx = 0.0
    fy = 0.0
    fth = 0.0
    if read:
        best = -1
        for i in range(n_pending):
            slot = pending[i]
            if slot[0] >= 0.0 and slot[4] <= k:
                if best < 0:
                    best = i
                else:
                    b = pending[best]
                    if slot[4] < b[4] or (slot[4] == b[4] and slot[0] < b[0]):
                        best = i
        if best >= 0:
            slot = pending[best]
            fix = True
            fix_k = int(slot[0])
            fx = slot[1]
            fy = slot[2]
            fth = slot[3]
            slot[0] = -1.0
    return Measurements(phi_l, phi_r, gyro, tl, tr, fix, fix_k, fx, fy, fth)


@_jit.twin
def fix_queue_reset(pending, n_pending: int) -> None:
    """Empty the ring of fixes in flight (every slot free, the link's state cleared).

    Parameters
    ----------
    pending : array, shape (n_pending + 1, 5)
    n_pending : int
    """
    for i in range(n_pending):
        pending[i, 0] = -1.0
    for j in range(pending.shape[1]):
        pending[n_pending, j] = 0.0


def fix_slots(spec: SensorSpec) -> int:
    """Slots of the ring of pending fixes: enough for every fix taken within the latency
    (and, with timing faults, the longest extra latency that arrives). The ring is an
    array of ``(fix_slots + 1, 5)`` (:func:`measure`).

    Parameters
    ----------
    spec : SensorSpec

    Returns
    -------
    int
    """
    if not spec.pose:
        return 1
    return int(math.floor((spec.latency + spec.transit) * spec.pose_every)) + 2
