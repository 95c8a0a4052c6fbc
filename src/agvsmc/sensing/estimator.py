"""The state estimator as an object: the controller's full state from what the sensors
measure, in a real-time loop (docs/estimation.md).

The estimator is in three modules, by concern:

* :mod:`.estimator_design` -- the tuning (:class:`EstimatorTuning`) and the design
  computed once in Python (:func:`design_estimator`: channel models, Kalman gains, the
  noises of each measurement);
* :mod:`.estimator_kernel` -- one sample in plain floats, compiled for the batch engine
  (:func:`estimator_start`, :func:`estimator_step`) on a state of named arrays
  (:class:`EstimatorState`, :class:`EstimatorMemory`);
* this module -- :class:`Estimator`, the deployable object: checks its inputs, keeps the
  state (as Python lists) and calls the kernel.

The names of the other two are importable from here too.
"""

from __future__ import annotations

import math
import operator
from typing import Mapping, NamedTuple, Sequence

from ..errors import ParameterError
from ..plant.vehicle import State, VehicleParams
from ..validation import RATE_HZ, Interval, _show, check_flag, check_instance, check_real
from .estimator_design import (
    MIN_STD,
    EstimatorDesign,
    EstimatorTuning,
    channel_filters,
    channel_measurements,
    channel_models,
    design_estimator,
    kalman_gain,
    placeholder_design,
)
from .estimator_kernel import (
    F_COASTED,
    F_DROPPED,
    EstimatorMemory,
    EstimatorState,
    RingSlot,
    estimator_coast,
    estimator_memory,
    estimator_memory_lists,
    estimator_start,
    estimator_step,
)
from .sensors import Measurements, Sensors

__all__ = [
    "EstimatorTuning",
    "EstimatorDesign",
    "EstimatorState",
    "RingSlot",
    "EstimatorMemory",
    "Estimator",
    "EstimatorFaults",
    "design_estimator",
    "placeholder_design",
    "estimator_start",
    "estimator_step",
    "estimator_coast",
    "estimator_memory",
    "estimator_memory_lists",
    "channel_models",
    "channel_measurements",
    "channel_filters",
    "kalman_gain",
    "MAX_READING",
    "MAX_GAP",
    "MIN_STD",
]

#: Largest magnitude :meth:`Estimator.update` takes of a measurement, a voltage or a start
#: coordinate, in its SI unit (rad, rad/s, N m, m, V): far beyond any vehicle, and far
#: below where the filter's arithmetic overflows into NaN (about 1e150).
MAX_READING = 1e9
_READING = Interval(-MAX_READING, MAX_READING, low_open=False, high_open=False)
#: Longest gap between two updates that :meth:`Estimator.update` propagates over, s (a
#: longer one is a stopped loop, not a late sample: :meth:`Estimator.reset`).
MAX_GAP = 1.0


class EstimatorFaults(NamedTuple):
    """What the estimator did without: counts since the last :meth:`Estimator.reset`."""

    fixes_dropped: int  # pose fixes not fused: too old for the buffer, out of order, future
    samples_coasted: int  # samples propagated without readings (skipped, or not finite)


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

    Notes
    -----
    Late and missing data do not stop the loop (:meth:`update`): a pose fix too old for
    the buffer, out of order or from the future is dropped, a skipped sample is
    propagated over with the voltages held, a reading that is not finite (or beyond
    :data:`MAX_READING`) makes its sample a propagation without readings; each is counted
    in :attr:`faults`. Inputs of the wrong kind (not a :class:`Measurements`, a fix index
    that is not an integer, voltages that are not two finite numbers) and a time that does
    not move forward are refused with :class:`~agvsmc.errors.ParameterError`.

    Examples
    --------
    >>> est = Estimator(Sensors(exact=False), x0=(0.0, 0.0, 0.0))
    >>> state = est.update(0.0, Measurements(0.0, 0.0, math.nan, math.nan, math.nan,
    ...                                      False, 0, 0.0, 0.0, 0.0), (0.0, 0.0))
    >>> state.v
    0.0
    """

    def __init__(
        self,
        sensors: Sensors,
        *,
        vehicle: VehicleParams | None = None,
        rate_hz: float = 1000.0,
        tuning: EstimatorTuning | None = None,
        x0: Sequence[float] = (0.0, 0.0, 0.0),
    ):
        self.sensors = check_instance(sensors, Sensors, "sensors")
        self.vehicle = (
            VehicleParams()
            if vehicle is None
            else check_instance(vehicle, VehicleParams, "vehicle")
        )
        self.rate_hz = check_real(rate_hz, "rate_hz", RATE_HZ, owner="estimator")
        if isinstance(x0, (str, bytes)) or not hasattr(x0, "__len__") or len(x0) != 3:
            raise ParameterError(f"estimator: x0 must be X,Y,THETA (3 numbers), got {x0!r}")
        self.x0 = tuple(
            check_real(v, f"x0.{n}", _READING, owner="estimator")
            for v, n in zip(x0, ("X", "Y", "theta"))
        )
        self.design = design_estimator(self.sensors, self.vehicle, self.rate_hz, tuning)
        self._memory = estimator_memory_lists(self.design.slots)
        self._k = -1
        self._t = 0.0

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz

    def reset(self) -> None:
        """Start again: the next :meth:`update` is the first sample, at the start pose
        (the fault counts start from zero)."""
        self._k = -1

    @property
    def faults(self) -> EstimatorFaults:
        """Pose fixes dropped and samples propagated without readings since the start."""
        if self._k < 0:
            return EstimatorFaults(0, 0)
        f = self._memory.state[0].faults
        return EstimatorFaults(int(f[F_DROPPED]), int(f[F_COASTED]))

    def update(
        self, t: float, measurements: Measurements, applied_voltages: Sequence[float]
    ) -> State:
        """The state estimate at time ``t`` from this sample's measurements.

        Parameters
        ----------
        t : float
            Time of this sample, s: normally one sample period after the last update
            (the first update after :meth:`reset` may be at any time). A later time is a
            skipped sample: the estimator propagates over the samples missed (the
            nearest whole number, at most :data:`MAX_GAP` s) with the voltages held.
        measurements : Measurements
            This sample's measurements; a fix's ``fix_k`` is the index of the sample it
            was taken at (0: the first update).
        applied_voltages : (u_left, u_right)
            The voltages applied since the last update, V (not used at the first
            update).

        Returns
        -------
        State
            ``(X, Y, theta, v, dv/dt, omega, domega/dt)``, SI units.

        Raises
        ------
        ParameterError
            A time that is not after the last update (or more than :data:`MAX_GAP` s
            after it), measurements that are not a :class:`Measurements` record, a fix
            flag that is not a ``bool`` or a fix index that is not an integer, voltages
            that are not two finite reals of magnitude at most :data:`MAX_READING`, a fix
            with sensors that have none. The message names the input, and the estimator
            is left as it was. Late or missing data are not refused (the class's Notes).
        """
        t = check_real(t, "t", owner="estimator")
        skipped = self._skipped(t)
        m, readable = self._check(measurements)
        u_l, u_r = _voltages(applied_voltages)
        if self._k < 0:
            if not readable:  # the encoders count from the first readings
                for name in self.sensors.readings:
                    check_real(getattr(m, name), name, _READING, owner="estimator: measurements")
            out = estimator_start(self.design, self._memory, self.x0[0], self.x0[1], self.x0[2], m)
        else:
            k = self._k
            for _ in range(skipped):
                k += 1
                estimator_coast(self.design, self._memory, k, u_l, u_r)
            if readable:
                out = estimator_step(self.design, self._memory, k + 1, m, u_l, u_r)
            else:
                out = estimator_coast(self.design, self._memory, k + 1, u_l, u_r)
                if m.fix:  # no readings to fuse it with
                    self._memory.state[0].faults[F_DROPPED] += 1.0
        self._k += 1 + skipped
        self._t = float(t)
        return out

    def _skipped(self, t: float) -> int:
        """Samples skipped before ``t`` (0 at the first update)."""
        if self._k < 0:
            return 0
        gap = (t - self._t) / self.dt
        steps = round(gap) if math.isfinite(gap) else 0
        if steps < 1 or gap > MAX_GAP * self.rate_hz + 0.5:
            raise ParameterError(
                f"estimator: t = {t:g} s must be after the last update at {self._t:g} s "
                f"by one sample ({self.dt:g} s) or, a skipped sample, by at most "
                f"{MAX_GAP:g} s (reset() to start again)"
            )
        return steps - 1

    def _check(self, m) -> tuple[Measurements, bool]:
        """The measurements with the fix checked, and whether the readings are usable
        (finite, within :data:`MAX_READING`). An unusable fix is cleared (and counted)."""
        if not isinstance(m, Measurements):
            raise ParameterError(
                f"estimator: measurements must be a Measurements record, got {type(m).__name__}"
            )
        readable = all(_usable(getattr(m, name)) for name in self.sensors.readings)
        if type(m.fix) is not bool:  # numpy's bool: as a bool; "yes", 1: refused
            m = m._replace(fix=check_flag(m.fix, "fix", owner="estimator: measurements"))
        if m.fix:
            if not self.sensors.pose:
                raise ParameterError(
                    "estimator: measurements: a pose fix, but the sensors "
                    "have no pose fixes (Sensors.pose)"
                )
            try:
                j = operator.index(m.fix_k)
            except TypeError:
                raise ParameterError(
                    f"estimator: measurements: fix_k must be an integer "
                    f"sample index, got {m.fix_k!r}"
                ) from None
            m = m._replace(fix_k=j)
            if not all(_usable(getattr(m, n)) for n in ("fix_x", "fix_y", "fix_theta")):
                # counted as a dropped fix: one the kernel cannot use (from the future)
                m = m._replace(fix_k=self._k + 2**40, fix_x=0.0, fix_y=0.0, fix_theta=0.0)
        return m, readable


def _usable(x) -> bool:
    """A reading the estimator can use: a real, finite, within :data:`MAX_READING`."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return False
    return abs(x) <= MAX_READING


def _voltages(u) -> tuple[float, float]:
    """``(u_left, u_right)`` as two floats within :data:`MAX_READING` (V)."""
    try:
        if isinstance(u, (str, bytes, Mapping)):
            raise TypeError
        u = list(u)
    except TypeError:
        raise ParameterError(
            f"estimator: applied_voltages must be (u_left, u_right), got {_show(u)}"
        ) from None
    if len(u) != 2:
        raise ParameterError(
            f"estimator: applied_voltages must be (u_left, u_right), got {len(u)} values"
        )
    return (
        check_real(u[0], "u_left", _READING, owner="estimator"),
        check_real(u[1], "u_right", _READING, owner="estimator"),
    )
