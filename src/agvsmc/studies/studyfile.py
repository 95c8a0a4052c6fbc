"""Study files: the sweeps of ``agvsmc sweep`` and the tuning of ``agvsmc tune``.

A study file is TOML. ``[base]`` is a run configuration in the schema of ``simulate`` and
``montecarlo`` (docs/config.md); ``[sweep]`` names the axes to vary and ``[tune]`` the
parameters to optimise. An axis or a tuned parameter is a dotted key into that schema
(``"gains.kx"``, ``"law.params.k1"``, ``"rate_hz"``, ``"controller"``,
``"disturbance.amplitude"``, ``"uncertainty.rel.M"``, ``"sensors"``, ``"reference"`` ...),
applied to ``[base]`` as written, so each cell or trial is validated like a configuration
file. docs/sweeps.md has the schema and examples.

Everything is checked before anything runs: every cell's configuration, the objective,
the constraints and the search space. Errors are one line naming the file and the key.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
from dataclasses import dataclass
import re
from typing import Any, Iterator, Mapping, NamedTuple, overload

import numpy as np

from ..errors import ParameterError
from ..control.base import ControllerChoice
from ..sim.config import (
    CONFIRM_VEHICLE_STEPS,
    MAX_RUNS,
    RunConfig,
    _is_number,
    apply_setting,
    canonical_key,
    migrate,
)
from ..sim.configfile import ConfigFileError, _read
from ..sim.metrics import METRIC_NAMES
from ..sim.results import QUANTILES
from ..validation import ECHO_LIMIT, echo

__all__ = [
    "StudyFileError",
    "Study",
    "SweepSpec",
    "TuneSpec",
    "Cell",
    "Objective",
    "Parameter",
    "load_study",
    "parse_study",
    "other_seed",
    "apply_setting",
    "STATISTICS",
    "DERIVED_METRICS",
    "MAX_CELLS",
    "CONFIRM_VEHICLE_STEPS",
]

#: Most cells a sweep may have (each is a Monte Carlo; counted before the grid is
#: expanded). Checking a cell's configuration takes about 1.5 ms: 2-3 min at the limit.
MAX_CELLS = 100_000
#: Statistics of a metric over a cell's vehicles: quantiles of the Monte Carlo summary
#: (over the vehicles that did not diverge), the mean, and ``failures`` (the share of
#: vehicles that lost the path or diverged).
STATISTICS = tuple(f"q{int(100 * q):02d}" for q in QUANTILES) + ("mean",)
#: Metrics derived from two wheels' (the names of ``agvsmc compare``): chattering index,
#: mean of the wheels, V/s; the longer of the two wheels' times at the limit, s.
DERIVED_METRICS = ("chattering", "saturation_time")
_METRICS = METRIC_NAMES + DERIVED_METRICS + ("failures",)
#: Tuning: trials asked of the optimiser at once and evaluated in parallel, default.
DEFAULT_BATCH = 4
_MONTECARLO_KEYS = ("runs", "seed")
#: Axes that are also columns of a cell's vehicles (``runs/cell-*.parquet``): what to
#: sweep instead.
_ROW_COLUMNS = {
    "x0": "its parts x0.X, x0.Y, x0.theta (x0 is the column of each vehicle's initial X)",
    "vehicle": "its parameters vehicle.M, vehicle.J_z, ... (vehicle is the "
    "column of each vehicle's number)",
}
#: Largest seed of ``[sweep]`` and ``[tune]``: that of :class:`RunConfig` (below 2**63).
MAX_SEED = 2**63 - 1
#: Largest magnitude of an integer bound or choice of ``[tune.space]`` (2**53): exact as a
#: float, and an integer column of ``trials.parquet``.
MAX_TUNE_INT = 2**53


class StudyFileError(ConfigFileError):
    """A study file that cannot be read or describes an invalid study."""


class Cell(NamedTuple):
    """One cell of a sweep: its number, the axis values and its configuration."""

    index: int  # type: ignore[assignment]  # (a field: shadows tuple.index, not called)
    values: dict  #: axis name -> value, as in the file
    config: RunConfig  #: the cell's Monte Carlo (runs and seed of the sweep)


class Objective(NamedTuple):
    """A statistic of a metric over a Monte Carlo's vehicles (lower is better)."""

    metric: str = "position_error_late_max"
    statistic: str = "q95"
    #: Constraint bound (constraints only): the statistic must be at most this.
    max: float = math.inf
    #: Constraints only: 0 makes it a constraint of the optimiser (TPE's feasibility);
    #: above 0, a penalty ``penalty * max(0, value - max)`` added to the objective.
    penalty: float = 0.0

    @property
    def label(self) -> str:
        return f"{self.metric} {self.statistic}"


class Parameter(NamedTuple):
    """A tuned parameter: a range (``low``, ``high``, ``log``; integer if both bounds are)
    or ``choices``."""

    key: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    choices: tuple | None = None


@dataclass(frozen=True)
class SweepSpec:
    """The ``[sweep]`` table: axes, runs per cell, seed and what to plot."""

    axes: tuple  #: axis names, in the order of the columns
    settings: tuple  #: per cell, a dict axis -> value
    runs: int
    seed: int
    chunk: int
    objective: Objective
    plot: tuple  #: one or two axes of the figure

    @property
    def vehicle_runs(self) -> int:
        return len(self.settings) * self.runs


@dataclass(frozen=True)
class TuneSpec:
    """The ``[tune]`` table: search space, objective, constraints and the Monte Carlos."""

    space: tuple  #: of Parameter
    objective: Objective
    constraints: tuple  #: of Objective
    runs: int
    seed: int
    holdout: int
    holdout_seed: int
    trials: int | None
    batch: int
    chunk: int


@dataclass(frozen=True)
class Study:
    """A study file: the base configuration and its sweep and tuning, if any."""

    path: str
    base: dict  #: the ``[base]`` table as written
    sweep: SweepSpec | None
    tune: TuneSpec | None

    def config(self, settings: Mapping[str, Any], *, runs: int, seed: int) -> RunConfig:
        """The configuration of ``[base]`` with ``settings`` applied (dotted keys).

        Parameters
        ----------
        settings : mapping
            Dotted key -> value.
        runs, seed : int
            The Monte Carlo's vehicles and seed.
        """
        data = migrate(copy.deepcopy(self.base))  # in today's schema: a short key applies
        over = {canonical_key(k): v for k, v in settings.items()}
        name = over.pop("controller", None)
        if isinstance(name, str):  # another controller: the options it shares stay
            data["controller"] = (
                ControllerChoice.of(data.get("controller", "discrete"))
                .for_controller(name)
                .as_dict()
            )
        elif name is not None:
            over["controller"] = name
        keys = sorted(over, key=lambda k: not k.endswith(".name"))  # a name first
        for key in keys:
            apply_setting(data, key, over[key])
        data["runs"] = runs
        data["seed"] = seed
        return RunConfig.from_dict(data)

    def cells(self) -> list[Cell]:
        """Every cell of the sweep, validated."""
        return list(self.iter_cells())

    def iter_cells(self) -> Iterator[Cell]:
        """The cells of the sweep one at a time, each validated as it comes (a size check
        can stop at the first cells that are too many vehicle-steps already)."""
        if self.sweep is None:
            raise StudyFileError(f"{echo(self.path, quote=False)}: no [sweep] table")
        for i, settings in enumerate(self.sweep.settings):
            try:
                config = self.config(settings, runs=self.sweep.runs, seed=self.sweep.seed)
            except ParameterError as exc:
                raise StudyFileError(
                    f"{echo(self.path, quote=False)}: sweep: cell {i} ({describe(settings)}): {exc}"
                ) from None
            yield Cell(i, dict(settings), config)


def other_seed(seed: int) -> int:
    """Another seed than ``seed`` for new vehicles (``seed + 1``, or ``seed - 1`` at the
    largest): a tuning's held-out vehicles, a tuned comparison's training vehicles.

    Parameters
    ----------
    seed : int
        The seed of the vehicles to avoid, 0 to :data:`MAX_SEED`.

    Returns
    -------
    int
    """
    return seed + 1 if seed < MAX_SEED else seed - 1


def describe(settings: Mapping[str, Any]) -> str:
    """``"rate_hz = 100, gains.kx = 2"``: a cell's or a trial's settings as one line."""
    return ", ".join(f"{k} = {_show(v)}" for k, v in settings.items()) or "the base"


def _show(value: Any) -> str:
    if isinstance(value, np.generic):  # a value read back from a table: numpy's bool ...
        value = value.item()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str):
        return echo(value)
    return echo(
        json.dumps(value, separators=(",", ":"), default=str), quote=False, limit=ECHO_LIMIT
    )


def _real(value: Any) -> float | None:
    """``value`` as a finite float; None if it is not a number or is beyond the float
    range (a TOML integer of 400 digits)."""
    if not _is_number(value):
        return None
    try:
        x = float(value)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


# ---------------------------------------------------------------------------- parsing


class _Where:
    """Errors that name the file, the table and the key's line."""

    def __init__(self, name: str, text: str):
        self.name, self.text = echo(name, quote=False), text  # name: as messages show it

    def line(self, table: str, key: str) -> int | None:
        """The line of ``key`` (bare or quoted) in ``[table]`` or ``[[table]]``."""
        inside = False
        pattern = re.compile(rf"\s*(\"?){re.escape(key)}\1\s*=")
        for number, line in enumerate(self.text.splitlines(), start=1):
            header = re.match(r"\s*\[+\s*([^\]]+?)\s*\]+", line)
            if header:
                inside = header.group(1) == table
            elif inside and pattern.match(line):
                return number
        return None

    def error(self, table: str, key: str | None, message: str) -> StudyFileError:
        line = self.line(table, key) if key else None
        at = f"line {line}: " if line else ""
        return StudyFileError(f"{self.name}: {at}{table}: {message}")


def _only(w: _Where, table: Mapping, allowed, where: str) -> None:
    for key in table:
        if key not in allowed:
            raise w.error(where, key, f"unknown key {echo(key)}; choose from {', '.join(allowed)}")


@overload
def _int(
    w: _Where, table: Mapping, key: str, where: str, default: int, low: int, high: int
) -> int: ...


@overload
def _int(
    w: _Where, table: Mapping, key: str, where: str, default: int | None, low: int, high: int
) -> int | None: ...


def _int(
    w: _Where, table: Mapping, key: str, where: str, default: int | None, low: int, high: int
) -> int | None:
    value = table.get(key, default)
    if value is None:
        return None
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise w.error(where, key, f"{key} must be an integer in [{low}, {high}], got {echo(value)}")
    return value


def _objective(w: _Where, table: Any, where: str, *, constraint: bool) -> Objective:
    if not isinstance(table, dict):
        raise w.error(
            where, None, f"must be a table {{metric = ..., statistic = ...}}, got {echo(table)}"
        )
    keys = ("metric", "statistic", "max", "penalty") if constraint else ("metric", "statistic")
    _only(w, table, keys, where)
    metric = table.get("metric", Objective._field_defaults["metric"] if not constraint else None)
    if metric not in _METRICS:
        raise w.error(
            where, "metric", f"metric must be one of {', '.join(_METRICS)}, got {echo(metric)}"
        )
    statistic = table.get("statistic", "q95")
    if metric == "failures":
        statistic = table.get("statistic", "share")
        if statistic != "share":
            raise w.error(
                where,
                "statistic",
                f"the statistic of failures is 'share' (the "
                f"share of vehicles), got {echo(statistic)}",
            )
    elif statistic not in STATISTICS:
        raise w.error(
            where,
            "statistic",
            f"statistic must be one of {', '.join(STATISTICS)}, got {echo(statistic)}",
        )
    bound: Any = math.inf  # (TOML values, checked below)
    penalty: Any = 0.0
    if constraint:
        bound = table.get("max")
        if _real(bound) is None:
            raise w.error(where, "max", f"max must be a finite number, got {echo(bound)}")
        penalty = table.get("penalty", 0.0)
        if _real(penalty) is None or not penalty >= 0.0:
            raise w.error(
                where, "penalty", f"penalty must be a finite number >= 0, got {echo(penalty)}"
            )
    return Objective(metric, statistic, float(bound), float(penalty))


def _values(w: _Where, axis: str, values: Any, where: str) -> list:
    if not isinstance(values, list):
        raise w.error(
            where, axis, f"axis {echo(axis)} must be a list of values, got {echo(values)}"
        )
    if not values:
        raise w.error(where, axis, f"axis {echo(axis)} is empty: give it at least one value")
    if axis in ("controller", "controller.name"):  # an alias is its controller: one cell
        from ..control.base import CONTROLLER_ALIASES

        names = [CONTROLLER_ALIASES.get(v, v) if isinstance(v, str) else v for v in values]
        twice = next((n for j, n in enumerate(names) if n in names[:j]), None)
        if twice is not None:
            raise w.error(
                where,
                axis,
                f"axis {echo(axis)} names the controller {echo(twice)} "
                f"twice ({', '.join(map(str, values))})",
            )
    return values


def _check_axis(w: _Where, axis: str, where: str) -> None:
    parts = axis.split(".")
    if not all(p.replace("_", "a").isalnum() for p in parts):
        raise w.error(
            where,
            axis,
            f"axis {echo(axis)} is not a dotted key of the configuration (docs/config.md)",
        )
    if parts[0] in _MONTECARLO_KEYS and where.startswith("tune"):
        raise w.error(
            where,
            axis,
            f"{parts[0]} is set by the tuning ([tune] runs, seed, "
            f"holdout and holdout_seed), not a parameter to tune",
        )
    if parts[0] in _MONTECARLO_KEYS:
        raise w.error(
            where, axis, f"{parts[0]} is set by the sweep ([sweep] runs and seed), not an axis"
        )
    if axis in _ROW_COLUMNS and where.startswith("sweep"):
        raise w.error(
            where,
            axis,
            f"axis {axis!r} would be a column of the vehicles' rows; sweep {_ROW_COLUMNS[axis]}",
        )


def _one_name_each(w: _Where, keys: list[str], where: str) -> None:
    """Refuse two keys that name the same setting (``gains.kx`` is
    ``controller.options.gains.kx``)."""
    seen: dict[str, str] = {}
    for key in keys:
        same = seen.setdefault(canonical_key(key), key)
        if same != key:
            raise w.error(
                where,
                key,
                f"{echo(key)} and {echo(same)} name the same setting ({canonical_key(key)})",
            )


def _sweep(w: _Where, table: Any, base: dict) -> SweepSpec:
    where = "sweep"
    if not isinstance(table, dict):
        raise w.error(where, None, "must be a table")
    _only(w, table, ("runs", "seed", "chunk", "objective", "plot", "grid", "cases"), where)
    runs = _int(w, table, "runs", where, base.get("runs"), 1, MAX_RUNS)
    if runs is None:
        raise w.error(where, None, "runs (vehicles per cell) is missing")
    seed = _int(w, table, "seed", where, base.get("seed", 0), 0, MAX_SEED)
    chunk = _int(w, table, "chunk", where, 250, 1, MAX_RUNS)
    objective = _objective(w, table.get("objective", {}), "sweep.objective", constraint=False)
    grid = table.get("grid", {})
    cases = table.get("cases", [])
    if not isinstance(grid, dict):
        raise w.error(where, "grid", "grid must be a table of axis = [values]")
    if not isinstance(cases, list) or not all(isinstance(c, dict) for c in cases):
        raise w.error(where, "cases", "cases must be a list of tables ([[sweep.cases]])")
    if not grid and not cases:
        raise w.error(where, None, "no axes: give [sweep.grid] or [[sweep.cases]]")
    axes: list[str] = []
    for case in cases:
        if not case:
            raise w.error("sweep.cases", None, "a case is empty")
        for axis in case:
            _check_axis(w, axis, "sweep.cases")
            if axis not in axes:
                axes.append(axis)
    grid_axes = []
    count = max(1, len(cases))
    for axis, values in grid.items():
        _check_axis(w, axis, "sweep.grid")
        if axis in axes:
            raise w.error("sweep.grid", axis, f"axis {echo(axis)} is in the cases too")
        count *= len(_values(w, axis, values, "sweep.grid"))
        grid_axes.append(axis)
        if count > MAX_CELLS:
            raise w.error("sweep.grid", axis, f"the sweep has more than {MAX_CELLS:,} cells")
    if count > MAX_CELLS:
        raise w.error("sweep", "cases", f"the sweep has more than {MAX_CELLS:,} cells")
    axes += grid_axes
    _one_name_each(w, axes, "sweep")
    settings = []
    for case in cases or [{}]:
        for combo in itertools.product(*(grid[a] for a in grid_axes)):
            settings.append({**case, **dict(zip(grid_axes, combo))})
    plot = table.get("plot", None)
    if plot is None:
        varied = [a for a in axes if len({_show(s.get(a)) for s in settings}) > 1]
        plot = tuple((varied or axes)[:2])
    else:
        if isinstance(plot, str):
            plot = [plot]
        if (
            not isinstance(plot, list)
            or not 1 <= len(plot) <= 2
            or any(p not in axes for p in plot)
        ):
            raise w.error(
                where,
                "plot",
                f"plot must be one or two of the axes {', '.join(axes)}, got {echo(plot)}",
            )
        plot = tuple(plot)
    return SweepSpec(tuple(axes), tuple(settings), runs, seed, chunk, objective, plot)


def _parameter(w: _Where, key: str, spec: Any) -> Parameter:
    where = "tune.space"
    _check_axis(w, key, where)
    if isinstance(spec, list):
        spec = {"choices": spec}
    if not isinstance(spec, dict):
        raise w.error(
            where,
            key,
            f"{key} must be {{low = ..., high = ...}} or a list of choices, got {echo(spec)}",
        )
    if "choices" in spec:
        _only(w, spec, ("choices",), f"tune.space.{key}")
        choices = spec["choices"]
        if not isinstance(choices, list) or not choices:
            raise w.error(where, key, f"{key}: choices must be a non-empty list")
        if not all(isinstance(c, (str, int, float, bool)) for c in choices):
            raise w.error(where, key, f"{key}: choices must be numbers, strings or booleans")
        big = next((c for c in choices if isinstance(c, int) and abs(c) > MAX_TUNE_INT), None)
        if big is not None:
            raise w.error(
                where,
                key,
                f"{key}: an integer choice must be within +-2**53 "
                f"({MAX_TUNE_INT}), got {echo(big)}",
            )
        return Parameter(key, choices=tuple(choices))
    _only(w, spec, ("low", "high", "log"), f"tune.space.{key}")
    low: Any
    high: Any  # (TOML values, checked below)
    low, high, log = spec.get("low"), spec.get("high"), spec.get("log", False)
    if _real(low) is None or _real(high) is None or not low < high:
        raise w.error(
            where,
            key,
            f"{key}: low and high must be finite numbers with low < "
            f"high, got {echo(low)} and {echo(high)}",
        )
    if not isinstance(log, bool) or (log and low <= 0):
        raise w.error(where, key, f"{key}: log must be true or false, and low > 0 with log")
    integer = isinstance(low, int) and isinstance(high, int)
    if integer and max(abs(low), abs(high)) > MAX_TUNE_INT:
        raise w.error(
            where,
            key,
            f"{key}: integer bounds must be within +-2**53 "
            f"({MAX_TUNE_INT}), got {echo(low)} and {echo(high)} (write "
            f"a float, such as 1e23, for a real range)",
        )
    return Parameter(key, float(low), float(high), log, integer)


def _tune(w: _Where, table: Any, base: dict) -> TuneSpec:
    where = "tune"
    if not isinstance(table, dict):
        raise w.error(where, None, "must be a table")
    _only(
        w,
        table,
        (
            "runs",
            "seed",
            "holdout",
            "holdout_seed",
            "trials",
            "batch",
            "chunk",
            "objective",
            "constraints",
            "space",
        ),
        where,
    )
    runs = _int(w, table, "runs", where, base.get("runs"), 1, MAX_RUNS)
    if runs is None:
        raise w.error(where, None, "runs (vehicles of each trial's Monte Carlo) is missing")
    seed = _int(w, table, "seed", where, base.get("seed", 0), 0, MAX_SEED)
    holdout = _int(w, table, "holdout", where, 1000, 1, MAX_RUNS)
    holdout_seed = _int(w, table, "holdout_seed", where, other_seed(seed), 0, MAX_SEED)
    if holdout_seed == seed:
        raise w.error(
            where,
            "holdout_seed",
            "holdout_seed must differ from seed (the held-out vehicles are new ones)",
        )
    trials = _int(w, table, "trials", where, None, 1, 100_000)
    batch = _int(w, table, "batch", where, DEFAULT_BATCH, 1, 1024)
    chunk = _int(w, table, "chunk", where, 250, 1, MAX_RUNS)
    objective = _objective(w, table.get("objective", {}), "tune.objective", constraint=False)
    raw = table.get("constraints", [])
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list):
        raise w.error(where, "constraints", "constraints must be a list of tables")
    constraints = tuple(_objective(w, c, "tune.constraints", constraint=True) for c in raw)
    space = table.get("space")
    if not isinstance(space, dict) or not space:
        raise w.error(
            where,
            "space",
            "space must be a non-empty table of parameter = "
            "{low = ..., high = ...} (or a list of choices)",
        )
    params = tuple(_parameter(w, key, spec) for key, spec in space.items())
    _one_name_each(w, list(space), "tune.space")
    return TuneSpec(
        params, objective, constraints, runs, seed, holdout, holdout_seed, trials, batch, chunk
    )


def parse_study(data: Any, text: str = "", *, name: str = "study") -> Study:
    """A :class:`Study` from the parsed TOML ``data`` (``text``: the file, for line
    numbers in errors).

    Parameters
    ----------
    data : dict
        The parsed TOML.
    text : str
        The file's text (line numbers).
    name : str
        The file's name, for errors.

    Raises
    ------
    StudyFileError
        One line naming ``name``, the table and the key.
    """
    w = _Where(name, text)
    if not isinstance(data, dict):
        raise StudyFileError(f"{w.name}: a study file is a TOML table")
    _only(w, data, ("base", "sweep", "tune"), "study")
    base = data.get("base", {})
    if not isinstance(base, dict):
        raise w.error("base", None, "must be a table (a run configuration)")
    if "sweep" not in data and "tune" not in data:
        raise StudyFileError(f"{w.name}: neither [sweep] nor [tune]: nothing to run")
    try:
        RunConfig.from_dict(base)
    except ParameterError as exc:
        found = re.search(r"unknown key '(\w+)'|^(\w+)[: ]", str(exc))
        key = (found.group(1) or found.group(2)) if found else None
        raise w.error("base", key, str(exc)) from None
    sweep = _sweep(w, data["sweep"], base) if "sweep" in data else None
    tune = _tune(w, data["tune"], base) if "tune" in data else None
    return Study(name, base, sweep, tune)


def load_study(path: str | os.PathLike) -> Study:
    """Read and check a study file (TOML).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Study

    Raises
    ------
    StudyFileError
        One line naming the file and the key: unreadable, invalid TOML, an unknown table
        or key, an empty axis, an invalid base configuration.
    """
    name = os.fspath(path)
    try:
        data, text, is_json = _read(name)
    except ConfigFileError as exc:
        raise StudyFileError(str(exc).replace("--config:", "study file:")) from None
    if is_json:
        raise StudyFileError(
            f"{echo(name, quote=False)}: a study file is TOML (docs/sweeps.md), not JSON"
        )
    return parse_study(data, text, name=name)
