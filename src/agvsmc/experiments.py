"""The paper's experiments, registered by name, and :func:`reproduce`.

An experiment is a function returning an :class:`ExperimentResult`: figures (by
file name), JSON-ready metrics and a Markdown section for the report. It is
registered with :func:`register` together with its options (real numbers with a
default, a constraint and a description). :func:`reproduce` runs a selection,
then writes every figure, ``metrics.json`` (one key per experiment) and
``report.md`` at once.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from . import __version__
from .errors import ParameterError
from .output import check_directory, figure_png, to_json, write_files
from .reaching import DoublePowerLaw, ImprovedLaw, QuickPowerLaw
from .validation import Interval, OPEN_UNIT, check_real

__all__ = ["Option", "Experiment", "ExperimentResult", "EXPERIMENTS", "register",
           "run_experiment", "reproduce", "fig4"]


@dataclass(frozen=True)
class Option:
    """A real-valued experiment option."""

    default: float
    constraint: Interval
    doc: str


@dataclass(frozen=True)
class ExperimentResult:
    """What an experiment produced.

    Attributes
    ----------
    name : str
        Experiment name (the key in ``metrics.json``).
    figures : dict of str to Figure
        Figures by the PNG file name they are written to.
    metrics : dict
        JSON-ready numbers.
    report : str
        Markdown section (starting with a ``##`` heading) for ``report.md``.
    """

    name: str
    figures: Mapping[str, Any]
    metrics: Mapping[str, Any]
    report: str


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    run: Callable[..., ExperimentResult]
    options: Mapping[str, Option] = field(default_factory=dict)


EXPERIMENTS: dict[str, Experiment] = {}


def register(name: str, title: str, **options: Option):
    """Decorator registering ``fn(**options) -> ExperimentResult`` as experiment ``name``."""

    def deco(fn):
        EXPERIMENTS[name] = Experiment(name=name, title=title, run=fn, options=options)
        return fn

    return deco


def _resolve(name: str, settings: Mapping[str, Any] | None) -> dict[str, float]:
    exp = EXPERIMENTS[name]
    settings = dict(settings or {})
    for key in settings:
        if key not in exp.options:
            known = ", ".join(exp.options) or "none"
            raise ParameterError(f"{name}: unknown option {key!r}; its options are {known}")
    return {key: check_real(settings.get(key, opt.default), key, opt.constraint, owner=name)
            for key, opt in exp.options.items()}


def run_experiment(name: str, **settings: float) -> ExperimentResult:
    """Run one registered experiment with its options (others at their defaults).

    Raises
    ------
    ParameterError
        Unknown experiment or option, or an invalid option value.
    """
    if name not in EXPERIMENTS:
        raise ParameterError(
            f"unknown experiment {name!r}; choose from {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name].run(**_resolve(name, settings))


def reproduce(out_dir: str | os.PathLike, *, only: Iterable[str] | None = None,
              settings: Mapping[str, Mapping[str, float]] | None = None) -> list[Path]:
    """Run experiments and write their figures, ``metrics.json`` and ``report.md``.

    Parameters
    ----------
    out_dir : path
        Output directory, created if missing.
    only : iterable of str, optional
        Experiment names; all registered ones by default.
    settings : mapping, optional
        ``{experiment: {option: value}}``.

    Returns
    -------
    list of Path
        The files written. Nothing is written if any experiment fails.
    """
    names = list(EXPERIMENTS) if only is None else list(dict.fromkeys(only))
    if not names:
        raise ParameterError("only: no experiment selected")
    settings = dict(settings or {})
    for name in [*names, *settings]:
        if name not in EXPERIMENTS:
            raise ParameterError(
                f"unknown experiment {name!r}; choose from {', '.join(EXPERIMENTS)}")
    for name in settings:
        if name not in names:
            raise ParameterError(f"options given for {name!r}, which is not selected")
    resolved = {name: _resolve(name, settings.get(name)) for name in names}
    check_directory(out_dir)
    results = [EXPERIMENTS[name].run(**resolved[name]) for name in names]

    files: dict[str, bytes | str] = {}
    for res in results:
        for fname, fig in res.figures.items():
            files[fname] = figure_png(fig)
    files["metrics.json"] = to_json({res.name: res.metrics for res in results})
    files["report.md"] = _report(results, resolved)
    return write_files(out_dir, files)


def _report(results: list[ExperimentResult], resolved: Mapping[str, Mapping[str, float]]) -> str:
    lines = [
        "# agvsmc: reproduction of Han, Cheng, Xu (IEEE Access 2019)",
        "",
        f"Generated by agvsmc {__version__} with `agvsmc reproduce`. Every number below is",
        "computed by this run and stored in `metrics.json`; deviations from the paper are",
        "listed in `docs/paper-notes.md` of the project.",
        "",
    ]
    for res in results:
        opts = ", ".join(f"{k} = {v:g}" for k, v in resolved[res.name].items())
        lines.append(res.report.rstrip())
        if opts:
            lines += ["", f"Options: {opts}."]
        lines.append("")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# Fig 4: reaching of s under Eq 34, 35, 36
# --------------------------------------------------------------------------------------

#: A relative time difference below SLIGHT is "slight"; one of SIGNIFICANT or more is
#: "significant" (docs/paper-notes.md, F2).
SLIGHT = 0.10
SIGNIFICANT = 0.20


def _seconds(x: float) -> str:
    return f"{x:.6g} s"


def _gain(fast: float, slow: float) -> float:
    """Relative time saved by ``fast`` against ``slow`` (negative if it is slower; 0 if
    both are 0)."""
    if slow == 0.0:
        return 0.0 if fast == 0.0 else -math.inf
    return (slow - fast) / slow


def _compare(a_name: str, a: float, b_name: str, b: float) -> str:
    """Sentence fragment saying whether ``a`` is faster than ``b`` and by how much."""
    rel = _gain(a, b)
    if rel > 0:
        size = ("slightly " if rel < SLIGHT else
                "significantly " if rel >= SIGNIFICANT else "")
        return (f"{a_name} is {size}faster than {b_name} ({_seconds(a)} vs {_seconds(b)}, "
                f"{100 * rel:.1f} % less)")
    return (f"{a_name} is not faster than {b_name} ({_seconds(a)} vs {_seconds(b)}, "
            f"{100 * -rel:.1f} % more)")


def _claim_slightly_faster(rel: float) -> str:
    """Verdict on "double power is slightly faster than quick power"."""
    if rel <= 0:
        return "does not hold (double power is not faster)"
    if rel < SLIGHT:
        return "holds"
    return f"holds in direction, but the margin ({100 * rel:.1f} %) is more than slight"


def _claim_significantly_faster(rel: float) -> str:
    """Verdict on "the improved law is significantly faster than both"."""
    if rel <= 0:
        return "does not hold (the improved law is not the fastest)"
    if rel < SIGNIFICANT:
        return (f"holds in direction only: the improved law is the fastest, but by "
                f"{100 * rel:.1f} %, short of the {100 * SIGNIFICANT:g} % we call significant")
    return f"holds (the improved law is {100 * rel:.1f} % faster than the better of the two)"


@register("fig4", "Fig 4: reaching of s under the quick power, double power and improved laws",
          s0=Option(10.0, Interval(0.0, 1e12, high_open=False), "initial sliding variable s(0)"),
          band=Option(0.01, OPEN_UNIT, "band |s| <= band * s(0) for the 'practical' reaching time"))
def fig4(*, s0: float = 10.0, band: float = 0.01) -> ExperimentResult:
    """Fig 4: ``s(t)`` and ``ds/dt(t)`` for Eq 34, 35, 36 with the paper's parameters.

    Parameters
    ----------
    s0 : float
        ``s(0)`` (the paper does not give it; default 10).
    band : float
        Relative level for the second reaching time: the time until
        ``|s| = band * s0`` (default 1 %).

    Returns
    -------
    ExperimentResult
        Figure ``fig4_reaching.png``; metrics per law: parameters, exact reaching
        time, time to the band and the theory's bound, all in seconds.
    """
    laws = [QuickPowerLaw(), DoublePowerLaw(), ImprovedLaw()]
    level = band * s0
    times = {law.name: law.reaching_time(s0) for law in laws}
    t_end = 1.15 * max(times.values())
    t = np.linspace(0.0, t_end, 1501)
    trajectories = [law.solve(s0, t) for law in laws]

    from .plots import plot_reaching

    fig = plot_reaching(trajectories, title=f"(a) sliding variable s(t), s(0) = {s0:g}")
    metrics: dict[str, Any] = {"s0": s0, "band": band, "level": level, "laws": {}}
    for law in laws:
        metrics["laws"][law.name] = {
            "equation": law.equation,
            "params": law.as_dict(),
            "reaching_time": times[law.name],
            "time_to_level": law.time_to(s0, level),
            "bound": law.reaching_time_bound(s0),
            "bound_formula": law.bound_formula,
        }
    m = metrics["laws"]
    q, d, i = "quick-power", "double-power", "improved"

    rows = ["| law | exact reaching time [s] | time to \\|s\\| = "
            f"{level:g} [s] | bound [s] |", "|---|---:|---:|---:|"]
    for name, v in m.items():
        rows.append(f"| {name} | {v['reaching_time']:.6g} | {v['time_to_level']:.6g} | "
                    f"{v['bound']:.6g} ({v['bound_formula']}) |")

    readings = {"reaching_time": "exact reaching time",
                "time_to_level": f"time to the {100 * band:g} % band"}
    sentences = []
    for key, what in readings.items():
        parts = [_compare("double power", m[d][key], "quick power", m[q][key]),
                 _compare("the improved law", m[i][key], "double power", m[d][key]),
                 _compare("the improved law", m[i][key], "quick power", m[q][key])]
        claim_1 = _claim_slightly_faster(_gain(m[d][key], m[q][key]))
        claim_2 = _claim_significantly_faster(
            _gain(m[i][key], min(m[d][key], m[q][key])))
        sentences.append(f"On the {what}, {'; '.join(parts)}. So the first claim {claim_1}, "
                         f"and the second {claim_2}.")
    alpha_term = 1.0 / (m[d]["params"]["k1"] * (m[d]["params"]["alpha"] - 1.0))
    if s0 > 1.0:
        alpha_note = (f"the double-power bound is dominated by its alpha-stage term "
                      f"1/(k1 (alpha-1)) = {alpha_term:.3g} s, large because alpha = "
                      f"{m[d]['params']['alpha']:g} is close to 1")
    else:
        alpha_note = (f"for |s(0)| <= 1 the double-power bound still carries its alpha-stage "
                      f"term {alpha_term:.3g} s although that stage never occurs (for the "
                      f"improved law Eq 44 drops it, paper-notes R3)")
    paragraph = (
        f"The paper claims (Sec IV-A) that double power reaches slightly faster than quick "
        f"power and that the improved law reaches significantly faster than double power "
        f"(and so than both). For s(0) = {s0:g} we read 'reaching' two ways: exactly s = 0, "
        f"and |s| <= {level:g} ({100 * band:g} % of s(0)). {' '.join(sentences)} "
        f"The bounds of the two laws without a closed-form reaching time are above their "
        f"exact times (double power {_seconds(m[d]['bound'])} against "
        f"{_seconds(m[d]['reaching_time'])}, improved {_seconds(m[i]['bound'])} against "
        f"{_seconds(m[i]['reaching_time'])}); {alpha_note}.")

    report = "\n".join([
        "## Fig 4: reaching of s (Eq 34, 35, 36)",
        "",
        "![Fig 4](fig4_reaching.png)",
        "",
        f"Paper parameters alpha = 1.02, beta = 0.9, k1 = 1.5, k2 = 1.2, c'1 = 1.2, "
        f"c'2 = 1.4; s(0) = {s0:g}. Exact reaching times from the closed form "
        f"(quick power) or adaptive quadrature (relative error <= 1e-9).",
        "",
        *rows,
        "",
        paragraph,
    ])
    return ExperimentResult(name="fig4", figures={"fig4_reaching.png": fig},
                            metrics=metrics, report=report)


# --------------------------------------------------------------------------------------
# Fig 5: speed and attitude responses of the inner loop under Eq 34, 35, 36
# --------------------------------------------------------------------------------------

@register("fig5", "Fig 5: speed and attitude responses under the three laws (inner loop)",
          v_d=Option(1.0, Interval(-5.0, 5.0, low_open=False, high_open=False),
                     "target speed, m/s"),
          theta_d=Option(1.0, Interval(-math.pi, math.pi, high_open=False), "target heading, rad"),
          rate=Option(10_000.0, Interval(10.0, 100_000.0, low_open=False, high_open=False),
                      "controller rate, Hz"),
          duration=Option(10.0, Interval(0.0, 600.0, high_open=False), "run length, s"))
def fig5(*, v_d: float = 1.0, theta_d: float = 1.0, rate: float = 10_000.0,
         duration: float = 10.0) -> ExperimentResult:
    """Fig 5: from rest to ``v_d``, ``theta_d`` with the inner loop alone.

    Returns
    -------
    ExperimentResult
        ``fig5_attitude.png``; per law: settling times of ``v`` and ``theta`` (2 % band),
        reaching times of ``s3``, ``s4`` (1 % of ``|s(0)|``) in the run and from the law's
        exact solution, peak voltage.
    """
    from .controller import Setpoint
    from .plots import plot_responses
    from .simulator import simulate

    laws = [QuickPowerLaw(), DoublePowerLaw(), ImprovedLaw()]
    target = Setpoint(v_d=v_d, theta_d=theta_d)
    runs = [(law.name, simulate(target, law=law, rate_hz=rate, duration=duration,
                                controller="continuous")) for law in laws]
    metrics: dict[str, Any] = {"v_d": v_d, "theta_d": theta_d, "rate_hz": rate,
                               "duration": duration, "laws": {}}
    for law, (name, r) in zip(laws, runs):
        mm = r.metrics
        metrics["laws"][name] = {
            "settling_time_v": mm["settling_time_v"],
            "settling_time_theta": mm["settling_time_theta"],
            "reaching_time_s3": mm["reaching_time_s3"],
            "reaching_time_s4": mm["reaching_time_s4"],
            "law_time_s3": law.time_to(r.s3[0], 0.01 * abs(r.s3[0])),
            "law_time_s4": law.time_to(r.s4[0], 0.01 * abs(r.s4[0])),
            "s3_0": float(r.s3[0]), "s4_0": float(r.s4[0]),
            "peak_voltage": mm["peak_voltage"],
        }
    fig = plot_responses(runs, title=f"Fig 5: from rest to v_d = {v_d:g} m/s, "
                                     f"theta_d = {theta_d:g} rad ({rate:g} Hz)")
    m = metrics["laws"]
    q, d, i = "quick-power", "double-power", "improved"

    def cell(x):
        return "never" if x is None else f"{x:.3f}"

    rows = ["| law | settling v [s] | settling theta [s] | s3 to 1 % [s] (law) | "
            "s4 to 1 % [s] (law) | peak voltage [V] |", "|---|---:|---:|---:|---:|---:|"]
    for name, v in m.items():
        rows.append(f"| {name} | {cell(v['settling_time_v'])} | {cell(v['settling_time_theta'])} | "
                    f"{cell(v['reaching_time_s3'])} ({v['law_time_s3']:.3f}) | "
                    f"{cell(v['reaching_time_s4'])} ({v['law_time_s4']:.3f}) | "
                    f"{v['peak_voltage']:.1f} |")
    sentences = []
    for key, what in (("settling_time_v", "speed"), ("settling_time_theta", "attitude")):
        vals = {n: m[n][key] for n in (q, d, i)}
        if any(x is None for x in vals.values()):
            sentences.append(f"The {what} does not settle within {duration:g} s for every law.")
            continue
        best = min(vals[q], vals[d])
        rel = _gain(vals[i], best)
        verdict = ("much faster (at least 20 % less time)" if rel >= SIGNIFICANT else
                   "faster" if rel > 0 else "not faster")
        sentences.append(
            f"The {what} settles (2 % band) in {vals[q]:.3f} s with quick power, "
            f"{vals[d]:.3f} s with double power and {vals[i]:.3f} s with the improved law, "
            f"which is {verdict} than the better of the other two ({100 * rel:+.1f} %).")
    gaps = [abs(v[f"reaching_time_{k}"] - v[f"law_time_{k}"]) / v[f"law_time_{k}"]
            for v in m.values() for k in ("s3", "s4")
            if v[f"reaching_time_{k}"] is not None and v[f"law_time_{k}"] > 0]
    follow = (f"each run's time to 1 % of |s(0)| is within {100 * max(gaps):.1f} % of the "
              f"law's exact time (in brackets); the gap is the sampled-data error of "
              f"evaluating Eq 49-50 once per sample at {rate:g} Hz" if gaps else
              "no run has a reaching phase to compare")
    paragraph = (
        "The paper claims (Sec IV-B) that the improved law gives a much faster attitude "
        "response than double power or quick power. " + " ".join(sentences)
        + f" The sliding variables follow their reaching laws: {follow}.")
    report = "\n".join([
        "## Fig 5: speed and attitude responses (Eq 45-50)",
        "", "![Fig 5](fig5_attitude.png)", "",
        f"Inner loop alone, from rest at theta = 0 to v_d = {v_d:g} m/s and theta_d = "
        f"{theta_d:g} rad; paper vehicle, our motor constants and gains (docs/paper-notes.md); "
        f"continuous-time controller sampled at {rate:g} Hz.", "",
        *rows, "", paragraph])
    return ExperimentResult(name="fig5", figures={"fig5_attitude.png": fig}, metrics=metrics,
                            report=report)


# --------------------------------------------------------------------------------------
# Fig 6: tracking of the paper's three references with the improved law
# --------------------------------------------------------------------------------------

#: Final position error below which we call a reference "tracked", m.
TRACKED = 2e-2


@register("fig6", "Fig 6: tracking of the line, sine and function references",
          rate=Option(1000.0, Interval(10.0, 100_000.0, low_open=False, high_open=False),
                      "controller rate, Hz"),
          duration=Option(20.0, Interval(0.0, 600.0, high_open=False), "run length, s"))
def fig6(*, rate: float = 1000.0, duration: float = 20.0) -> ExperimentResult:
    """Fig 6: Eq 53-55 tracked with the improved law, with and without feedforward.

    Returns
    -------
    ExperimentResult
        ``fig6_tracking.png``; per reference and feedforward setting: position error
        (RMS, max, final, max over the second half), heading error RMS, peak voltage,
        chattering index.
    """
    from .plots import plot_paths
    from .simulator import simulate
    from .trajectories import TRAJECTORIES, make_trajectory

    names = ("line", "sine", "function")
    keys = ("position_error_rms", "position_error_max", "position_error_final",
            "position_error_late_max", "heading_error_rms", "peak_voltage",
            "chattering_left", "chattering_right")
    runs, metrics = [], {"rate_hz": rate, "duration": duration, "law": "improved",
                         "x0": [0.0, 0.0, 0.0], "references": {}}
    for name in names:
        ref = make_trajectory(name)
        with_ff = simulate(ref, rate_hz=rate, duration=duration, controller="continuous")
        without = simulate(ref, rate_hz=rate, duration=duration, feedforward=False,
                           controller="continuous")
        runs.append((TRAJECTORIES[name][2], with_ff, without))
        metrics["references"][name] = {
            "feedforward": {k: with_ff.metrics[k] for k in keys},
            "no_feedforward": {k: without.metrics[k] for k in keys},
        }
    fig = plot_paths(runs, title=f"Fig 6: improved law, {rate:g} Hz, from rest at the origin")
    m = metrics["references"]
    rows = ["| reference | feedforward | RMS error [m] | final error [m] | late max error [m] | "
            "peak voltage [V] |", "|---|---|---:|---:|---:|---:|"]
    for name in names:
        for key, label in (("feedforward", "exact"), ("no_feedforward", "none")):
            v = m[name][key]
            rows.append(f"| {name} | {label} | {v['position_error_rms']:.3g} | "
                        f"{v['position_error_final']:.3g} | {v['position_error_late_max']:.3g} | "
                        f"{v['peak_voltage']:.1f} |")
    tracked = [n for n in names if m[n]["feedforward"]["position_error_final"] < TRACKED]
    better = [n for n in names if m[n]["feedforward"]["position_error_late_max"]
              < m[n]["no_feedforward"]["position_error_late_max"]]
    paragraph = (
        "The paper claims (Sec IV-C) that the double closed loop tracks the different given "
        "trajectories effectively. With exact feedforward, "
        + (f"all three end within {TRACKED:g} m of the reference"
           if len(tracked) == len(names) else
           f"{', '.join(tracked) or 'none'} of the three end within {TRACKED:g} m")
        + f" after {duration:g} s (final errors "
        + ", ".join(f"{n} {m[n]['feedforward']['position_error_final']:.2g} m" for n in names)
        + "). Without it (the derivatives of v_d and theta_d taken as 0, the naive reading of "
        "the paper), the late error is "
        + ", ".join(f"{n} {m[n]['no_feedforward']['position_error_late_max']:.2g} m" for n in names)
        + f"; feedforward lowers it on {len(better)} of {len(names)} references. What "
        "remains with feedforward on the curved references comes from evaluating the "
        f"continuous-time law Eq 49-50 once per sample at {rate:g} Hz (the motors' "
        "electrical time constant is 1 ms).")
    report = "\n".join([
        "## Fig 6: trajectory tracking (Eq 53-55)",
        "", "![Fig 6](fig6_tracking.png)", "",
        f"Improved law (paper parameters), our gains, the paper's continuous-time controller "
        f"(Eq 49-50) evaluated at {rate:g} Hz, {duration:g} s, from rest at the pose (0, 0, 0), "
        "24 V limit. The discrete-time design is compared in the sampling study.", "", *rows,
        "", paragraph])
    return ExperimentResult(name="fig6", figures={"fig6_tracking.png": fig}, metrics=metrics,
                            report=report)


# --------------------------------------------------------------------------------------
# Sampling study: continuous emulation against the discrete-time design
# --------------------------------------------------------------------------------------

SAMPLING_RATES = (100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10_000.0)


@register("sampling", "Sampling study: late error and chattering against the controller rate",
          duration=Option(20.0, Interval(10.0, 600.0, low_open=False, high_open=False),
                          "run length, s (late error over its second half)"))
def sampling(*, duration: float = 20.0) -> ExperimentResult:
    """Sine (Eq 54) tracked at 100 Hz - 10 kHz by both controller designs and three laws.

    Returns
    -------
    ExperimentResult
        ``sampling.png`` (log-log); per mode, law and rate: late error (max position
        error over the second half, m), chattering index (V/s, mean of both wheels),
        peak voltage (V) and time in saturation (s).
    """
    from .plots import plot_sampling
    from .simulator import simulate
    from .trajectories import make_trajectory

    ref = make_trajectory("sine")
    laws = [QuickPowerLaw(), DoublePowerLaw(), ImprovedLaw()]
    table: dict[str, Any] = {}
    finals: dict[float, float] = {}
    for mode in ("continuous", "discrete"):
        table[mode] = {}
        for law in laws:
            rows = []
            for rate in SAMPLING_RATES:
                mm = simulate(ref, law=law, rate_hz=rate, duration=duration,
                              controller=mode).metrics
                if mode == "discrete" and law.name == "improved":
                    finals[rate] = mm["position_error_final"]
                rows.append({"rate_hz": rate, "late_error": mm["position_error_late_max"],
                             "chattering": 0.5 * (mm["chattering_left"] + mm["chattering_right"]),
                             "peak_voltage": mm["peak_voltage"],
                             "saturation_time": mm["saturation_time_left"]
                             + mm["saturation_time_right"]})
            table[mode][law.name] = rows
    fig = plot_sampling(table, title=f"Sine (Eq 54), {duration:g} s from rest at the origin")
    metrics = {"reference": "sine", "duration": duration, "rates_hz": list(SAMPLING_RATES),
               "modes": table}

    def at(mode, law, rate):
        return next(r for r in table[mode][law] if r["rate_hz"] == rate)

    header = "| mode | law | " + " | ".join(f"{r:g} Hz" for r in SAMPLING_RATES) + " |"
    rule = "|---|---|" + "---:|" * len(SAMPLING_RATES)
    late_rows, chat_rows = [header, rule], [header, rule]
    for mode in table:
        for law in table[mode]:
            late_rows.append(f"| {mode} | {law} | " + " | ".join(
                f"{r['late_error']:.2e}" for r in table[mode][law]) + " |")
            chat_rows.append(f"| {mode} | {law} | " + " | ".join(
                f"{r['chattering']:.2f}" for r in table[mode][law]) + " |")
    imp_d1k, imp_d100 = at("discrete", "improved", 1000.0), at("discrete", "improved", 100.0)
    imp_c1k, imp_c100 = at("continuous", "improved", 1000.0), at("continuous", "improved", 100.0)
    peak = max(r["peak_voltage"] for m in table.values() for rows in m.values() for r in rows)
    ratio_10k = (at("continuous", "improved", 10_000.0)["late_error"]
                 / at("discrete", "improved", 10_000.0)["late_error"])
    disc = [r["late_error"] for r in table["discrete"]["improved"]]
    plateau = next(rate for rate, e in zip(SAMPLING_RATES, disc)
                   if all(abs(x - e) <= 0.1 * e for x in disc[SAMPLING_RATES.index(rate):]))
    imp_d1k_final = finals[1000.0]
    sat = {mode: sum(r["saturation_time"] for rows in table[mode].values() for r in rows)
           for mode in table}

    def verdict(value, target):
        if duration != 20.0:  # the targets are defined on 20 s runs
            return f"{value:.3g} m"
        return f"{value:.3g} m ({'meets' if value <= target else 'misses'} the target {target:g} m)"

    paragraph = (
        "Evaluating the paper's continuous-time law once per sample ('continuous') degrades "
        "as the rate drops, because the motors' electrical time constant (1 ms) is as short "
        "as the sample period. The discrete-time design uses the exact zero-order-hold model "
        "and makes the sliding variables follow s(k+1) = s(k) + T R(s(k)). With the improved "
        f"law its late error is {verdict(imp_d1k['late_error'], 2e-4)} at 1 kHz and "
        f"{verdict(imp_d100['late_error'], 1.5e-3)} at 100 Hz, against "
        f"{imp_c1k['late_error']:.3g} m and {imp_c100['late_error']:.3g} m for the continuous "
        f"law at the same rates. The largest voltage in the study is {peak:.1f} V (limit "
        f"24 V); time in saturation summed over all runs: {sat['discrete']:.3g} s (discrete), "
        f"{sat['continuous']:.3g} s (continuous). Even at 10 kHz the continuous law's late "
        f"error is {ratio_10k:.3g} times the discrete design's, which is why discrete is the "
        f"default (below about 20 Hz neither design fits the 24 V limit; docs/discrete.md)."
        + (f" From {plateau:g} Hz up the discrete late error no longer falls: what remains "
           f"in the window is the decaying transient of the start from rest (final error at "
           f"{duration:g} s: {imp_d1k_final:.2g} m at 1 kHz)."
           if plateau < SAMPLING_RATES[-1] else ""))
    report = "\n".join([
        "## Sampling study (digital implementation)", "", "![Sampling](sampling.png)", "",
        f"Sine (Eq 54), {duration:g} s from rest at the origin, paper law parameters, our "
        "gains, 24 V limit. Late error: max position error over the second half [m].", "",
        *late_rows, "", "Chattering index (total variation of the voltage per second, mean of "
        "the two wheels) [V/s]:", "", *chat_rows, "", paragraph])
    return ExperimentResult(name="sampling", figures={"sampling.png": fig}, metrics=metrics,
                            report=report)


# --------------------------------------------------------------------------------------
# Robustness: Monte Carlo over uncertain vehicles
# --------------------------------------------------------------------------------------

@register("robustness", "Robustness: 1,000 uncertain vehicles under each law and design",
          runs=Option(1000.0, Interval(10.0, 1e6, low_open=False, high_open=False),
                      "vehicles per configuration"),
          uncertainty=Option(0.2, Interval(0.0, 0.9, low_open=False, high_open=False),
                             "relative parameter error (uniform half-width)"),
          load=Option(0.1, Interval(0.0, 10.0, low_open=False, high_open=False),
                      "constant load torque per wheel, N m"),
          seed=Option(0.0, Interval(0.0, 2 ** 31, low_open=False), "random seed"))
def robustness(*, runs: float = 1000.0, uncertainty: float = 0.2, load: float = 0.1,
               seed: float = 0.0) -> ExperimentResult:
    """The sine (Eq 54) at 1 kHz, 20 s, for the three laws and both controller designs,
    on vehicles with uniform parameter errors and a constant load torque.

    Returns
    -------
    ExperimentResult
        ``robustness.png``; per design and law: failures and the median and 95th
        percentile of late error, reaching times of s3 and s4, chattering, peak voltage.
    """
    from .montecarlo import Disturbance, Uncertainty, run_montecarlo
    from .plots import plot_robustness
    from .trajectories import make_trajectory

    ref = make_trajectory("sine")
    keys = ("position_error_late_max", "reaching_time_s3", "reaching_time_s4",
            "chattering_left", "peak_voltage")
    metrics: dict[str, Any] = {"reference": "sine", "rate_hz": 1000.0, "duration": 20.0,
                               "runs": int(runs), "uncertainty": uncertainty,
                               "load_torque": load, "seed": int(seed), "results": {}}
    late_by: dict[str, Any] = {}
    for mode in ("discrete", "continuous"):
        metrics["results"][mode] = {}
        for law in (QuickPowerLaw(), DoublePowerLaw(), ImprovedLaw()):
            res = run_montecarlo(ref, runs=int(runs), seed=int(seed), law=law,
                                 uncertainty=Uncertainty(uncertainty),
                                 disturbance=Disturbance("constant", load),
                                 controller=mode, duration=20.0)
            summ = res.summary()
            metrics["results"][mode][law.name] = {
                "failures": summ["failures"],
                **{k: {q: summ["metrics"][k].get(q) for q in ("q50", "q95", "count")}
                   for k in keys}}
            from .metrics import METRIC_NAMES
            late_by[f"{mode}, {law.name}"] = res.metrics[
                ~res.failed, METRIC_NAMES.index("position_error_late_max")]
    fig = plot_robustness(late_by, title=f"Sine, {int(runs)} vehicles, +-{100 * uncertainty:g} % "
                                         f"parameters, {load:g} N m load")
    # the same vehicles without uncertainty or load: the nominal reference point
    nominal, nominal_reach = {}, {}
    for mode in ("discrete", "continuous"):
        m = run_montecarlo(ref, runs=1, controller=mode, duration=20.0).summary()
        nominal[mode] = m["metrics"]["position_error_late_max"]["q50"]
        nominal_reach[mode] = m["metrics"]["reaching_time_s3"].get("q50")
    metrics["nominal_late_error"] = nominal
    metrics["nominal_reaching_time_s3"] = nominal_reach

    def cell(d, k, q):
        v = d[k][q]
        return "n/a" if v is None else f"{v:.3g}"

    rows = ["| design | law | failures | late error [m] | s3 reaching [s] | s4 reaching [s] | "
            "chattering (left) [V/s] | peak voltage [V] |",
            "|---|---|---:|---:|---:|---:|---:|---:|"]

    def both(d, k):
        return f"{cell(d, k, 'q50')} / {cell(d, k, 'q95')}"

    for mode, laws in metrics["results"].items():
        for name, d in laws.items():
            rows.append(f"| {mode} | {name} | {d['failures']} | "
                        f"{both(d, 'position_error_late_max')} | {both(d, 'reaching_time_s3')} | "
                        f"{both(d, 'reaching_time_s4')} | {both(d, 'chattering_left')} | "
                        f"{both(d, 'peak_voltage')} |")
    res_d = metrics["results"]["discrete"]
    med = {name: d["position_error_late_max"]["q50"] for name, d in res_d.items()}
    best = min(med, key=lambda k: med[k] if med[k] is not None else math.inf)
    # the two causes apart (improved law, discrete design)
    apart = {}
    for label, unc, dist in (("load only", Uncertainty(0.0), Disturbance("constant", load)),
                             ("uncertainty only", Uncertainty(uncertainty), Disturbance())):
        summ = run_montecarlo(ref, runs=int(runs), seed=int(seed), law=ImprovedLaw(),
                              uncertainty=unc, disturbance=dist, duration=20.0).summary()
        apart[label] = summ["metrics"]["position_error_late_max"].get("q50")
    metrics["causes_apart_late_error_median"] = apart
    # a constant load T on both wheels adds 2 k_R T / (k_T S_v) to d2v/dt2 (Eq 31): on the
    # surface the reaching law must supply it, which it does only at a large |s3|
    from scipy.optimize import brentq

    from .vehicle import VehicleParams

    p = VehicleParams()
    push = 2.0 * p.k_R * load / (p.k_T * p.S_v)
    s_eq = (brentq(lambda x: abs(ImprovedLaw().rate(x)) - push, 0.0, 1e6) if push > 0 else 0.0)
    metrics["load_equivalent_jerk"] = push
    metrics["s3_to_balance_load"] = s_eq
    paragraph = (
        f"With +-{100 * uncertainty:g} % errors on every physical parameter and a "
        f"{load:g} N m load on each wheel, the median late error of the discrete design is "
        + ", ".join(f"{name} {v:.3g} m" for name, v in med.items() if v is not None)
        + f" (nominal vehicle: {nominal['discrete']:.3g} m); the best law here is {best}. "
        f"Taken apart (improved law): the load alone gives a median of "
        f"{apart['load only']:.3g} m, the parameter errors alone {apart['uncertainty only']:.3g} m; "
        f"either breaks tracking. The controller cancels the nominal model exactly (Eq 49-50 "
        f"and their discrete counterpart) and leaves everything else to the reaching law: a "
        f"{load:g} N m load adds {push:.3g} m/s^3 to d2v/dt2 (Eq 31), which the improved law "
        f"balances only at |s3| = {s_eq:.3g}, so the surface is never reached (median s3 "
        f"reaching time {res_d[best]['reaching_time_s3']['q50']:.3g} s against "
        f"{nominal_reach['discrete']:.3g} s nominal) and the voltages sit at the limit; a "
        "mismatched model leaves residuals of the same kind in the large k_R S dv/dt and "
        "back-EMF terms. The paper's claims concern the nominal model; the robustness it "
        "gives as the reason for sliding mode control is not delivered with its reaching-law "
        "gains (k1 = 1.5, k2 = 1.2).")
    report = "\n".join([
        "## Robustness (Monte Carlo)", "", "![Robustness](robustness.png)", "",
        f"Sine (Eq 54), 1 kHz, 20 s, from rest at the origin, {int(runs)} vehicles per row, "
        f"parameters uniform within +-{100 * uncertainty:g} % of nominal, constant load "
        f"torque {load:g} N m per wheel, seed {int(seed)}. Each cell: median / 95th "
        "percentile over the vehicles (reaching times over those that reach 1 % of the peak "
        "of |s|).", "", *rows, "", paragraph])
    return ExperimentResult(name="robustness", figures={"robustness.png": fig},
                            metrics=metrics, report=report)
