"""Command line: ``agvsmc reaching``, ``simulate``, ``montecarlo``, ``compare``, ``sweep``,
``tune``, ``margins`` and ``reproduce`` (the studies' commands: :mod:`agvsmc.cli_studies`).

A thin shell over the library: it reads the options (:mod:`agvsmc.cli_parser`) into dotted
overrides of ``--config``'s :class:`~agvsmc.sim.RunConfig`, calls the library, and prints.
Bad input of any kind ends in one line on stderr, ``agvsmc: error: ...``, and exit code 2,
with nothing written; Ctrl-C ends in ``agvsmc: interrupted`` and exit code 130 (SIGTERM:
``agvsmc: terminated``, 143), with every output file as it was or complete
(:mod:`agvsmc._program`).
"""

from __future__ import annotations

import json
import sys
from typing import Any, Sequence

from . import _program
from ._extras import check
from ._program import OutputError, Progress, emit, say
from .cli_parser import UsageError, build_parser, parse_command_line
from .cli_studies import _cmd_margins, _cmd_sweep, _cmd_tune  # noqa: F401  (by name)
from .errors import AgvsmcError

__all__ = ["main", "build_parser"]


def _params(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, value in pairs:
        if name in out:
            raise UsageError(f"parameter {name!r} given twice")
        out[name] = value
    return out


_REFERENCE = ("trajectory", "x", "waypoints")
_LIMITS = ("v_max", "a_max", "j_max", "corner_tolerance", "omega_max", "alpha_max")


def _flags(dests) -> str:
    return ", ".join("--" + d.replace("_", "-") for d in dests)


def _reference(args):
    """The reference the options give (``--trajectory``, ``--x``/``--y``, ``--waypoints``,
    and a route's limits)."""
    from .paths import ROUTES, Trajectory, make_trajectory, route_from_csv

    limits = {key: getattr(args, key) for key in _LIMITS if getattr(args, key) is not None}
    if limits and args.waypoints is None and args.trajectory not in ROUTES:
        raise UsageError(
            f"{_flags(limits)}: for waypoint routes only (--waypoints or a route name)"
        )
    other = "--waypoints" if args.waypoints is not None else "--trajectory"
    if args.y is not None and (args.waypoints is not None or args.trajectory is not None):
        raise UsageError(f"--y goes with --x, not with {other}")
    if args.waypoints is not None:
        return route_from_csv(args.waypoints, **limits)
    if args.trajectory is not None:
        return make_trajectory(args.trajectory, **limits)
    if args.y is None:
        raise UsageError("--x needs --y")
    return Trajectory.from_expressions(args.x, args.y)


def _overrides(args, fresh: bool) -> dict[str, Any]:
    """The dotted configuration keys the options set (every one ``fresh``, else those
    given): each option's :attr:`~agvsmc.report.help.Option.key`, and ``-o NAME=VALUE`` as
    ``controller.options.NAME``."""
    from .report.help import command_options

    over: dict[str, Any] = {}
    for option in command_options(args.command):
        value = getattr(args, option.name)
        if option.key is None or value is None or not (fresh or option.name in args.given):
            continue
        if option.repeat:
            over |= {f"{option.key}.{name}": v for name, v in _params(value).items()}
        else:
            over[option.key] = value
    for name, value in _params(args.option).items():
        if isinstance(value, str) and value.lower() in ("true", "false"):
            value = value.lower() == "true"  # a flag
        key = f"controller.options.{name}"
        # (a name set by its flag, --law, holds the whole option: -o law.params.k1 clashes)
        clash = [k.removesuffix(".name") for k in over if k.startswith("controller.options.")]
        clash = [k for k in clash if k == key or key.startswith(k + ".") or k.startswith(key + ".")]
        if clash:
            raise UsageError(f"-o {name}: {clash[0][19:]} is given twice (also by its own flag)")
        over[key] = value
    return over


def _config(args, *, montecarlo: bool = False, design: bool = True):
    """The run's :class:`~agvsmc.sim.RunConfig`: the options as dotted overrides of
    ``--config``'s file (only those given when there is one), read by
    :meth:`~agvsmc.sim.RunConfig.from_sources`, which holds every rule between them."""
    from .sim import RunConfig
    from .sim.results import route_end_warning

    fresh, given = args.config is None, args.given
    if fresh and all(getattr(args, d) is None for d in _REFERENCE):
        raise UsageError("one of --trajectory, --x, --waypoints or --config is required")
    over: dict[str, Any] = {}
    source = ("trajectory", "x", "y", "waypoints", *_LIMITS)
    if fresh or set(source) & given:
        if not fresh and not set(_REFERENCE) & given:
            flags = _flags(d for d in source if d in given)
            raise UsageError(f"{flags}: give the reference too (--trajectory, --x or --waypoints)")
        over["reference"] = _reference(args)
    if montecarlo and fresh and args.runs is None:
        raise UsageError("--runs is required (or a --config that sets runs)")
    for key, value in _overrides(args, fresh).items():
        if design or not key.startswith("controller"):
            over[key] = value
    reference = over.get("reference")
    config = RunConfig.from_sources(args.config, over, reference=reference, ensemble=montecarlo)
    early = route_end_warning(config.as_dict())
    if early is not None and args.strict:  # (a run that ends before its route does)
        raise UsageError(f"--strict: {early}")
    return config


def _output(args, names) -> None:
    """``--out``, ``--json``, ``--quiet``, ``--strict`` from ``--config``'s ``[output]``
    where the command line does not give them; the output files checked."""
    from .output import check_targets

    if getattr(args, "config", None) is not None:
        from .sim import load_output

        exclusive = {"json": "quiet", "quiet": "json"}  # what the command line says wins
        for key, value in load_output(args.config).items():
            if key not in args.given and exclusive.get(key) not in args.given:
                setattr(args, key, value)
    if args.out is None:
        raise UsageError("--out is required (or out in the [output] table of --config)")
    check_targets(args.out, names)


def _write(args, outputs, result=None, staged=None) -> int:
    """Stage the files, print the short text (the JSON with ``--json``, nothing with
    ``--quiet``), put the files in place, then print ``result``'s warnings; 1 with
    ``--strict`` after a warning."""
    from .output import stage_streamed

    if staged is None:
        staged = stage_streamed(args.out, outputs.files, outputs.writers)
    json_ = getattr(args, "json", False) and outputs.summary
    text = outputs.summary if json_ else "" if getattr(args, "quiet", False) else outputs.text
    staged.commit_after(lambda: emit(text) if text else None)
    warnings = result.warnings() if result is not None else []
    for line in warnings:
        say("warning", line)
    return 1 if warnings and getattr(args, "strict", False) else 0


def _cmd_reaching(args) -> int:
    from .laws import make_law
    from .report.runs import reaching_summary

    table, text = reaching_summary(make_law(args.law, **_params(args.param)), args.s0, args.to)
    emit(json.dumps(table, allow_nan=False) + "\n" if args.json else text)
    return 0


def _cmd_simulate(args) -> int:
    from .report.files import RUN_FILES, run_files
    from .sim import run_single

    _output(args, RUN_FILES)
    result = run_single(_config(args))
    return _write(args, run_files(result), result)


def _compiling(names, what: str) -> None:
    from .sim import batch_engine_ready

    if not all(batch_engine_ready(name) for name in names):
        print(f"agvsmc: compiling the batch engine (once{what})", file=sys.stderr, flush=True)


def _cmd_montecarlo(args) -> int:
    from .report.files import MONTECARLO_FILES, montecarlo_files
    from .sim import montecarlo
    from .sim.config import size_error

    check(("pyarrow",), "agvsmc montecarlo (its runs.parquet)")
    _output(args, MONTECARLO_FILES)
    config = _config(args, montecarlo=True)
    too_large = size_error(config.runs * config.samples, "Monte Carlo")
    if too_large is not None and not args.yes:
        raise UsageError(too_large)
    bar = Progress("montecarlo", quiet=not sys.stderr.isatty())
    _compiling([config.controller], ", about 20 s")
    result = montecarlo(config, progress=lambda i, n: bar.show(i / n, f"{i}/{n} vehicles", i == n))
    return _write(args, montecarlo_files(result), result)


def _cmd_compare(args) -> int:
    from .report.files import COMPARE_FILES, compare_files, tuned_names
    from .studies import compare as study

    _output(args, COMPARE_FILES)
    controllers: list = [c.strip() for c in args.controllers.split(",")]
    if not all(controllers):
        raise UsageError(f"--controllers: expected NAME,..., got {args.controllers!r}")
    if "controller" in args.given:
        raise UsageError("--controller: compare runs each of --controllers")
    config = _config(args, montecarlo=True, design=False)
    given = _overrides(args, False).items()
    design = study.design_options(config, {k: v for k, v in given if k.startswith("controller.")})
    from_file = args.config is not None and "controllers" not in args.given
    ran = study.controllers_from_file(args.config) if from_file else None
    names = [study.ControllerChoice.of(c).name for c in (controllers if ran is None else ran)]
    tuning = _tuning(args)  # its options, extra and files before the case's gains are sized
    if tuning is not None:
        from .output import check_targets

        check_targets(args.out, (*COMPARE_FILES, *tuned_names(names)))
    config, controllers, design = study.prepare_comparison(
        config,
        controllers,
        design,
        ran=ran,
        load=args.config is None and "disturbance" not in args.given,  # the defaults where
        size_gains=args.config is None and "robust" not in design,  # no flag nor file speaks
    )
    names = [study.ControllerChoice.of(c).name for c in controllers]
    if tuning is not None:
        tuning.check_size(config, len(names), yes=args.yes)
    _compiling(names, " per controller, 4 to 20 s")
    result = study.compare_controllers(config, controllers=controllers, design=design)
    tuned = None
    if tuning is not None:
        from .studies.fair_tuning import tune_and_compare

        bar = Progress("compare --tune", args.quiet)
        show = lambda n, p: bar.show(  # noqa: E731
            p.done / p.total, f"{n}: trials {p.done}/{p.total}", p.done == p.total
        )
        result, tuned = tune_and_compare(config, controllers, design, result, tuning=tuning,
                                         progress=show, yes=args.yes)  # fmt: skip
    return _write(args, compare_files(result, config, tuned, tuning))


def _tuning(args, command: str = "compare"):
    """``--tune`` and ``--tuning`` as a FairTuning (None without ``--tune``), checked with
    the extra it needs before anything runs."""
    if args.tune is None:
        if args.tuning:
            raise UsageError("--tuning: give --tune TRIALS too")
        return None
    from .studies.fair_tuning import TUNING_EXTRAS, FairTuning

    check(TUNING_EXTRAS, f"agvsmc {command} --tune")
    return FairTuning.from_options(args.tune, _params(args.tuning or []))


def _cmd_reproduce(args) -> int:
    from .report import stage_reproduction
    from .report.files import Outputs

    names = [] if args.only is None else [n.strip() for n in args.only.split(",")]
    if any(names) and (not all(names) or len(set(names)) < len(names)):
        raise UsageError(f"--only: expected distinct NAME,..., got {args.only!r}")
    only = None if args.only is None else [n for n in names if n]
    settings: dict[str, dict[str, float]] = {}
    for key, value in args.settings:
        exp, dot, option = key.partition(".")
        if not dot or not exp or not option:
            raise UsageError(f"--set expects EXPERIMENT.OPTION=VALUE, got {key!r}")
        if option in settings.setdefault(exp, {}):
            raise UsageError(f"--set {key} given twice")
        settings[exp][option] = value
    staged = stage_reproduction(args.out, only=only, settings=settings)
    text = "".join(f"{path}\n" for path in staged.targets)
    return _write(args, Outputs({}, {}, "", text), staged=staged)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0 success, 1 a warning with ``--strict``, 2 bad input, 130 Ctrl-C,
        143 SIGTERM.
    """
    return _program.guarded(lambda: _run(sys.argv[1:] if argv is None else argv))


def _run(argv: Sequence[str]) -> int:
    try:
        args = parse_command_line(argv)
        return globals()[f"_cmd_{args.command}"](args)
    except (UsageError, AgvsmcError, OutputError, OSError) as exc:
        if _program.signal_code(exc) is not None:  # raised while a signal was handled
            raise
        say("error", f"cannot write output: {exc}" if isinstance(exc, OSError) else exc)
        return 2


def console() -> None:  # pragma: no cover - exercised in subprocess tests
    """The ``agvsmc`` program (``python -m agvsmc``): :func:`main`, then the end of the
    process with its code (:func:`agvsmc._program.leave`)."""
    _program.leave(lambda: main())


if __name__ == "__main__":  # pragma: no cover
    console()
