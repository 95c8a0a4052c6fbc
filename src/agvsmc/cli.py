"""Command line: ``agvsmc reaching``, ``simulate``, ``montecarlo`` and ``reproduce``.

A thin shell over the library. Bad input of any kind ends in one line on
stderr, ``agvsmc: error: ...``, and exit code 2, with nothing written.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import warnings
from typing import Sequence

from . import __version__
from .errors import AgvsmcError
from .reaching import LAWS, make_law

__all__ = ["main"]


class UsageError(Exception):
    """A command-line usage error (reported in one line, exit code 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D401 - argparse hook
        raise UsageError(message)


_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(inf|infinity|nan)",
                     re.IGNORECASE)


def number(text: str) -> float:
    """A decimal number as typed: ``12``, ``-1.5e-3``, ``.5`` (and ``inf``/``nan``,
    which the validation then rejects by name). Nothing is evaluated."""
    t = text.strip()
    if not _NUMBER.fullmatch(t):
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    return float(t)


def _assignment(text: str) -> tuple[str, float]:
    """Parse ``NAME=VALUE`` with a real VALUE."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name, number(value)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"{name}: expected a number, got {value.strip()!r}") from None


def _directory(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def _laws_epilog() -> str:
    lines = ["reaching laws and their parameters (-p NAME=VALUE):"]
    for name, cls in LAWS.items():
        lines.append(f"  {name}: {cls.equation}")
        for pname, doc in cls.parameter_docs().items():
            lines.append(f"      {pname:<8s}{doc}")
    return "\n".join(lines)


def _experiments_epilog() -> str:
    from .experiments import EXPERIMENTS

    lines = ["experiments and their options (--set EXPERIMENT.OPTION=VALUE):"]
    for name, exp in EXPERIMENTS.items():
        lines.append(f"  {name}: {exp.title}")
        for oname, opt in exp.options.items():
            lines.append(f"      {oname:<8s}{opt.doc} ({opt.constraint.describe()}, "
                         f"default {opt.default:g})")
    return "\n".join(lines)


def _triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,THETA, got {text!r}")
    return tuple(number(p) for p in parts)


def _pair(text: str) -> tuple[float, float]:
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected two numbers A,B, got {text!r}")
    return tuple(number(p) for p in parts)


def _simulate_epilog() -> str:
    from .controller import Gains
    from .trajectories import TRAJECTORIES
    from .vehicle import VehicleParams

    lines = ["built-in trajectories (--trajectory):"]
    lines += [f"  {name:<13s}{desc}" for name, (_, _, desc) in TRAJECTORIES.items()]
    lines += ["", "expressions (--x, --y): numbers, t, pi, e, + - * / ** ( ) and the functions",
              "  sin cos tan exp log sqrt abs tanh sinh cosh atan asin acos,",
              "  e.g. --x \"t\" --y \"sin(0.5*t) + 0.5*t + 1\"", "",
              "controller gains (--gain):"]
    lines += [f"  {n:<8s}{d}" for n, d in Gains.parameter_docs().items()]
    lines += ["", "vehicle parameters (--vehicle):"]
    lines += [f"  {n:<8s}{d}" for n, d in VehicleParams.parameter_docs().items()]
    lines += ["", "reaching laws and their parameters: see 'agvsmc reaching --help'."]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The ``agvsmc`` argument parser."""
    parser = _Parser(prog="agvsmc",
                     description="Sliding mode trajectory-tracking control of "
                                 "differential-drive AGVs (Han, Cheng, Xu 2019).")
    parser.add_argument("--version", action="version", version=f"agvsmc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "reaching", help="reaching time, bound and time to a level of one reaching law",
        description="Exact reaching time of ds/dt = R(s) from s(0) = S0, the theory's "
                    "upper bound and, with --to, the time until |s| = LEVEL.",
        epilog=_laws_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("law", metavar="LAW", help=f"one of: {', '.join(LAWS)}")
    p.add_argument("--s0", type=number, required=True, help="initial sliding variable s(0)")
    p.add_argument("-p", "--param", type=_assignment, action="append", default=[],
                   metavar="NAME=VALUE", help="set a law parameter (repeatable)")
    p.add_argument("--to", type=number, metavar="LEVEL",
                   help="also the time until |s| = LEVEL (0 <= LEVEL <= |s0|)")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    sim = sub.add_parser(
        "simulate", help="one closed-loop run; write timeseries.csv, summary.json, tracking.png",
        description="Simulate the double closed-loop SMC tracking a reference from rest at "
                    "the pose --x0, with the controller sampled at --rate (zero-order hold) "
                    "and the plant propagated exactly. Writes DIR/timeseries.csv, "
                    "DIR/summary.json and DIR/tracking.png (all or nothing).",
        epilog=_simulate_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    src = sim.add_mutually_exclusive_group(required=True)
    src.add_argument("--trajectory", metavar="NAME", help="a built-in reference (see below)")
    src.add_argument("--x", metavar="EXPR", help="X_d(t) as an expression in t (with --y)")
    sim.add_argument("--y", metavar="EXPR", help="Y_d(t) as an expression in t (with --x)")
    sim.add_argument("--law", default="improved", metavar="LAW",
                     help=f"reaching law (default improved): {', '.join(LAWS)}")
    sim.add_argument("-p", "--param", type=_assignment, action="append", default=[],
                     metavar="NAME=VALUE", help="set a reaching-law parameter (repeatable)")
    sim.add_argument("--gain", type=_assignment, action="append", default=[],
                     metavar="NAME=VALUE", help="set a controller gain: kx, ky, c0, c1, c2")
    sim.add_argument("--vehicle", type=_assignment, action="append", default=[],
                     metavar="NAME=VALUE", help="set a vehicle parameter (see below)")
    sim.add_argument("--duration", type=number, default=20.0, metavar="S",
                     help="run length, s (default 20)")
    sim.add_argument("--rate", type=number, default=1000.0, metavar="HZ",
                     help="controller rate, 10 to 100000 Hz (default 1000)")
    sim.add_argument("--controller", default="discrete", metavar="MODE",
                     help="discrete (default: exact zero-order-hold design) or continuous "
                          "(the paper's Eq 49-50 evaluated once per sample)")
    sim.add_argument("--no-feedforward", action="store_true",
                     help="take the derivatives of v_d and theta_d as 0 (naive reading)")
    sim.add_argument("--x0", type=_triple, default=(0.0, 0.0, 0.0), metavar="X,Y,THETA",
                     help="initial pose in m, m, rad (default 0,0,0); the AGV starts at rest")
    sim.add_argument("--out", type=_directory, required=True, metavar="DIR",
                     help="output directory")
    sim.add_argument("--json", action="store_true", help="also print the summary as JSON")

    mc = sub.add_parser(
        "montecarlo", help="robustness study: N uncertain vehicles; runs.parquet, summary.json, "
                           "montecarlo.png",
        description="Simulate N vehicles whose true parameters, initial pose, load "
                    "disturbance and noise differ, all under the same nominal controller "
                    "design, with the compiled batch engine. Writes DIR/runs.parquet (one row "
                    "per vehicle: parameters and metrics), DIR/summary.json (quantiles, "
                    "failures) and DIR/montecarlo.png (all or nothing).",
        epilog="disturbance SPEC: none | constant:A | sine:A,F | random:A  (load torque per "
               "wheel, A in N m, F in Hz)\nnoise SPEC: NAME=STD,... with NAME in voltage (V), "
               "position (m), heading (rad),\n  speed (m/s), acceleration (m/s^2), yaw_rate "
               "(rad/s), yaw_acceleration (rad/s^2)",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    mc.add_argument("--trajectory", required=True, metavar="NAME", help="a built-in reference")
    mc.add_argument("--law", default="improved", metavar="LAW", help="reaching law (default improved)")
    mc.add_argument("-p", "--param", type=_assignment, action="append", default=[],
                    metavar="NAME=VALUE", help="set a reaching-law parameter (repeatable)")
    mc.add_argument("--runs", type=int, required=True, metavar="N", help="number of vehicles")
    mc.add_argument("--uncertainty", type=number, default=0.0, metavar="REL",
                    help="relative parameter error (half-width, default 0)")
    mc.add_argument("--distribution", default="uniform", metavar="uniform|normal",
                    help="distribution of the parameter errors (default uniform)")
    mc.add_argument("--disturbance", default="none", metavar="SPEC", help="load torque (see below)")
    mc.add_argument("--noise", default=None, metavar="SPEC", help="noise std devs (see below)")
    mc.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    mc.add_argument("--x0", type=_triple, default=(0.0, 0.0, 0.0), metavar="X,Y,THETA",
                    help="mean initial pose in m, m, rad (default 0,0,0)")
    mc.add_argument("--x0-spread", type=_pair, default=(0.0, 0.0), metavar="DXY,DTHETA",
                    help="std of the initial position (m) and heading (rad), default 0,0")
    mc.add_argument("--duration", type=number, default=20.0, metavar="S", help="run length, s")
    mc.add_argument("--rate", type=number, default=1000.0, metavar="HZ", help="controller rate, Hz")
    mc.add_argument("--controller", default="discrete", metavar="MODE",
                    help="discrete (default) or continuous")
    mc.add_argument("--out", type=_directory, required=True, metavar="DIR", help="output directory")
    mc.add_argument("--json", action="store_true", help="also print the summary as JSON")

    r = sub.add_parser(
        "reproduce", help="run the paper's experiments; write figures, metrics.json, report.md",
        description="Run the registered experiments and write DIR/<figures>.png, "
                    "DIR/metrics.json and DIR/report.md (all or nothing).",
        epilog=_experiments_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("--out", type=_directory, required=True, metavar="DIR",
                   help="output directory")
    r.add_argument("--only", metavar="NAME,...", help="comma-separated experiment names")
    r.add_argument("--set", dest="settings", type=_assignment, action="append", default=[],
                   metavar="EXP.OPTION=VALUE", help="set an experiment option (repeatable)")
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
    if args.json:
        print(json.dumps({"law": law.name, "params": law.as_dict(), "s0": args.s0,
                          "reaching_time": reaching_time, "bound": bound,
                          "time_to": time_to}, allow_nan=False))
        return 0
    params = ", ".join(f"{k}={v:.12g}" for k, v in law.as_dict().items())
    print(f"law            {law.name}  ({law.equation})")
    print(f"parameters     {params}")
    print(f"s0             {args.s0:.12g}")
    print(f"reaching time  {reaching_time:.12g} s")
    print(f"bound          {bound:.12g} s  ({law.bound_formula})")
    if time_to is not None:
        print(f"time to {args.to:.12g}".ljust(15) + f"{time_to:.12g} s")
    return 0


def _named(cls, pairs, what: str):
    values = _params(pairs)
    known = cls.parameter_names()
    for name in values:
        if name not in known:
            raise UsageError(f"unknown {what} {name!r}; choose from {', '.join(known)}")
    return cls(**values)


def _cmd_simulate(args) -> int:
    from .controller import Gains
    from .output import check_directory, figure_png, to_json, write_files
    from .simulator import simulate
    from .trajectories import Trajectory, make_trajectory
    from .vehicle import VehicleParams

    check_directory(args.out)
    law = make_law(args.law, **_params(args.param))
    gains = _named(Gains, args.gain, "gain")
    vehicle = _named(VehicleParams, args.vehicle, "vehicle parameter")
    if args.trajectory is not None:
        if args.y is not None:
            raise UsageError("--y goes with --x, not with --trajectory")
        reference = make_trajectory(args.trajectory)
    else:
        if args.y is None:
            raise UsageError("--x needs --y")
        reference = Trajectory.from_expressions(args.x, args.y)
    result = simulate(reference, law=law, vehicle=vehicle, gains=gains, rate_hz=args.rate,
                      duration=args.duration, x0=args.x0,
                      feedforward=not args.no_feedforward, controller=args.controller)
    summary = to_json(result.summary())
    write_files(args.out, {"timeseries.csv": result.csv_bytes(), "summary.json": summary,
                           "tracking.png": figure_png(result.plot(), dpi=100)})
    if args.json:
        print(summary, end="")
    return 0


def _cmd_montecarlo(args) -> int:
    import io

    from .montecarlo import Uncertainty, parse_disturbance, parse_noise, run_montecarlo
    from .output import check_directory, figure_png, to_json, write_files
    from .trajectories import make_trajectory

    check_directory(args.out)
    law = make_law(args.law, **_params(args.param))
    reference = make_trajectory(args.trajectory)
    uncertainty = Uncertainty(args.uncertainty, args.distribution)
    disturbance = parse_disturbance(args.disturbance)
    noise = parse_noise(args.noise) if args.noise else None
    progress = None
    if sys.stderr.isatty():
        def progress(done, total):
            filled = int(30 * done / total)
            bar = "#" * filled + "." * (30 - filled)
            print(f"\r[{bar}] {done}/{total} vehicles", end="" if done < total else "\n",
                  file=sys.stderr, flush=True)
    result = run_montecarlo(reference, runs=args.runs, seed=args.seed, uncertainty=uncertainty,
                            disturbance=disturbance, noise=noise, law=law,
                            rate_hz=args.rate, duration=args.duration,
                            controller=args.controller, x0=args.x0,
                            x0_spread=args.x0_spread, progress=progress)
    table = io.BytesIO()
    result.to_frame().to_parquet(table, index=False)
    summary = to_json(result.summary())
    write_files(args.out, {"runs.parquet": table.getvalue(), "summary.json": summary,
                           "montecarlo.png": figure_png(result.plot())})
    if args.json:
        print(summary, end="")
    return 0


def _cmd_reproduce(args) -> int:
    from .experiments import reproduce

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
    for path in reproduce(args.out, only=only, settings=settings):
        print(path)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 success, 2 bad input)."""
    parser = build_parser()
    with warnings.catch_warnings():
        # numpy/matplotlib warnings on extreme values are not errors of the user's input;
        # the command reports problems in one line of its own
        warnings.simplefilter("ignore", RuntimeWarning)
        return _run(parser, argv)


def _run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    try:
        args = parser.parse_args(argv)
        commands = {"reaching": _cmd_reaching, "simulate": _cmd_simulate,
                    "montecarlo": _cmd_montecarlo, "reproduce": _cmd_reproduce}
        return commands[args.command](args)
    except (UsageError, AgvsmcError) as exc:
        print(f"agvsmc: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"agvsmc: error: cannot write output: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
