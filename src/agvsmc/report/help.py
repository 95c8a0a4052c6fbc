"""The command line's help texts, written from the registries: the reaching laws, the
experiments, the trajectories and routes, the controllers and their ``Options`` records,
the vehicle, the sensors and the estimator's tuning (``agvsmc COMMAND --help``)."""

from __future__ import annotations

import textwrap
from typing import NamedTuple

__all__ = [
    "COMMANDS",
    "CommandHelp",
    "Option",
    "command_options",
    "description",
    "epilog",
    "laws_help",
    "experiments_help",
    "run_help",
    "owners",
]


class CommandHelp(NamedTuple):
    """A command's line in ``agvsmc --help`` and the paragraph of its own ``--help``."""

    summary: str
    description: str


COMMANDS: dict[str, CommandHelp] = {
    "reaching": CommandHelp(
        "reaching time, bound and time to a level of one reaching law",
        "Exact reaching time of ds/dt = R(s) from s(0) = S0, the theory's upper bound and, "
        "with --to, the time until |s| = LEVEL.",
    ),
    "simulate": CommandHelp(
        "one closed-loop run; write timeseries.csv, summary.json, tracking.png",
        "Simulate a controller (default: the double closed-loop SMC, discrete design) "
        "tracking a reference from rest at the pose --x0, sampled at --rate (zero-order "
        "hold), with the plant propagated exactly. Writes DIR/timeseries.csv, "
        "DIR/summary.json and DIR/tracking.png (all or nothing).",
    ),
    "montecarlo": CommandHelp(
        "robustness study: N uncertain vehicles; runs.parquet, summary.json, montecarlo.png",
        "Simulate N vehicles whose true parameters, initial pose, load disturbance and "
        "noise differ, all under the same nominal controller design, with the compiled "
        "batch engine. Writes DIR/runs.parquet (one row per vehicle: parameters and "
        "metrics), DIR/summary.json (quantiles, failures) and DIR/montecarlo.png (all or "
        "nothing).",
    ),
    "compare": CommandHelp(
        "controllers side by side on one case; compare.csv, compare.json, compare.png, compare.md",
        "Run the case (reference, rate, vehicle, sensors, ...) for each of --controllers, "
        "on the nominal vehicle and in a Monte Carlo of --runs uncertain vehicles "
        "(defaults: 1000 vehicles, +-20 % on every parameter, a constant 0.1 N m load: "
        "--disturbance constant:0.1), with the same metrics for every controller and a "
        "verdict on discrete (the SMC as built, also smc) if listed, else on the first of "
        "--controllers. The switching gains of the switching designs, and the input "
        "gains the discrete designs invert, are sized for the case (docs/robust.md) "
        "unless --robust or --config is given. --law, -p, --gain "
        "and --baseline go to the controllers that take them. With --config, the file's "
        "case is compared as it is (its runs, uncertainty and load; the defaults above are "
        "the command line's). Writes DIR/compare.csv (one row per controller and case), "
        "DIR/compare.json (the rows, the verdict and the case), DIR/compare.png (late "
        "error against chattering) and DIR/compare.md (all or nothing). docs/baselines.md.",
    ),
    "sweep": CommandHelp(
        "a Monte Carlo per cell of a grid or list of cases, on Dask; runs/, cells.parquet, "
        "sweep.png, sweep.md",
        "Run a Monte Carlo for each cell of the study file's [sweep] (a grid of axes "
        "and/or a list of cases over any configuration key) in chunks of vehicles on a "
        "Dask cluster (a LocalCluster of one single-threaded worker per core by default, "
        "or --scheduler). Writes, as cells complete, DIR/runs/cell-NNNNNN.parquet (one row "
        "per vehicle, a Parquet dataset) and DIR/cells.parquet (per-cell statistics), then "
        "DIR/sweep.png and DIR/sweep.md. Rerunning the same command resumes: complete "
        "cells are skipped. docs/sweeps.md.",
    ),
    "tune": CommandHelp(
        "tune a controller's gains for a robust objective (optuna, on Dask); best.toml, "
        "trials.parquet, tuning.png, tuning.md",
        "Optimise the parameters of the study file's [tune.space] (gains, law or observer "
        "parameters) with optuna's seeded TPE for [tune] objective (default the 95th "
        "percentile of the late error) over a Monte Carlo of uncertain vehicles, under its "
        "constraints; trials run in parallel on a Dask cluster (a LocalCluster by "
        "default). The best and the defaults are rerun on held-out vehicles. Writes "
        "DIR/best.toml (for simulate/montecarlo --config), DIR/trials.parquet, "
        "DIR/tuning.png and DIR/tuning.md (all or nothing). docs/sweeps.md.",
    ),
    "margins": CommandHelp(
        "the largest delay, friction, uncertainty, load (and fix timing faults) one "
        "controller holds; margins.csv, margins.json, margins.png, margins.md",
        "Design the controller by its rule for the case (default: 200 vehicles, +-20 % on "
        "every parameter, a constant 0.1 N m load; the switching and input gains sized for "
        "it, as compare does unless --robust or --config is given), then grow one effect "
        "at a time, the design unchanged, until a vehicle of the Monte Carlo is lost, "
        "found by bisection to --tolerance with the seed fixed (a vehicle is lost past "
        "0.1 m of late error or at the voltage limit for more than 5 % of the run after "
        "its first second). The effects (--effects): delay (samples), friction (Coulomb N "
        "m per wheel, breakaway 1.25 times it), slip (the floor's friction coefficient, "
        "down from 1), uncertainty, load (N m per wheel) and, with sensors that take pose "
        "fixes, jitter (s) and drop (a probability). Writes DIR/margins.csv (one row per effect), "
        "DIR/margins.json (the rows, every evaluation, the verdict and the case), "
        "DIR/margins.png and DIR/margins.md (all or nothing). docs/margins.md.",
    ),
    "reproduce": CommandHelp(
        "run the paper's experiments; write figures, metrics.json, report.md",
        "Run the registered experiments and write DIR/<figures>.png, DIR/metrics.json and "
        "DIR/report.md (all or nothing).",
    ),
}


class Option(NamedTuple):
    """One command-line option, as :mod:`agvsmc.cli` declares it.

    ``kind`` is how its value reads: ``text``, ``number``, ``integer``, ``directory`` (a
    non-empty path), ``pose`` (``X,Y,THETA``), ``pair`` (``A,B``), ``assignment``
    (``NAME=NUMBER``), ``setting`` (``NAME=NUMBER`` or ``NAME=WORD``), ``flag`` (``--x`` /
    ``--no-x``) or ``switch`` (``--x`` alone). ``repeat``: given once per value (a
    ``NAME=VALUE`` each). ``group``: options of one group exclude each other. ``key``: the
    configuration key it sets (:meth:`agvsmc.sim.RunConfig.from_sources`; ``KEY.NAME`` for
    each ``NAME=VALUE`` of a repeated one).
    """

    flag: str
    help: str
    kind: str = "text"
    default: object = None
    metavar: str | None = None
    repeat: bool = False
    group: str | None = None
    positional: bool = False
    required: bool = False
    dest: str | None = None
    key: str | None = None

    @property
    def name(self) -> str:
        """Its destination: ``dest``, or the last flag's name (``--x0-spread``: ``x0_spread``)."""
        return self.dest or self.flag.split()[-1].lstrip("-").replace("-", "_")


_NV = "NAME=VALUE"
_YES = "run more than 1e11 vehicle-steps (vehicles x samples)"
_LIMITS = (
    ("--v-max", "speed", "m/s", 1.0),
    ("--a-max", "acceleration", "m/s^2", 0.5),
    ("--j-max", "jerk", "m/s^3", 1.0),
    ("--corner-tolerance", "corner tolerance", "m", 0.1),
    ("--omega-max", "yaw rate (turns on the spot)", "rad/s", 1.0),
    ("--alpha-max", "yaw acceleration (turns on the spot)", "rad/s^2", 1.0),
)
_SOURCE = (
    Option(
        "--config",
        "take the run from a TOML file or a summary.json (docs/config.md); options given "
        "here override it",
        metavar="FILE",
    ),
    Option("--trajectory", "a built-in reference (see below)", metavar="NAME", group="reference"),
    Option("--x", "X_d(t) as an expression in t (with --y)", metavar="EXPR", group="reference"),
    Option(
        "--waypoints",
        "a route through the waypoints of a CSV file (x,y[,v_max,dwell,direction]; docs/paths.md)",
        metavar="CSV",
        group="reference",
    ),
    Option("--y", "Y_d(t) as an expression in t (with --x)", metavar="EXPR"),
    *(
        Option(
            flag,
            f"route {what} limit, {unit} (routes only; default {d:g})",
            "number",
            None,
            flag[2].upper(),
        )
        for flag, what, unit, d in _LIMITS
    ),
)
_CASE = (
    Option("--controller", "", "controllers"),  # (where the controllers' options go)
    Option(
        "--vehicle", "set a nominal vehicle parameter (see below)", "assignment", None, _NV, True
    ),
    Option(
        "--x0",
        "initial pose in m, m, rad (montecarlo: the mean; default 0,0,0)",
        "pose",
        (0.0, 0.0, 0.0),
        "X,Y,THETA",
    ),
    Option(
        "--duration",
        "run length, s (default: a route's end time plus 5 s at the goal; 20 for a path "
        "that does not stop)",
        "number",
        metavar="S",
    ),
    Option("--rate", "controller rate, 10 to 100000 Hz (default 1000)", "number", 1000.0, "HZ"),
    Option(
        "--disturbance",
        "load torque on each wheel (see below; default none)",
        default="none",
        metavar="SPEC",
    ),
    Option("--noise", "noise standard deviations (see below; default none)", metavar="SPEC"),
    Option(
        "--sensors",
        "what the vehicle measures (see below; default exact: the true state)",
        default="exact",
        metavar="SPEC",
    ),
    Option(
        "--fix-timing",
        "timing faults of the pose fixes: jitter=S (mean extra latency, exponential), "
        "drop=P (probability a fix is lost), burst=N (mean run of lost fixes); needs "
        "--sensors with pose fixes (default none)",
        metavar="SPEC",
    ),
    Option(
        "--delay",
        "input delay, samples, 0 to 5 (a fraction: a transport delay inside the hold; default 0)",
        "number",
        metavar="SAMPLES",
    ),
    Option(
        "--friction",
        "friction per wheel: coulomb=N_M,viscous=N_M_S,static=N_M (breakaway at rest),"
        "band=RAD_S (where a wheel can stick; default 0.01); default none",
        metavar="SPEC",
    ),
    Option(
        "--slip",
        "the wheels slip on the floor, a linear-saturated tyre: mu=.. (friction "
        "coefficient), stiffness=N (per unit slip ratio; default 20 times the normal "
        "load), normal=N (per driven wheel; default half the weight), speed=M_S (the "
        "regularisation, default 0.05), mu_spread=.. (a Monte Carlo draws each vehicle's "
        "mu uniformly within it); default none",
        metavar="SPEC",
    ),
    Option(
        "--battery",
        "the supply: resistance=OHM (internal, it sags with the current drawn), voltage=V "
        "(open circuit; default the vehicle's u_max); each motor's voltage is limited to it "
        "(default ideal)",
        metavar="SPEC",
    ),
    Option(
        "--pwm-bits",
        "the drive's duty-cycle resolution, bits, 2 to 24: each voltage a whole step of "
        "supply / (2^bits - 1) (default 0: none)",
        "integer",
        metavar="N",
    ),
    Option(
        "--overrun",
        "probability per sample that the controller misses the sample (a timer overrun: "
        "the last voltages stay on; default 0)",
        "number",
        metavar="P",
    ),
    Option("--estimator", "tune the state estimator (see below)", "setting", None, _NV, True),
    Option("--seed", "seed of every random draw (default 0)", "integer", 0, "S"),
    Option(
        "--out",
        "output directory (required, here or in --config's [output])",
        "directory",
        metavar="DIR",
    ),
    Option("--json", "print summary.json instead of the short summary", "flag", False),
    Option("--quiet", "print no summary (warnings still go to stderr)", "flag", False),
    Option(
        "--strict",
        "exit with 1 after a warning (voltage at the limit for more than 5 %% of the run, "
        "tracking lost, a singular reference, a heading at the goal off by more than 10 "
        "degrees); a --duration that ends before the route does is refused",
        "flag",
        False,
    ),
)
_ENSEMBLE = (
    Option(
        "--runs",
        "number of vehicles, 1 to 1000000 (required without --config)",
        "integer",
        metavar="N",
    ),
    Option(
        "--uncertainty",
        "relative error of every physical parameter (uniform half-width or normal std, default 0)",
        "number",
        0.0,
        "REL",
    ),
    Option(
        "--distribution",
        "distribution of the parameter errors (default uniform)",
        default="uniform",
        metavar="uniform|normal",
    ),
    Option(
        "--x0-spread",
        "std of the initial position (m) and heading (rad), default 0,0",
        "pair",
        (0.0, 0.0),
        "DXY,DTHETA",
    ),
)
_STUDY = (
    Option("study", "the study file", metavar="STUDY.toml", positional=True),
    Option("--out", "output directory", "directory", metavar="DIR", required=True),
    Option(
        "--scheduler",
        "an existing Dask scheduler (default: start a LocalCluster)",
        metavar="tcp://HOST:PORT",
    ),
    Option(
        "--workers",
        "worker processes of the LocalCluster, 1 to 256, at most what the memory holds at "
        "about 300 MB each (default: one per core)",
        "integer",
        metavar="N",
    ),
    Option(
        "--no-workers-timeout",
        "seconds the cluster may have no worker while tasks wait before the command stops, "
        "keeping the finished work (default: 60)",
        "number",
        60.0,
        "S",
    ),
    Option("--yes", "run a study of " + _YES[4:], "switch"),
    Option("--quiet", "print nothing on success (no progress, no summary)", "switch"),
)


#: The configuration key each option of a run sets (:attr:`Option.key`).
CONFIG_KEYS = {
    "--vehicle": "vehicle",
    "--x0": "x0",
    "--duration": "duration",
    "--rate": "rate_hz",
    "--disturbance": "disturbance",
    "--noise": "noise",
    "--sensors": "sensors",
    "--fix-timing": "sensors.fix_timing",
    "--delay": "effects.delay",
    "--overrun": "effects.overrun",
    "--friction": "effects.friction",
    "--battery": "effects.battery",
    "--slip": "effects.slip",
    "--pwm-bits": "effects.pwm_bits",
    "--estimator": "estimator",
    "--seed": "seed",
    "--runs": "runs",
    "--uncertainty": "uncertainty",
    "--distribution": "uncertainty.distribution",
    "--x0-spread": "x0_spread",
}


def controller_options() -> list[Option]:
    """``--controller``, ``-o/--option NAME=VALUE`` for any option of the controllers by
    its dotted name, and the flags their ``Options`` records declare (``--gain``,
    ``--robust``, ``--baseline``, ``--law`` with ``-p``, ``--[no-]feedforward``)."""
    from ..control import option_fields

    out = [
        Option(
            "--controller",
            "controller (default discrete; see below)",
            default="discrete",
            metavar="NAME",
            key="controller.name",
        ),
        Option(
            "-o --option",
            "set one of the controller's own options by its dotted name in "
            "[controller.options] (e.g. gains.c0=50; see below; repeatable)",
            "setting",
            None,
            _NV,
            True,
        ),
    ]
    for f, names in option_fields():
        kind, cli, doc, takes = (
            f.metadata["kind"],
            f.metadata.get("cli"),
            f.metadata["doc"],
            owners(names),
        )
        key, dest = f"controller.options.{f.name}", f"opt_{f.name}"
        if kind == "record" and cli:
            text = f"set one of the {f.name}: {doc} (-o {f.name}.NAME=VALUE; {takes}; see below)"
            out.append(Option(f"--{cli}", text, "setting", None, _NV, True, dest=dest, key=key))
        elif kind == "flag":
            text = f"{doc} (default {str(f.default).lower()}; {takes})"
            out.append(Option(f"--{f.name.replace('_', '-')}", text, "flag", dest=dest, key=key))
        elif kind == "object" and cli:
            text = f"{doc}: by name, default {f.default_factory().name} ({takes}; see 'agvsmc reaching --help')"
            out.append(Option(cli["flag"], text, metavar="NAME", dest=dest, key=key + ".name"))
            text = f"set a parameter of the {cli['flag'][2:]} (repeatable)"
            params = " ".join(cli["params"])
            out.append(
                Option(
                    params,
                    text,
                    "assignment",
                    None,
                    _NV,
                    True,
                    dest=dest + "_params",
                    key=key + ".params",
                )
            )
    return out


def command_options(command: str) -> tuple[Option, ...]:
    """The options of ``command``, in the order ``--help`` lists them, each run option with
    its configuration key (:data:`CONFIG_KEYS`) and the controllers' options after the
    reference (:func:`controller_options`).

    Parameters
    ----------
    command : str
        A command of :data:`COMMANDS`.

    Returns
    -------
    tuple of Option
    """
    out: list[Option] = []
    for option in _command_options(command):
        if option.kind == "controllers":
            out += controller_options()
        else:
            out.append(option._replace(key=CONFIG_KEYS.get(option.flag)))
    return tuple(out)


def _tune_options() -> tuple[Option, ...]:
    """``--tuning`` and ``--yes`` of a command with ``--tune`` (compare, margins)."""
    return (
        Option(
            "--tuning",
            "what every tuned controller gets, with --tune (repeatable): "
            + ", ".join(_tuning_keys()),
            "assignment",
            None,
            _NV,
            True,
        ),
        Option("--yes", "tune for " + _YES[4:], "switch"),
    )


def _tuning_keys() -> list[str]:
    """``--tuning``'s names with their defaults (:class:`~agvsmc.studies.fair_tuning.
    FairTuning`, all but ``trials``, which is ``--tune``)."""
    from ..studies.fair_tuning import FairTuning

    shown = {None: "u_max"}
    return [
        f"{k} (default {shown.get(v, v)})"
        for k, v in FairTuning().as_dict().items()
        if k != "trials"
    ]


def _command_options(command: str) -> tuple[Option, ...]:
    """The options of ``command``, in the order ``--help`` lists them; ``simulate``,
    ``montecarlo`` and ``compare`` take the controllers' options where the ``controller``
    entry stands (:func:`agvsmc.control.option_fields`)."""
    from ..laws import LAWS
    from ..studies.compare import COMPARED

    if command == "reaching":
        return (
            Option("law", f"one of: {', '.join(LAWS)}", metavar="LAW", positional=True),
            Option("--s0", "initial sliding variable s(0)", "number", required=True),
            Option("-p --param", "set a law parameter (repeatable)", "assignment", None, _NV, True),
            Option(
                "--to",
                "also the time until |s| = LEVEL (0 <= LEVEL <= |s0|)",
                "number",
                metavar="LEVEL",
            ),
            Option("--json", "print one JSON object", "switch"),
        )
    if command == "simulate":
        return _SOURCE + _CASE
    if command == "montecarlo":
        return _SOURCE + _CASE + _ENSEMBLE + (Option("--yes", _YES, "switch"),)
    if command == "compare":
        runs, rel = _ENSEMBLE[:2]
        return (
            _SOURCE
            + _CASE
            + (
                Option(
                    "--controllers",
                    f"comma-separated registered controllers, smc for discrete (default "
                    f"{','.join(COMPARED)})",
                    default=",".join(COMPARED),
                    metavar="NAME,...",
                ),
                runs._replace(
                    help="vehicles of the Monte Carlo, 1 (nominal only) to 1000000 (default 1000)",
                    default=1000,
                ),
                rel._replace(
                    help="relative error of every physical parameter (default 0.2)", default=0.2
                ),
                *_ENSEMBLE[2:],
                Option(
                    "--tune",
                    "also tune every controller with the same optuna budget, TRIALS per "
                    "controller, on training vehicles of another seed, and report the "
                    "tuned beside the rule-based on the Monte Carlo's held-out vehicles; "
                    "writes DIR/tuned-NAME.toml per controller (needs the studies extra; "
                    "docs/baselines.md)",
                    "integer",
                    metavar="TRIALS",
                ),
                *_tune_options(),
            )
        )
    if command == "margins":
        runs, rel = _ENSEMBLE[:2]
        return (
            _SOURCE
            + _CASE
            + (
                runs._replace(
                    help="vehicles of the Monte Carlo, 2 to 1000000 (default 200)", default=200
                ),  # fmt: skip
                rel._replace(
                    help="relative error of every physical parameter (default 0.2)", default=0.2
                ),
                *_ENSEMBLE[2:],
                Option(
                    "--effects",
                    "comma-separated effects to grow: delay, friction, slip, uncertainty, "
                    "load, jitter, drop (default the first five, and jitter and drop with "
                    "pose fixes)",
                    metavar="NAME,...",
                ),
                Option(
                    "--tolerance",
                    "relative width of each boundary, 0.001 to 0.5 (default 0.05)",
                    "number",
                    0.05,
                    "REL",
                ),
                Option(
                    "--tune",
                    "also tune the controller for the case (compare --tune's fair tuning, "
                    "TRIALS trials) and find the tuned controller's margins beside the "
                    "rule's (needs the studies extra)",
                    "integer",
                    metavar="TRIALS",
                ),
                *_tune_options(),
            )
        )
    if command == "sweep":
        return _STUDY
    if command == "tune":
        trials = Option(
            "--trials", "trials, 1 to 100000 (default: [tune] trials)", "integer", metavar="N"
        )
        return _STUDY[:2] + (trials,) + _STUDY[2:]
    if command == "reproduce":
        return (
            Option("--out", "output directory", "directory", metavar="DIR", required=True),
            Option("--only", "comma-separated experiment names", metavar="NAME,..."),
            Option(
                "--set",
                "set an experiment option (repeatable)",
                "assignment",
                None,
                "EXP.OPTION=VALUE",
                True,
                dest="settings",
            ),
        )
    raise KeyError(command)


def description(command: str) -> str:
    """The paragraph of ``agvsmc COMMAND --help``, wrapped at 88 columns.

    Parameters
    ----------
    command : str
        A command of :data:`COMMANDS`.

    Returns
    -------
    str
    """
    return textwrap.fill(COMMANDS[command].description, 88)


def epilog(command: str) -> str | None:
    """What ``agvsmc COMMAND --help`` shows below the options.

    Parameters
    ----------
    command : str
        A command of :data:`COMMANDS`.

    Returns
    -------
    str or None
    """
    if command == "reaching":
        return laws_help()
    if command == "reproduce":
        return experiments_help()
    if command in ("simulate", "montecarlo", "compare", "margins"):
        return run_help(command != "simulate")
    return None


def _entries(items, width: int = 10) -> list[str]:
    """``name  description`` lines with the description in its own column."""
    return [f"  {name:<{width}s}  {doc}" for name, doc in items]


def owners(names: list[str]) -> str:
    """Which controllers take an option: ``every controller`` or ``controllers a, b``.

    Parameters
    ----------
    names : list of str
        The controllers that take it.

    Returns
    -------
    str
    """
    from ..control import CONTROLLERS

    if len(names) == len(CONTROLLERS):
        return "every controller"
    return "controllers " + ", ".join(names)


def laws_help() -> str:
    """The reaching laws, their equations and parameters (``agvsmc reaching --help``)."""
    from ..laws import LAWS

    lines = ["reaching laws and their parameters (-p NAME=VALUE):"]
    for name, cls in LAWS.items():
        lines.append(f"  {name}: {cls.equation}")
        lines += ["    " + line for line in _entries(cls.parameter_docs().items(), 6)]
    return "\n".join(lines)


def experiments_help() -> str:
    """The experiments and their options (``agvsmc reproduce --help``)."""
    from ..studies import EXPERIMENTS

    lines = ["experiments and their options (--set EXPERIMENT.OPTION=VALUE):"]
    for name, exp in EXPERIMENTS.items():
        lines.append(f"  {name}: {exp.title}")
        docs = (
            (
                oname,
                f"{opt.doc} ({'integer ' if opt.integer else ''}"
                f"{opt.constraint.describe()}, default {opt.default:g})",
            )
            for oname, opt in exp.options.items()
        )
        lines += ["    " + line for line in _entries(docs, 11)]
    return "\n".join(lines)


def _controllers_help() -> list[str]:
    from ..control import CONTROLLERS, option_fields
    from ..control.base import CONTROLLER_ALIASES

    lines = ["controllers (--controller):"]
    lines += _entries(((name, spec.description) for name, spec in CONTROLLERS.items()), 12)
    lines += _entries(
        ((alias, f"the same as {name}") for alias, name in CONTROLLER_ALIASES.items()), 12
    )
    for f, names in option_fields():
        kind, cli, doc = f.metadata["kind"], f.metadata.get("cli"), f.metadata["doc"]
        if kind == "record":
            how = f"--{cli} NAME=VALUE or " if cli else ""
            lines += ["", f"{doc} ({how}-o {f.name}.NAME=VALUE; {owners(names)}):"]
            docs = f.metadata["cls"].parameter_docs()
            lines += _entries(docs.items(), max(map(len, docs), default=6))
        elif kind == "object" and cli:
            lines += [
                "",
                f"{f.name} ({cli['flag']} NAME, {'/'.join(cli['params'])} "
                f"NAME=VALUE; {owners(names)}): {doc}",
            ]
        elif kind != "flag":
            lines += ["", f"{f.name} (-o {f.name}=VALUE; {owners(names)}): {doc}"]
    return lines


def run_help(montecarlo: bool) -> str:
    """What ``simulate``, ``montecarlo`` and ``compare`` take, below their options: the
    references, the controllers and their options, the vehicle, loads, noise, sensors and
    the estimator's tuning.

    Parameters
    ----------
    montecarlo : bool
        Add the note on the batch engine's first compile.

    Returns
    -------
    str
    """
    from ..paths import ROUTES, TRAJECTORIES
    from ..plant import VehicleParams
    from ..sensing import EstimatorTuning, Sensors
    from ..sensing.sensors import sensor_forms

    lines = ["built-in trajectories (--trajectory):"]
    lines += _entries(((name, desc) for name, (_, _, desc) in TRAJECTORIES.items()), 16)
    lines += _entries(((name, f"route: {desc}") for name, (_, desc) in ROUTES.items()), 16)
    lines += [
        "",
        "expressions (--x, --y): numbers, t, pi, e, + - * / ** ( ) and the functions",
        "  sin cos tan exp log sqrt abs tanh sinh cosh atan asin acos,",
        '  e.g. --x "t" --y "sin(0.5*t) + 0.5*t + 1"',
        "",
        *_controllers_help(),
        "",
        "vehicle parameters (--vehicle NAME=VALUE):",
        *_entries(VehicleParams.parameter_docs().items(), 6),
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
        *_entries(EstimatorTuning.parameter_docs().items(), 20),
        "",
        "reaching laws and their parameters: see 'agvsmc reaching --help'.",
    ]
    if montecarlo:
        lines += [
            "",
            "The first run compiles the batch engine (once, about 20 s; cached in",
            "$AGVSMC_CACHE_DIR or ~/.cache/agvsmc).",
        ]
    return "\n".join(lines)
