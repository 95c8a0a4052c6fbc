"""The studies' commands: ``agvsmc sweep``, ``tune`` and ``margins`` (:mod:`agvsmc.cli`
dispatches to them; the same thin shell over the library)."""

from __future__ import annotations

import functools
import os

from ._extras import check
from ._program import Progress, emit, say
from .cli_parser import UsageError
from .validation import echo


def _study(args, names, extras):
    """The study file of ``sweep`` or ``tune``, checked, with its Dask cluster's keywords."""
    from .output import check_targets
    from .studies.cluster import check_cluster, dask_log_level
    from .studies.studyfile import load_study

    check(extras, f"agvsmc {args.command}")
    level = dask_log_level()
    study = load_study(args.study)
    if (study.sweep if args.command == "sweep" else study.tune) is None:
        other = "tune" if args.command == "sweep" else "sweep"
        raise UsageError(f"{args.study}: no [{args.command}] table; agvsmc {other} runs this file")
    check_targets(args.out, names)
    keys = {"workers": args.workers, "no_workers_timeout": args.no_workers_timeout}
    check_cluster(args.scheduler, **keys)  # before anything is written
    return study, {"scheduler": args.scheduler, **keys, "log_level": level}


def _cmd_sweep(args) -> int:
    from .report.files import SWEEP_FILES, sweep_into
    from .studies.sweep import CELLS_FILE, CHECKSUMS, MANIFEST

    names = (*SWEEP_FILES, CELLS_FILE, MANIFEST, CHECKSUMS)
    study, cluster = _study(args, names, ("dask", "distributed", "pyarrow"))
    bar = Progress("sweep", args.quiet)

    def progress(p) -> None:
        rate = p.vehicles_done / p.elapsed if p.elapsed > 0 else 0.0
        eta = bar.eta(p.vehicles_done, p.vehicles_total, p.elapsed)
        text = f"cells {p.cells_done}/{p.cells_total}, vehicles {p.vehicles_done}/"
        text += f"{p.vehicles_total}, {rate:.3g} vehicles/s, {eta}"
        bar.show(p.cells_done / p.cells_total, text, p.cells_done == p.cells_total)

    note = functools.partial(say, "note")
    result, outputs = sweep_into(
        study, args.out, cluster=cluster, yes=args.yes, progress=progress, note=note
    )
    if not result.found:
        see = echo(os.path.join(args.out, "sweep.md"), quote=False)
        say(
            "warning",
            f"no cell has a finite {result.objective.label} (vehicles diverged); see {see}",
        )
    elif not args.quiet:
        emit(outputs.text)
    return 0


def _cmd_tune(args) -> int:
    from .report.files import TUNING_FILES, tune_into
    from .studies.tune import check_tuning

    study, cluster = _study(args, TUNING_FILES, ("optuna", "dask", "distributed", "pyarrow"))
    trials = check_tuning(study, trials=args.trials, yes=args.yes)  # before any cluster
    bar = Progress("tune", args.quiet)

    def progress(p) -> None:
        eta = bar.eta(p.done, p.total, p.elapsed)
        bar.show(
            p.done / p.total,
            f"trials {p.done}/{p.total}, best {p.best:.4g}, {eta}",
            p.done == p.total,
        )

    announce = None if args.quiet else emit
    note = functools.partial(say, "note")
    tune_into(
        study,
        args.out,
        cluster=cluster,
        trials=trials,
        yes=args.yes,
        progress=progress,
        note=note,
        announce=announce,
    )
    return 0


def _runs(n: int) -> str:
    return f"{n} Monte Carlo run" + ("" if n == 1 else "s")


def _cmd_margins(args) -> int:
    from . import cli
    from .report.files import MARGINS_FILES, margins_files
    from .studies import compare as study
    from .studies.margins import check_case, margin_rows, margins_metrics, tuning_label

    cli._output(args, MARGINS_FILES)
    axes = None
    if args.effects is not None:
        axes = [a.strip() for a in args.effects.split(",")]
        if not all(axes):
            raise UsageError(f"--effects: expected NAME,..., got {args.effects!r}")
    config = cli._config(args, montecarlo=True)
    name = config.controller.name
    given = cli._overrides(args, False).items()
    over = {k: v for k, v in given if k.startswith("controller.options.")}
    design = study.design_options(config, over)
    tuning = cli._tuning(args, "margins")  # before the case's gains are sized
    config, design = study.compare_case(
        config,
        [name],
        load=args.config is None and "disturbance" not in args.given,
        size_gains=args.config is None and "robust" not in design,
        design=design,
    )
    config = study._for_controller(config, name, design)
    names, _ = check_case(config, axes, args.tolerance)  # before anything compiles
    if tuning is not None:
        tuning.check_size(config, 1, yes=args.yes)
    bar = Progress("margins", args.quiet)
    count = [0]

    def progress(axis: str, value: float, lost: int) -> None:
        count[0] += 1
        done = names.index(axis) / len(names) if axis in names else 0.0
        bar.show(done, f"{axis} = {value:.4g}: {lost} of {config.runs} lost "
                 f"({_runs(count[0])})", False)  # fmt: skip

    cli._compiling([config.controller], ", about 20 s")
    rows = margin_rows(config, axes, tolerance=args.tolerance, progress=progress)
    summary = None
    if tuning is not None:
        from .studies.margins import tuned_case

        bar.show(1.0, f"{name}: tuning, {tuning.trials} trials", False)
        tuned, summary = tuned_case(config, tuning, yes=args.yes)
        if tuned is not None:
            found = margin_rows(tuned, axes, tolerance=args.tolerance, progress=progress)
            rows += [r | {"tuning": "tuned"} for r in found]
    bar.show(1.0, _runs(count[0]), True)
    metrics = margins_metrics(rows, args.tolerance)
    if summary is not None:
        metrics["tunings"] = {tuning_label(config): {name: summary}}
    outputs = margins_files(metrics, config)
    if summary is not None and tuned is None:  # (the rows say nothing of it)
        why = summary["note"] or "the rule is kept: no trial beat it on the training vehicles"
        outputs = outputs._replace(text=outputs.text + f"tuned: {why}\n")
    return cli._write(args, outputs)
