"""Parameter sweeps: a Monte Carlo per cell of a grid (or list of cases), on Dask.

:func:`run_sweep` runs every cell of a study file's ``[sweep]`` (docs/sweeps.md) in chunks
of vehicles on a :class:`~agvsmc.studies.cluster.Cluster` and writes, as cells complete:

- ``DIR/runs/cell-NNNNNN.parquet``: one row per vehicle (the cell, its axis values, the
  vehicle's parameters, initial pose and metrics: ``runs.parquet`` of ``montecarlo``);
  together a Parquet dataset (``pandas.read_parquet(DIR / "runs")``);
- ``DIR/cells.parquet``: one row per completed cell, its axis values, failures and the
  statistics of every metric (:data:`~agvsmc.studies.studyfile.STATISTICS`);
- ``DIR/study.json``: what the sweep is, so that a rerun into ``DIR`` resumes it.

Each cell's file is put in place whole, once all its vehicles are in: an interrupted sweep
loses at most the cells in flight, and a rerun skips the cells already there. The rows are
bit for bit those of ``montecarlo`` on the cell's configuration, whatever the chunk size,
the workers and the order of completion.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np

from ..errors import AgvsmcError
from ..sim.metrics import METRIC_NAMES
from ..sim.results import SimulationResult, metric_stats
from .cluster import Cluster
from .studyfile import (CONFIRM_VEHICLE_RUNS, DERIVED_METRICS, STATISTICS, Cell, Objective,
                        Study, StudyFileError, describe)

__all__ = ["run_sweep", "prepare_sweep", "SweepPlan", "SweepResult", "SweepProgress",
           "SweepError", "statistic", "with_derived", "value_at", "compile_first",
           "RUNS_DIR", "CELLS_FILE", "MANIFEST", "check_size"]

RUNS_DIR = "runs"
CELLS_FILE = "cells.parquet"
MANIFEST = "study.json"
#: cells.parquet is rewritten at most this often while a sweep runs, s.
CELLS_EVERY = 2.0


class SweepError(AgvsmcError):
    """A sweep that cannot run: too large without confirmation, or an output directory
    that holds something else."""


class SweepProgress(NamedTuple):
    """Where a sweep is: cells and vehicles done (``skipped``: cells already complete
    from an earlier run), of the totals; seconds since the start."""

    cells_done: int
    cells_total: int
    vehicles_done: int
    vehicles_total: int
    skipped: int
    elapsed: float


def with_derived(frame):
    """The runs frame with the two-wheel metrics :data:`DERIVED_METRICS` added.

    Parameters
    ----------
    frame : pandas.DataFrame
        ``runs.parquet``'s frame (:meth:`SimulationResult.runs_frame`).
    """
    frame = frame.copy()
    frame["chattering"] = 0.5 * (frame["chattering_left"] + frame["chattering_right"])
    frame["saturation_time"] = np.fmax(frame["saturation_time_left"],
                                       frame["saturation_time_right"])
    return frame


def statistic(frame, objective: Objective) -> float:
    """The statistic of ``objective`` over a runs frame (with :func:`with_derived`
    columns), a diverged vehicle counting as the worst value (+inf): a quantile or the
    mean over the vehicles where the metric is defined, or ``failures``, the share that
    diverged or lost the path. NaN if no vehicle has the metric defined.

    Parameters
    ----------
    frame : pandas.DataFrame
        A runs frame (:func:`with_derived`).
    objective : Objective
        The metric and statistic.
    """
    if objective.metric == "failures":
        return float(np.mean(frame["failed"].to_numpy())) if len(frame) else math.nan
    values = frame[objective.metric].to_numpy(dtype=float).copy()
    values[frame["diverged"].to_numpy()] = math.inf
    values = values[~np.isnan(values)]
    if not values.size:
        return math.nan
    if objective.statistic == "mean":
        return float(np.mean(values))
    q = int(objective.statistic[1:]) / 100.0
    with np.errstate(invalid="ignore"):
        found = float(np.quantile(values, q))
    return math.inf if math.isnan(found) else found  # (between two diverged vehicles)


def value_at(data: dict, key: str) -> Any:
    """The value at a dotted key of a configuration dict (None if absent).

    Parameters
    ----------
    data : dict
        A configuration dict.
    key : str
        A dotted key.
    """
    for part in key.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data


def _kind(values: list) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return "float"
    if all(isinstance(v, str) for v in values):
        return "str"
    return "json"


def _column(value: Any, kind: str) -> Any:
    if kind == "float":
        return float(value)
    if kind == "json":
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    return value


@dataclass(frozen=True)
class SweepResult:
    """The cells of a sweep and where its files are.

    Attributes
    ----------
    cells : pandas.DataFrame
        One row per cell (``cells.parquet``): ``cell``, the axis values, ``runs``,
        ``failures``, ``diverged``, ``objective`` and ``<metric>_<statistic>`` columns.
    axes : tuple of str
    objective : Objective
        The metric and statistic of ``objective`` and of the figure (lower is better).
    plot_axes : tuple of str
        One or two axes of the figure.
    directory : Path
    skipped : int
        Cells found complete from an earlier run.
    """

    cells: Any
    axes: tuple
    objective: Objective
    plot_axes: tuple
    directory: Path
    skipped: int = 0

    def to_frame(self):
        """The cells as a :class:`pandas.DataFrame` (a copy)."""
        return self.cells.copy()

    def runs(self):
        """Every vehicle of every cell: the Parquet dataset ``DIR/runs``."""
        import pandas as pd

        frame = pd.read_parquet(self.directory / RUNS_DIR)
        return frame.sort_values(["cell", "vehicle"], kind="stable").reset_index(drop=True)

    @property
    def found(self) -> bool:
        """Whether any cell has a finite objective (else every cell had diverged vehicles
        where its statistic falls)."""
        return bool(np.isfinite(self.cells["objective"].to_numpy(dtype=float)).any())

    @property
    def best(self):
        """The row of the cell with the lowest objective (a :class:`pandas.Series`)."""
        values = self.cells["objective"].to_numpy(dtype=float)
        if not np.isfinite(values).any():
            raise SweepError("no cell has a finite objective "
                             f"({self.objective.label}); every vehicle diverged")
        return self.cells.iloc[int(np.nanargmin(values))]

    def plot(self):
        """The objective against one or two axes, the best cell marked (a Figure)."""
        from ..report.plots import plot_sweep

        return plot_sweep(self)


def check_size(vehicle_runs: int, *, confirmed: bool, what: str = "sweep") -> None:
    """Refuse more than :data:`CONFIRM_VEHICLE_RUNS` vehicle-runs unless ``confirmed``.

    Parameters
    ----------
    vehicle_runs : int
        The study's size.
    confirmed : bool
        ``--yes``.
    what : str
        ``sweep`` or ``tuning``, for the message.
    """
    if vehicle_runs > CONFIRM_VEHICLE_RUNS and not confirmed:
        raise SweepError(f"the {what} is {vehicle_runs:,} vehicle-runs, more than "
                         f"{CONFIRM_VEHICLE_RUNS:,}; give --yes (yes=True) to run it")


def _manifest(study: Study, cells: list[Cell]) -> dict:
    spec = study.sweep
    digest = hashlib.sha256()
    for c in cells:
        digest.update(json.dumps(c.config.as_dict(), sort_keys=True).encode())
    return {"kind": "agvsmc sweep", "runs": spec.runs, "seed": spec.seed,
            "axes": list(spec.axes), "cells": len(cells), "digest": digest.hexdigest()}


def _prepare_directory(out: Path, manifest: dict) -> list[int]:
    """The cells already complete in ``out`` (after checking it holds this sweep)."""
    from ..output import check_directory

    check_directory(out)
    path = out / MANIFEST
    if path.exists():
        try:
            found = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SweepError(f"{path}: cannot read the sweep it holds ({exc})") from None
        if found != json.loads(json.dumps(manifest)):
            raise SweepError(f"{out} holds another sweep ({MANIFEST} differs: other cells, "
                             f"runs or seed); give another --out")
    elif out.exists() and any(out.iterdir()):
        raise SweepError(f"{out} is not empty and holds no sweep ({MANIFEST}); give an "
                         f"empty or new --out")
    runs = out / RUNS_DIR
    done = []
    if runs.is_dir():
        for i in range(manifest["cells"]):
            if (runs / _cell_file(i)).is_file():
                done.append(i)
    return done


def _cell_file(i: int) -> str:
    return f"cell-{i:06d}.parquet"


@dataclass(frozen=True)
class SweepPlan:
    """A sweep checked and ready to run (:func:`prepare_sweep`): nothing is written yet.

    Attributes
    ----------
    study : Study
    out : Path
        The output directory.
    cells : list of Cell
        Every cell, validated.
    manifest : dict
        What ``study.json`` holds.
    done : frozenset of int
        Cells complete in ``out`` from an earlier run (skipped).
    """

    study: Study
    out: Path
    cells: list
    manifest: dict
    done: frozenset

    def run(self, cluster: Cluster, *,
            progress: Callable[[SweepProgress], None] | None = None) -> SweepResult:
        """Run the cells not done on ``cluster``, writing each as it completes.

        Parameters
        ----------
        cluster : Cluster
            Where the chunks run.
        progress : callable, optional
            Called with a :class:`SweepProgress` as chunks complete.

        Returns
        -------
        SweepResult

        Raises
        ------
        ClusterError
            A task failed on the cluster.
        """
        from ..output import write_files

        spec, out, cells, done = self.study.sweep, self.out, self.cells, self.done
        write_files(out, {MANIFEST: json.dumps(self.manifest, indent=1) + "\n"})
        kinds = {a: _kind([_axis_value(c, a) for c in cells]) for a in spec.axes}
        rows: dict[int, dict] = {}
        for i in sorted(done):  # resumed: the statistics of the cells already there
            rows[i] = _cell_row(cells[i], _read_cell(out, i), spec, kinds)
        todo = [c for c in cells if c.index not in done]
        compile_first([c.config for c in todo], cluster)
        start = time.monotonic()
        state = {"vehicles": 0, "cells": 0, "written": time.monotonic()}

        def report() -> None:
            if progress is not None:
                progress(SweepProgress(len(done) + state["cells"], len(cells),
                                       state["vehicles"], spec.runs * len(todo), len(done),
                                       time.monotonic() - start))

        def on_chunk(vehicles: int) -> None:
            state["vehicles"] += vehicles
            report()

        def on_done(cell: Cell, result: SimulationResult) -> None:
            frame = _frame(cell, result, kinds)
            buffer = io.BytesIO()
            frame.to_parquet(buffer, index=False)
            write_files(out / RUNS_DIR, {_cell_file(cell.index): buffer.getvalue()})
            rows[cell.index] = _cell_row(cell, frame, spec, kinds)
            state["cells"] += 1
            if time.monotonic() - state["written"] > CELLS_EVERY:
                _write_cells(out, rows)
                state["written"] = time.monotonic()

        report()
        try:
            cluster.montecarlos(((c, c.config.as_dict()) for c in todo), chunk=spec.chunk,
                                on_done=on_done, on_chunk=on_chunk,
                                name=lambda c: f"cell {c.index} ({describe(c.values)})")
        finally:
            _write_cells(out, rows)  # what is complete, also after an interrupt
        return SweepResult(_cells_frame(rows), spec.axes, spec.objective, spec.plot, out,
                           skipped=len(done))


def prepare_sweep(study: Study, out: str | os.PathLike, *, yes: bool = False) -> SweepPlan:
    """Check the sweep of ``study`` into ``out`` (every cell, the size, the directory) and
    find the cells already complete there; nothing is written.

    Parameters
    ----------
    study : Study
        With a ``[sweep]`` (:func:`~agvsmc.studies.studyfile.load_study`).
    out : path
        Output directory: new, empty, or holding this same sweep (resumed).
    yes : bool
        Allow a sweep of more than :data:`CONFIRM_VEHICLE_RUNS` vehicle-runs.

    Returns
    -------
    SweepPlan

    Raises
    ------
    StudyFileError
        No ``[sweep]``, or a cell's configuration is invalid.
    SweepError
        Too large without ``yes``, or ``out`` holds something else.
    """
    spec = study.sweep
    if spec is None:
        raise StudyFileError(f"{study.path}: no [sweep] table")
    check_size(spec.vehicle_runs, confirmed=yes)
    cells = study.cells()
    out = Path(out)
    manifest = _manifest(study, cells)
    return SweepPlan(study, out, cells, manifest,
                     frozenset(_prepare_directory(out, manifest)))


def run_sweep(study: Study, out: str | os.PathLike, *, cluster: Cluster,
              progress: Callable[[SweepProgress], None] | None = None,
              yes: bool = False) -> SweepResult:
    """Run (or resume) the sweep of ``study`` on ``cluster``, writing into ``out``:
    :func:`prepare_sweep`, then :meth:`SweepPlan.run`.

    Parameters
    ----------
    study : Study
        With a ``[sweep]`` (:func:`~agvsmc.studies.studyfile.load_study`).
    out : path
        Output directory: new, empty, or holding this same sweep (resumed).
    cluster : Cluster
        Where the chunks run.
    progress : callable, optional
        Called with a :class:`SweepProgress` as chunks complete.
    yes : bool
        Run a sweep of more than :data:`CONFIRM_VEHICLE_RUNS` vehicle-runs.

    Returns
    -------
    SweepResult

    Raises
    ------
    StudyFileError
        A cell's configuration is invalid (checked for every cell before any runs).
    SweepError
        Too large without ``yes``, or ``out`` holds something else.
    ClusterError
        A task failed on the cluster.
    """
    return prepare_sweep(study, out, yes=yes).run(cluster, progress=progress)


def compile_first(configs, cluster: Cluster) -> None:
    """On a LocalCluster, compile (or load) each controller's batch engine here first, so
    that the workers load it from the cache instead of each compiling it.

    Parameters
    ----------
    configs : iterable of RunConfig
        What will run.
    cluster : Cluster
        Where it will run.
    """
    if not cluster.is_local:
        return
    from ..sim import run_vehicles

    seen = set()
    for config in configs:
        if config.controller not in seen:
            seen.add(config.controller)
            empty = np.empty((0, 3)), np.empty((0, 9)), np.empty(0, dtype=np.int64)
            run_vehicles(config, *empty, threads=1)


def _axis_value(cell: Cell, axis: str) -> Any:
    if axis in cell.values:
        return cell.values[axis]
    return value_at(cell.config.as_dict(), axis)


def _frame(cell: Cell, result: SimulationResult, kinds: dict):
    frame = with_derived(result.runs_frame())
    frame.insert(0, "cell", np.full(len(frame), cell.index, dtype=np.int64))
    for j, (axis, kind) in enumerate(kinds.items()):
        frame.insert(1 + j, axis, [_column(_axis_value(cell, axis), kind)] * len(frame))
    return frame


def _read_cell(out: Path, i: int):
    import pandas as pd

    try:
        return pd.read_parquet(out / RUNS_DIR / _cell_file(i))
    except Exception as exc:  # noqa: BLE001 - a damaged file is named
        raise SweepError(f"{out / RUNS_DIR / _cell_file(i)}: cannot read it ({exc}); "
                         f"delete it to run that cell again") from None


def _cell_row(cell: Cell, frame, spec, kinds: dict) -> dict:
    row: dict[str, Any] = {"cell": cell.index}
    for axis, kind in kinds.items():
        row[axis] = _column(_axis_value(cell, axis), kind)
    row["runs"] = len(frame)
    row["failures"] = int(frame["failed"].sum())
    row["diverged"] = int(frame["diverged"].sum())
    row["objective"] = statistic(frame, spec.objective)
    ok = ~frame["diverged"].to_numpy()
    for metric in METRIC_NAMES + DERIVED_METRICS:
        stats = metric_stats(frame[metric].to_numpy()[ok])
        for name in STATISTICS:
            row[f"{metric}_{name}"] = stats.get(name, math.nan)
    return row


def _cells_frame(rows: dict):
    import pandas as pd

    return pd.DataFrame([rows[i] for i in sorted(rows)])


def _write_cells(out: Path, rows: dict) -> None:
    from ..output import write_files

    if not rows:
        return
    buffer = io.BytesIO()
    _cells_frame(rows).to_parquet(buffer, index=False)
    write_files(out, {CELLS_FILE: buffer.getvalue()})

