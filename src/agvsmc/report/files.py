"""The files each command writes, as bytes (and writers of the large ones), and the line
it prints: what :mod:`agvsmc.output` then stages and puts in place all at once."""

from __future__ import annotations

import io
import os
from typing import Any, Callable, NamedTuple

from ..output import figure_png, to_json
from ..validation import echo

__all__ = [
    "Outputs",
    "RUN_FILES",
    "MONTECARLO_FILES",
    "COMPARE_FILES",
    "SWEEP_FILES",
    "TUNING_FILES",
    "MARGINS_FILES",
    "margins_files",
    "run_files",
    "montecarlo_files",
    "compare_files",
    "tuned_names",
    "sweep_files",
    "tuning_files",
    "sweep_into",
    "tune_into",
]

RUN_FILES = ("timeseries.csv", "summary.json", "tracking.png")
MONTECARLO_FILES = ("runs.parquet", "summary.json", "montecarlo.png")
COMPARE_FILES = ("compare.csv", "compare.json", "compare.png", "compare.md")
SWEEP_FILES = ("sweep.png", "sweep.md")
MARGINS_FILES = ("margins.csv", "margins.json", "margins.png", "margins.md")
TUNING_FILES = ("best.toml", "trials.parquet", "tuning.png", "tuning.md")


class Outputs(NamedTuple):
    """A command's files: name -> content, name -> writer of a file written in pieces
    (:func:`agvsmc.output.stage_streamed`), the JSON summary (``--json``) and the short
    text it prints."""

    files: dict[str, Any]
    writers: dict[str, Callable]
    summary: str
    text: str


def _parquet(frame) -> bytes:
    table = io.BytesIO()
    frame.to_parquet(table, index=False)
    return table.getvalue()


def run_files(result) -> Outputs:
    """``simulate``'s :data:`RUN_FILES` (the CSV in pieces).

    Parameters
    ----------
    result : RunResult
        The run.

    Returns
    -------
    Outputs
    """
    from .runs import run_summary

    summary = to_json(result.summary())
    files = {"summary.json": summary, "tracking.png": figure_png(result.plot(), dpi=100)}
    return Outputs(files, {"timeseries.csv": result.write_csv}, summary, run_summary(result))


def montecarlo_files(result) -> Outputs:
    """``montecarlo``'s :data:`MONTECARLO_FILES`.

    Parameters
    ----------
    result : EnsembleResult
        The Monte Carlo.

    Returns
    -------
    Outputs
    """
    from .runs import run_summary

    summary = to_json(result.summary())
    files = {
        "runs.parquet": _parquet(result.runs_frame()),
        "summary.json": summary,
        "montecarlo.png": figure_png(result.plot()),
    }
    return Outputs(files, {}, summary, run_summary(result))


def tuned_names(controllers) -> list[str]:
    """The files ``compare --tune`` adds: ``tuned-NAME.toml`` per controller.

    Parameters
    ----------
    controllers : iterable of str
        The controllers' names.

    Returns
    -------
    list of str
    """
    from ..studies.fair_tuning import tuned_file

    return [tuned_file(name) for name in controllers]


def compare_files(result, config, tuned=None, tuning=None) -> Outputs:
    """``compare``'s :data:`COMPARE_FILES` of a :class:`~agvsmc.studies.compare.Comparison`
    of the case ``config`` (compare.json holds the case and the controllers as they ran:
    ``--config`` reruns it), and with ``tuned`` (``compare --tune``) each tuned
    controller's configuration (:func:`tuned_names`).

    Parameters
    ----------
    result : Comparison
        The comparison.
    config : RunConfig
        Its case.
    tuned : sequence of TunedController, optional
        The tunings (:func:`agvsmc.studies.fair_tuning.tune_controllers`).
    tuning : FairTuning, optional
        Their budget and constraints (``compare.json``'s ``tuning_budget``).

    Returns
    -------
    Outputs
    """
    from .sections import comparison_section

    table = io.StringIO()
    result.to_frame().to_csv(table, index=False)
    section = comparison_section(result)
    verdict = result.verdict()
    summary = to_json(
        {
            "config": config.as_dict(),
            "controllers": [c.as_dict() for c in result.controllers],
            "rows": [r._asdict() for r in result.rows],
            "verdict": verdict,
            **(
                {
                    "tuning": {t.name: t.summary() for t in tuned},
                    "tuning_budget": None if tuning is None else tuning.as_dict(),
                }
                if tuned
                else {}
            ),
        }
    )
    files = {
        "compare.csv": table.getvalue(),
        "compare.json": summary,
        "compare.png": figure_png(section.figures["compare.png"]),
        "compare.md": section.text + "\n",
    }
    for t, name in zip(tuned or (), tuned_names(t.name for t in tuned or ())):
        files[name] = t.toml(config)
    text = (
        f"{verdict['reference']} ranks first in {verdict['wins']} of {verdict['cases']} "
        f"cases; beaten in {len(verdict['beaten'])} (see compare.md)\n"
    )
    return Outputs(files, {}, summary, text)


def margins_files(metrics, config) -> Outputs:
    """``margins``' :data:`MARGINS_FILES` of one case's margins study (margins.json holds
    the case: ``--config`` reruns it).

    Parameters
    ----------
    metrics : dict
        :func:`agvsmc.studies.margins.margins_metrics`.
    config : RunConfig
        The case as designed.

    Returns
    -------
    Outputs
    """
    import csv

    from ..sim.plots import scenario
    from .sections import margins_section

    table = io.StringIO()
    fields = ["controller", "tuning", "rate_hz", "sensors", "axis", "base", "held", "lost",
              "bound", "censored", "evaluations"]  # fmt: skip
    writer = csv.writer(table, lineterminator="\n")
    writer.writerow(fields)
    for r in metrics["rows"]:
        r = {"tuning": "rule", **r}
        writer.writerow([*(r[f] for f in fields[:-1]), len(r["tried"])])
    section = margins_section(metrics, case=scenario(config.as_dict()) + ".")
    summary = to_json({"config": config.as_dict(), **metrics})
    files = {
        "margins.csv": table.getvalue(),
        "margins.json": summary,
        "margins.png": figure_png(section.figures["margins.png"]),
        "margins.md": section.text + "\n",
    }
    lines = []
    for r in metrics["rows"]:
        unit = metrics["axes"][r["axis"]]["unit"]
        axis = r["axis"] + (", tuned" if r.get("tuning") == "tuned" else "")
        if r["held"] is None:
            lines.append(f"{axis}: lost at the case's value {r['base']:.4g} {unit}")
        else:
            more = ("<= " if r.get("downward") else ">= ") if r["lost"] is None else ""
            what = "holds down to" if r.get("downward") else "holds"
            lines.append(f"{axis}: {what} {more}{r['held']:.4g} {unit}".rstrip())
    return Outputs(files, {}, summary, "\n".join(lines) + "\n")


def sweep_files(result, study_path, out) -> Outputs:
    """``sweep``'s :data:`SWEEP_FILES` of a :class:`~agvsmc.studies.sweep.SweepResult`
    (its cells are written as they complete); the text is empty when no cell has a
    finite objective.

    Parameters
    ----------
    result : SweepResult
        The sweep.
    study_path : path
        Its study file (named in sweep.md).
    out : path
        The output directory (named in the text).

    Returns
    -------
    Outputs
    """
    from ..studies.studyfile import describe
    from .sections import sweep_section

    section = sweep_section(result, source=os.path.basename(study_path))
    files = {"sweep.png": figure_png(section.figures["sweep.png"]), "sweep.md": section.text + "\n"}
    text = ""
    if result.found:
        best = result.best
        text = (
            f"{len(result.cells)} cells ({result.skipped} already done); best cell "
            f"{int(best['cell'])} ({describe({a: best[a] for a in result.axes})}): "
            f"{result.objective.label} = {best['objective']:.4g}; see "
            f"{echo(os.path.join(out, 'sweep.md'), quote=False)}\n"
        )
    return Outputs(files, {}, "", text)


def tuning_files(result, study_path, out) -> Outputs:
    """``tune``'s :data:`TUNING_FILES`.

    Parameters
    ----------
    result : TuningResult
        The tuning.
    study_path : path
        Its study file (named in tuning.md).
    out : path
        The output directory (named in the text).

    Returns
    -------
    Outputs
    """
    from .sections import tuning_section

    section = tuning_section(result, source=os.path.basename(study_path))
    files = {
        "best.toml": result.best_toml(),
        "trials.parquet": _parquet(result.to_frame()),
        "tuning.png": figure_png(section.figures["tuning.png"]),
        "tuning.md": section.text + "\n",
    }
    held = result.holdout
    text = (
        f"best of {len(result.trials)} trials: {result.objective.label} "
        f"{result.best_value:.4g} (defaults {result.default_value:.4g}); held-out "
        f"{held['tuned'].value:.4g} (defaults {held['defaults'].value:.4g}); "
        f"{echo(os.path.join(out, 'best.toml'), quote=False)}\n"
    )
    return Outputs(files, {}, "", text)


def sweep_into(study, out, *, cluster: dict, yes: bool = False, progress=None, note=None):
    """Run ``study``'s sweep into the directory ``out``: locked until every file is
    written, however it ends; every cell prepared (and checked) before any cluster starts;
    run on a :class:`~agvsmc.studies.cluster.Cluster` of the keywords ``cluster``, its
    cells written as they complete (:mod:`agvsmc.studies.sweep`); then
    :data:`SWEEP_FILES`.

    Parameters
    ----------
    study : Study
        With a ``[sweep]`` table.
    out : path
        The output directory.
    cluster : dict
        Keywords of :class:`~agvsmc.studies.cluster.Cluster`.
    yes : bool
        Run a study of more than 1e11 vehicle-steps.
    progress, note : callable, optional
        Called with each :class:`~agvsmc.studies.sweep.SweepProgress` and with each
        note (a stale lock taken over, cells already done).

    Returns
    -------
    (SweepResult, Outputs)
    """
    from ..output import DirectoryLock, write_files
    from ..studies.cluster import Cluster
    from ..studies.sweep import prepare_sweep

    note = note or (lambda line: None)
    with DirectoryLock(out, "sweep") as lock:
        if lock.note is not None:
            note(lock.note)
        plan = prepare_sweep(study, out, yes=yes)  # every cell, before any cluster
        for line in plan.notes:
            note(line)
        with Cluster(**cluster) as dask:
            result = plan.run(dask, progress=progress)
        outputs = sweep_files(result, study.path, out)
        write_files(out, outputs.files)
    return result, outputs


def tune_into(
    study, out, *, cluster: dict, trials: int, yes=False, progress=None, note=None, announce=None
):
    """Tune ``study`` (:func:`agvsmc.studies.tune.tune`) into the directory ``out``,
    locked until every file is written, however it ends: :data:`TUNING_FILES`, put in
    place after ``announce(text)`` (the command's line) returns.

    Parameters
    ----------
    study : Study
        With a ``[tune]`` table.
    out : path
        The output directory.
    cluster : dict
        Keywords of :class:`~agvsmc.studies.cluster.Cluster`.
    trials : int
        As :func:`~agvsmc.studies.tune.check_tuning` returns it.
    yes : bool
        Run a study of more than 1e11 vehicle-steps.
    progress, note, announce : callable, optional
        Called with each progress record, each note and the text of the result.

    Returns
    -------
    TuningResult
    """
    from ..output import DirectoryLock, stage_files
    from ..studies.cluster import Cluster
    from ..studies.tune import tune

    with DirectoryLock(out, "tune") as lock:
        if lock.note is not None and note is not None:
            note(lock.note)
        with Cluster(**cluster) as dask:
            result = tune(study, cluster=dask, trials=trials, progress=progress, yes=yes)
        outputs = tuning_files(result, study.path, out)
        stage_files(out, outputs.files).commit_after(announce and (lambda: announce(outputs.text)))
    return result
