"""Command line: ``agvsmc reaching``, ``simulate``, ``montecarlo`` and ``reproduce``.

A thin shell over the library. Bad input of any kind ends in one line on stderr,
``agvsmc: error: ...``, and exit code 2, with nothing written; Ctrl-C ends in
``agvsmc: interrupted`` and exit code 130 (SIGTERM: ``agvsmc: terminated``, 143), with
every output file as it was or complete.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import signal
import sys
import textwrap
import threading
import warnings
from typing import Any, Sequence

from . import __version__
from ._extras import check
from .errors import AgvsmcError, NumericalError
from .laws import LAWS, make_law
from .validation import echo, parse_number

__all__ = ["main", "build_parser"]


class UsageError(Exception):
    """A command-line usage error (reported in one line, exit code 2)."""


class Terminated(BaseException):
    """SIGTERM arrived (raised by the handler the command line installs)."""


_NUMBER_LIKE = re.compile(r"^-\.?[0-9]")


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        if kwargs.get("description"):  # the epilogs are preformatted: wrap this by hand
            kwargs["description"] = textwrap.fill(kwargs["description"], 88)
        super().__init__(*args, **kwargs)
        #: The commands' parsers by name (:func:`build_parser`).
        self.commands: dict[str, _Parser] = {}

    def error(self, message: str):  # noqa: D401 - argparse hook
        raise UsageError(message)


def _glue_numbers(argv: Sequence[str]) -> list[str]:
    """``argv`` with a value that starts like a negative number glued to the long option
    before it: ``--x0 -1,0,0`` is ``--x0=-1,0,0``, ``--s0 -1e3`` is ``--s0=-1e3``
    (argparse takes only plain ``-1`` and ``-1.5`` for numbers, the rest for options; no
    option of agvsmc starts with a digit)."""
    out: list[str] = []
    for token in map(str, argv):
        if "--" in out:
            out.append(token)
        elif (
            _NUMBER_LIKE.match(token)
            and out
            and out[-1].startswith("--")
            and "=" not in out[-1]
            and out[-1] != "--"
        ):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def number(text: str) -> float:
    """A decimal number as typed: ``12``, ``-1.5e-3``, ``.5`` (and ``inf``/``nan``, which the
    validation then rejects by name). ASCII digits only; nothing is evaluated."""
    x = parse_number(text)
    if x is None:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    return x


_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)


def integer(text: str) -> int:
    """A decimal integer as typed (ASCII digits only)."""
    t = text.strip()
    if not _INTEGER.fullmatch(t) or len(t) > 30:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
    return int(t)


def _assignment(text: str, *, words: bool = False) -> tuple[str, float | str]:
    """Parse ``NAME=VALUE`` with a real VALUE (or, with ``words``, a word: a choice such
    as ``method=raw``, which the record checks)."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    x = parse_number(value)
    if x is None:
        word = value.strip()
        if words and word.isidentifier():
            return name, word
        raise argparse.ArgumentTypeError(
            f"{name}: expected a number{' or a word' if words else ''}, got {word!r}"
        )
    return name, x


def _setting(text: str) -> tuple[str, float | str]:
    """``NAME=VALUE`` with a number or a word (:func:`_assignment`)."""
    return _assignment(text, words=True)


def _directory(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def _triple(text: str) -> tuple[float, ...]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,THETA, got {text!r}")
    return tuple(number(p) for p in parts)


def _pair(text: str) -> tuple[float, ...]:
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected two numbers A,B, got {text!r}")
    return tuple(number(p) for p in parts)


def _entries(items, width: int = 10) -> list[str]:
    """``name  description`` lines with the description in its own column."""
    return [f"  {name:<{width}s}  {doc}" for name, doc in items]


def _laws_epilog() -> str:
    lines = ["reaching laws and their parameters (-p NAME=VALUE):"]
    for name, cls in LAWS.items():
        lines.append(f"  {name}: {cls.equation}")
        lines += ["    " + line for line in _entries(cls.parameter_docs().items(), 6)]
    return "\n".join(lines)


def _experiments_epilog() -> str:
    from .studies import EXPERIMENTS

    lines = ["experiments and their options (--set EXPERIMENT.OPTION=VALUE):"]
    for name, exp in EXPERIMENTS.items():
        lines.append(f"  {name}: {exp.title}")
        lines += [
            "    " + line
            for line in _entries(
                (
                    (
                        oname,
                        f"{opt.doc} ({'integer ' if opt.integer else ''}"
                        f"{opt.constraint.describe()}, default {opt.default:g})",
                    )
                    for oname, opt in exp.options.items()
                ),
                11,
            )
        ]
    return "\n".join(lines)


def _run_epilog(montecarlo: bool) -> str:
    from .control import CONTROLLERS
    from .control.base import CONTROLLER_ALIASES
    from .sensing import EstimatorTuning, Sensors
    from .sensing.sensors import sensor_forms
    from .paths import ROUTES, TRAJECTORIES
    from .plant import VehicleParams

    lines = ["built-in trajectories (--trajectory):"]
    lines += _entries(((name, desc) for name, (_, _, desc) in TRAJECTORIES.items()), 16)
    lines += _entries(((name, f"route: {desc}") for name, (_, desc) in ROUTES.items()), 16)
    lines += [
        "",
        "expressions (--x, --y): numbers, t, pi, e, + - * / ** ( ) and the functions",
        "  sin cos tan exp log sqrt abs tanh sinh cosh atan asin acos,",
        '  e.g. --x "t" --y "sin(0.5*t) + 0.5*t + 1"',
        "",
        "controllers (--controller):",
    ]
    lines += _entries(((name, spec.description) for name, spec in CONTROLLERS.items()), 12)
    lines += _entries(
        ((alias, f"the same as {name}") for alias, name in CONTROLLER_ALIASES.items()), 12
    )
    for f, owners in _option_fields():
        kind, cli, doc = f.metadata["kind"], f.metadata.get("cli"), f.metadata["doc"]
        if kind == "record":
            how = f"--{cli} NAME=VALUE or " if cli else ""
            lines += ["", f"{doc} ({how}-o {f.name}.NAME=VALUE; {_owners(owners)}):"]
            docs = f.metadata["cls"].parameter_docs()
            lines += _entries(docs.items(), max(map(len, docs), default=6))
        elif kind == "object" and cli:
            lines += [
                "",
                f"{f.name} ({cli['flag']} NAME, {'/'.join(cli['params'])} "
                f"NAME=VALUE; {_owners(owners)}): {doc}",
            ]
        elif kind != "flag":
            lines += ["", f"{f.name} (-o {f.name}=VALUE; {_owners(owners)}): {f.metadata['doc']}"]
    lines += ["", "vehicle parameters (--vehicle NAME=VALUE):"]
    lines += _entries(VehicleParams.parameter_docs().items(), 6)
    lines += [
        "",
        "load (--disturbance SPEC): none | constant:A | sine:A,F | random:A",
        "  (torque on each wheel, A in N m, F in Hz)",
        "noise (--noise SPEC): NAME=STD,... with NAME in voltage (V), position (m),",
        "  heading (rad), speed (m/s), acceleration (m/s^2), yaw_rate (rad/s),",
        "  yaw_acceleration (rad/s^2); with --sensors only voltage applies",
        "",
        *textwrap.wrap(
            f"sensors (--sensors SPEC; docs/estimation.md): exact | default | a list of "
            f"{sensor_forms()}; default = {Sensors.default().describe()}. The controller "
            f"is then given the state estimator's estimate. The fix rate must not exceed "
            f"the control rate; the latency is at most 1 s and shorter than the run.",
            width=79,
            subsequent_indent="  ",
            break_on_hyphens=False,
            break_long_words=False,
        ),
        "",
        "tuning of the state estimator (--estimator NAME=VALUE, one per flag, with",
        "sensors other than exact):",
    ]
    lines += _entries(EstimatorTuning.parameter_docs().items(), 20)
    lines += ["", "reaching laws and their parameters: see 'agvsmc reaching --help'."]
    if montecarlo:
        lines += [
            "",
            "The first run compiles the batch engine (once, about 20 s; cached in",
            "$AGVSMC_CACHE_DIR or ~/.cache/agvsmc).",
        ]
    return "\n".join(lines)


def _option_fields() -> list[tuple[Any, list[str]]]:
    """Every field of the registered controllers' ``Options`` records, once by name, with
    the controllers that take it."""

    from .control import CONTROLLERS

    fields: dict[str, tuple[Any, list[str]]] = {}
    for name, spec in CONTROLLERS.items():
        for f in spec.options_type.declared_fields():
            if "kind" in f.metadata:
                fields.setdefault(f.name, (f, []))[1].append(name)
    return list(fields.values())


def _controller_options(p: argparse.ArgumentParser) -> None:
    """``--controller`` and the controllers' options, generated from their ``Options``
    records: ``-o/--option NAME=VALUE`` for any of them by its dotted name, and the flag a
    field declares (``--gain``, ``--robust``, ``--baseline``, ``--law`` with ``-p``,
    ``--[no-]feedforward``)."""
    p.add_argument(
        "--controller",
        default="discrete",
        metavar="NAME",
        help="controller (default discrete; see below)",
    )
    p.add_argument(
        "-o",
        "--option",
        type=_setting,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set one of the controller's own options by its dotted name in "
        "[controller.options] (e.g. gains.c0=50; see below; repeatable)",
    )
    for f, owners in _option_fields():
        kind, cli, doc = f.metadata["kind"], f.metadata.get("cli"), f.metadata["doc"]
        takes = _owners(owners)
        if kind == "record" and cli:
            p.add_argument(
                f"--{cli}",
                dest=f"opt_{f.name}",
                type=_assignment,
                action="append",
                default=[],
                metavar="NAME=VALUE",
                help=f"set one of the {f.name}: {doc} (-o {f.name}.NAME=VALUE; {takes}; see below)",
            )
        elif kind == "flag":
            p.add_argument(
                f"--{f.name.replace('_', '-')}",
                dest=f"opt_{f.name}",
                action=argparse.BooleanOptionalAction,
                default=None,
                help=f"{doc} (default {str(f.default).lower()}; {takes})",
            )
        elif kind == "object" and cli:
            p.add_argument(
                cli["flag"],
                dest=f"opt_{f.name}",
                default=None,
                metavar="NAME",
                help=f"{doc}: by name, default {f.default_factory().name} "
                f"({takes}; see 'agvsmc reaching --help')",
            )
            p.add_argument(
                *cli["params"],
                dest=f"opt_{f.name}_params",
                type=_assignment,
                action="append",
                default=[],
                metavar="NAME=VALUE",
                help=f"set a parameter of the {cli['flag'][2:]} (repeatable)",
            )


def _owners(names: list[str]) -> str:
    from .control import CONTROLLERS

    if len(names) == len(CONTROLLERS):
        return "every controller"
    return "controllers " + ", ".join(names)


def _run_options() -> _Parser:
    """The options ``simulate`` and ``montecarlo`` share (an argparse parent)."""
    p = _Parser(add_help=False, allow_abbrev=False)
    p.add_argument(
        "--config",
        metavar="FILE",
        help="take the run from a TOML file or a summary.json (docs/config.md); "
        "options given here override it",
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--trajectory", metavar="NAME", help="a built-in reference (see below)")
    src.add_argument("--x", metavar="EXPR", help="X_d(t) as an expression in t (with --y)")
    src.add_argument(
        "--waypoints",
        metavar="CSV",
        help="a route through the waypoints of a CSV file (x,y[,v_max,dwell,"
        "direction]; docs/paths.md)",
    )
    p.add_argument("--y", metavar="EXPR", help="Y_d(t) as an expression in t (with --x)")
    for flag, what, unit, default in (
        ("--v-max", "speed", "m/s", 1.0),
        ("--a-max", "acceleration", "m/s^2", 0.5),
        ("--j-max", "jerk", "m/s^3", 1.0),
        ("--corner-tolerance", "corner tolerance", "m", 0.1),
        ("--omega-max", "yaw rate (turns on the spot)", "rad/s", 1.0),
        ("--alpha-max", "yaw acceleration (turns on the spot)", "rad/s^2", 1.0),
    ):
        p.add_argument(
            flag,
            type=number,
            default=None,
            metavar=flag[2].upper(),
            help=f"route {what} limit, {unit} (routes only; default {default:g})",
        )
    _controller_options(p)
    p.add_argument(
        "--vehicle",
        type=_assignment,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a nominal vehicle parameter (see below)",
    )
    p.add_argument(
        "--x0",
        type=_triple,
        default=(0.0, 0.0, 0.0),
        metavar="X,Y,THETA",
        help="initial pose in m, m, rad (montecarlo: the mean; default 0,0,0)",
    )
    p.add_argument(
        "--duration",
        type=number,
        default=None,
        metavar="S",
        help="run length, s (default: a route's end time plus 5 s at the goal; "
        "20 for a path that does not stop)",
    )
    p.add_argument(
        "--rate",
        type=number,
        default=1000.0,
        metavar="HZ",
        help="controller rate, 10 to 100000 Hz (default 1000)",
    )
    p.add_argument(
        "--disturbance",
        default="none",
        metavar="SPEC",
        help="load torque on each wheel (see below; default none)",
    )
    p.add_argument(
        "--noise",
        default=None,
        metavar="SPEC",
        help="noise standard deviations (see below; default none)",
    )
    p.add_argument(
        "--sensors",
        default="exact",
        metavar="SPEC",
        help="what the vehicle measures (see below; default exact: the true state)",
    )
    p.add_argument(
        "--estimator",
        type=_setting,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="tune the state estimator (see below)",
    )
    p.add_argument(
        "--seed", type=integer, default=0, metavar="S", help="seed of every random draw (default 0)"
    )
    p.add_argument(
        "--out",
        type=_directory,
        default=None,
        metavar="DIR",
        help="output directory (required, here or in --config's [output])",
    )
    p.add_argument(
        "--json",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="print summary.json instead of the short summary",
    )
    p.add_argument(
        "--quiet",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="print no summary (warnings still go to stderr)",
    )
    p.add_argument(
        "--strict",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="exit with 1 after a warning (voltage at the limit for more than 5 %% "
        "of the run, tracking lost, a singular reference, a heading at the "
        "goal off by more than 10 degrees); a --duration that ends before "
        "the route does is refused",
    )
    return p


def build_parser() -> _Parser:
    """The ``agvsmc`` argument parser."""
    from .studies.compare import COMPARED

    parser = _Parser(
        prog="agvsmc",
        description="Sliding mode trajectory-tracking control of "
        "differential-drive AGVs (Han, Cheng, Xu 2019).",
    )
    parser.add_argument("--version", action="version", version=f"agvsmc {__version__}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=_Parser
    )

    def add(name: str, **kwargs) -> _Parser:
        parser.commands[name] = command = sub.add_parser(name, **kwargs)
        return command

    raw = argparse.RawDescriptionHelpFormatter

    p = add(
        "reaching",
        help="reaching time, bound and time to a level of one reaching law",
        description="Exact reaching time of ds/dt = R(s) from s(0) = S0, the theory's "
        "upper bound and, with --to, the time until |s| = LEVEL.",
        epilog=_laws_epilog(),
        formatter_class=raw,
    )
    p.add_argument("law", metavar="LAW", help=f"one of: {', '.join(LAWS)}")
    p.add_argument("--s0", type=number, required=True, help="initial sliding variable s(0)")
    p.add_argument(
        "-p",
        "--param",
        type=_assignment,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a law parameter (repeatable)",
    )
    p.add_argument(
        "--to",
        type=number,
        metavar="LEVEL",
        help="also the time until |s| = LEVEL (0 <= LEVEL <= |s0|)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")

    shared = _run_options()
    add(
        "simulate",
        parents=[shared],
        help="one closed-loop run; write timeseries.csv, summary.json, tracking.png",
        description="Simulate a controller (default: the double closed-loop SMC, discrete "
        "design) tracking a reference from rest at the pose --x0, sampled at "
        "--rate (zero-order hold), with the plant propagated exactly. "
        "Writes DIR/timeseries.csv, "
        "DIR/summary.json and DIR/tracking.png (all or nothing).",
        epilog=_run_epilog(False),
        formatter_class=raw,
    )

    mc = add(
        "montecarlo",
        parents=[shared],
        help="robustness study: N uncertain vehicles; runs.parquet, summary.json, montecarlo.png",
        description="Simulate N vehicles whose true parameters, initial pose, load "
        "disturbance and noise differ, all under the same nominal controller "
        "design, with the compiled batch engine. Writes DIR/runs.parquet (one row "
        "per vehicle: parameters and metrics), DIR/summary.json (quantiles, "
        "failures) and DIR/montecarlo.png (all or nothing).",
        epilog=_run_epilog(True),
        formatter_class=raw,
    )
    mc.add_argument(
        "--runs",
        type=integer,
        default=None,
        metavar="N",
        help="number of vehicles, 1 to 1000000 (required without --config)",
    )
    mc.add_argument(
        "--uncertainty",
        type=number,
        default=0.0,
        metavar="REL",
        help="relative error of every physical parameter (uniform half-width or "
        "normal std, default 0)",
    )
    mc.add_argument(
        "--distribution",
        default="uniform",
        metavar="uniform|normal",
        help="distribution of the parameter errors (default uniform)",
    )
    mc.add_argument(
        "--x0-spread",
        type=_pair,
        default=(0.0, 0.0),
        metavar="DXY,DTHETA",
        help="std of the initial position (m) and heading (rad), default 0,0",
    )
    mc.add_argument(
        "--yes", action="store_true", help="run more than 1e11 vehicle-steps (vehicles x samples)"
    )

    cmp = add(
        "compare",
        parents=[shared],
        help="controllers side by side on one case; compare.csv, compare.json, compare.png, "
        "compare.md",
        description="Run the case (reference, rate, vehicle, sensors, ...) for each of "
        "--controllers, on the nominal vehicle and in a Monte Carlo of --runs "
        "uncertain vehicles (defaults: 1000 vehicles, +-20 % on every parameter, "
        "a constant 0.1 N m load: --disturbance constant:0.1), with the same "
        "metrics for every controller and a verdict on discrete (the SMC as "
        "built, also smc) if listed, else on the first of --controllers. The "
        "switching gains of the switching designs are sized for the case "
        "(docs/robust.md) unless --robust or --config is given. --law, -p, "
        "--gain and --baseline go to the controllers that take them. With "
        "--config, the file's case is compared as it is (its runs, uncertainty "
        "and load; the defaults above are the command line's). Writes "
        "DIR/compare.csv "
        "(one row per controller and case), DIR/compare.json (the rows, the "
        "verdict and the case), DIR/compare.png (late error against chattering) "
        "and DIR/compare.md (all or nothing). docs/baselines.md.",
        epilog=_run_epilog(True),
        formatter_class=raw,
    )
    cmp.add_argument(
        "--controllers",
        metavar="NAME,...",
        default=",".join(COMPARED),
        help=f"comma-separated registered controllers, smc for discrete "
        f"(default {','.join(COMPARED)})",
    )
    cmp.add_argument(
        "--runs",
        type=integer,
        default=1000,
        metavar="N",
        help="vehicles of the Monte Carlo, 1 (nominal only) to 1000000 (default 1000)",
    )
    cmp.add_argument(
        "--uncertainty",
        type=number,
        default=0.2,
        metavar="REL",
        help="relative error of every physical parameter (default 0.2)",
    )
    cmp.add_argument(
        "--distribution",
        default="uniform",
        metavar="uniform|normal",
        help="distribution of the parameter errors (default uniform)",
    )
    cmp.add_argument(
        "--x0-spread",
        type=_pair,
        default=(0.0, 0.0),
        metavar="DXY,DTHETA",
        help="std of the initial position (m) and heading (rad), default 0,0",
    )

    for name in ("sweep", "tune"):
        tuning = name == "tune"
        st = add(
            name,
            help=(
                "tune a controller's gains for a robust objective (optuna, on Dask); "
                "best.toml, trials.parquet, tuning.png, tuning.md"
            )
            if tuning
            else (
                "a Monte Carlo per cell of a grid or list of cases, on Dask; runs/, "
                "cells.parquet, sweep.png, sweep.md"
            ),
            description=(
                "Optimise the parameters of the study file's [tune.space] (gains, law or "
                "observer parameters) with optuna's seeded TPE for [tune] objective (default "
                "the 95th percentile of the late error) over a Monte Carlo of uncertain "
                "vehicles, under its constraints; trials run in parallel on a Dask cluster "
                "(a LocalCluster by default). The best and the defaults are rerun on "
                "held-out vehicles. Writes DIR/best.toml (for simulate/montecarlo "
                "--config), DIR/trials.parquet, DIR/tuning.png and DIR/tuning.md (all or "
                "nothing). docs/sweeps.md."
                if tuning
                else "Run a Monte Carlo for each cell of the study file's [sweep] (a grid of "
                "axes and/or a list of cases over any configuration key) in chunks of "
                "vehicles on a Dask cluster (a LocalCluster of one single-threaded worker "
                "per core by default, or --scheduler). Writes, as cells complete, "
                "DIR/runs/cell-NNNNNN.parquet (one row per vehicle, a Parquet dataset) and "
                "DIR/cells.parquet (per-cell statistics), then DIR/sweep.png and "
                "DIR/sweep.md. Rerunning the same command resumes: complete cells are "
                "skipped. docs/sweeps.md."
            ),
            formatter_class=raw,
        )
        st.add_argument("study", metavar="STUDY.toml", help="the study file")
        st.add_argument(
            "--out", type=_directory, required=True, metavar="DIR", help="output directory"
        )
        if tuning:
            st.add_argument(
                "--trials",
                type=integer,
                default=None,
                metavar="N",
                help="trials, 1 to 100000 (default: [tune] trials)",
            )
        st.add_argument(
            "--scheduler",
            metavar="tcp://HOST:PORT",
            default=None,
            help="an existing Dask scheduler (default: start a LocalCluster)",
        )
        st.add_argument(
            "--workers",
            type=integer,
            default=None,
            metavar="N",
            help="worker processes of the LocalCluster, 1 to 256, at most "
            "what the memory holds at about 300 MB each (default: one "
            "per core)",
        )
        st.add_argument(
            "--no-workers-timeout",
            type=number,
            default=60.0,
            metavar="S",
            help="seconds the cluster may have no worker while tasks wait "
            "before the command stops, keeping the finished work "
            "(default: 60)",
        )
        st.add_argument(
            "--yes",
            action="store_true",
            help="run a study of more than 1e11 vehicle-steps (vehicles x samples)",
        )
        st.add_argument(
            "--quiet",
            action="store_true",
            help="print nothing on success (no progress, no summary)",
        )

    r = add(
        "reproduce",
        help="run the paper's experiments; write figures, metrics.json, report.md",
        description="Run the registered experiments and write DIR/<figures>.png, "
        "DIR/metrics.json and DIR/report.md (all or nothing).",
        epilog=_experiments_epilog(),
        formatter_class=raw,
    )
    r.add_argument("--out", type=_directory, required=True, metavar="DIR", help="output directory")
    r.add_argument("--only", metavar="NAME,...", help="comma-separated experiment names")
    r.add_argument(
        "--set",
        dest="settings",
        type=_assignment,
        action="append",
        default=[],
        metavar="EXP.OPTION=VALUE",
        help="set an experiment option (repeatable)",
    )
    return parser


def _params(pairs: list[tuple[str, float]]) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, value in pairs:
        if name in out:
            raise UsageError(f"parameter {name!r} given twice")
        out[name] = value
    return out


def _cmd_reaching(args) -> int:
    law = make_law(args.law, **_params(args.param))
    reaching_time = law.reaching_time(args.s0)
    bound = law.reaching_time_bound(args.s0)
    time_to = None if args.to is None else law.time_to(args.s0, args.to)
    if not all(math.isfinite(x) for x in (reaching_time, bound, time_to or 0.0)):
        raise NumericalError(f"{law.name}: a time is not finite in double precision")
    if args.json:
        _emit(
            json.dumps(
                {
                    "law": law.name,
                    "params": law.as_dict(),
                    "s0": args.s0,
                    "reaching_time": reaching_time,
                    "bound": bound,
                    "time_to": time_to,
                },
                allow_nan=False,
            )
            + "\n"
        )
        return 0
    params = ", ".join(f"{k}={v:.12g}" for k, v in law.as_dict().items())
    lines = [
        f"law            {law.name}  ({law.equation})",
        f"parameters     {params}",
        f"s0             {args.s0:.12g}",
        f"reaching time  {reaching_time:.12g} s",
        f"bound          {bound:.12g} s  ({law.bound_formula})",
    ]
    if time_to is not None:
        lines.append(f"time to {args.to:.12g}".ljust(15) + f"{time_to:.12g} s")
    _emit("\n".join(lines) + "\n")
    return 0


def _reference(args):
    from .paths import ROUTES, Trajectory, make_trajectory, route_from_csv

    limits = {
        key: getattr(args, key)
        for key in ("v_max", "a_max", "j_max", "corner_tolerance", "omega_max", "alpha_max")
        if getattr(args, key) is not None
    }
    route = args.waypoints is not None or args.trajectory in ROUTES
    if limits and not route:
        flags = ", ".join("--" + key.replace("_", "-") for key in limits)
        raise UsageError(f"{flags}: for waypoint routes only (--waypoints or a route name)")
    if args.waypoints is not None:
        if args.y is not None:
            raise UsageError("--y goes with --x, not with --waypoints")
        return route_from_csv(args.waypoints, **limits)
    if args.trajectory is not None:
        if args.y is not None:
            raise UsageError("--y goes with --x, not with --trajectory")
        return make_trajectory(args.trajectory, **limits)
    if args.y is None:
        raise UsageError("--x needs --y")
    return Trajectory.from_expressions(args.x, args.y)


def _output_options(args) -> None:
    """``--out``, ``--json``, ``--quiet``, ``--strict`` from the ``[output]`` table of
    ``--config`` where the command line does not give them."""
    if args.config is not None:
        from .sim import load_output

        exclusive = {"json": "quiet", "quiet": "json"}  # what the command line says wins
        for key, value in load_output(args.config).items():
            if key not in args.given and exclusive.get(key) not in args.given:
                setattr(args, key, value)
    if args.out is None:
        raise UsageError("--out is required (or out in the [output] table of --config)")


_SOURCE = (
    "trajectory",
    "x",
    "y",
    "waypoints",
    "v_max",
    "a_max",
    "j_max",
    "corner_tolerance",
    "omega_max",
    "alpha_max",
)


def _config(args, *, montecarlo: bool = False, design: bool = True):
    """The run's :class:`RunConfig`: the options as dotted-key overrides of ``--config``'s
    file (only those given on the command line, ``args.given``, when there is one), read
    by :meth:`RunConfig.from_sources`, which holds every rule between them."""
    from .sensing import parse_sensors
    from .sim import Noise, RunConfig, Uncertainty, load_config, parse_disturbance, parse_noise

    given = args.given
    fresh = args.config is None
    cli_reference = None
    if not fresh and {"trajectory", "x", "waypoints"} & given:
        cli_reference = _reference(args)
    if fresh and args.trajectory is None and args.x is None and args.waypoints is None:
        raise UsageError("one of --trajectory, --x, --waypoints or --config is required")

    def want(*dests: str) -> bool:
        return fresh or any(d in given for d in dests)

    over: dict[str, Any] = {}
    if want(*_SOURCE):
        if not fresh and not {"trajectory", "x", "waypoints"} & given:
            flags = ", ".join("--" + d.replace("_", "-") for d in _SOURCE if d in given)
            raise UsageError(f"{flags}: give the reference too (--trajectory, --x or --waypoints)")
        over["reference"] = cli_reference if cli_reference is not None else _reference(args)
    if design:
        over |= _option_overrides(args, fresh)
    for dest, field in (("vehicle", "vehicle"), ("estimator", "estimator")):
        for name, value in _params(getattr(args, dest)).items():
            over[f"{field}.{name}"] = value
    for dest, field in (
        ("rate", "rate_hz"),
        ("duration", "duration"),
        ("x0", "x0"),
        ("seed", "seed"),
    ):
        if want(dest):
            over[field] = getattr(args, dest)
    if want("disturbance"):
        over["disturbance"] = parse_disturbance(args.disturbance)
    if want("noise"):
        over["noise"] = parse_noise(args.noise) if args.noise is not None else Noise()
    if want("sensors"):
        over["sensors"] = parse_sensors(args.sensors)
    base = None if fresh else load_config(args.config, reference=cli_reference)
    sensors = over["sensors"] if "sensors" in over else (base.sensors if base is not None else None)
    if "estimator" in given and (sensors is None or sensors.exact):
        raise UsageError(
            "--estimator: the sensors are exact (the controller sees the true "
            "state), so no estimator runs; choose sensors with --sensors"
        )
    if montecarlo:
        if want("runs"):
            if args.runs is None:
                raise UsageError("--runs is required (or a --config that sets runs)")
            over["runs"] = args.runs
        if want("x0_spread"):
            over["x0_spread"] = args.x0_spread
        if fresh:
            over["uncertainty"] = Uncertainty(args.uncertainty, args.distribution)
        else:
            if "uncertainty" in given:
                over["uncertainty"] = args.uncertainty  # every parameter, as the flag says
            if "distribution" in given:
                over["uncertainty.distribution"] = args.distribution
    elif base is not None and base.runs != 1:
        raise UsageError(
            f"{args.config}: a Monte Carlo configuration (runs = {base.runs}); "
            f"run it with agvsmc montecarlo"
        )
    if montecarlo and base is not None and base.plant is not None:
        raise UsageError(
            f"{args.config}: plant: a Monte Carlo draws its true vehicles from "
            f"vehicle and uncertainty; remove plant"
        )
    if not montecarlo and base is not None and any(base.x0_spread):
        raise UsageError(f"{args.config}: x0_spread: only a Monte Carlo spreads the start")
    return RunConfig.from_sources(base, over)


def _option_overrides(args, fresh: bool) -> dict[str, Any]:
    """The controller and its options as the command line gives them, as dotted keys
    (``controller.name``, ``controller.options.gains.kx`` ...)."""
    over: dict[str, Any] = {}
    if fresh or "controller" in args.given:
        over["controller.name"] = args.controller
    for f, _ in _option_fields():
        kind, cli = f.metadata["kind"], f.metadata.get("cli")
        key = f"controller.options.{f.name}"
        if kind == "record" and cli:
            for name, value in _params(getattr(args, f"opt_{f.name}")).items():
                over[f"{key}.{name}"] = value
        elif kind == "flag" and getattr(args, f"opt_{f.name}") is not None:
            over[key] = getattr(args, f"opt_{f.name}")
        elif kind == "object" and cli:
            name = getattr(args, f"opt_{f.name}")
            params = _params(getattr(args, f"opt_{f.name}_params"))
            if name is not None:
                over[key] = {"name": name, "params": params}
            for pname, value in ({} if name is not None else params).items():
                over[f"{key}.params.{pname}"] = value
    for name, value in _params(args.option).items():
        if isinstance(value, str) and value.lower() in ("true", "false"):
            value = value.lower() == "true"  # a flag
        key = f"controller.options.{name}"
        clash = next(
            (k for k in over if k == key or k.startswith(key + ".") or key.startswith(k + ".")),
            None,
        )
        if clash is not None:
            raise UsageError(
                f"-o {name}: {clash[len('controller.options.') :]} is given "
                f"twice (also by its own flag)"
            )
        over[key] = value
    return over


def _design_options(args, config) -> dict:
    """The controllers' options given on the command line (``--law``/``-p``, ``--gain``,
    ``--baseline``, ``-o`` ...), each option whole (over ``config``'s where its controller
    has it), for the controllers of a comparison that take them."""
    from .control import ControllerChoice, controller_spec
    from .sim.config import apply_setting

    over = {
        k: v
        for k, v in _option_overrides(args, False).items()
        if k.startswith("controller.options.")
    }
    out: dict = {}
    for f, owners in _option_fields():
        mine = {
            k: v
            for k, v in over.items()
            if k == f"controller.options.{f.name}" or k.startswith(f"controller.options.{f.name}.")
        }
        if not mine:
            continue
        free = [o for o in owners if f.name not in controller_spec(o).fixed]
        if not free:
            raise UsageError(f"{f.name}: every controller that has it fixes it")
        mine_too = config.controller.name in free  # the file's value is the start
        owner = config.controller.name if mine_too else free[0]
        options = (
            config.options.as_dict()
            if mine_too
            else controller_spec(owner).options_type().as_dict()
        )
        data: dict = {"controller": {"name": owner, "options": {f.name: options[f.name]}}}
        for key, value in mine.items():
            apply_setting(data, key, value)
        out[f.name] = getattr(ControllerChoice.of(data["controller"]).options, f.name)
    unknown = sorted({k.split(".")[2] for k in over} - {f.name for f, _ in _option_fields()})
    if unknown:
        raise UsageError(f"-o {unknown[0]}: no controller has this option")
    return out


#: ASCII control characters (but tab and line feed) a printed line shows escaped.
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f]")


def _printable(text: str) -> str:
    """``text`` with every character that is not printable escaped, but its tabs and line
    breaks: a control character or a Unicode format character (a right-to-left override)
    in a value cannot rewrite the terminal. The paths a line shows are escaped whole where
    it is built (:func:`~agvsmc.validation.echo`), line breaks included."""
    if text.isascii():
        return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)
    return "".join(c if c.isprintable() or c in "\n\t" else repr(c)[1:-1] for c in text)


def _emit(text: str) -> None:
    """Write ``text`` to stdout, what is not printable escaped (:func:`_printable`), and
    flush; a failure (a full disk, a closed pipe) is an error of this command, reported
    before any file is put in place."""
    text = _printable(text)
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except OSError as exc:
        try:  # later flushes (at exit) must not fail again
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        raise _OutputError(f"cannot write to standard output: {exc.strerror or exc}") from None


class _OutputError(Exception):
    pass


def _finish(out_dir, files: dict, summary_text: str | None, writers=None) -> None:
    """Stage ``files`` (and ``writers``' files, written in pieces), print the JSON summary
    (if asked), then put the files in place."""
    from .output import stage_streamed

    _commit_after(stage_streamed(out_dir, files, writers or {}), summary_text)


def _finish_run(args, config, result, files: dict, summary: str, writers=None) -> int:
    """Write the files (and ``writers``': :func:`_finish`), print the short summary (or
    the JSON with ``--json``, nothing with ``--quiet``), then the warnings on stderr; 1
    with ``--strict`` after a warning."""
    from .report import run_summary

    text = summary if args.json else None if args.quiet else run_summary(result)
    _finish(args.out, files, text, writers)
    warnings = result.warnings()
    for line in warnings:
        print(f"agvsmc: warning: {_one_line(line)}", file=sys.stderr, flush=True)
    return 1 if warnings and args.strict else 0


def _check_route_duration(args, config) -> None:
    """With ``--strict``, a run that would end before its route does is refused."""
    from .sim.results import route_end_warning

    early = route_end_warning(config.as_dict())
    if early is not None and args.strict:
        raise UsageError(f"--strict: {early}")


def _commit_after(staged, text: str | None) -> None:
    """Print ``text`` (if any), then put the staged files in place (or discard them if
    printing fails or is interrupted)."""
    try:
        if text is not None:
            _emit(text)
    except BaseException:
        staged.discard()
        raise
    staged.commit()


def _cmd_simulate(args) -> int:
    from .output import check_targets, figure_png, to_json
    from .sim import run_single

    names = ("timeseries.csv", "summary.json", "tracking.png")
    _output_options(args)
    check_targets(args.out, names)
    config = _config(args)
    _check_route_duration(args, config)
    result = run_single(config)
    summary = to_json(result.summary())
    files = {"summary.json": summary, "tracking.png": figure_png(result.plot(), dpi=100)}
    return _finish_run(
        args,
        config,
        result,
        files,
        summary,  # the CSV in chunks
        {"timeseries.csv": result.write_csv},
    )


def _cmd_montecarlo(args) -> int:
    import io

    from .output import check_targets, figure_png, to_json
    from .sim import batch_engine_ready, montecarlo
    from .sim.config import size_error

    names = ("runs.parquet", "summary.json", "montecarlo.png")
    check(("pyarrow",), "agvsmc montecarlo (its runs.parquet)")
    _output_options(args)
    check_targets(args.out, names)
    config = _config(args, montecarlo=True)
    _check_route_duration(args, config)
    too_large = size_error(config.runs * config.samples, "Monte Carlo")
    if too_large is not None and not args.yes:
        raise UsageError(too_large)
    progress = None
    if sys.stderr.isatty():

        def progress(done, total):
            filled = int(30 * done / total)
            bar = "#" * filled + "." * (30 - filled)
            print(
                f"\r[{bar}] {done}/{total} vehicles",
                end="" if done < total else "\n",
                file=sys.stderr,
                flush=True,
            )

    if not batch_engine_ready(config.controller):
        print("agvsmc: compiling the batch engine (once, about 20 s)", file=sys.stderr, flush=True)
    result = montecarlo(config, progress=progress)
    table = io.BytesIO()
    result.runs_frame().to_parquet(table, index=False)
    summary = to_json(result.summary())
    files = {
        "runs.parquet": table.getvalue(),
        "summary.json": summary,
        "montecarlo.png": figure_png(result.plot()),
    }
    return _finish_run(args, config, result, files, summary)


def _cmd_compare(args) -> int:
    import io

    from .control import ControllerChoice
    from .output import check_targets, figure_png, to_json
    from .report.sections import comparison_section
    from .sim import batch_engine_ready
    from .studies.compare import check_design, compare_case, compare_controllers

    names = ("compare.csv", "compare.json", "compare.png", "compare.md")
    _output_options(args)
    check_targets(args.out, names)
    controllers: list = [c.strip() for c in args.controllers.split(",")]
    if not all(controllers):
        raise UsageError(f"--controllers: expected NAME,..., got {args.controllers!r}")
    if "controller" in args.given:
        raise UsageError("--controller: compare runs each of --controllers")
    config = _config(args, montecarlo=True, design=False)
    design = _design_options(args, config)  # for the controllers that take them
    ran = _ran(args.config) if args.config is not None and "controllers" not in args.given else None
    if ran is not None:  # a compare.json's controllers as they ran, the options given over
        choices = [ControllerChoice.of(c) for c in ran]
        check_design([c.name for c in choices], design)
        controllers = [_with_options(c, design) for c in choices]
        design = {}
    compared = [ControllerChoice.of(c).name for c in controllers]  # unknown ones: now
    config, design = compare_case(  # the study's defaults where no flag nor file speaks
        config,
        compared,
        load=args.config is None and "disturbance" not in args.given,
        size_gains=args.config is None and "robust" not in design,
        design=design,
    )
    check_design(controllers, design)  # before anything runs or compiles
    for name in compared:
        if not batch_engine_ready(name):
            print(
                "agvsmc: compiling the batch engine (once per controller, 4 to 20 s)",
                file=sys.stderr,
                flush=True,
            )
            break
    result = compare_controllers(config, controllers=controllers, design=design)
    table = io.StringIO()
    result.to_frame().to_csv(table, index=False)
    section = comparison_section(result)
    summary = to_json(
        {
            "config": config.as_dict(),
            "controllers": [c.as_dict() for c in result.controllers],
            "rows": [r._asdict() for r in result.rows],
            "verdict": result.verdict(),
        }
    )
    files = {
        "compare.csv": table.getvalue(),
        "compare.json": summary,
        "compare.png": figure_png(section.figures["compare.png"]),
        "compare.md": section.text + "\n",
    }
    verdict = result.verdict()
    text = (
        None
        if args.quiet
        else (
            summary
            if args.json
            else f"{verdict['reference']} ranks first in {verdict['wins']} of {verdict['cases']} "
            f"cases; beaten in {len(verdict['beaten'])} (see compare.md)\n"
        )
    )
    _finish(args.out, files, text)
    return 0


def _with_options(choice, design: dict):
    """``choice`` with the options of ``design`` it takes (not those its registration
    fixes: :meth:`~agvsmc.control.ControllerChoice.for_controller`)."""
    fields = choice.spec.options_type.field_names()
    return choice.for_controller(choice.name, **{k: v for k, v in design.items() if k in fields})


def _ran(path) -> list | None:
    """The controllers of a ``compare.json`` as they ran (names and options), or None for
    any other file."""
    if not str(path).endswith(".json"):
        return None
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError, RecursionError):
        return None  # (the configuration's own reading names the problem)
    ran = data.get("controllers") if isinstance(data, dict) else None
    if isinstance(ran, list) and ran and all(isinstance(c, dict) for c in ran):
        return ran
    return None


def _cluster(args):
    """The Dask cluster of ``sweep`` and ``tune`` (connected and checked: nothing is
    written before)."""
    from .studies.cluster import Cluster

    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--workers: the workers of --scheduler are the cluster's own")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise UsageError(f"--workers must be in [1, 256], got {args.workers}")
    if not 0 < args.no_workers_timeout < 1e9:
        raise UsageError(
            f"--no-workers-timeout must be in (0, 1e9) s, got {args.no_workers_timeout}"
        )
    return Cluster(
        args.scheduler,
        workers=args.workers,
        no_workers_timeout=args.no_workers_timeout,
        log_level=args.dask_log,
    )


#: The environment variable that lets Dask's own log messages through (a level name:
#: ``WARNING``, ``INFO``, ``DEBUG``); by default the command prints only its own lines.
DASK_LOG = "AGVSMC_DASK_LOG"


def _dask_log_level() -> int:
    """The level of Dask's log messages to print (:data:`DASK_LOG`; default none), set
    here on the loggers of Dask and its event loop (tornado, asyncio)."""
    import logging

    given = os.environ.get(DASK_LOG, "")
    name = given.strip().upper()
    level = logging.getLevelName(name) if name else logging.CRITICAL + 1
    if not isinstance(level, int):
        raise UsageError(
            f"{DASK_LOG}: expected a log level (WARNING, INFO, DEBUG), got {echo(given)}"
        )
    import distributed  # noqa: F401 - it configures its loggers when first imported

    for name in list(logging.root.manager.loggerDict):  # the children have levels of their own
        if name.split(".", 1)[0] in ("distributed", "tornado", "asyncio"):
            logging.getLogger(name).setLevel(level)
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(level)
    return level


class _Progress:
    """Progress of a study on stderr: a bar on a terminal, else a line every 30 s."""

    def __init__(self, what: str, quiet: bool = False):
        self.what, self.tty, self.last, self.quiet = what, sys.stderr.isatty(), 0.0, quiet

    def show(self, fraction: float, text: str, final: bool) -> None:
        import time

        if self.quiet:
            return
        now = time.monotonic()
        if self.tty:
            filled = int(30 * min(1.0, fraction))
            print(
                f"\r[{'#' * filled}{'.' * (30 - filled)}] {text}\033[K",
                end="\n" if final else "",
                file=sys.stderr,
                flush=True,
            )
        elif final or now - self.last >= 30.0:
            print(f"agvsmc: {self.what}: {text}", file=sys.stderr, flush=True)
            self.last = now


def _eta(done: float, total: float, elapsed: float) -> str:
    if done <= 0 or elapsed <= 0:
        return "ETA -"
    left = elapsed * (total - done) / done
    return f"ETA {left:.0f} s" if left < 120 else f"ETA {left / 60:.0f} min"


def _study(args):
    from .studies.studyfile import load_study

    study = load_study(args.study)
    if (study.sweep if args.command == "sweep" else study.tune) is None:
        raise UsageError(
            f"{args.study}: no [{args.command}] table; agvsmc "
            f"{'tune' if args.command == 'sweep' else 'sweep'} runs this file"
        )
    return study


@contextlib.contextmanager
def _locked(out, command: str):
    """Hold the output directory's lock (a stale lock taken over is noted on stderr)."""
    from .output import DirectoryLock

    with DirectoryLock(out, command) as lock:
        if lock.note is not None:
            _note(lock.note)
        yield lock


def _note(text: str) -> None:
    print(f"agvsmc: note: {_one_line(text)}", file=sys.stderr, flush=True)


def _cmd_sweep(args) -> int:
    from .output import check_targets
    from .studies.sweep import CELLS_FILE, CHECKSUMS, MANIFEST

    check(("dask", "distributed", "pyarrow"), "agvsmc sweep")
    args.dask_log = _dask_log_level()
    study = _study(args)
    check_targets(args.out, ("sweep.png", "sweep.md", CELLS_FILE, MANIFEST, CHECKSUMS))
    with _locked(args.out, "sweep"):  # until every file is written, however it ends
        return _sweep(args, study)


def _sweep(args, study) -> int:
    from .output import figure_png, write_files
    from .report.sections import sweep_section
    from .studies.sweep import prepare_sweep

    plan = prepare_sweep(study, args.out, yes=args.yes)  # every cell, before any cluster
    for note in plan.notes:
        _note(note)
    bar = _Progress("sweep", args.quiet)

    def progress(p) -> None:
        rate = p.vehicles_done / p.elapsed if p.elapsed > 0 else 0.0
        final = p.cells_done == p.cells_total
        bar.show(
            p.cells_done / p.cells_total,
            f"cells {p.cells_done}/{p.cells_total}, vehicles "
            f"{p.vehicles_done}/{p.vehicles_total}, {rate:.3g} vehicles/s, "
            f"{_eta(p.vehicles_done, p.vehicles_total, p.elapsed)}",
            final,
        )

    with _cluster(args) as cluster:
        result = plan.run(cluster, progress=progress)
    section = sweep_section(result, source=os.path.basename(args.study))
    write_files(
        args.out,
        {"sweep.png": figure_png(section.figures["sweep.png"]), "sweep.md": section.text + "\n"},
    )
    if not result.found:
        print(
            f"agvsmc: warning: no cell has a finite {result.objective.label} (vehicles "
            f"diverged); see {echo(os.path.join(args.out, 'sweep.md'), quote=False)}",
            file=sys.stderr,
        )
    elif not args.quiet:
        from .studies.studyfile import describe

        best = result.best
        _emit(
            f"{len(result.cells)} cells ({result.skipped} already done); best cell "
            f"{int(best['cell'])} ({describe({a: best[a] for a in result.axes})}): "
            f"{result.objective.label} = {best['objective']:.4g}; see "
            f"{echo(os.path.join(args.out, 'sweep.md'), quote=False)}\n"
        )
    return 0


def _cmd_tune(args) -> int:
    from .output import check_targets
    from .studies.tune import check_tuning

    names = ("best.toml", "trials.parquet", "tuning.png", "tuning.md")
    check(("optuna", "dask", "distributed", "pyarrow"), "agvsmc tune")
    args.dask_log = _dask_log_level()
    study = _study(args)
    check_targets(args.out, names)
    bar = _Progress("tune", args.quiet)

    def progress(p) -> None:
        bar.show(
            p.done / p.total,
            f"trials {p.done}/{p.total}, best {p.best:.4g}, {_eta(p.done, p.total, p.elapsed)}",
            p.done == p.total,
        )

    if args.trials is not None and not 1 <= args.trials <= 100_000:
        raise UsageError(f"--trials must be in [1, 100000], got {args.trials}")
    trials = check_tuning(study, trials=args.trials, yes=args.yes)  # before any cluster
    with _locked(args.out, "tune"):  # until every file is written, however it ends
        return _tune(args, study, trials, progress)


def _tune(args, study, trials: int, progress) -> int:
    import io

    from .output import figure_png
    from .report.sections import tuning_section
    from .studies.tune import tune

    with _cluster(args) as cluster:
        result = tune(study, cluster=cluster, trials=trials, progress=progress, yes=args.yes)
    section = tuning_section(result, source=os.path.basename(args.study))
    table = io.BytesIO()
    result.to_frame().to_parquet(table, index=False)
    files = {
        "best.toml": result.best_toml(),
        "trials.parquet": table.getvalue(),
        "tuning.png": figure_png(section.figures["tuning.png"]),
        "tuning.md": section.text + "\n",
    }
    held = result.holdout
    text = (
        None
        if args.quiet
        else (
            f"best of {len(result.trials)} trials: {result.objective.label} "
            f"{result.best_value:.4g} (defaults {result.default_value:.4g}); held-out "
            f"{held['tuned'].value:.4g} (defaults {held['defaults'].value:.4g}); "
            f"{echo(os.path.join(args.out, 'best.toml'), quote=False)}\n"
        )
    )
    _finish(args.out, files, text)
    return 0


def _cmd_reproduce(args) -> int:
    from .report import stage_reproduction

    only = None
    if args.only is not None:
        only = [name.strip() for name in args.only.split(",") if name.strip()]
    settings: dict[str, dict[str, float]] = {}
    for key, value in args.settings:
        exp, dot, option = key.partition(".")
        if not dot or not exp or not option:
            raise UsageError(f"--set expects EXPERIMENT.OPTION=VALUE, got {key!r}")
        if option in settings.setdefault(exp, {}):
            raise UsageError(f"--set {key} given twice")
        settings[exp][option] = value
    staged = stage_reproduction(args.out, only=only, settings=settings)
    _commit_after(staged, "".join(f"{path}\n" for path in staged.targets))
    return 0


def _on_sigterm(signum, frame):  # pragma: no cover - exercised in a subprocess test
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0 success, 2 bad input, 130 Ctrl-C, 143 SIGTERM.
    """
    if os.environ.get("AGVSMC_CACHE_DIR") and not os.environ.get("MPLCONFIGDIR"):
        # keep matplotlib's font cache with agvsmc's own (README: files outside --out)
        os.environ["MPLCONFIGDIR"] = os.path.join(os.environ["AGVSMC_CACHE_DIR"], "matplotlib")
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main else None
    streams, hook = (sys.stdout, sys.stderr), sys.unraisablehook
    sys.unraisablehook = _unraisable
    try:
        _open_closed_streams()
        parser = build_parser()
        with warnings.catch_warnings():
            # numpy/matplotlib warnings on extreme values are not errors of the user's
            # input; the command reports problems in one line of its own
            warnings.simplefilter("ignore", RuntimeWarning)
            return _run(parser, argv)
    except BaseException as exc:  # noqa: BLE001 - a signal, however a library wrapped it
        code = _signal_code(exc)
        if code is None:
            raise
        print("agvsmc: interrupted" if code == 130 else "agvsmc: terminated", file=sys.stderr)
        return code
    finally:
        sys.stdout, sys.stderr = streams
        sys.unraisablehook = hook
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _signal_code(exc: BaseException | None) -> int | None:
    """130 or 143 when ``exc`` is a Ctrl-C or a SIGTERM, or was raised while handling one
    (Dask re-raises an interrupted wait as its own error), else None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return 130
        if isinstance(exc, Terminated):
            return 143
        exc = exc.__cause__ or exc.__context__
    return None


def _unraisable(info) -> None:  # pragma: no cover - exercised in subprocess tests
    """An exception Python cannot raise (in a finaliser or a garbage-collection callback:
    Dask has several). A Ctrl-C or SIGTERM that landed there is sent again a moment later,
    from another thread, so that it stops the command (raised here it would be lost
    again); any other is Dask's to report (:data:`DASK_LOG`)."""
    try:
        code = _signal_code(info.exc_value) if info.exc_value is not None else None
        if code is None:
            if os.environ.get(DASK_LOG):
                sys.__unraisablehook__(info)
            return
    except BaseException as exc:  # noqa: BLE001 - a signal in this very hook
        code = _signal_code(exc)
        if code is None:
            return
    _resend(signal.SIGINT if code == 130 else signal.SIGTERM)


def _resend(signum) -> None:  # pragma: no cover - exercised in subprocess tests
    timer = threading.Timer(0.05, os.kill, (os.getpid(), signum))
    timer.daemon = True
    timer.start()


def _open_closed_streams() -> None:
    """A closed standard output or error (``>&-``) as ``/dev/null``: the command runs and
    writes its files, printing nothing there. The descriptor is opened too, so that no file
    the command opens takes its number (and a worker process's output)."""
    for fd, name in ((1, "stdout"), (2, "stderr")):
        if getattr(sys, name) is not None:
            continue
        try:
            os.fstat(fd)
        except OSError:  # closed: take the number with /dev/null
            null = os.open(os.devnull, os.O_WRONLY)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
        setattr(sys, name, open(os.devnull, "w", encoding="utf-8"))  # noqa: SIM115


#: Longest message line the command prints (a last guard: messages cut what they echo).
MAX_MESSAGE = 1000


def _one_line(message) -> str:
    """A message as one line of at most :data:`MAX_MESSAGE` characters, control characters
    escaped: a name or path with a line break or an ANSI escape in it cannot spoof more
    lines or rewrite the terminal."""
    return echo(str(message), quote=False, limit=MAX_MESSAGE)


class _Unset(list):
    """The value of an option before the command line gives it (a list, so that an
    ``append`` option can append to it)."""


def _given(parser: _Parser, args, argv: list[str]) -> set:
    """The destinations of the options given on the command line (not defaults): the
    command's arguments parsed again into a namespace where every destination is already
    set (argparse then sets no default), and those still unset are not given."""
    command = getattr(args, "command", None)
    sub = parser.commands.get(command) if isinstance(command, str) else None
    if sub is None or command is None:
        return set()
    rest = argv[argv.index(command) + 1 :]
    unset = {dest: _Unset() for dest in vars(args) if dest != "command"}
    again = sub.parse_args(rest, namespace=argparse.Namespace(**unset))
    return {
        dest
        for dest, value in vars(again).items()
        if dest in unset and not (isinstance(value, _Unset) and not value)
    }


def _run(parser: _Parser, argv: Sequence[str] | None) -> int:
    try:
        argv = _glue_numbers(sys.argv[1:] if argv is None else argv)
        args = parser.parse_args(argv)
        args.given = _given(parser, args, argv)
        commands = {
            "reaching": _cmd_reaching,
            "simulate": _cmd_simulate,
            "montecarlo": _cmd_montecarlo,
            "compare": _cmd_compare,
            "sweep": _cmd_sweep,
            "tune": _cmd_tune,
            "reproduce": _cmd_reproduce,
        }
        return commands[args.command](args)
    except (UsageError, AgvsmcError, _OutputError, OSError) as exc:
        if _signal_code(exc) is not None:  # raised while a signal was handled: the signal
            raise
        if isinstance(exc, OSError):
            print(f"agvsmc: error: cannot write output: {_one_line(exc)}", file=sys.stderr)
        else:
            print(f"agvsmc: error: {_one_line(exc)}", file=sys.stderr)
        return 2


def console() -> None:  # pragma: no cover - exercised in subprocess tests
    """The ``agvsmc`` program (``python -m agvsmc``): :func:`main`, then the end of the
    process at once with its code, once its output is flushed. The interpreter's own
    shutdown is skipped: Dask's exit handlers and threads run in it, and a signal there
    (a Ctrl-C just after "agvsmc: interrupted") ended the process with no code of ours."""
    try:
        code = main()
    except KeyboardInterrupt:  # in the instant after main's own handler: still one line
        print("agvsmc: interrupted", file=sys.stderr)
        code = 130
    except Terminated:
        print("agvsmc: terminated", file=sys.stderr)
        code = 143
    for signum in (signal.SIGINT, signal.SIGTERM):  # the code is decided: nothing to stop
        signal.signal(signum, signal.SIG_IGN)
    finalizers = getattr(sys.modules.get("multiprocessing.util"), "_run_finalizers", None)
    if finalizers is not None:  # release what multiprocessing holds, as Python's exit does
        try:
            finalizers(0)
        except Exception:  # noqa: BLE001 - nothing left to report it to
            pass
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed or broken stream: nothing to add
            pass
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
