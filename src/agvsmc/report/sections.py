"""Report sections: one renderer per experiment, from its :class:`StudyResult` to
Markdown and figures. The verdicts on the paper's claims are computed here, from the
numbers, with the thresholds stated below."""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

from ..laws.improved import ImprovedLaw
from ..studies.base import StudyResult
from .tables import fmt, markdown_table, seconds

__all__ = ["SECTIONS", "Section", "SLIGHT", "SIGNIFICANT", "TRACKED", "DIGITAL_TARGETS",
           "LOST_TRACKING"]

#: A relative time difference below SLIGHT is "slight"; one of SIGNIFICANT or more is
#: "significant" (docs/paper-notes.md, F2).
SLIGHT = 0.10
SIGNIFICANT = 0.20
#: Final position error below which a reference counts as "tracked", m.
TRACKED = 2e-2
#: Late error targets of the discrete design on the sine (20 s runs): rate -> m.
DIGITAL_TARGETS = {1000.0: 2e-4, 100.0: 1.5e-3}
#: Late error above which a vehicle has lost the path, m.
LOST_TRACKING = 0.1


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
                raise RuntimeError(f"section {name!r} rendered {sorted(section.figures)}, "
                                   f"declared {sorted(figures)}")
            return section

        render.__name__, render.__doc__ = fn.__name__, fn.__doc__
        SECTIONS[name] = render
        SECTION_FIGURES[name] = figures
        return fn
    return deco


def _gain(fast: float, slow: float) -> float:
    """Relative time saved by ``fast`` against ``slow`` (negative if slower; 0 if both 0)."""
    if slow == 0.0:
        return 0.0 if fast == 0.0 else -math.inf
    return (slow - fast) / slow


def _compare(a_name: str, a: float, b_name: str, b: float) -> str:
    rel = _gain(a, b)
    if rel > 0:
        size = ("slightly " if rel < SLIGHT else "significantly " if rel >= SIGNIFICANT else "")
        return (f"{a_name} is {size}faster than {b_name} ({seconds(a)} vs {seconds(b)}, "
                f"{100 * rel:.1f} % less)")
    return (f"{a_name} is not faster than {b_name} ({seconds(a)} vs {seconds(b)}, "
            f"{100 * -rel:.1f} % more)")


def _claim_slightly_faster(rel: float) -> str:
    if rel <= 0:
        return "does not hold (double power is not faster)"
    if rel < SLIGHT:
        return "holds"
    return f"holds in direction, but the margin ({100 * rel:.1f} %) is more than slight"


def _claim_significantly_faster(rel: float) -> str:
    if rel <= 0:
        return "does not hold (the improved law is not the fastest)"
    if rel < SIGNIFICANT:
        return (f"holds in direction only: the improved law is the fastest, but by "
                f"{100 * rel:.1f} %, short of the {100 * SIGNIFICANT:g} % we call significant")
    return f"holds (the improved law is {100 * rel:.1f} % faster than the better of the two)"


@_section("fig4", "fig4_reaching.png")
def fig4_section(res: StudyResult) -> Section:
    """Fig 4: reaching times, bounds and the verdict on the paper's two claims."""
    from .plots import plot_reaching

    metrics = res.metrics
    s0, band, level = metrics["s0"], metrics["band"], metrics["level"]
    m = metrics["laws"]
    q, d, i = "quick-power", "double-power", "improved"
    fig = plot_reaching(res.data["trajectories"],
                        title=f"(a) sliding variable s(t), s(0) = {s0:g}")
    rows = markdown_table(
        ["law", "exact reaching time [s]", f"time to \\|s\\| = {level:g} [s]", "bound [s]"],
        [[name, f"{v['reaching_time']:.6g}", f"{v['time_to_level']:.6g}",
          f"{v['bound']:.6g} ({v['bound_formula']})"] for name, v in m.items()])
    readings = {"reaching_time": "exact reaching time",
                "time_to_level": f"time to the {100 * band:g} % band"}
    sentences = []
    for key, what in readings.items():
        parts = [_compare("double power", m[d][key], "quick power", m[q][key]),
                 _compare("the improved law", m[i][key], "double power", m[d][key]),
                 _compare("the improved law", m[i][key], "quick power", m[q][key])]
        claim_1 = _claim_slightly_faster(_gain(m[d][key], m[q][key]))
        claim_2 = _claim_significantly_faster(_gain(m[i][key], min(m[d][key], m[q][key])))
        sentences.append(f"On the {what}, {'; '.join(parts)}. So the first claim {claim_1}, "
                         f"and the second {claim_2}.")
    dp = m[d]["params"]
    alpha_term = 1.0 / (dp["k1"] * (dp["alpha"] - 1.0))
    if s0 > 1.0:
        alpha_note = (f"the double-power bound is dominated by its alpha-stage term "
                      f"1/(k1 (alpha-1)) = {alpha_term:.3g} s, large because alpha = "
                      f"{dp['alpha']:g} is close to 1")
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
        f"exact times (double power {seconds(m[d]['bound'])} against "
        f"{seconds(m[d]['reaching_time'])}, improved {seconds(m[i]['bound'])} against "
        f"{seconds(m[i]['reaching_time'])}); {alpha_note}.")
    ip = m[i]["params"]
    text = "\n".join([
        "## Fig 4: reaching of s (Eq 34, 35, 36)", "", "![Fig 4](fig4_reaching.png)", "",
        f"Paper parameters alpha = {ip['alpha']:g}, beta = {ip['beta']:g}, k1 = {ip['k1']:g}, "
        f"k2 = {ip['k2']:g}, c'1 = {ip['c1']:g}, c'2 = {ip['c2']:g}; s(0) = {s0:g}. Exact "
        f"reaching times from the closed form (quick power) or adaptive quadrature (relative "
        f"error <= 1e-9).", "", *rows, "", paragraph])
    return Section(text, {"fig4_reaching.png": fig})


@_section("fig5", "fig5_attitude.png")
def fig5_section(res: StudyResult) -> Section:
    """Fig 5: settling and reaching times of the inner loop, and the verdict."""
    from .plots import plot_responses

    metrics = res.metrics
    v_d, theta_d, rate, duration = (metrics["v_d"], metrics["theta_d"], metrics["rate_hz"],
                                    metrics["duration"])
    fig = plot_responses(res.data["runs"], title=f"Fig 5: from rest to v_d = {v_d:g} m/s, "
                                                 f"theta_d = {theta_d:g} rad ({rate:g} Hz)")
    m = metrics["laws"]
    q, d, i = "quick-power", "double-power", "improved"

    def cell(x):
        return fmt(x, ".3f", "never")

    rows = markdown_table(
        ["law", "settling v [s]", "settling theta [s]", "s3 to 1 % [s] (law)",
         "s4 to 1 % [s] (law)", "peak voltage [V]"],
        [[name, cell(v["settling_time_v"]), cell(v["settling_time_theta"]),
          f"{cell(v['reaching_time_s3'])} ({v['law_time_s3']:.3f})",
          f"{cell(v['reaching_time_s4'])} ({v['law_time_s4']:.3f})",
          f"{v['peak_voltage']:.1f}"] for name, v in m.items()])
    sentences = []
    for key, what in (("settling_time_v", "speed"), ("settling_time_theta", "attitude")):
        vals = {n: m[n][key] for n in (q, d, i)}
        if any(x is None for x in vals.values()):
            sentences.append(f"The {what} does not settle within {duration:g} s for every law.")
            continue
        rel = _gain(vals[i], min(vals[q], vals[d]))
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
    text = "\n".join([
        "## Fig 5: speed and attitude responses (Eq 45-50)", "", "![Fig 5](fig5_attitude.png)",
        "", f"Inner loop alone, from rest at theta = 0 to v_d = {v_d:g} m/s and theta_d = "
        f"{theta_d:g} rad; paper vehicle, our motor constants and gains (docs/paper-notes.md); "
        f"continuous-time controller sampled at {rate:g} Hz.", "", *rows, "", paragraph])
    return Section(text, {"fig5_attitude.png": fig})


@_section("fig6", "fig6_tracking.png")
def fig6_section(res: StudyResult) -> Section:
    """Fig 6: tracking errors with and without feedforward, and the verdict."""
    from .plots import plot_paths

    metrics = res.metrics
    rate, duration = metrics["rate_hz"], metrics["duration"]
    fig = plot_paths(res.data["runs"],
                     title=f"Fig 6: improved law, {rate:g} Hz, from rest at the origin")
    m = metrics["references"]
    names = list(m)
    rows = markdown_table(
        ["reference", "feedforward", "RMS error [m]", "final error [m]", "late max error [m]",
         "peak voltage [V]"],
        [[name, label, f"{v['position_error_rms']:.3g}", f"{v['position_error_final']:.3g}",
          f"{v['position_error_late_max']:.3g}", f"{v['peak_voltage']:.1f}"]
         for name in names for key, label in (("feedforward", "exact"), ("no_feedforward", "none"))
         for v in (m[name][key],)], align="llrrrr")
    tracked = [n for n in names if m[n]["feedforward"]["position_error_final"] < TRACKED]
    better = [n for n in names if m[n]["feedforward"]["position_error_late_max"]
              < m[n]["no_feedforward"]["position_error_late_max"]]
    x0 = metrics["x0"]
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
    text = "\n".join([
        "## Fig 6: trajectory tracking (Eq 53-55)", "", "![Fig 6](fig6_tracking.png)", "",
        f"Improved law (paper parameters), our gains, the paper's continuous-time controller "
        f"(Eq 49-50) evaluated at {rate:g} Hz, {duration:g} s, from rest at the pose "
        f"({x0[0]:g}, {x0[1]:g}, {x0[2]:g}), 24 V limit. The discrete-time design is compared "
        "in the sampling study.", "", *rows, "", paragraph])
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
    late_rows = markdown_table(header, [[mode, law] + [f"{r['late_error']:.2e}" for r in rows]
                                        for mode in table for law, rows in table[mode].items()],
                               align="ll" + "r" * len(rates))
    chat_rows = markdown_table(header, [[mode, law] + [f"{r['chattering']:.2f}" for r in rows]
                                        for mode in table for law, rows in table[mode].items()],
                               align="ll" + "r" * len(rates))
    imp_d1k, imp_d100 = at("discrete", "improved", 1000.0), at("discrete", "improved", 100.0)
    imp_c1k, imp_c100 = at("continuous", "improved", 1000.0), at("continuous", "improved", 100.0)
    peak = max(r["peak_voltage"] for m in table.values() for rows in m.values() for r in rows)
    ratio_10k = (at("continuous", "improved", 10_000.0)["late_error"]
                 / at("discrete", "improved", 10_000.0)["late_error"])
    disc = [r["late_error"] for r in table["discrete"]["improved"]]
    plateau = next(rate for rate, e in zip(rates, disc)
                   if all(abs(x - e) <= 0.1 * e for x in disc[rates.index(rate):]))
    final_1k = imp_d1k["final_error"]
    sat = {mode: sum(r["saturation_time"] for rows in table[mode].values() for r in rows)
           for mode in table}

    def verdict(value, rate):
        target = DIGITAL_TARGETS[rate]
        if duration != 20.0:  # the targets are defined on 20 s runs
            return f"{value:.3g} m"
        return f"{value:.3g} m ({'meets' if value <= target else 'misses'} the target {target:g} m)"

    paragraph = (
        "Evaluating the paper's continuous-time law once per sample ('continuous') degrades "
        "as the rate drops, because the motors' electrical time constant (1 ms) is as short "
        "as the sample period. The discrete-time design uses the exact zero-order-hold model "
        "and makes the sliding variables follow s(k+1) = s(k) + T R(s(k)). With the improved "
        f"law its late error is {verdict(imp_d1k['late_error'], 1000.0)} at 1 kHz and "
        f"{verdict(imp_d100['late_error'], 100.0)} at 100 Hz, against "
        f"{imp_c1k['late_error']:.3g} m and {imp_c100['late_error']:.3g} m for the continuous "
        f"law at the same rates. The largest voltage in the study is {peak:.1f} V (limit "
        f"24 V); time in saturation summed over all runs: {sat['discrete']:.3g} s (discrete), "
        f"{sat['continuous']:.3g} s (continuous). Even at 10 kHz the continuous law's late "
        f"error is {ratio_10k:.3g} times the discrete design's, which is why discrete is the "
        f"default (below about 20 Hz neither design fits the 24 V limit; docs/discrete.md)."
        + (f" From {plateau:g} Hz up the discrete late error no longer falls: what remains "
           f"in the window is the decaying transient of the start from rest (final error at "
           f"{duration:g} s: {final_1k:.2g} m at 1 kHz)."
           if plateau < rates[-1] else ""))
    designs = metrics["designs"]
    origin = designs["from_origin"]
    d_rates = list(next(iter(origin.values()))["discrete"])
    design_rows = markdown_table(
        ["reference, start", "rate", "discrete late error [m]", "continuous late error [m]"],
        [[f"{name}, origin", f"{r} Hz", f"{origin[name]['discrete'][r]:.3g}",
          f"{origin[name]['continuous'][r]:.3g}"] for name in origin for r in d_rates]
        + [["line, on the reference", f"{r} Hz",
            f"{designs['line_on_reference']['discrete'][r]:.3g}",
            f"{designs['line_on_reference']['continuous'][r]:.3g}"] for r in d_rates],
        align="llrr")
    curved = [(n, r) for n in origin if n != "line" for r in d_rates]
    wins = [(n, r) for n, r in curved
            if origin[n]["discrete"][r] < origin[n]["continuous"][r]]
    line_losses = [f"at {r} Hz from {start} ({d['discrete'][r]:.2g} m discrete, "
                   f"{d['continuous'][r]:.2g} m continuous)"
                   for start, d in (("the origin", origin["line"]),
                                    ("the reference", designs["line_on_reference"]))
                   for r in d_rates if d["discrete"][r] >= d["continuous"][r]]
    steady = designs["line_steady"]
    design_paragraph = (
        f"On the curved references the discrete design has the smaller late error in "
        f"{len(wins)} of {len(curved)} cases (rates {', '.join(d_rates)} Hz). The line is "
        "different: its only error is the decaying transient of the start from rest, which "
        "the outer loop removes as e^-t whatever the design, so the late window measures how "
        "the start went, not how the path is tracked. "
        + (("The continuous design's transient happens to be the smaller one "
            + " and ".join(line_losses) + ". ") if line_losses else "")
        + f"Once the transient has decayed both designs track the line exactly: after "
        f"{metrics['steady_duration']:g} s at 1 kHz the error is "
        f"{steady['discrete']:.2g} m (discrete) and {steady['continuous']:.2g} m (continuous), "
        "rounding level.")
    text = "\n".join([
        "## Sampling study (digital implementation)", "", "![Sampling](sampling.png)", "",
        f"Sine (Eq 54), {duration:g} s from rest at the origin, paper law parameters, our "
        "gains, 24 V limit. Late error: max position error over the second half [m].", "",
        *late_rows, "", "Chattering index (total variation of the voltage per second, mean of "
        "the two wheels) [V/s]:", "", *chat_rows, "", paragraph, "",
        "The two designs on every paper reference (improved law, late error over the second "
        f"half of {duration:g} s; 'on the reference': from rest at the path's start, facing "
        "along it):", "", *design_rows, "", design_paragraph])
    return Section(text, {"sampling.png": fig})


@_section("robustness", "robustness.png")
def robustness_section(res: StudyResult) -> Section:
    """The robustness Monte Carlo: the table, the causes apart and the verdict."""
    from .plots import plot_robustness

    metrics = res.metrics
    runs, uncertainty, load, seed = (metrics["runs"], metrics["uncertainty"],
                                     metrics["load_torque"], metrics["seed"])
    fig = plot_robustness(res.data["late_by"],
                          title=f"Sine, {runs} vehicles, +-{100 * uncertainty:g} % "
                                f"parameters, {load:g} N m load")

    def both(d, k):
        return f"{fmt(d[k]['q50'])} / {fmt(d[k]['q95'])}"

    rows = markdown_table(
        ["design", "law", "failures", "late error [m]", "s3 reaching [s]", "s4 reaching [s]",
         "chattering (left) [V/s]", "peak voltage [V]"],
        [[mode, name, str(d["failures"]), both(d, "position_error_late_max"),
          both(d, "reaching_time_s3"), both(d, "reaching_time_s4"), both(d, "chattering_left"),
          both(d, "peak_voltage")]
         for mode, laws in metrics["results"].items() for name, d in laws.items()],
        align="llrrrrrr")
    res_d = metrics["results"]["discrete"]
    med = {name: d["position_error_late_max"]["q50"] for name, d in res_d.items()}
    best = min(med, key=lambda k: med[k] if med[k] is not None else math.inf)
    nominal, nominal_reach = metrics["nominal_late_error"], metrics["nominal_reaching_time_s3"]
    apart = metrics["causes_apart_late_error_median"]
    push, s_eq = metrics["load_equivalent_jerk"], metrics["s3_to_balance_load"]
    reach_best = res_d[best]["reaching_time_s3"]["q50"]
    reach_text = ("the median vehicle never reaches it" if reach_best is None
                  else f"median s3 reaching time {reach_best:.3g} s")
    lost = {k: v is not None and v > LOST_TRACKING for k, v in apart.items()}
    causes = ("either breaks tracking" if all(lost.values()) else
              "neither alone breaks tracking" if not any(lost.values()) else
              f"only the {next(k for k, v in lost.items() if v).split()[0]} breaks tracking")
    held = all(v is not None and v <= LOST_TRACKING for v in med.values())
    verdict = ("The robustness it gives as the reason for sliding mode control holds here: "
               f"every law keeps the median late error below {LOST_TRACKING:g} m."
               if held else
               "The paper's claims concern the nominal model; the robustness it gives as the "
               "reason for sliding mode control is not delivered with its reaching-law gains "
               f"(k1 = {ImprovedLaw().k1:g}, k2 = {ImprovedLaw().k2:g}): the median late "
               f"error exceeds {LOST_TRACKING:g} m, where we call tracking lost.")
    paragraph = (
        f"With +-{100 * uncertainty:g} % errors on every physical parameter and a "
        f"{load:g} N m load on each wheel, the median late error of the discrete design is "
        + ", ".join(f"{name} {fmt(v)} m" for name, v in med.items())
        + f" (nominal vehicle: {fmt(nominal['discrete'])} m); the best law here is {best}. "
        f"Taken apart (improved law): the load alone gives a median of "
        f"{fmt(apart['load only'])} m, the parameter errors alone "
        f"{fmt(apart['uncertainty only'])} m; {causes}. The controller cancels the nominal "
        f"model exactly (Eq 49-50 and their discrete counterpart) and leaves everything else "
        f"to the reaching law: a {load:g} N m load adds {push:.3g} m/s^3 to d2v/dt2 (Eq 31), "
        f"which the improved law balances only at |s3| = {s_eq:.3g} ({reach_text}, against "
        f"{fmt(nominal_reach['discrete'])} s nominal); a mismatched model leaves residuals of "
        f"the same kind in the large k_R S dv/dt and back-EMF terms. {verdict}")
    text = "\n".join([
        "## Robustness (Monte Carlo)", "", "![Robustness](robustness.png)", "",
        f"Sine (Eq 54), 1 kHz, 20 s, from rest at the origin, {runs} vehicles per row, "
        f"parameters uniform within +-{100 * uncertainty:g} % of nominal, constant load "
        f"torque {load:g} N m per wheel, seed {seed}. Each cell: median / 95th "
        "percentile over the vehicles (reaching times over those that reach 1 % of the peak "
        "of |s|).", "", *rows, "", paragraph])
    return Section(text, {"robustness.png": fig})
