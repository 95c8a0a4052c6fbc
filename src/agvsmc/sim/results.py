"""The result of a run: one vehicle or many, one type (as python-control's
``TimeResponseData``).

A :class:`SimulationResult` holds the recorded series of the recorded vehicles, the
metrics, final state, true parameters and initial pose of every vehicle, and the run's
configuration. For a single run the series read as 1-D arrays (``result.x``) and the
metrics as a dict of floats; for a Monte Carlo the series have a leading axis over the
recorded vehicles and each metric is an array over all vehicles.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from ..errors import ParameterError
from ..plant.vehicle import PHYSICAL, STATE_NAMES
from .loop import OK, SERIES
from .metrics import METRIC_NAMES, metrics_dict

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = [
    "SimulationResult",
    "RunResult",
    "EnsembleResult",
    "metric_stats",
    "COLUMNS",
    "QUANTILES",
    "LOST_TRACKING",
    "SATURATION_WARNING",
    "HEADING_WARNING",
    "route_end_warning",
    "start_heading_warning",
]

#: Columns of the recorded time series (:data:`agvsmc.sim.loop.SERIES`).
COLUMNS = SERIES
#: Rows of a CSV formatted at a time (:meth:`SimulationResult.write_csv`): about 8 MB of
#: text.
CSV_CHUNK = 16384
#: Quantiles in a Monte Carlo summary.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
#: A vehicle whose late error (max position error over the second half of the run) is
#: above this, m, has lost the path: it counts as failed, as does one whose run diverged.
LOST_TRACKING = 0.1
#: :meth:`SimulationResult.warnings` speaks up when a wheel's voltage was at the limit for
#: more than this share of the run.
SATURATION_WARNING = 0.05
#: ... and when the heading at the goal, or while parked, is off the path's by more than
#: this, rad.
HEADING_WARNING = math.radians(10.0)


def metric_stats(values) -> dict:
    """``{"count", "mean", "q05", ..., "q95"}`` of a metric over the vehicles given, NaN
    (undefined) values left out; ``{"count": 0}`` if none is defined (the statistics of a
    Monte Carlo summary, of a sweep's cells and of a tuning's objective).

    Parameters
    ----------
    values : array_like
        The metric of each vehicle (the diverged ones already left out).

    Returns
    -------
    dict
    """
    col = np.asarray(values, dtype=float)
    col = col[np.isfinite(col)]
    if not col.size:
        return {"count": 0}
    return {
        "count": int(col.size),
        "mean": float(np.mean(col)),
        **{f"q{int(100 * q):02d}": float(np.quantile(col, q)) for q in QUANTILES},
    }


def route_end_warning(config: dict) -> str | None:
    """The warning for a run that ends before its route does, or None.

    Parameters
    ----------
    config : dict
        A run's configuration (:meth:`agvsmc.sim.RunConfig.as_dict`).

    Returns
    -------
    str or None
    """
    reference = config.get("reference")
    end = reference.get("end_time") if isinstance(reference, dict) else None
    duration = config.get("duration")
    rate = config.get("rate_hz")
    if (
        not isinstance(end, (int, float))
        or not isinstance(duration, (int, float))
        or duration >= end
    ):
        return None
    least = end  # the shortest duration whose last sample is at or after the end
    if isinstance(rate, (int, float)) and rate > 0:
        least = math.ceil(end * rate * (1 - 1e-15)) / rate
    return (
        f"the run ends at {duration:.10g} s, before the route does ({end:.10g} s): its "
        f"final error is a point on the way; leave the duration out (the route's end plus "
        f"5 s) or give at least {least:.10g} s"
    )


def start_heading_warning(config: dict) -> str | None:
    """The warning for a vehicle that starts facing away from its route's heading there
    (more than :data:`HEADING_WARNING`), or None.

    Parameters
    ----------
    config : dict
        A run's configuration (:meth:`agvsmc.sim.RunConfig.as_dict`).

    Returns
    -------
    str or None
    """
    reference = config.get("reference")
    start = reference.get("start_heading") if isinstance(reference, dict) else None
    x0 = config.get("x0")
    if (
        not isinstance(reference, dict)
        or not isinstance(start, (int, float))
        or not isinstance(x0, (list, tuple))
        or len(x0) != 3
    ):
        return None
    off = abs(math.remainder(x0[2] - start, 2.0 * math.pi))
    if off <= HEADING_WARNING:
        return None
    directions = reference.get("direction")
    backwards = isinstance(directions, list) and directions[:1] == ["reverse"]
    return (
        f"the vehicle starts {math.degrees(off):.3g} degrees off the route's heading at "
        f"its start ({math.degrees(start):.4g} degrees"
        f"{': the first segment is driven in reverse' if backwards else ''}); a "
        f"controller turns it on the spot first or cannot follow the route: start it at "
        f"that heading (--x0)"
    )


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time series, metrics and configuration of one run or of a Monte Carlo: the common
    base of :class:`RunResult` (a single run, 1-D series) and :class:`EnsembleResult` (a
    Monte Carlo, 2-D series), which the simulations return; their series are typed
    attributes.

    Attributes
    ----------
    t : ndarray, shape (n_samples,)
        Recorded times, s.
    data : ndarray, shape (n_recorded, n_samples, len(COLUMNS))
        Recorded series of the first ``n_recorded`` vehicles (see :data:`COLUMNS`); each is
        also an attribute (``result.x``, ``result.u_left``, ...), 1-D for a single run.
    metric_table : ndarray, shape (runs, len(METRIC_NAMES))
        Metrics per vehicle (NaN where undefined or where the run diverged).
    status : ndarray of int, shape (runs,)
        0: completed; 1: non-finite voltages; 2: non-finite state
        (:data:`agvsmc.sim.loop.OK` ...).
    params : ndarray, shape (runs, 9)
        True physical parameters of each vehicle (:data:`agvsmc.plant.PHYSICAL`).
    x0 : ndarray, shape (runs, 3)
        Initial poses.
    final : ndarray, shape (runs, 7)
        Final (or last finite) state of each vehicle.
    config : dict
        The run's configuration (:meth:`agvsmc.sim.RunConfig.as_dict`).
    ensemble : bool
        Whether this is a Monte Carlo (its summary gives quantiles).
    reference : path, optional
        The reference a single run followed (for :meth:`warnings`; not compared).
    """

    t: np.ndarray
    data: np.ndarray
    metric_table: np.ndarray
    status: np.ndarray
    params: np.ndarray
    x0: np.ndarray
    final: np.ndarray
    config: dict = field(default_factory=dict)
    ensemble: bool = False
    floors: Any = None  # each vehicle's floor friction coefficient (a random floor)
    reference: Any = field(default=None, repr=False, compare=False)

    def __getstate__(self) -> dict:
        # the reference stays behind (a user's path class need not pickle): a result read
        # back gives the warnings of its series and configuration, not the singular one
        return {**self.__dict__, "reference": None}

    def __getattr__(self, name: str):
        if name in COLUMNS and "data" in self.__dict__:
            series = self.data[..., COLUMNS.index(name)]
            return series[0] if not self.ensemble and series.shape[0] == 1 else series
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def runs(self) -> int:
        """Number of vehicles."""
        return int(self.status.shape[0])

    @property
    def diverged(self) -> np.ndarray:
        """Per vehicle: the run diverged (non-finite voltages or state)."""
        return self.status != OK

    @property
    def failed(self) -> np.ndarray:
        """Per vehicle: the run diverged or lost the path (late error above
        :data:`LOST_TRACKING`; a setpoint run fails only by diverging)."""
        late = self.metric_table[:, METRIC_NAMES.index("position_error_late_max")]
        with np.errstate(invalid="ignore"):
            return self.diverged | (late > LOST_TRACKING)

    @property
    def metrics(self) -> dict:
        """The metrics by name: floats (``None`` where undefined) for a single run, arrays
        over the vehicles for a Monte Carlo."""
        if not self.ensemble:
            return metrics_dict(self.metric_table[0])
        return {name: self.metric_table[:, j] for j, name in enumerate(METRIC_NAMES)}

    def to_frame(self) -> pd.DataFrame:
        """The recorded time series as a :class:`pandas.DataFrame`: columns :data:`COLUMNS`,
        and a leading ``run`` column for a Monte Carlo."""
        import pandas as pd

        if not self.ensemble:
            return pd.DataFrame({name: getattr(self, name) for name in COLUMNS})
        n_rec, n_t = self.data.shape[:2]
        cols: dict[str, Any] = {"run": np.repeat(np.arange(n_rec), n_t)}
        for j, name in enumerate(COLUMNS):
            cols[name] = self.data[:, :, j].ravel()
        return pd.DataFrame(cols)

    def runs_frame(self) -> pd.DataFrame:
        """One row per vehicle: ``vehicle``, parameters, initial pose, ``failed``, metrics
        (what ``runs.parquet`` holds)."""
        import pandas as pd

        cols: dict[str, Any] = {"vehicle": np.arange(self.runs)}
        for j, name in enumerate(PHYSICAL):
            cols[name] = self.params[:, j]
        for j, name in enumerate(("x0", "y0", "theta0")):
            cols[name] = self.x0[:, j]
        if self.floors is not None:
            cols["slip_mu"] = np.asarray(self.floors)
        cols["failed"] = self.failed
        cols["diverged"] = self.diverged
        for j, name in enumerate(METRIC_NAMES):
            cols[name] = self.metric_table[:, j]
        return pd.DataFrame(cols)

    def write_csv(self, handle, *, chunk: int = CSV_CHUNK) -> None:
        """Write the time series of :meth:`to_frame` as CSV with a header row to the binary
        file ``handle``, :data:`CSV_CHUNK` rows at a time (numbers in full double
        precision, shortest round-trip form): the text is never whole in memory.

        Parameters
        ----------
        handle : binary file
            Where to write (its ``write`` takes bytes).
        chunk : int
            Rows formatted at a time (the file does not depend on it).
        """
        import pandas as pd

        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise ParameterError(f"chunk must be an integer >= 1, got {chunk!r}")
        names = (["run"] if self.ensemble else []) + list(COLUMNS)
        handle.write((",".join(names) + "\n").encode("ascii"))
        n_rec, n_t = self.data.shape[:2]
        for k in range(n_rec if self.ensemble else min(n_rec, 1)):
            for lo in range(0, n_t, chunk):
                block = self.data[k, lo : lo + chunk]
                cols = {name: block[:, j] for j, name in enumerate(COLUMNS)}
                if self.ensemble:
                    cols = {"run": np.full(block.shape[0], k, dtype=np.int64), **cols}
                # floats in their shortest form that reads back the same (repr)
                text = pd.DataFrame(cols).to_csv(
                    header=False, index=False, na_rep="nan", lineterminator="\n"
                )
                handle.write(text.encode("ascii"))

    def csv_bytes(self) -> bytes:
        """The CSV of :meth:`write_csv` as bytes (all in memory: for a long run, write it
        to a file with :meth:`to_csv`)."""
        buf = io.BytesIO()
        self.write_csv(buf)
        return buf.getvalue()

    def to_csv(self, path: str | os.PathLike | None = None) -> str | None:
        """Write (or, without ``path``, return) the time series as CSV with a header row.
        The file is written in chunks under a temporary name, then renamed into place: it
        is either whole or as it was.

        Parameters
        ----------
        path : path, optional
            File to write.

        Returns
        -------
        str or None
            The CSV text when no ``path`` is given.
        """
        if path is None:
            return self.csv_bytes().decode("ascii")
        from ..output import stage_streamed

        path = os.path.abspath(os.fspath(path))
        stage_streamed(os.path.dirname(path), {}, {os.path.basename(path): self.write_csv}).commit()
        return None

    def _singular_warning(self) -> str | None:
        """A single run's reference near a singularity of Eq 15 at a sample, or None."""
        if self.ensemble or self.reference is None:
            return None
        from ..paths import SINGULAR_HEADING_RATE, singular_times

        rate = float(self.config.get("rate_hz") or 0.0)
        duration = float(self.config.get("duration") or 0.0)
        if not rate > 0:
            return None
        samples = int(round(duration * rate))
        times = singular_times(self.reference, np.arange(samples + 1) / rate)
        if not times.size:
            return None
        return (
            f"the reference is near a singularity of Eq 15 at {times.size} sample"
            f"{'s' if times.size > 1 else ''} (first at t = {times[0]:g} s): it "
            f"reverses, or turns faster than {SINGULAR_HEADING_RATE:g} rad/s"
        )

    def warnings(self) -> list[str]:
        """What a user should know about this result, one sentence each (empty if all is
        well): a single run's reference near a singularity of Eq 15 (it reverses, or turns
        on the spot, where the desired heading is undefined), a run that ends before its
        route does, the voltage at the limit for more
        than :data:`SATURATION_WARNING` of the run, tracking lost (late error above
        :data:`LOST_TRACKING`), a diverged run, and at a route's goal a heading off the
        final segment's by more than :data:`HEADING_WARNING` (at the end, or at any time
        while parked).

        Returns
        -------
        list of str
        """
        out = []
        duration = float(self.config.get("duration") or 0.0)
        for early in (route_end_warning(self.config), start_heading_warning(self.config)):
            if early is not None:
                out.append(early)
        singular = self._singular_warning()
        if singular is not None:
            out.append(singular)
        out += self._heading_warnings()
        out += self._fault_warnings()
        sat = np.fmax(
            self.metric_table[:, METRIC_NAMES.index("saturation_time_left")],
            self.metric_table[:, METRIC_NAMES.index("saturation_time_right")],
        )
        late = self.metric_table[:, METRIC_NAMES.index("position_error_late_max")]
        lost = self.failed & ~self.diverged
        if not self.ensemble:
            if self.diverged[0]:
                out.append("the run diverged (non-finite voltages or state)")
            if duration > 0 and sat[0] > SATURATION_WARNING * duration:
                out.append(
                    f"the voltage was at the limit for {sat[0]:.3g} s "
                    f"({100 * sat[0] / duration:.0f} % of the run)"
                )
            if lost[0]:
                out.append(
                    f"tracking was lost: late error {late[0]:.3g} m (above {LOST_TRACKING:g} m)"
                )
            return out
        n = self.runs
        with np.errstate(invalid="ignore"):
            saturated = (
                int(np.count_nonzero(sat > SATURATION_WARNING * duration)) if duration > 0 else 0
            )
        if saturated:
            out.append(
                f"{saturated} of {n} vehicles were at the voltage limit for more "
                f"than {100 * SATURATION_WARNING:g} % of the run"
            )
        if np.any(lost):
            out.append(
                f"{int(np.count_nonzero(lost))} of {n} vehicles lost tracking "
                f"(late error above {LOST_TRACKING:g} m)"
            )
        if np.any(self.diverged):
            out.append(f"{int(np.count_nonzero(self.diverged))} of {n} vehicles diverged")
        return out

    def _fault_warnings(self) -> list[str]:
        """The timing faults the run lived through (configured ones: overruns, lost or
        late fixes), so that a result that held the path under them says so."""
        out = []
        with np.errstate(invalid="ignore"):
            skipped = np.nansum(self.metric_table[:, METRIC_NAMES.index("samples_skipped")])
            dropped = np.nansum(self.metric_table[:, METRIC_NAMES.index("fixes_dropped")])
        where = "" if not self.ensemble else f" (over {self.runs} vehicles)"
        if skipped > 0:
            out.append(
                f"{int(skipped)} controller samples were skipped (timer overruns: the last "
                f"voltages stayed on){where}"
            )
        if dropped > 0:
            out.append(
                f"{int(dropped)} pose fixes were dropped by the estimator (too late for its "
                f"buffer, out of order, or arrived at a skipped sample){where}"
            )
        return out

    def _heading_warnings(self) -> list[str]:
        final = self.metric_table[:, METRIC_NAMES.index("final_heading_error")]
        parked = self.metric_table[:, METRIC_NAMES.index("parked_heading_max")]
        with np.errstate(invalid="ignore"):
            off, turned = final > HEADING_WARNING, parked > HEADING_WARNING
        out = []
        if not self.ensemble:
            if off[0]:
                out.append(
                    f"the heading at the goal is {math.degrees(final[0]):.3g} degrees "
                    f"off the path's"
                )
            if turned[0]:
                out.append(
                    f"while parked the heading was up to {math.degrees(parked[0]):.3g} "
                    f"degrees off the path's"
                )
            return out
        n = self.runs
        if np.any(off):
            out.append(
                f"{int(np.count_nonzero(off))} of {n} vehicles end with a heading more "
                f"than {math.degrees(HEADING_WARNING):g} degrees off the path's at the "
                f"goal"
            )
        if np.any(turned):
            out.append(
                f"{int(np.count_nonzero(turned))} of {n} vehicles turned more than "
                f"{math.degrees(HEADING_WARNING):g} degrees off the path's heading while "
                f"parked"
            )
        return out

    def summary(self) -> dict:
        """JSON-ready summary. Single run: ``{"config", "metrics"}``. Monte Carlo:
        ``{"config", "runs", "failures", "diverged", "lost_tracking", "metrics"}``:
        ``failures`` counts the vehicles that lost the path (late error above
        ``lost_tracking``, m) or diverged, ``diverged`` those whose run became non-finite;
        per metric the count, mean and quantiles (5, 25, 50, 75, 95 %) over the vehicles
        that did not diverge."""
        if not self.ensemble:
            return {"config": self.config, "metrics": self.metrics}
        ok = ~self.diverged
        stats = {
            name: metric_stats(self.metric_table[ok, j]) for j, name in enumerate(METRIC_NAMES)
        }
        return {
            "config": self.config,
            "runs": self.runs,
            "failures": int(np.count_nonzero(self.failed)),
            "diverged": int(np.count_nonzero(self.diverged)),
            "lost_tracking": LOST_TRACKING,
            "metrics": stats,
        }

    def plot(self):
        """A matplotlib Figure: path, errors, sliding variables and voltages of a single run;
        distributions of the late error and the chattering index of a Monte Carlo."""
        from .plots import plot_montecarlo, plot_tracking

        return plot_montecarlo(self) if self.ensemble else plot_tracking(self)

    def final_state(self, run: int = 0) -> dict:
        """The final state of one vehicle by name.

        Parameters
        ----------
        run : int
            Vehicle index.

        Returns
        -------
        dict
        """
        return dict(zip(STATE_NAMES, map(float, self.final[run])))


class _Series:
    """A recorded series of a result by its name (:data:`COLUMNS`): a typed attribute,
    ``result.x``, one vehicle's samples (:class:`RunResult`) or the recorded vehicles'
    (:class:`EnsembleResult`)."""

    def __init__(self, doc: str, *, ensemble: bool = False):
        self.__doc__ = doc
        self.ensemble = ensemble
        self.index = -1

    def __set_name__(self, owner: type, name: str) -> None:
        self.index = COLUMNS.index(name)

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> "_Series": ...

    @overload
    def __get__(self, obj: SimulationResult, owner: type | None = None) -> np.ndarray: ...

    def __get__(self, obj: SimulationResult | None, owner: type | None = None):
        if obj is None:
            return self
        if self.ensemble:
            return obj.data[:, :, self.index]
        return obj.data[0, :, self.index]


@dataclass(frozen=True, eq=False)
class RunResult(SimulationResult):
    """One closed-loop run (:func:`agvsmc.simulate`): each series a 1-D array of the
    samples, shape ``(n_samples,)``, beside ``t`` (s); metrics as floats."""

    ensemble: bool = False

    x = _Series("X position, m")
    y = _Series("Y position, m")
    theta = _Series("heading, rad")
    v = _Series("speed, m/s")
    omega = _Series("yaw rate, rad/s")
    x_d = _Series("reference X, m")
    y_d = _Series("reference Y, m")
    theta_d = _Series("desired heading, rad")
    v_d = _Series("desired speed, m/s")
    e_x = _Series("X error, m")
    e_y = _Series("Y error, m")
    e_theta = _Series("heading error, rad")
    e_v = _Series("speed error, m/s")
    s3 = _Series("sliding variable of the speed channel")
    s4 = _Series("sliding variable of the attitude channel")
    u_left = _Series("left wheel voltage, V")
    u_right = _Series("right wheel voltage, V")
    x_hat = _Series("estimated X, m (the true one with exact sensors)")
    y_hat = _Series("estimated Y, m")
    theta_hat = _Series("estimated heading, rad")
    v_hat = _Series("estimated speed, m/s")
    omega_hat = _Series("estimated yaw rate, rad/s")


@dataclass(frozen=True, eq=False)
class EnsembleResult(SimulationResult):
    """A Monte Carlo (:func:`agvsmc.run_montecarlo`): per-vehicle arrays of metrics,
    parameters and poses, and each recorded series a 2-D array, shape ``(n_recorded,
    n_samples)`` (the first ``record`` vehicles, every ``decimate``-th sample)."""

    ensemble: bool = True

    x = _Series("X position, m", ensemble=True)
    y = _Series("Y position, m", ensemble=True)
    theta = _Series("heading, rad", ensemble=True)
    v = _Series("speed, m/s", ensemble=True)
    omega = _Series("yaw rate, rad/s", ensemble=True)
    x_d = _Series("reference X, m", ensemble=True)
    y_d = _Series("reference Y, m", ensemble=True)
    theta_d = _Series("desired heading, rad", ensemble=True)
    v_d = _Series("desired speed, m/s", ensemble=True)
    e_x = _Series("X error, m", ensemble=True)
    e_y = _Series("Y error, m", ensemble=True)
    e_theta = _Series("heading error, rad", ensemble=True)
    e_v = _Series("speed error, m/s", ensemble=True)
    s3 = _Series("sliding variable of the speed channel", ensemble=True)
    s4 = _Series("sliding variable of the attitude channel", ensemble=True)
    u_left = _Series("left wheel voltage, V", ensemble=True)
    u_right = _Series("right wheel voltage, V", ensemble=True)
    x_hat = _Series("estimated X, m (the true one with exact sensors)", ensemble=True)
    y_hat = _Series("estimated Y, m", ensemble=True)
    theta_hat = _Series("estimated heading, rad", ensemble=True)
    v_hat = _Series("estimated speed, m/s", ensemble=True)
    omega_hat = _Series("estimated yaw rate, rad/s", ensemble=True)
