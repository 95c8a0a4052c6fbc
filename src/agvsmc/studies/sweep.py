"""Parameter sweeps: a Monte Carlo per cell of a grid (or list of cases), on Dask.

:func:`run_sweep` runs every cell of a study file's ``[sweep]`` (docs/sweeps.md) in chunks
of vehicles on a :class:`~agvsmc.studies.cluster.Cluster` and writes, as cells complete:

- ``DIR/runs/cell-NNNNNN.parquet``: one row per vehicle (the cell, its axis values, the
  vehicle's parameters, initial pose and metrics: ``runs.parquet`` of ``montecarlo``);
  together a Parquet dataset (``pandas.read_parquet(DIR / "runs")``);
- ``DIR/cells.parquet``: one row per completed cell, its axis values, failures and the
  statistics of every metric (:data:`~agvsmc.studies.studyfile.STATISTICS`);
- ``DIR/study.json``: what the sweep is, so that a rerun into ``DIR`` resumes it;
- ``DIR/cells.jsonl``: one line per cell file put in place: its rows and its sha256.

Each cell's file is put in place whole, once all its vehicles are in: an interrupted sweep
loses at most the cells in flight, and a rerun skips the cells already there, once each
has passed its check (its rows, its ``cell`` column, its vehicle ids and its checksum); a
cell that fails it runs again, and the run says so (:attr:`SweepPlan.notes`). The rows are
bit for bit those of ``montecarlo`` on the cell's configuration, whatever the chunk size,
the workers and the order of completion. The output directory is locked while the sweep
runs (:class:`~agvsmc.output.DirectoryLock`).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np

from ..errors import AgvsmcError
from ..sim.config import size_error
from ..sim.metrics import METRIC_NAMES
from ..sim.results import SimulationResult, metric_stats
from .cluster import Cluster
from .studyfile import DERIVED_METRICS, STATISTICS, Cell, Objective, Study, StudyFileError, describe

__all__ = [
    "run_sweep",
    "prepare_sweep",
    "SweepPlan",
    "SweepResult",
    "SweepProgress",
    "SweepError",
    "statistic",
    "with_derived",
    "value_at",
    "compile_first",
    "RUNS_DIR",
    "CELLS_FILE",
    "MANIFEST",
    "CHECKSUMS",
    "check_size",
]

RUNS_DIR = "runs"
CELLS_FILE = "cells.parquet"
MANIFEST = "study.json"
#: One JSON line per cell file put in place: ``cell``, ``file``, ``rows``, ``bytes``,
#: ``sha256`` and the ``study`` digest of ``study.json``.
CHECKSUMS = "cells.jsonl"
#: At most this many cells that failed their check are named one by one in the notes.
NOTED_CELLS = 10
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
    frame["saturation_time"] = np.fmax(
        frame["saturation_time_left"], frame["saturation_time_right"]
    )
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
    """The value at a dotted key of a configuration dict (None if absent): ``controller``
    is the controller's name, an older key of a controller's option (``gains.kx``:
    :data:`~agvsmc.sim.config.OLD_OPTION_KEYS`) is read in ``controller.options``, and an
    effect in ``plant`` (``plant.delay``) in ``effects``.

    Parameters
    ----------
    data : dict
        A configuration dict (:meth:`RunConfig.as_dict`).
    key : str
        A dotted key.
    """
    from ..sim.config import OLD_OPTION_KEYS, PLANT_EFFECT_KEYS, canonical_key

    parts = key.split(".")
    if len(parts) > 1 and parts[0] == "plant" and parts[1] in PLANT_EFFECT_KEYS:
        parts = canonical_key(key).split(".")  # (read into effects)
    if parts[0] in OLD_OPTION_KEYS and parts[0] not in data:
        parts = ["controller", "options", *parts]
    for part in parts:
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    if key == "controller" and isinstance(data, dict):
        return data.get("name")
    return data


def _kind(values: list) -> str:
    given = [v for v in values if v is not None]  # None: the cell's controller has no such
    if not given:  # option (a NaN, a None in the column)
        return "json"
    if all(isinstance(v, bool) for v in given):
        return "bool"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in given):
        return "float"
    if all(isinstance(v, str) for v in given):
        return "str"
    return "json"


def _column(value: Any, kind: str) -> Any:
    if kind == "float":
        return math.nan if value is None else float(value)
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
    notes : tuple of str
        A stale lock taken over, and the cell files that failed their check and ran
        again (:attr:`SweepPlan.notes`).
    """

    cells: Any
    axes: tuple
    objective: Objective
    plot_axes: tuple
    directory: Path
    skipped: int = 0
    notes: tuple = ()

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
            raise SweepError(
                f"no cell has a finite objective ({self.objective.label}); every vehicle diverged"
            )
        return self.cells.iloc[int(np.nanargmin(values))]

    def plot(self):
        """The objective against one or two axes, the best cell marked (a Figure)."""
        from .plots import plot_sweep

        return plot_sweep(self)


def check_size(
    vehicle_steps: int, *, confirmed: bool, what: str = "sweep", counted: str = ""
) -> None:
    """Refuse more than :data:`~agvsmc.sim.config.CONFIRM_VEHICLE_STEPS` vehicle-steps
    (vehicles x samples, summed over the Monte Carlos) unless ``confirmed``.

    Parameters
    ----------
    vehicle_steps : int
        The study's size.
    confirmed : bool
        ``--yes``.
    what : str
        ``sweep`` or ``tuning``, for the message.
    counted : str
        The part of the study that ``vehicle_steps`` counts, if not all of it
        (:func:`~agvsmc.sim.config.size_error`).
    """
    message = size_error(vehicle_steps, what, "--yes (yes=True)", counted=counted)
    if message is not None and not confirmed:
        raise SweepError(message)


def _manifest(study: Study, cells: list[Cell]) -> dict:
    spec = study.sweep
    assert spec is not None  # prepare_sweep refused a study without [sweep]
    digest = hashlib.sha256()
    for c in cells:
        digest.update(json.dumps(c.config.as_dict(), sort_keys=True).encode())
    return {
        "kind": "agvsmc sweep",
        "runs": spec.runs,
        "seed": spec.seed,
        "axes": list(spec.axes),
        "cells": len(cells),
        "digest": digest.hexdigest(),
    }


def _prepare_directory(out: Path, manifest: dict) -> list[int]:
    """The cells with a file in ``out`` (after checking it can be written and holds this
    sweep); :func:`_verify_cells` checks the files."""
    from ..output import LOCK_FILE, check_writable

    check_writable(out)
    path = out / MANIFEST
    if path.exists():
        try:
            size = path.stat().st_size
            if size > _MAX_MANIFEST:
                raise SweepError(
                    f"{path}: {size:,} bytes, more than the record of a sweep "
                    f"can be ({_MAX_MANIFEST:,}); not a sweep's, give another "
                    f"--out"
                )
            found = json.loads(path.read_text(encoding="utf-8"))
        except RecursionError:
            raise SweepError(
                f"{path}: cannot read the sweep it holds (nested too deeply)"
            ) from None
        except (OSError, ValueError) as exc:
            raise SweepError(f"{path}: cannot read the sweep it holds ({exc})") from None
        if found != json.loads(json.dumps(manifest)):
            raise SweepError(
                f"{out} holds another sweep ({MANIFEST} differs: other cells, "
                f"runs or seed); give another --out"
            )
    elif out.exists() and any(p.name != LOCK_FILE for p in out.iterdir()):
        raise SweepError(
            f"{out} is not empty and holds no sweep ({MANIFEST}); give an empty or new --out"
        )
    runs = out / RUNS_DIR
    if runs.is_symlink() or (runs.exists() and not runs.is_dir()):
        raise SweepError(f"{runs} exists and is not a directory; remove it")
    done = []
    if runs.is_dir():
        for i in range(manifest["cells"]):
            cell = runs / _cell_file(i)
            if cell.is_file():
                done.append(i)
            elif cell.exists() or cell.is_symlink():
                raise SweepError(f"{cell} exists and is not a regular file; remove it")
        ours = {_cell_file(i) for i in range(manifest["cells"])}
        for entry in runs.iterdir():  # the dataset holds this sweep's cells, nothing else
            if entry.name not in ours and not entry.name.startswith((".", "_")):
                raise SweepError(
                    f"{entry} is not a cell file of this sweep (cells 0-"
                    f"{manifest['cells'] - 1}): reading {runs} as a dataset "
                    f"would mix it in; remove it"
                )
    return done


#: Largest ``study.json`` read (a sweep's is a few hundred bytes: its digest, not its cells).
_MAX_MANIFEST = 1 << 20


def _read_checksums(out: Path, digest: str) -> dict[int, dict]:
    """The entries of ``cells.jsonl`` of this sweep (``digest``), the last one of each
    cell; a line cut short or not this sweep's is left out (its cell then runs again)."""
    entries: dict[int, dict] = {}
    try:
        with open(out / CHECKSUMS, "rb") as fh:
            while line := fh.readline(_LINE):
                if len(line) == _LINE and not line.endswith(b"\n"):  # not ours: skip it
                    while (line := fh.readline(_LINE)) and not line.endswith(b"\n"):
                        pass
                    continue
                try:
                    entry = json.loads(line)
                except (ValueError, RecursionError):
                    continue
                if (
                    isinstance(entry, dict)
                    and entry.get("study") == digest
                    and all(type(entry.get(k)) is int for k in ("cell", "bytes"))
                    and isinstance(entry.get("sha256"), str)
                ):
                    entries[entry["cell"]] = entry
    except OSError:
        return {}
    return entries


_LINE = 4096  # a line of cells.jsonl is about 250 bytes


def _check_cell(out: Path, cell: Cell, spec, kinds: dict, entry: dict | None):
    """``(row, None)`` for a cell file that passes its check (its rows, its ``cell``
    column, its vehicle ids, its checksum), else ``(None, why)``."""
    import pandas as pd

    path = out / RUNS_DIR / _cell_file(cell.index)
    if entry is None:
        return None, "no checksum is recorded for it in cells.jsonl"
    try:
        size = path.stat().st_size
        if size > 2 * entry["bytes"] + 2**20:  # not what was written: not read at all
            return None, f"{size} bytes, where {entry['bytes']} were written"
        data = path.read_bytes()
    except OSError as exc:
        return None, f"cannot read it: {exc.strerror or exc}"
    try:
        frame = pd.read_parquet(io.BytesIO(data))
    except Exception:  # noqa: BLE001 - anything that is not a Parquet file of ours
        return None, "not a readable Parquet file"
    if len(frame) != spec.runs:
        return None, f"rows {len(frame)}, expected {spec.runs}"
    if "cell" not in frame or "vehicle" not in frame:
        return None, "no cell or vehicle column"
    wrong = frame["cell"].to_numpy()[frame["cell"].to_numpy() != cell.index]
    if wrong.size:
        return None, f"its cell column says {wrong[0]}, expected {cell.index}"
    if not np.array_equal(frame["vehicle"].to_numpy(), np.arange(spec.runs)):
        return None, f"its vehicle ids are not 0 to {spec.runs - 1} in order"
    if entry["sha256"] != hashlib.sha256(data).hexdigest():
        return None, "its sha256 is not the one recorded when it was written"
    try:
        return _cell_row(cell, frame, spec, kinds), None
    except Exception:  # noqa: BLE001 - a column missing or of another type
        return None, "its columns are not those of this sweep"


def _verify_cells(
    out: Path, manifest: dict, cells: list[Cell], spec, kinds: dict, present: list[int]
) -> tuple[dict, dict, list[str]]:
    """The rows (``cells.parquet``) and ``cells.jsonl`` entries of the cell files that pass
    their check, and a note for those that fail it (they run again)."""
    entries = _read_checksums(out, manifest["digest"])
    rows, checks, failed = {}, {}, []
    for i in present:
        row, why = _check_cell(out, cells[i], spec, kinds, entries.get(i))
        if row is None:
            failed.append((i, why))
        else:
            rows[i], checks[i] = row, entries[i]
    notes = [
        f"cell {i}: {RUNS_DIR}/{_cell_file(i)} failed its check ({why}); it runs again"
        for i, why in failed[:NOTED_CELLS]
    ]
    if len(failed) > NOTED_CELLS:
        notes.append(f"{len(failed) - NOTED_CELLS} more cells failed their check; they run again")
    return rows, checks, notes


def _kinds(spec, cells: list[Cell]) -> dict:
    return {a: _kind([_axis_value(c, a) for c in cells]) for a in spec.axes}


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
        Cells complete in ``out`` from an earlier run, whose files passed their check
        (skipped).
    notes : tuple of str
        The cell files that failed their check (they run again): ``cell 3:
        runs/cell-000003.parquet failed its check (rows 10, expected 20); it runs again``.
    """

    study: Study
    out: Path
    cells: list
    manifest: dict
    done: frozenset
    notes: tuple = ()
    _rows: dict = field(default_factory=dict, repr=False, compare=False)
    _checks: dict = field(default_factory=dict, repr=False, compare=False)
    _hold: Any = field(default=None, repr=False, compare=False)

    def run(
        self, cluster: Cluster, *, progress: Callable[[SweepProgress], None] | None = None
    ) -> SweepResult:
        """Run the cells not done on ``cluster``, writing each as it completes, with the
        output directory locked (:class:`~agvsmc.output.DirectoryLock`; if the plan was
        not made under the same lock, the directory is checked again first).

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
        OutputDirectoryError
            Another command holds the output directory.
        ClusterError
            A task failed on the cluster.
        OSError
            A file cannot be written (named); ``cells.parquet`` is then that of the cell
            files in place, or removed if it cannot be written.
        """
        from ..output import DirectoryLock, _hold_of

        with DirectoryLock(self.out, "sweep") as lock:
            plan = self
            if self._hold is None or self._hold is not _hold_of(self.out):
                plan = _plan(self.study, self.out, self.cells, self.manifest)
            notes = ((lock.note,) if lock.note else ()) + plan.notes
            return plan._run(cluster, progress, notes)

    def _run(self, cluster: Cluster, progress, notes: tuple) -> SweepResult:
        from ..output import _signals_held, stage_files

        spec, out, cells, done = self.study.sweep, self.out, self.cells, self.done
        assert spec is not None  # prepare_sweep refused a study without [sweep]
        kinds = _kinds(spec, cells)
        rows, checks = dict(self._rows), dict(self._checks)
        _start_files(out, self.manifest, rows, checks)
        todo = [c for c in cells if c.index not in done]
        compile_first([c.config for c in todo], cluster)
        start = time.monotonic()
        state: dict[str, Any] = {"vehicles": 0, "cells": 0, "written": time.monotonic()}

        def report() -> None:
            if progress is not None:
                progress(
                    SweepProgress(
                        len(done) + state["cells"],
                        len(cells),
                        state["vehicles"],
                        spec.runs * len(todo),
                        len(done),
                        time.monotonic() - start,
                    )
                )

        def on_chunk(vehicles: int) -> None:
            state["vehicles"] += vehicles
            report()

        def on_done(cell: Cell, result: SimulationResult) -> None:
            frame = _frame(cell, result, kinds)
            buffer = io.BytesIO()
            frame.to_parquet(buffer, index=False)
            data = buffer.getvalue()
            entry = {
                "cell": cell.index,
                "file": _cell_file(cell.index),
                "rows": len(frame),
                "bytes": len(data),
                "sha256": hashlib.sha256(data).hexdigest(),
                "study": self.manifest["digest"],
            }
            staged = stage_files(out / RUNS_DIR, {_cell_file(cell.index): data})
            with _signals_held():  # the file and its checksum, or (on a failure) neither
                staged.commit()
                _append_checksum(out, entry)
            rows[cell.index] = _cell_row(cell, frame, spec, kinds)
            state["cells"] += 1
            if time.monotonic() - state["written"] > CELLS_EVERY:
                _write_cells(out, rows)
                state["written"] = time.monotonic()

        report()
        try:
            cluster.montecarlos(
                ((c, c.config.as_dict()) for c in todo),
                chunk=spec.chunk,
                on_done=on_done,
                on_chunk=on_chunk,
                name=lambda c: f"cell {c.index} ({describe(c.values)})",
            )
        except BaseException:
            _settle_cells(out, rows)  # what is complete, also after an interrupt
            raise
        _settle_cells(out, rows, strict=True)
        return SweepResult(
            _cells_frame(rows),
            spec.axes,
            spec.objective,
            spec.plot,
            out,
            skipped=len(done),
            notes=notes,
        )


def _plan(study: Study, out: Path, cells: list[Cell], manifest: dict) -> SweepPlan:
    """The plan of a sweep into ``out``: the cell files there, checked."""
    from ..output import _hold_of

    present = _prepare_directory(out, manifest)
    rows, checks, notes = _verify_cells(
        out, manifest, cells, study.sweep, _kinds(study.sweep, cells), present
    )
    return SweepPlan(
        study, out, cells, manifest, frozenset(rows), tuple(notes), rows, checks, _hold_of(out)
    )


def prepare_sweep(study: Study, out: str | os.PathLike, *, yes: bool = False) -> SweepPlan:
    """Check the sweep of ``study`` into ``out`` (every cell, the size, the directory:
    writable, and new, empty or holding this sweep) and find the cells already complete
    there, each file checked (:attr:`SweepPlan.notes` names those that fail); nothing is
    written.

    Parameters
    ----------
    study : Study
        With a ``[sweep]`` (:func:`~agvsmc.studies.studyfile.load_study`).
    out : path
        Output directory: new, empty, or holding this same sweep (resumed).
    yes : bool
        Allow a sweep of more than
        :data:`~agvsmc.sim.config.CONFIRM_VEHICLE_STEPS` vehicle-steps.

    Returns
    -------
    SweepPlan

    Raises
    ------
    StudyFileError
        No ``[sweep]``, or a cell's configuration is invalid.
    SweepError
        Too large without ``yes``, or ``out`` holds something else.
    OutputDirectoryError
        ``out`` cannot be written.
    """
    from .._extras import check

    check(("dask", "distributed", "pyarrow"), "a sweep (agvsmc sweep)")
    spec = study.sweep
    if spec is None:
        raise StudyFileError(f"{study.path}: no [sweep] table")
    # (at most MAX_CELLS, counted before the grid is expanded); without --yes the size
    # check stops at the first cells that are too many vehicle-steps already
    cells, steps = [], 0
    total = len(spec.settings)
    for cell in study.iter_cells():
        cells.append(cell)
        steps += cell.config.runs * cell.config.samples
        if not yes and len(cells) < total and size_error(steps, "sweep") is not None:
            check_size(steps, confirmed=yes, counted=f"its first {len(cells):,} of {total:,} cells")
    check_size(steps, confirmed=yes)
    out = Path(out)
    return _plan(study, out, cells, _manifest(study, cells))


def run_sweep(
    study: Study,
    out: str | os.PathLike,
    *,
    cluster: Cluster,
    progress: Callable[[SweepProgress], None] | None = None,
    yes: bool = False,
) -> SweepResult:
    """Run (or resume) the sweep of ``study`` on ``cluster``, writing into ``out``:
    :func:`prepare_sweep`, then :meth:`SweepPlan.run`, with ``out`` locked throughout.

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
        Run a sweep of more than
        :data:`~agvsmc.sim.config.CONFIRM_VEHICLE_STEPS` vehicle-steps.

    Returns
    -------
    SweepResult

    Raises
    ------
    StudyFileError
        A cell's configuration is invalid (checked for every cell before any runs).
    SweepError
        Too large without ``yes``, or ``out`` holds something else.
    OutputDirectoryError
        ``out`` cannot be written, or another command holds it.
    ClusterError
        A task failed on the cluster.
    """
    from ..output import DirectoryLock

    with DirectoryLock(out, "sweep") as lock:  # the plan made under the run's lock
        result = prepare_sweep(study, out, yes=yes).run(cluster, progress=progress)
    if lock.note is not None:
        result = replace(result, notes=(lock.note,) + result.notes)
    return result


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
        if config.controller.spec.cls not in seen:  # one compile per class
            seen.add(config.controller.spec.cls)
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


def _cells_bytes(rows: dict) -> bytes:
    buffer = io.BytesIO()
    _cells_frame(rows).to_parquet(buffer, index=False)
    return buffer.getvalue()


def _write_cells(out: Path, rows: dict) -> None:
    """``cells.parquet`` of ``rows`` (removed if there are none)."""
    from ..output import write_files

    if not rows:
        (out / CELLS_FILE).unlink(missing_ok=True)
        return
    write_files(out, {CELLS_FILE: _cells_bytes(rows)})


def _settle_cells(out: Path, rows: dict, *, strict: bool = False) -> None:
    """Write ``cells.parquet`` of the cells in place; if it cannot be written, remove it
    (never stale), and raise the error if ``strict``."""
    try:
        _write_cells(out, rows)
    except OSError:
        try:
            (out / CELLS_FILE).unlink(missing_ok=True)
        except OSError:
            pass
        if strict:
            raise


def _start_files(out: Path, manifest: dict, rows: dict, checks: dict) -> None:
    """At the start of a run: ``study.json``, ``cells.jsonl`` of the cell files that
    passed their check and ``cells.parquet`` of them, as one set."""
    from ..output import write_files

    files: dict[str, str | bytes] = {
        MANIFEST: json.dumps(manifest, indent=1) + "\n",
        CHECKSUMS: "".join(json.dumps(checks[i], sort_keys=True) + "\n" for i in sorted(checks)),
    }
    if rows:
        files[CELLS_FILE] = _cells_bytes(rows)
    try:
        write_files(out, files)
        if not rows:
            (out / CELLS_FILE).unlink(missing_ok=True)
    except OSError:
        _settle_cells(out, {})  # (the old one may be stale)
        raise


def _append_checksum(out: Path, entry: dict) -> None:
    """Add a cell's line to ``cells.jsonl`` (after its file is in place); if that fails,
    the cell file is removed again (a cell file without its checksum would run again)."""
    path = out / CHECKSUMS
    line = (json.dumps(entry, sort_keys=True) + "\n").encode()
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            if os.write(fd, line) != len(line):
                raise OSError(28, os.strerror(28))
        finally:
            os.close(fd)
    except OSError as exc:
        try:
            (out / RUNS_DIR / entry["file"]).unlink(missing_ok=True)
        except OSError:
            pass
        if exc.filename is None:
            exc.filename = str(path)
        raise
