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

import operator
from typing import Mapping, Sequence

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
    EstimatorMemory,
    EstimatorState,
    RingSlot,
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
    "design_estimator",
    "placeholder_design",
    "estimator_start",
    "estimator_step",
    "estimator_memory",
    "estimator_memory_lists",
    "channel_models",
    "channel_measurements",
    "channel_filters",
    "kalman_gain",
    "MAX_READING",
    "MIN_STD",
]

#: Largest magnitude :meth:`Estimator.update` takes of a measurement, a voltage or a start
#: coordinate, in its SI unit (rad, rad/s, N m, m, V): far beyond any vehicle, and far
#: below where the filter's arithmetic overflows into NaN (about 1e150).
MAX_READING = 1e9
_READING = Interval(-MAX_READING, MAX_READING, low_open=False, high_open=False)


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
        self._last_fix = -1

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz

    def reset(self) -> None:
        """Start again: the next :meth:`update` is the first sample, at the start pose."""
        self._k = -1
        self._last_fix = -1

    def update(
        self, t: float, measurements: Measurements, applied_voltages: Sequence[float]
    ) -> State:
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
            out = estimator_start(self.design, self._memory, self.x0[0], self.x0[1], self.x0[2], m)
        else:
            out = estimator_step(self.design, self._memory, self._k + 1, m, u_l, u_r)
        self._k += 1
        self._t = float(t)
        if m.fix:
            self._last_fix = m.fix_k
        return out

    def _check(self, t, m) -> Measurements:
        t = check_real(t, "t", owner="estimator")
        if self._k >= 0 and abs(t - self._t - self.dt) > 1e-6 * self.dt:
            raise ParameterError(
                f"estimator: t = {t:g} s is not one sample ({self.dt:g} s) "
                f"after the last update at {self._t:g} s"
            )
        if not isinstance(m, Measurements):
            raise ParameterError(
                f"estimator: measurements must be a Measurements record, got {type(m).__name__}"
            )
        for name in self.sensors.readings:
            check_real(getattr(m, name), name, _READING, owner="estimator: measurements")
        if type(m.fix) is not bool:  # numpy's bool: as a bool; "yes", 1: refused
            m = m._replace(fix=check_flag(m.fix, "fix", owner="estimator: measurements"))
        if m.fix:
            if not self.sensors.pose:
                raise ParameterError(
                    "estimator: measurements: a pose fix, but the sensors "
                    "have no pose fixes (Sensors.pose)"
                )
            k = self._k + 1
            try:
                j = operator.index(m.fix_k)
            except TypeError:
                raise ParameterError(
                    f"estimator: measurements: fix_k must be an integer "
                    f"sample index, got {m.fix_k!r}"
                ) from None
            m = m._replace(fix_k=j)
            if j > k or j < k - (self.design.slots - 1) or j <= self._last_fix:
                raise ParameterError(
                    f"estimator: measurements: fix_k = {j!r} must be a sample index after "
                    f"the last fix fused and within the last {self.design.slots - 1} samples "
                    f"(this sample is {k})"
                )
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
