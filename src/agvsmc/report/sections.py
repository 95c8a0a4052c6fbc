"""Report sections: one renderer per experiment, from its :class:`StudyResult` to
Markdown and figures. The verdicts on the paper's claims are the experiment's
(``metrics["verdict"]``, decided by :mod:`agvsmc.studies.verdicts`); a section only puts
them, and the numbers they were decided on, into words."""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

from ..sim.results import LOST_TRACKING
from ..studies.base import StudyResult
from .tables import fmt, markdown_table, seconds

__all__ = [
    "SECTIONS",
    "Section",
    "SECTION_FIGURES",
    "comparison_section",
    "sweep_section",
    "tuning_section",
    "margins_section",
]


class Section:
    """A rendered section.

    Parameters
    ----------
    text : str
        Markdown, starting with a ``##`` heading.
    figures : mapping of str to Figure
        Figures by file name.
    """

    def __init__(self, text: str, figures: Mapping[str, Any]):
        self.text = text
        self.figures = dict(figures)


SECTIONS: dict[str, Callable[[StudyResult], Section]] = {}
#: The figure files each section renders (known before anything runs, so that the output
#: directory can be checked first).
SECTION_FIGURES: dict[str, tuple[str, ...]] = {}


def _section(name: str, *figures: str):
    def deco(fn):
        def render(result: StudyResult) -> Section:
            section = fn(result)
            if sorted(section.figures) != sorted(figures):  # pragma: no cover - a bug here
                raise RuntimeError(
                    f"section {name!r} rendered {sorted(section.figures)}, "
                    f"declared {sorted(figures)}"
                )
            return section

        render.__name__, render.__doc__ = fn.__name__, fn.__doc__
        SECTIONS[name] = render
        SECTION_FIGURES[name] = figures
        return fn

    return deco


#: How the laws of Fig 4 read in a sentence.
_LAW_WORDS = {
    "quick-power": "quick power",
    "double-power": "double power",
    "improved": "the improved law",
}


def _compare(c: Mapping[str, Any], a: float, b: float) -> str:
    """A comparison of :func:`~agvsmc.studies.verdicts.fig4_verdict` in words (``a``,
    ``b``: the two times)."""
    a_name, b_name, rel = _LAW_WORDS[c["law"]], _LAW_WORDS[c["against"]], c["gain"]
    if c["outcome"] != "not faster":
        return (
            f"{a_name} is {c['outcome']} than {b_name} ({seconds(a)} vs {seconds(b)}, "
            f"{100 * rel:.1f} % less)"
        )
    return (
        f"{a_name} is not faster than {b_name} ({seconds(a)} vs {seconds(b)}, "
        f"{100 * -rel:.1f} % more)"
    )


def _claim_slightly_faster(claim: Mapping[str, Any]) -> str:
    rel = claim["gain"]
    if claim["outcome"] == "does not hold":
        return "does not hold (double power is not faster)"
    if claim["outcome"] == "holds":
        return "holds"
    return f"holds in direction, but the margin ({100 * rel:.1f} %) is more than slight"


def _claim_significantly_faster(claim: Mapping[str, Any], significant: float) -> str:
    rel = claim["gain"]
    if claim["outcome"] == "does not hold":
        return "does not hold (the improved law is not the fastest)"
    if claim["outcome"] == "direction only":
        return (
            f"holds in direction only: the improved law is the fastest, but by "
            f"{100 * rel:.1f} %, short of the {100 * significant:g} % we call significant"
        )
    return f"holds (the improved law is {100 * rel:.1f} % faster than the better of the two)"


@_section("fig4", "fig4_reaching.png")
def fig4_section(res: StudyResult) -> Section:
    """Fig 4: reaching times, bounds and the verdict on the paper's two claims."""
    from .plots import plot_reaching

    metrics = res.metrics
    s0, band, level = metrics["s0"], metrics["band"], metrics["level"]
    m = metrics["laws"]
    d, i = "double-power", "improved"
    fig = plot_reaching(res.data["trajectories"], title=f"(a) sliding variable s(t), s(0) = {s0:g}")
    rows = markdown_table(
        ["law", "exact reaching time [s]", f"time to \\|s\\| = {level:g} [s]", "bound [s]"],
        [
            [
                name,
                f"{v['reaching_time']:.6g}",
                f"{v['time_to_level']:.6g}",
                f"{v['bound']:.6g} ({v['bound_formula']})",
            ]
            for name, v in m.items()
        ],
    )
    readings = {
        "reaching_time": "exact reaching time",
        "time_to_level": f"time to the {100 * band:g} % band",
    }
    verdict = metrics["verdict"]
    sentences = []
    for key, what in readings.items():
        read = verdict["readings"][key]
        parts = [_compare(c, m[c["law"]][key], m[c["against"]][key]) for c in read["comparisons"]]
        claim_1 = _claim_slightly_faster(read["claim_1"])
        claim_2 = _claim_significantly_faster(read["claim_2"], verdict["thresholds"]["significant"])
        sentences.append(
            f"On the {what}, {'; '.join(parts)}. So the first claim {claim_1}, "
            f"and the second {claim_2}."
        )
    dp = m[d]["params"]
    alpha_term = verdict["alpha_stage_bound"]
    if verdict["alpha_stage_reached"]:
        alpha_note = (
            f"the double-power bound is dominated by its alpha-stage term "
            f"1/(k1 (alpha-1)) = {alpha_term:.3g} s, large because alpha = "
            f"{dp['alpha']:g} is close to 1"
        )
    else:
        alpha_note = (
            f"for |s(0)| <= 1 the double-power bound still carries its alpha-stage "
            f"term {alpha_term:.3g} s although that stage never occurs (for the "
            f"improved law Eq 44 drops it, paper-notes R3)"
        )
    paragraph = (
        f"The paper claims (Sec IV-A) that double power reaches slightly faster than quick "
        f"power and that the improved law reaches significantly faster than double power "
        f"(and so than both). For s(0) = {s0:g} we read 'reaching' two ways: exactly s = 0, "
        f"and |s| <= {level:g} ({100 * band:g} % of s(0)). {' '.join(sentences)} "
        f"The bounds of the two laws without a closed-form reaching time are above their "
        f"exact times (double power {seconds(m[d]['bound'])} against "
        f"{seconds(m[d]['reaching_time'])}, improved {seconds(m[i]['bound'])} against "
        f"{seconds(m[i]['reaching_time'])}); {alpha_note}."
    )
    ip = m[i]["params"]
    text = "\n".join(
        [
            "## Fig 4: reaching of s (Eq 34, 35, 36)",
            "",
            "![Fig 4](fig4_reaching.png)",
            "",
            f"Paper parameters alpha = {ip['alpha']:g}, beta = {ip['beta']:g}, k1 = {ip['k1']:g}, "
            f"k2 = {ip['k2']:g}, c'1 = {ip['c1']:g}, c'2 = {ip['c2']:g}; s(0) = {s0:g}. Exact "
            f"reaching times from the closed form (quick power) or adaptive quadrature (relative "
            f"error <= 1e-9).",
            "",
            *rows,
            "",
            paragraph,
        ]
    )
    return Section(text, {"fig4_reaching.png": fig})


@_section("fig5", "fig5_attitude.png")
def fig5_section(res: StudyResult) -> Section:
    """Fig 5: settling and reaching times of the inner loop, and the verdict."""
    from .plots import plot_responses

    metrics = res.metrics
    v_d, theta_d, rate, duration = (
        metrics["v_d"],
        metrics["theta_d"],
        metrics["rate_hz"],
        metrics["duration"],
    )
    fig = plot_responses(
        res.data["runs"],
        title=f"Fig 5: from rest to v_d = {v_d:g} m/s, theta_d = {theta_d:g} rad ({rate:g} Hz)",
    )
    m = metrics["laws"]
    q, d, i = "quick-power", "double-power", "improved"

    def cell(x):
        return fmt(x, ".3f", "never")

    rows = markdown_table(
        [
            "law",
            "settling v [s]",
            "settling theta [s]",
            "s3 to 1 % [s] (law)",
            "s4 to 1 % [s] (law)",
            "peak voltage [V]",
        ],
        [
            [
                name,
                cell(v["settling_time_v"]),
                cell(v["settling_time_theta"]),
                f"{cell(v['reaching_time_s3'])} ({v['law_time_s3']:.3f})",
                f"{cell(v['reaching_time_s4'])} ({v['law_time_s4']:.3f})",
                f"{v['peak_voltage']:.1f}",
            ]
            for name, v in m.items()
        ],
    )
    verdict = metrics["verdict"]
    sentences = []
    for key, what in (("settling_time_v", "speed"), ("settling_time_theta", "attitude")):
        response = verdict["responses"][key]
        if not response["settles"]:
            sentences.append(f"The {what} does not settle within {duration:g} s for every law.")
            continue
        vals = {n: m[n][key] for n in (q, d, i)}
        rel = response["gain"]
        outcome = (
            f"much faster (at least {100 * verdict['significant']:g} % less time)"
            if response["outcome"] == "much faster"
            else response["outcome"]
        )
        sentences.append(
            f"The {what} settles (2 % band) in {vals[q]:.3f} s with quick power, "
            f"{vals[d]:.3f} s with double power and {vals[i]:.3f} s with the improved law, "
            f"which is {outcome} than the better of the other two ({100 * rel:+.1f} %)."
        )
    gap = verdict["reaching_gap_max"]
    follow = (
        f"each run's time to 1 % of |s(0)| is within {100 * gap:.1f} % of the "
        f"law's exact time (in brackets); the gap is the sampled-data error of "
        f"evaluating Eq 49-50 once per sample at {rate:g} Hz"
        if gap is not None
        else "no run has a reaching phase to compare"
    )
    paragraph = (
        "The paper claims (Sec IV-B) that the improved law gives a much faster attitude "
        "response than double power or quick power. "
        + " ".join(sentences)
        + f" The sliding variables follow their reaching laws: {follow}."
    )
    text = "\n".join(
        [
            "## Fig 5: speed and attitude responses (Eq 45-50)",
            "",
            "![Fig 5](fig5_attitude.png)",
            "",
            f"Inner loop alone, from rest at theta = 0 to v_d = {v_d:g} m/s and theta_d = "
            f"{theta_d:g} rad; paper vehicle, our motor constants and gains (docs/paper-notes.md); "
            f"continuous-time controller sampled at {rate:g} Hz.",
            "",
            *rows,
            "",
            paragraph,
        ]
    )
    return Section(text, {"fig5_attitude.png": fig})


@_section("fig6", "fig6_tracking.png")
def fig6_section(res: StudyResult) -> Section:
    """Fig 6: tracking errors with and without feedforward, and the verdict."""
    from .plots import plot_paths

    metrics = res.metrics
    rate, duration = metrics["rate_hz"], metrics["duration"]
    fig = plot_paths(
        res.data["runs"],
        title=f"Fig 6: controller {metrics['controller']} (Eq 49-50), improved "
        f"reaching law, {rate:g} Hz, from rest at the origin",
    )
    m = metrics["references"]
    names = list(m)
    rows = markdown_table(
        [
            "reference",
            "feedforward",
            "RMS error [m]",
            "final error [m]",
            "late max error [m]",
            "peak voltage [V]",
        ],
        [
            [
                name,
                label,
                f"{v['position_error_rms']:.3g}",
                f"{v['position_error_final']:.3g}",
                f"{v['position_error_late_max']:.3g}",
                f"{v['peak_voltage']:.1f}",
            ]
            for name in names
            for key, label in (("feedforward", "exact"), ("no_feedforward", "none"))
            for v in (m[name][key],)
        ],
        align="llrrrr",
    )
    verdict = metrics["verdict"]
    tracked, better, below = (
        verdict["tracked"],
        verdict["feedforward_lowers"],
        verdict["tracked_below"],
    )
    x0 = metrics["x0"]
    paragraph = (
        "The paper claims (Sec IV-C) that the double closed loop tracks the different given "
        "trajectories effectively. With exact feedforward, "
        + (
            f"all three end within {below:g} m of the reference"
            if verdict["all_tracked"]
            else f"{', '.join(tracked) or 'none'} of the three end within {below:g} m"
        )
        + f" after {duration:g} s (final errors "
        + ", ".join(f"{n} {m[n]['feedforward']['position_error_final']:.2g} m" for n in names)
        + "). Without it (the derivatives of v_d and theta_d taken as 0, the naive reading of "
        "the paper), the late error is "
        + ", ".join(f"{n} {m[n]['no_feedforward']['position_error_late_max']:.2g} m" for n in names)
        + f"; feedforward lowers it on {len(better)} of {len(names)} references. What "
        "remains with feedforward on the curved references comes from evaluating the "
        f"continuous-time law Eq 49-50 once per sample at {rate:g} Hz (the motors' "
        "electrical time constant is 1 ms)."
    )
    text = "\n".join(
        [
            "## Fig 6: trajectory tracking (Eq 53-55)",
            "",
            "![Fig 6](fig6_tracking.png)",
            "",
            f"Improved law (paper parameters), our gains, the paper's continuous-time controller "
            f"(Eq 49-50) evaluated at {rate:g} Hz, {duration:g} s, from rest at the pose "
            f"({x0[0]:g}, {x0[1]:g}, {x0[2]:g}), 24 V limit. The discrete-time design is compared "
            "in the sampling study.",
            "",
            *rows,
            "",
            paragraph,
        ]
    )
    return Section(text, {"fig6_tracking.png": fig})


@_section("sampling", "sampling.png")
def sampling_section(res: StudyResult) -> Section:
    """The sampling study: late error and chattering against the rate, the two designs
    compared on every reference, and the verdict."""
    from .plots import plot_sampling

    metrics = res.metrics
    duration = metrics["duration"]
    rates = metrics["rates_hz"]
    table = metrics["modes"]
    fig = plot_sampling(table, title=f"Sine (Eq 54), {duration:g} s from rest at the origin")

    def at(mode, law, rate):
        return next(r for r in table[mode][law] if r["rate_hz"] == rate)

    header = ["mode", "law"] + [f"{r:g} Hz" for r in rates]
    late_rows = markdown_table(
        header,
        [
            [mode, law] + [f"{r['late_error']:.2e}" for r in rows]
            for mode in table
            for law, rows in table[mode].items()
        ],
        align="ll" + "r" * len(rates),
    )
    chat_rows = markdown_table(
        header,
        [
            [mode, law] + [f"{r['chattering']:.2f}" for r in rows]
            for mode in table
            for law, rows in table[mode].items()
        ],
        align="ll" + "r" * len(rates),
    )
    found = metrics["verdict"]
    imp_d1k = at("discrete", "improved", 1000.0)
    imp_c1k, imp_c100 = at("continuous", "improved", 1000.0), at("continuous", "improved", 100.0)
    peak, ratio_10k = found["peak_voltage"], found["continuous_over_discrete_10k"]
    plateau = found["plateau_hz"]
    final_1k = imp_d1k["final_error"]
    sat = found["saturation_time"]

    def verdict(rate):
        v = found["targets"][rate]
        if v["meets"] is None:  # the targets are defined on 20 s runs
            return f"{v['value']:.3g} m"
        return (
            f"{v['value']:.3g} m ({'meets' if v['meets'] else 'misses'} the target "
            f"{v['target']:g} m)"
        )

    paragraph = (
        "Evaluating the paper's continuous-time law once per sample ('continuous') degrades "
        "as the rate drops, because the motors' electrical time constant (1 ms) is as short "
        "as the sample period. The discrete-time design uses the exact zero-order-hold model "
        "and makes the sliding variables follow s(k+1) = s(k) + T R(s(k)). With the improved "
        f"law its late error is {verdict('1000')} at 1 kHz and "
        f"{verdict('100')} at 100 Hz, against "
        f"{imp_c1k['late_error']:.3g} m and {imp_c100['late_error']:.3g} m for the continuous "
        f"law at the same rates. The largest voltage in the study is {peak:.1f} V (limit "
        f"24 V); time in saturation summed over all runs: {sat['discrete']:.3g} s (discrete), "
        f"{sat['continuous']:.3g} s (continuous). Even at 10 kHz the continuous law's late "
        f"error is {ratio_10k:.3g} times the discrete design's, which is why discrete is the "
        f"default (below about 20 Hz neither design fits the 24 V limit; docs/discrete.md)."
        + (
            f" From {plateau:g} Hz up the discrete late error no longer falls: what remains "
            f"in the window is the decaying transient of the start from rest (final error at "
            f"{duration:g} s: {final_1k:.2g} m at 1 kHz)."
            if plateau is not None
            else ""
        )
    )
    designs = metrics["designs"]
    origin = designs["from_origin"]
    d_rates = list(next(iter(origin.values()))["discrete"])
    design_rows = markdown_table(
        ["reference, start", "rate", "discrete late error [m]", "continuous late error [m]"],
        [
            [
                f"{name}, origin",
                f"{r} Hz",
                f"{origin[name]['discrete'][r]:.3g}",
                f"{origin[name]['continuous'][r]:.3g}",
            ]
            for name in origin
            for r in d_rates
        ]
        + [
            [
                "line, on the reference",
                f"{r} Hz",
                f"{designs['line_on_reference']['discrete'][r]:.3g}",
                f"{designs['line_on_reference']['continuous'][r]:.3g}",
            ]
            for r in d_rates
        ],
        align="llrr",
    )
    compared = found["designs"]
    line = {
        "origin": ("the origin", origin["line"]),
        "reference": ("the reference", designs["line_on_reference"]),
    }
    line_losses = []
    for loss in compared["line_losses"]:
        (start, d), r = line[loss["start"]], loss["rate_hz"]
        line_losses.append(
            f"at {r} Hz from {start} ({d['discrete'][r]:.2g} m discrete, "
            f"{d['continuous'][r]:.2g} m continuous)"
        )
    steady = designs["line_steady"]
    design_paragraph = (
        f"On the curved references the discrete design has the smaller late error in "
        f"{compared['discrete_better']} of {compared['curved_cases']} cases (rates "
        f"{', '.join(d_rates)} Hz). The line is "
        "different: its only error is the decaying transient of the start from rest, which "
        "the outer loop removes as e^-t whatever the design, so the late window measures how "
        "the start went, not how the path is tracked. "
        + (
            (
                "The continuous design's transient happens to be the smaller one "
                + " and ".join(line_losses)
                + ". "
            )
            if line_losses
            else ""
        )
        + f"Once the transient has decayed both designs track the line exactly: after "
        f"{metrics['steady_duration']:g} s at 1 kHz the error is "
        f"{steady['discrete']:.2g} m (discrete) and {steady['continuous']:.2g} m (continuous), "
        "rounding level."
    )
    text = "\n".join(
        [
            "## Sampling study (digital implementation)",
            "",
            "![Sampling](sampling.png)",
            "",
            f"Sine (Eq 54), {duration:g} s from rest at the origin, paper law parameters, our "
            "gains, 24 V limit. Late error: max position error over the second half [m].",
            "",
            *late_rows,
            "",
            "Chattering index (total variation of the voltage per second, mean of "
            "the two wheels) [V/s]:",
            "",
            *chat_rows,
            "",
            paragraph,
            "",
            "The two designs on every paper reference (improved law, late error over the second "
            f"half of {duration:g} s; 'on the reference': from rest at the path's start, facing "
            "along it):",
            "",
            *design_rows,
            "",
            design_paragraph,
        ]
    )
    return Section(text, {"sampling.png": fig})


def design_labels() -> dict[str, str]:
    """How the controllers read in the report: each registration's ``label``
    (``register_controller(..., label=...)``; its name by default)."""
    from ..control import CONTROLLERS

    return {name: spec.label for name, spec in CONTROLLERS.items()}


def _failures(n: int) -> str:
    return f"{n} failure" if n == 1 else f"{n} failures"


@_section("robustness", "robustness.png")
def robustness_section(res: StudyResult) -> Section:
    """The robustness Monte Carlo: the designs side by side, the robust discrete design
    at 100 Hz, under time-varying loads, larger errors and noise, and the verdict."""
    from .plots import plot_robustness

    m = res.metrics
    runs, uncertainty, load, seed = m["runs"], m["uncertainty"], m["load_torque"], m["seed"]
    designs, nominal = m["designs"], m["nominal"]
    label = design_labels()
    fig = plot_robustness(
        {label[k]: v for k, v in res.data["late_by"].items()},
        title=f"Sine, 1 kHz, {runs} vehicles, +-{100 * uncertainty:g} % "
        f"parameters, {load:g} N m load",
        reference=("nominal vehicle, plain discrete", nominal["discrete-nominal"]["late_error"]),
    )
    rows = markdown_table(
        [
            "design",
            "failures: lost / diverged",
            "late error [m] median / 95 % / max",
            "chattering [V/s] median",
            "peak voltage [V] median",
            "at the limit after 1 s [s] median / max",
            "nominal late error [m]",
            "nominal chattering [V/s]",
        ],
        [
            [
                label[k],
                f"{d['failures'] - d['diverged']} / {d['diverged']}",
                f"{fmt(d['late_error']['q50'])} / {fmt(d['late_error']['q95'])} / "
                f"{fmt(d['late_error']['max'])}",
                fmt(d["chattering"]["q50"]),
                fmt(d["peak_voltage"]["q50"]),
                f"{fmt(d['saturation_after_1s']['q50'])} / {fmt(d['saturation_after_1s']['max'])}",
                fmt(nominal[k]["late_error"]),
                fmt(nominal[k]["chattering"]),
            ]
            for k, d in designs.items()
        ],
        align="lrrrrrrr",
    )
    rob, plain = designs["discrete"], designs["discrete-nominal"]
    late = rob["late_error"]
    verdict = m["verdict"]
    t = verdict["targets"]
    r100 = m["rate_100"]["discrete"]

    def meets(key):
        return "meets" if t[key]["meets"] else "misses"

    target_text = (
        f"The robust discrete design's late error over {runs} vehicles is "
        f"{fmt(t['median']['value'])} m median ({meets('median')} the target "
        f"{t['median']['target']:g} m), {fmt(t['q95']['value'])} m at the 95th percentile "
        f"({meets('q95')} {t['q95']['target']:g} m) and {fmt(t['max']['value'])} m at most "
        f"({meets('max')} {t['max']['target']:g} m); the voltage is at the limit for "
        f"{fmt(rob['saturation_after_1s']['max'])} s at most after the first second. At "
        f"100 Hz the median is {fmt(t['median_100']['value'])} m "
        f"({meets('median_100')} {t['median_100']['target']:g} m; "
        f"plain discrete: {fmt(m['rate_100']['discrete-nominal']['late_error']['q50'])} m). "
        f"On the nominal vehicle it is {fmt(nominal['discrete']['late_error'])} m at 1 kHz "
        f"and {fmt(r100['nominal_late_error'])} m at 100 Hz, against "
        f"{fmt(nominal['discrete-nominal']['late_error'])} m and "
        f"{fmt(m['rate_100']['discrete-nominal']['nominal_late_error'])} m for the plain "
        f"design, with a chattering index of {fmt(nominal['discrete']['chattering'])} V/s "
        f"against {fmt(nominal['discrete-nominal']['chattering'])} V/s."
    )
    loads = m["loads"]
    load_text = (
        "Under time-varying loads the robust discrete design's median late error is "
        + ", ".join(
            f"{fmt(d['late_error']['q50'])} m ({d['kind']}, {d['amplitude']:g} N m"
            + (f" at {d['frequency']:g} Hz" if d["kind"] == "sine" else "")
            + f"; {_failures(d['failures'])})"
            for d in loads.values()
        )
        + "."
    )
    sw = m["uncertainty_sweep"]
    sweep_text = (
        f"With larger parameter errors ({sw['runs']} vehicles each, the same load): "
        + ", ".join(
            f"+-{100 * float(rel):g} %: median {fmt(d['late_error']['q50'])} m, max "
            f"{fmt(d['late_error']['max'])} m, {_failures(d['failures'])}"
            for rel, d in sw["results"].items()
        )
        + ". The largest error it holds (median <= 2e-4 m, none above 1e-2 m, no failure) is "
        + (
            f"+-{100 * sw['largest_held']:g} %"
            if sw["largest_held"] is not None
            else "below +-20 %"
        )
        + "."
    )
    noise = m["noise"]
    noise_rows = []
    for name, setting in noise["settings"].items():
        for row in setting["rows"]:
            value = row[setting["parameter"]]
            noise_rows.append(
                [
                    label[name],
                    f"{setting['parameter']} = " + (f"{value:g} rad/s" if value else "default"),
                    fmt(row["nominal"]["late_error"]),
                    fmt(row["nominal"]["chattering"]),
                    fmt(row["uncertain"]["late_error"]),
                    fmt(row["uncertain"]["chattering"]),
                ]
            )
    noise_rows.append(
        [
            label["discrete-nominal"],
            "-",
            fmt(noise["discrete-nominal"]["late_error"]),
            fmt(noise["discrete-nominal"]["chattering"]),
            "-",
            "-",
        ]
    )
    noise_table = markdown_table(
        [
            "design",
            "setting",
            "nominal: late error [m]",
            "nominal: chattering [V/s]",
            f"+-{100 * uncertainty:g} %, {load:g} N m: late error [m]",
            "chattering [V/s]",
        ],
        noise_rows,
        align="llrrrr",
    )
    lv = noise["levels"]
    noise_intro = (
        f"Noise ({noise['runs']} vehicles each, medians): {lv['voltage']:g} V on each "
        f"voltage, and on the measured state {lv['position']:g} m, {lv['heading']:g} rad, "
        f"{lv['speed']:g} m/s, {lv['acceleration']:g} m/s^2, {lv['yaw_rate']:g} rad/s, "
        f"{lv['yaw_acceleration']:g} rad/s^2."
    )
    robust_rows = [label[k] for k in verdict["keep_every_vehicle"]]
    apart = m["causes_apart_late_error_median"]
    push, s_eq = m["load_equivalent_jerk"], m["s3_to_balance_load"]
    sw_d, bl_d, eso_d = (
        designs["continuous-switching"],
        designs["continuous-boundary"],
        designs["continuous-eso"],
    )
    switching_text = (
        f"The switching gain sized from the uncertainty bound gives a median late error of "
        f"{fmt(sw_d['late_error']['q50'])} m with a chattering index of "
        f"{fmt(sw_d['chattering']['q50'])} V/s and {fmt(sw_d['saturation_after_1s']['q50'])} s at "
        f"the voltage limit (median); with the boundary layer "
        f"{fmt(bl_d['late_error']['q50'])} m and {fmt(bl_d['chattering']['q50'])} V/s; the "
        f"observer {fmt(eso_d['late_error']['q50'])} m and {fmt(eso_d['chattering']['q50'])} V/s."
    )
    back, calm = verdict["back_to_nominal"], verdict["no_chattering_cost"]
    unfiltered = noise["settings"]["discrete"]["rows"][0]["nominal"]["chattering"]
    noisy_plain = noise["discrete-nominal"]["chattering"]
    robust_text = (
        "The robust discrete design "
        + (
            "brings the uncertain vehicles back to the nominal accuracy"
            if back
            else "does not bring the uncertain vehicles back to the nominal accuracy"
        )
        + f" (median {fmt(late['q50'])} m against {fmt(nominal['discrete']['late_error'])} m "
        f"nominal), "
        + (
            "at no cost in chattering on the noise-free vehicle"
            if calm
            else "at a cost in chattering on the noise-free vehicle"
        )
        + f" ({fmt(nominal['discrete']['chattering'])} against "
        f"{fmt(nominal['discrete-nominal']['chattering'])} V/s). Its price is noise: with the "
        f"measurement noise above its unfiltered estimate passes the noise to the voltages "
        f"(chattering {fmt(unfiltered)} V/s against {fmt(noisy_plain)} V/s for the plain "
        f"design), and filtering the estimate trades that chattering for robustness (table "
        f"above)."
    )
    conclusion = (
        f"The plain designs {'lose' if verdict['plain_lost'] else 'mostly hold'} the path "
        f"(median late "
        f"error {fmt(plain['late_error']['q50'])} m discrete, "
        f"{fmt(designs['continuous']['late_error']['q50'])} m continuous): they "
        f"cancel the nominal model and leave the rest to the reaching law; the load alone "
        f"gives {fmt(apart['load only'])} m, the parameter errors alone "
        f"{fmt(apart['uncertainty only'])} m (a {load:g} N m load adds {push:.3g} m/s^3 to "
        f"d2v/dt2, which the improved law balances only at |s3| = {s_eq:.3g}). "
        + (
            "Of the designs, " + ", ".join(robust_rows) + " keep every vehicle on the path "
            f"(late error below {verdict['lost_tracking']:g} m). "
            if robust_rows
            else "No design keeps every vehicle on the path. "
        )
        + switching_text
        + " "
        + robust_text
    )
    text = "\n".join(
        [
            "## Robustness (Monte Carlo)",
            "",
            "![Robustness](robustness.png)",
            "",
            f"Sine (Eq 54), 1 kHz, 20 s, improved law, from rest at the origin, {runs} vehicles "
            f"per row, parameters uniform within +-{100 * uncertainty:g} % of nominal, constant "
            f"load torque {load:g} N m per wheel, seed {seed}. Failures: vehicles that lost the "
            f"path (late error above {LOST_TRACKING:g} m) or diverged. Chattering: total "
            "variation of the voltage per second, mean of the two wheels. Designs: "
            "docs/robust.md.",
            "",
            *rows,
            "",
            target_text,
            "",
            load_text,
            "",
            sweep_text,
            "",
            noise_intro,
            "",
            *noise_table,
            "",
            conclusion,
        ]
    )
    return Section(text, {"robustness.png": fig})


@_section("sensing", "sensing.png")
def sensing_section(res: StudyResult) -> Section:
    """Sensors and the state estimator: the nominal vehicle per sensor set, the realistic
    Monte Carlo, the sweeps over the fix rate and noise, and the verdict."""
    from .plots import plot_sensing

    m = res.metrics
    t = m["verdict"]["targets"]
    nominal, real = m["nominal"], m["realistic"]
    runs = m["runs"]
    fig = plot_sensing(
        m,
        title=f"Sine, 1 kHz, robust discrete design, "
        f"{m['fix_rate']['runs']} vehicles a point: r, l +-2 %, the "
        f"rest +-20 %, 0.1 N m load",
    )

    def meets(key):
        return "meets" if t[key]["meets"] else "misses"

    rows = markdown_table(
        [
            "sensors",
            "rate [Hz]",
            "late error [m] on / off",
            "late RMS [m] on / off",
            "chattering [V/s] on / off",
        ],
        [
            [
                r["sensors"],
                f"{r['rate_hz']:g}",
                " / ".join(fmt(r[k]["late_error"]) if k in r else "-" for k in ("on", "off")),
                " / ".join(fmt(r[k]["late_rms"]) if k in r else "-" for k in ("on", "off")),
                " / ".join(fmt(r[k]["chattering"]) if k in r else "-" for k in ("on", "off")),
            ]
            for r in nominal.values()
        ],
        align="lrrrr",
    )
    real_rows = markdown_table(
        [
            "case",
            "failures: lost / diverged",
            "late RMS [m] median",
            "late error [m] median / max",
            "chattering [V/s] median",
        ],
        [
            [
                label,
                f"{d['failures'] - d['diverged']} / {d['diverged']}",
                fmt(d["late_rms"]),
                f"{fmt(d['late_error'])} / {fmt(d['late_error_max'])}",
                fmt(d["chattering"]),
            ]
            for label, d in real.items()
        ],
        align="lrrrr",
    )
    enc1, enc100 = t["encoders_1000"]["value"], t["encoders_100"]["value"]
    fix1 = nominal["encoders + gyro + fixes @ 1000 Hz"]["on"]["late_error"]
    exact1 = nominal["exact state @ 1000 Hz"]["on"]["late_error"]
    on = real["estimator on"]
    ratio = t["fix_ratio"]["value"]
    verdict = (
        f"On the nominal vehicle, encoders alone: {fmt(enc1)} m at 1 kHz "
        f"({meets('encoders_1000')} {t['encoders_1000']['target']:g} m; exact state "
        f"{fmt(exact1)} m) and {fmt(enc100)} m at 100 Hz ({meets('encoders_100')} "
        f"{t['encoders_100']['target']:g} m). With the gyro and the pose fixes at their "
        f"defaults it is {fmt(fix1)} m at 1 kHz, {ratio:.3g} times encoders alone "
        f"({meets('fix_ratio')} the {t['fix_ratio']['target']:g} times asked)"
        + (
            ""
            if t["fix_ratio"]["meets"]
            else ": fixes of 10 mm noise cannot improve an odometry that is exact, and an "
            "estimator that must learn the odometry's scale from them (the realistic case "
            "below) lets part of their noise through (docs/estimation.md)"
        )
        + ". In the realistic "
        f"case ({runs} vehicles) the median late RMS error is {fmt(t['rms']['value'])} m "
        f"({meets('rms')} {t['rms']['target']:g} m, "
        f"half the fix noise), the median late max error {fmt(t['max']['value'])} m "
        f"({meets('max')} {t['max']['target']:g} "
        f"m) with {_failures(on['failures'])}; without the estimator (dead reckoning reset "
        f"by each fix, rates by differences) {fmt(real['estimator off']['late_rms'])} m and "
        f"{_failures(real['estimator off']['failures'])}."
    )
    text = "\n".join(
        [
            "## Sensing (sensors and the state estimator)",
            "",
            "![Sensing](sensing.png)",
            "",
            f"Sine (Eq 54), 20 s from rest at a known start pose, improved law, robust discrete "
            f"design. The controller is given the state estimator's estimate ('on') or dead "
            f"reckoning from the encoders, reset to each fix on arrival, with speeds and "
            f"accelerations by finite differences ('off'). Default sensors: "
            f"{m['default_sensors']} (pose: rate Hz : position m : heading degrees : latency s). "
            "Errors are the true vehicle's: late error = max position error over [10, 20] s, "
            "late RMS = RMS over [10, 20] s.",
            "",
            "Nominal vehicle:",
            "",
            *rows,
            "",
            f"Realistic case: {runs} vehicles, r and l within +-2 % (calibrated), the other "
            "parameters +-20 %, 0.1 N m load on each wheel, 1 kHz:",
            "",
            *real_rows,
            "",
            verdict,
        ]
    )
    return Section(text, {"sensing.png": fig})


@_section("compare", "compare.png")
def compare_section(res: StudyResult) -> Section:
    """The SMC against the baselines: one table, the figure and the verdict."""
    gains = res.metrics["switching_gains"]
    return comparison_section(
        res.data["comparison"],
        note=(
            "The switching gains of the switching designs (continuous-switching, "
            "continuous-boundary, smc-sign, smc-boundary) are sized per path by the recipe of "
            "docs/robust.md (K_speed, K_attitude): "
            + ", ".join(
                f"{path} {g['K_speed']:g}, {g['K_attitude']:g}" for path, g in gains.items()
            )
            + "."
        ),
    )


def comparison_section(comparison, *, note: str = "") -> Section:
    """A comparison (:class:`agvsmc.studies.compare.Comparison`) as a report section.

    Parameters
    ----------
    comparison : Comparison
        The rows, the controller of the verdict and the case.
    note : str
        A sentence to add to the description.

    Returns
    -------
    Section
    """
    rows = comparison.rows
    v = comparison.verdict()
    ref = v["reference"]
    fig = comparison.plot()
    table = markdown_table(
        [
            "path",
            "rate [Hz]",
            "case",
            "controller",
            "failures",
            "late error [m]",
            "late error q95 [m]",
            "moving error q95 [m]",
            "RMS error [m]",
            "chattering [V/s]",
            "energy [J]",
            "peak voltage [V]",
            "saturated [s]",
            "heading at goal max [deg]",
            "parked peak [V]",
            "step [us]",
        ],
        [
            [
                r.path,
                f"{r.rate_hz:g}",
                r.case + (", tuned" if r.tuning == "tuned" else ""),
                r.controller,
                f"{r.failures} / {r.runs}",
                fmt(r.late_error),
                fmt(r.late_error_q95),
                fmt(r.moving_error_q95),
                fmt(r.rms_error),
                fmt(r.chattering),
                fmt(r.energy),
                fmt(r.peak_voltage),
                fmt(r.saturation_time),
                fmt(math.degrees(r.goal_heading)),
                fmt(r.parked_peak_voltage),
                fmt(r.step_time_us),
            ]
            for r in rows
        ],
        align="lrllrrrrrrrrrrrr",
    )
    who = f"The SMC as built ({ref})" if ref == "discrete" else ref
    lines = [f"{who} ranks first in {v['wins']} of {v['cases']} cases ({v['ranking']})."]
    if v["beaten"]:
        n = len(v["beaten"])
        lines.append(f"It is beaten in {n} case{'s' if n > 1 else ''}:")
        lines += [
            f"- {b['case']}: {ref} {fmt(b['ours'][1])} m, {fmt(b['ours_energy'])} J"
            + (f" ({b['ours'][0]} failures)" if b["ours"][0] else "")
            + "; "
            + ", ".join(
                f"{o['controller']} {fmt(o['error'])} m, {fmt(o['energy'])} J"
                + (f" ({o['failures']} failures)" if o["failures"] else "")
                + f" ({o['reason']})"
                for o in b["by"]
            )
            for b in v["beaten"]
        ]
        lines.append(
            f"Where it is beaten, it chatters less than every controller that beats "
            f"it in {v['calmer_where_beaten']} of these {n} cases, uses less "
            f"electrical energy in {v['less_energy_where_beaten']} and has a lower "
            f"peak voltage in {v['lower_peak_where_beaten']}."
        )
    else:
        lines.append("No controller beats it in any case.")
    lines.append(
        "First-ranked cases per controller (ties on every criterion shared): "
        + ", ".join(f"{name} {count}" for name, count in v["firsts"].items())
        + "."
    )
    text = "\n".join(
        [
            "## Is sliding mode worth it? (the SMC against the baselines)",
            "",
            "![Comparison](compare.png)",
            "",
            "Every controller in the same harness: same vehicle, voltage limit, rate, metrics and "
            "batch engine, gains by one rule for every controller (docs/baselines.md). "
            + (
                "The cases marked tuned rerun every controller as tuned by `compare --tune` "
                "(the same optuna budget, objective and constraints for each, on training "
                "vehicles of another seed; these vehicles are held out). "
                if any(r.tuning == "tuned" for r in rows)
                else ""
            )
            + f"{comparison.case} The Monte Carlo values are medians but the 95th percentile. "
            "Late error = max position error over the second half of the run; on a route the "
            "moving error = max position error from 2 s to the stop, and the goal's heading and "
            "the voltage after arrival are shown; a vehicle fails "
            f"if it diverges or its late error exceeds {LOST_TRACKING:g} m. Step = median "
            "compute time of the control law (`kernel_step`, Python) along the path. " + note,
            "",
            *table,
            "",
            "Verdict:",
            "",
            *lines,
        ]
    )
    return Section(text, {"compare.png": fig})


def sweep_section(sweep, *, source: str = "") -> Section:
    """A sweep (:class:`agvsmc.studies.sweep.SweepResult`) as ``sweep.md``'s text and
    ``sweep.png``: the best cell, and every cell (the 30 best of a larger sweep).

    Parameters
    ----------
    sweep : SweepResult
    source : str
        The study file's name, for the text.

    Returns
    -------
    Section
    """
    from ..studies.studyfile import describe

    cells = sweep.cells.sort_values("objective", kind="stable")
    found = sweep.found
    best = sweep.best if found else None
    label = sweep.objective.label
    shown = cells.head(30)
    metric = sweep.objective.metric
    extra = [f"{metric}_q50"] if f"{metric}_q50" in cells else []
    table = markdown_table(
        ["cell", *sweep.axes, "failures", label, *(c.replace("_q50", " median") for c in extra)],
        [
            [
                str(int(r["cell"])),
                *(_cell(r[a]) for a in sweep.axes),
                f"{int(r['failures'])} / {int(r['runs'])}",
                fmt(r["objective"]),
                *(fmt(r[c]) for c in extra),
            ]
            for _, r in shown.iterrows()
        ],
        align="r" + "l" * len(sweep.axes) + "rr" + "r" * len(extra),
    )
    runs = int(cells["runs"].iloc[0])
    text = "\n".join(
        [
            "## Sweep" + (f": {source}" if source else ""),
            "",
            "![Sweep](sweep.png)",
            "",
            f"{len(cells)} cells of {runs} vehicles each ({len(cells) * runs} vehicle-runs), the "
            f"same vehicles in every cell (common random numbers). Ranked by {label} (lower is "
            f"better; a diverged vehicle counts as the worst value). A vehicle fails if it "
            f"diverges or its late error exceeds {LOST_TRACKING:g} m.",
            "",
            (
                f"Best cell: {int(best['cell'])} ({describe({a: _plain(best[a]) for a in sweep.axes})})"
                f", {label} = {fmt(best['objective'])}, {int(best['failures'])} of {runs} failed."
                if best is not None
                else f"No cell has a finite {label}: in every cell, vehicles diverged where the "
                f"statistic falls."
            ),
            "",
            (
                "Cells, best first:"
                if len(cells) <= 30
                else f"The 30 best of {len(cells)} cells (all in cells.parquet):"
            ),
            "",
            *table,
        ]
    )
    return Section(text, {"sweep.png": sweep.plot()})


def _plain(value):
    return value.item() if hasattr(value, "item") else value


def _cell(value) -> str:
    value = _plain(value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def tuning_section(tuning, *, source: str = "") -> Section:
    """A tuning (:class:`agvsmc.studies.tune.TuningResult`) as ``tuning.md``'s text and
    ``tuning.png``: the best parameters against the defaults, on the tuning vehicles and on
    the held-out ones, and whether the tuned configuration beats the defaults there.

    Parameters
    ----------
    tuning : TuningResult
    source : str
        The study file's name, for the text.

    Returns
    -------
    Section
    """

    from ..studies.tune import run_value

    label = tuning.objective.label
    base = tuning.best_config.as_dict()
    trials = tuning.trials
    defaults = {p.key: run_value(tuning.default_config, p.key) for p in tuning.space}
    params = markdown_table(
        ["parameter", "search space", "default", "tuned"],
        [
            [
                p.key,
                (
                    ", ".join(map(str, p.choices))
                    if p.choices is not None
                    else f"{p.low:g} to {p.high:g}" + (" (log)" if p.log else "")
                ),
                _cell(defaults[p.key]) if defaults[p.key] is not None else "n/a",
                _cell(defaults[p.key] if tuning.best_is_default else tuning.best_params[p.key]),
            ]
            for p in tuning.space
        ],
        align="llrr",
    )
    held = tuning.holdout
    heads = ["", f"{label}, tuning vehicles", f"{label}, held-out", "failures (held-out)"]
    heads += [f"{c.label} (max {c.max:g}), held-out" for c in tuning.constraints]
    rows = []
    for name, value in (("tuned", tuning.best_value), ("defaults", tuning.default_value)):
        ev = held[name]
        rows.append(
            [
                name,
                fmt(value),
                fmt(ev.value),
                f"{ev.failures} / {ev.runs}",
                *(fmt(v) for v in ev.constraints),
            ]
        )
    found = tuning.verdict()
    verdict = (
        "No trial beats the defaults on the tuning vehicles: the defaults are the result "
        f"(held out: {label} {fmt(held['defaults'].value)})."
        if tuning.best_is_default
        else f"The tuned configuration beats the defaults on the held-out vehicles: "
        f"{label} {fmt(held['tuned'].value)} against {fmt(held['defaults'].value)} "
        f"({found['ratio']:.3g} times lower)."
        if found["beats"]
        else f"The tuned configuration does not beat the defaults on the held-out "
        f"vehicles ({fmt(held['tuned'].value)} against "
        f"{fmt(held['defaults'].value)}"
        + ("" if found["feasible"] else ", and it violates a constraint there")
        + ")."
    )
    constraints = (
        "; ".join(
            f"{c.label} <= {c.max:g}"
            + (f" (penalty {c.penalty:g} per unit above)" if c.penalty > 0 else "")
            for c in tuning.constraints
        )
        or "none"
    )
    n_feasible = int(trials["feasible"].sum())
    text = "\n".join(
        [
            "## Tuning" + (f": {source}" if source else ""),
            "",
            "![Tuning](tuning.png)",
            "",
            f"{len(trials)} trials of optuna's TPE (seed {tuning.seed}), each a Monte Carlo of "
            f"the same {tuning.runs} vehicles; objective: {label} (lower is better; a diverged "
            f"vehicle counts as the worst); constraints: {constraints}. {n_feasible} trials "
            f"were feasible. The best and the defaults were rerun on {tuning.holdout_runs} new "
            f"vehicles (seed {tuning.holdout_seed}).",
            "",
            *params,
            "",
            *markdown_table(heads, rows, align="l" + "r" * (len(heads) - 1)),
            "",
            verdict,
            "",
            f"Case: {base['reference'].get('name', 'route')}, controller "
            f"{base['controller']}, {base['rate_hz']:g} Hz, vehicle "
            + ", ".join(f"{k} = {v:g}" for k, v in base["vehicle"].items())
            + ".",
        ]
    )
    return Section(text, {"tuning.png": tuning.plot()})


@_section("arrival", "arrival.png")
def arrival_section(res: StudyResult) -> Section:
    """Arrival, parking and holding by controller: the table, the figure and the verdict."""
    from .plots import plot_arrival

    m = res.metrics
    found = m["verdict"]
    t = found["targets"]
    fig = plot_arrival(
        res.data["series"],
        res.data["route"],
        title=f"The {m['route']} route at {m['rate_hz']:g} Hz, nominal vehicle, "
        f"held {m['hold']:g} s after the stop",
    )
    holding = found["holding_voltage"]

    def row(name, case, d):
        return [
            name,
            case,
            fmt(d["final_error"]["max"]),
            fmt(d["final_heading_deg"]["max"]),
            fmt(d["settling_time"]["max"]),
            fmt(d["parked_heading_deg"]["max"]),
            fmt(d["parked_peak_voltage"]["max"]),
            fmt(d["parked_saturation_time"]["max"]),
            fmt(d["parked_speed"]["max"]),
            fmt(d["moving_error"]["max"]),
        ]

    rows = []
    for name, d in m["controllers"].items():
        rows.append(row(name, "nominal", d["nominal"]))
        rows.append(row(name, f"{d['uncertain']['runs']} uncertain", d["uncertain"]))
    table = markdown_table(
        [
            "controller",
            "vehicles",
            "final error [m]",
            "heading at the goal [deg]",
            "settling [s]",
            "parked heading max [deg]",
            "peak voltage parked [V]",
            "at the limit parked [s]",
            "speed parked [m/s]",
            "moving error [m]",
        ],
        rows,
        align="llrrrrrrrr",
    )

    good, bad = found["within"], found["outside"]
    verdict = (
        f"Every controller parks within all targets: {', '.join(good)}."
        if not bad
        else f"Within all targets: {', '.join(good) or 'none'}; outside at least one: "
        f"{', '.join(bad)}."
    )
    text = "\n".join(
        [
            "## Arrival (start, stop, turn on the spot, reverse into a dock, hold)",
            "",
            "![Arrival](arrival.png)",
            "",
            f"The `{m['route']}` route (10 m, a corner, a 5 s stop at "
            f"{m['stop'][0]:.4g} s with a turn on the spot, then 3 m backwards into a dock; it "
            f"ends at {m['end_time']:.4g} s facing out of the dock), {m['rate_hz']:g} Hz, exact "
            f"state, held {m['hold']:g} s after it ends. The nominal vehicle, and "
            f"{m['runs']} vehicles with +-{100 * m['uncertainty']:g} % on every parameter and a "
            f"{m['load_torque']:g} N m load on each wheel. Maxima over the vehicles. Parked: the "
            "samples at which the route rests after moving (the stop and the goal, not the turn); "
            "heading errors against the path's heading there; settling: from the goal's stop to "
            "within 5 mm and 2 degrees for good; speed from 1 s after each stop.",
            "",
            *table,
            "",
            f"Targets: final error <= {t['final_error'] * 1e3:g} mm, heading at the goal <= "
            f"{t['final_heading_deg']:g} degrees and never more than "
            f"{t['parked_heading_deg']:g} off while parked, no time at the limit, speed <= "
            f"{t['parked_speed'] * 1e3:g} mm/s, peak voltage <= the load's holding voltage "
            f"(k_R T, at most {holding:.3g} V here) + {t['volts_above_holding']:g} V. {verdict}",
        ]
    )
    return Section(text, {"arrival.png": fig})


@_section("margins", "margins.png")
def _margins_experiment(res: StudyResult) -> Section:
    """The ``margins`` experiment: the table, the figure and the verdict."""
    m = res.metrics
    case = (
        f"The sine, {m['duration']:g} s, {m['runs']} vehicles with +-{100 * m['uncertainty']:g} "
        f"% on every parameter and a {m['load_torque']:g} N m load on each wheel (seed "
        f"{m['seed']}), exact state at each rate; the timing faults with the default sensors."
    )
    section = margins_section(m, case=case)
    classical = m.get("classical")
    if classical is None:
        extra = [
            "",
            "Classical cross-check: not computed (" + m.get("classical_skipped", "") + ").",
        ]
    else:
        cells = [
            [
                r["controller"] + (" (delay = 0)" if r["controller"] == "discrete" else ""),
                f"{r['rate_hz']:g}",
                fmt(r["speed"]),
                fmt(r["attitude"]),
                fmt(r["both"]),
                ">= 5" if r["lost"] is None else f"{fmt(r['held'])} - {fmt(r['lost'])}",
            ]
            for r in classical
        ]
        extra = [
            "",
            "### Classical cross-check (python-control)",
            "",
            "The nominal vehicle on the straight line, linearised (the delay margin of "
            "each channel's loop at a time from `control.stability_margins`, and of a delay "
            "common to both from the eigenvalues of the return ratio), against the delay at "
            "which the simulated loop stops holding. In samples:",
            "",
            *markdown_table(
                [
                    "controller",
                    "rate [Hz]",
                    "speed loop",
                    "attitude loop",
                    "both (a drive)",
                    "simulated",
                ],  # fmt: skip
                cells,
            ),
            "",
            "A phase margin turns into a delay margin as a pure phase lag `-w tau`; a delay "
            "inside the hold is that only well below Nyquist's frequency. The SMC's loop "
            "crosses over near it, so its classical margin is below the simulated one "
            "(docs/margins.md).",
        ]
    return Section(section.text + "\n".join(extra), section.figures)


def margins_section(metrics: Mapping[str, Any], *, case: str = "") -> Section:
    """A margins study (:func:`agvsmc.studies.margins.margins` or ``agvsmc margins``):
    the table of the largest value of each effect held, the figure and the verdict.

    Parameters
    ----------
    metrics : mapping
        ``rows``, ``axes``, ``tolerance``, ``verdict``.
    case : str
        A sentence describing the case.

    Returns
    -------
    Section
    """
    from ..studies.verdicts import margin_name
    from .plots import margin_groups, plot_margins

    rows, axes = metrics["rows"], metrics["axes"]
    groups = margin_groups(rows)
    by: dict[str, dict[str, Any]] = {}
    for r in rows:
        label = f"{r['axis']} at {r['rate_hz']:g} Hz"
        label += "" if r["sensors"] == "exact" else f", {r['sensors']}"
        by.setdefault(margin_name(r), {})[label] = r

    def cell(r) -> str:
        if r is None:
            return ""
        if r["held"] is None:
            return "lost"
        bound = "<= " if r.get("downward") else ">= "
        return (bound if r["lost"] is None else "") + fmt(r["held"])

    def unit(label: str) -> str:
        u = axes[label.split(" at ")[0]]["unit"]
        return f" [{u}]" if u else ""

    table = markdown_table(
        ["controller", *(g + unit(g) for g in groups)],
        [[name, *(cell(d.get(g)) for g in groups)] for name, d in by.items()],
    )
    verdict = metrics["verdict"]
    lines = []
    for label, g in verdict["groups"].items():
        if g["best"]:
            lost = (
                f" (lost at the case's value: {', '.join(g['not_held'])})" if g["not_held"] else ""
            )
            lines.append(f"- {label}: {', '.join(g['best'])} ({fmt(g['held'])}){lost}")
        else:
            lines.append(f"- {label}: none holds the case's own value")
    firsts = sorted(verdict["firsts"].items(), key=lambda kv: -kv[1])
    ranking = ", ".join(f"{name} {n}" for name, n in firsts)
    targets = [
        f"- the default SMC, {label}: holds {fmt(t['held'])} (target {fmt(t['target'])}): "
        + ("met" if t["met"] else "NOT met")
        for label, t in verdict["targets"].items()
    ]
    effects = "; ".join(f"{name}: {a['doc']}" for name, a in axes.items())
    fig = plot_margins(rows, axes, title="Margins: the largest value of each effect held")
    text = "\n".join(
        [
            "## Margins (how much of what the model leaves out each controller holds)",
            "",
            "![Margins](margins.png)",
            "",
            (case + " " if case else "")
            + "Each controller is designed by its rule for the case (`NAME (tuned)`: also "
            "tuned for it, compare's fair tuning); one effect then grows "
            "(the design unchanged) until a vehicle is lost (diverged or a late error above "
            f"{LOST_TRACKING:g} m), found by bisection to {100 * metrics['tolerance']:g} % "
            "with the seed fixed. `>=`: the largest value searched held; `lost`: lost at the "
            f"case's own value (for `slip`, the smallest friction coefficient held; `<=`: the smallest "
            f"searched held). Effects: {effects}.",
            "",
            *table,
            "",
            "Who holds the most of each (ties: within the tolerance):",
            "",
            *lines,
            "",
            f"First places: {ranking}.",
            *([""] + targets if targets else []),
            *_tuned_values(metrics.get("tunings")),
        ]
    )
    return Section(text, {"margins.png": fig})


def _tuned_values(tunings: Mapping[str, Any] | None) -> list[str]:
    """The tuned controllers' values (a margins study with ``tune``), a line each."""
    if not tunings:
        return []
    out = ["", "Tuned (compare's fair tuning; the rule where it kept it):", ""]
    for case, by_name in tunings.items():
        for name, t in by_name.items():
            if t.get("note"):
                out.append(f"- {name}, {case}: {t['note']}")
            else:
                values = ", ".join(f"{k} = {fmt(v)}" for k, v in t["params"].items())
                out.append(f"- {name}, {case}: {values}")
    return out
