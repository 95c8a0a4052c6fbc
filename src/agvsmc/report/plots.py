"""Figures of the reproduction's experiments (with those of reaching laws, runs and
studies, which live beside them: :mod:`agvsmc.laws.plots`, :mod:`agvsmc.sim.plots`,
:mod:`agvsmc.studies.plots`). Every function returns a :class:`matplotlib.figure.Figure`.

Figures are built on the object-oriented API (no pyplot state, never shown), so
they can be saved from scripts, servers and tests alike.
"""

from __future__ import annotations

from typing import Mapping

from matplotlib.figure import Figure

from ..laws.plots import plot_reaching
from ..sim.plots import plot_montecarlo, plot_tracking, scenario
from ..studies.plots import plot_comparison

__all__ = [
    "plot_reaching",
    "plot_tracking",
    "plot_paths",
    "plot_responses",
    "plot_sampling",
    "plot_montecarlo",
    "plot_robustness",
    "plot_sensing",
    "plot_comparison",
    "scenario",
    "plot_arrival",
    "plot_margins",
    "margin_groups",
]


def plot_paths(runs, *, title: str | None = None) -> Figure:
    """Several runs' paths against their references, one panel each, with position errors.

    Parameters
    ----------
    runs : sequence of (label, SimulationResult, SimulationResult or None)
        Per reference: a label, the run with feedforward and optionally one without.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    import numpy as np

    fig = Figure(figsize=(4.0 * len(runs), 7.0), layout="constrained")
    axes = fig.subplots(2, len(runs), squeeze=False)
    for j, (label, run, naive) in enumerate(runs):
        ax, ax_e = axes[0, j], axes[1, j]
        ax.plot(run.x_d, run.y_d, "k--", linewidth=1, label="reference")
        ax.plot(run.x, run.y, label="with feedforward")
        ax_e.semilogy(
            run.t, np.maximum(np.hypot(run.e_x, run.e_y), 1e-12), label="with feedforward"
        )
        if naive is not None:
            ax.plot(naive.x, naive.y, alpha=0.7, label="without feedforward")
            ax_e.semilogy(
                naive.t,
                np.maximum(np.hypot(naive.e_x, naive.e_y), 1e-12),
                alpha=0.7,
                label="without feedforward",
            )
        ax.set_title(label)
        ax.set_xlabel("X  [m]")
        ax.set_ylabel("Y  [m]")
        ax_e.set_xlabel("t  [s]")
        ax_e.set_ylabel("position error  [m]")
        for a in (ax, ax_e):
            a.grid(True, alpha=0.3)
            a.legend(fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def plot_responses(runs, *, title: str | None = None) -> Figure:
    """Speed and heading responses of several inner-loop runs (Fig 5).

    Parameters
    ----------
    runs : sequence of (label, SimulationResult)
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    fig = Figure(figsize=(11.0, 7.0), layout="constrained")
    (ax_v, ax_th), (ax_s3, ax_s4) = fig.subplots(2, 2, sharex=True)
    for label, r in runs:
        ax_v.plot(r.t, r.v, label=label)
        ax_th.plot(r.t, r.theta, label=label)
        ax_s3.plot(r.t, r.s3, label=label)
        ax_s4.plot(r.t, r.s4, label=label)
    if runs:
        r = runs[0][1]
        ax_v.plot(r.t, r.v_d, "k--", linewidth=1, label="target")
        ax_th.plot(r.t, r.theta_d, "k--", linewidth=1, label="target")
    ax_v.set_ylabel("v  [m/s]")
    ax_th.set_ylabel("theta  [rad]")
    ax_s3.set_ylabel("s3  [m/s^2]")
    ax_s4.set_ylabel("s4  [rad/s^2]")
    ax_v.set_title("(a) speed")
    ax_th.set_title("(b) attitude")
    ax_s3.set_title("(c) speed sliding variable")
    ax_s4.set_title("(d) attitude sliding variable")
    for ax in (ax_v, ax_th, ax_s3, ax_s4):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    for ax in (ax_s3, ax_s4):
        ax.set_xlabel("t  [s]")
    if title:
        fig.suptitle(title)
    return fig


def plot_sampling(table, *, title: str | None = None) -> Figure:
    """Late error and chattering index against the controller rate (log-log).

    Parameters
    ----------
    table : dict
        ``{mode: {law: [{"rate_hz", "late_error", "chattering", ...}, ...]}}``.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    fig = Figure(figsize=(11.0, 4.5), layout="constrained")
    ax_e, ax_c = fig.subplots(1, 2)
    styles = {"continuous": "--", "discrete": "-"}
    for mode, laws in table.items():
        for j, (law, rows) in enumerate(laws.items()):
            rates = [r["rate_hz"] for r in rows]
            kw = dict(
                linestyle=styles.get(mode, "-"), marker="o", color=f"C{j}", label=f"{mode}, {law}"
            )
            ax_e.loglog(rates, [max(r["late_error"], 1e-12) for r in rows], **kw)
            ax_c.loglog(rates, [max(r["chattering"], 1e-12) for r in rows], **kw)
    ax_e.set_ylabel("late position error  [m]")
    ax_c.set_ylabel("chattering index  [V/s]")
    ax_e.set_title("(a) max position error over the second half")
    ax_c.set_title("(b) total variation of the voltages per second")
    for ax in (ax_e, ax_c):
        ax.set_xlabel("controller rate  [Hz]")
        ax.grid(True, which="both", alpha=0.3)
    ax_e.legend(fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def plot_robustness(
    late_by: dict, *, title: str | None = None, reference: tuple[str, float] | None = None
) -> Figure:
    """Box plot of the late position error per configuration (log scale).

    Parameters
    ----------
    late_by : dict of str to ndarray
        Late errors (m) of the vehicles of each configuration.
    title : str, optional
        Figure title.
    reference : (str, float), optional
        A labelled horizontal line, e.g. the nominal vehicle's late error.

    Returns
    -------
    Figure
    """
    import numpy as np

    fig = Figure(figsize=(9.0, 4.8), layout="constrained")
    ax = fig.subplots()
    labels = list(late_by)
    data = [np.maximum(np.asarray(late_by[k])[np.isfinite(late_by[k])], 1e-12) for k in labels]
    ax.boxplot(data, whis=(5, 95), showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20, ha="right", fontsize="small")
    ax.set_yscale("log")
    if reference is not None:
        ax.axhline(reference[1], color="C3", linestyle="--", linewidth=1, label=reference[0])
        ax.legend(fontsize="small", loc="upper right")
    ax.set_ylabel("late position error  [m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(
        (title + "\n" if title else "") + "box: quartiles and median, whiskers: 5-95 %",
        fontsize="medium",
    )
    return fig


def plot_sensing(metrics: Mapping, *, title: str | None = None) -> Figure:
    """The realistic case's median late RMS error against the fix rate and the fix noise,
    estimator on and off (log scales).

    Parameters
    ----------
    metrics : mapping
        The ``sensing`` experiment's metrics (``fix_rate``, ``fix_noise``).
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    from matplotlib.ticker import NullFormatter

    fig = Figure(figsize=(11.0, 4.5), layout="constrained")
    ax_r, ax_n = fig.subplots(1, 2)
    labels = {"on": "estimator on", "off": "estimator off (dead reckoning, differences)"}
    for ax, key, scale, unit in ((ax_r, "fix_rate", 1.0, "Hz"), (ax_n, "fix_noise", 1e3, "mm")):
        rows = metrics[key]["rows"]
        x = [r[key] * scale for r in rows]
        for j, method in enumerate(("on", "off")):
            y = [r[method]["late_rms"] for r in rows]
            ax.loglog(
                x,
                [max(v, 1e-9) if v is not None else float("nan") for v in y],
                marker="o",
                color=f"C{j}",
                label=labels[method],
            )
        ax.set_xlabel(
            ("pose fix rate" if key == "fix_rate" else "pose fix position noise") + f"  [{unit}]"
        )
        ax.grid(True, which="both", alpha=0.3)
    ax_n.loglog(
        [r["fix_noise"] * 1e3 for r in metrics["fix_noise"]["rows"]],
        [r["fix_noise"] / 2 for r in metrics["fix_noise"]["rows"]],
        "k--",
        lw=1,
        label="half the fix noise (the target)",
    )
    ax_r.axhline(0.005, color="k", linestyle="--", linewidth=1, label="5 mm (the target)")
    for ax, key, scale in ((ax_r, "fix_rate", 1.0), (ax_n, "fix_noise", 1e3)):
        x = [r[key] * scale for r in metrics[key]["rows"]]  # after the last loglog call
        ax.set_xticks(x, [f"{v:g}" for v in x])
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax_r.set_ylabel("median RMS position error over [10, 20] s  [m]")
    ax_r.set_title("(a) against the fix rate (10 mm, 0.5 degree)")
    ax_n.set_title("(b) against the fix noise (20 Hz)")
    ax_r.legend(fontsize="small")
    ax_n.legend(fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def plot_arrival(series: dict, route, *, title: str | None = None) -> Figure:
    """Arrival and the parked phase of each controller's nominal run on a route: the path
    (with the vehicle's headings at the stop and the goal), then the position error and the
    heading error against the path's from the stop at the goal on (log scales).

    Parameters
    ----------
    series : dict
        Controller name -> a single vehicle's recorded result (``run_montecarlo`` with
        ``record=1``) on ``route``.
    route : WaypointPath
        The route (its ``end_time`` and ``end_pose``).
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    import numpy as np

    fig = Figure(figsize=(13.0, 4.5), layout="constrained")
    ax_p, ax_e, ax_h = fig.subplots(1, 3)
    end = route.end_time
    x_g, y_g, th_g = route.end_pose
    for j, (name, res) in enumerate(series.items()):
        t = res.t
        x, y, th = res.x[0], res.y[0], res.theta[0]
        ax_p.plot(x, y, color=f"C{j}", lw=1, label=name)
        after = t >= end
        e = np.hypot(x[after] - x_g, y[after] - y_g)
        h = np.abs(np.angle(np.exp(1j * (th[after] - th_g)))) * 180.0 / np.pi
        ax_e.semilogy(t[after] - end, np.maximum(e, 1e-12), color=f"C{j}", label=name)
        ax_h.semilogy(t[after] - end, np.maximum(h, 1e-12), color=f"C{j}", label=name)
    first = next(iter(series.values()))
    ax_p.plot(first.x_d[0], first.y_d[0], "k--", lw=0.8, label="reference")
    ax_p.annotate(
        "",
        (x_g + 0.8 * np.cos(th_g), y_g + 0.8 * np.sin(th_g)),
        (x_g, y_g),
        arrowprops={"arrowstyle": "->", "color": "k"},
    )
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.set_xlabel("X  [m]")
    ax_p.set_ylabel("Y  [m]")
    ax_p.set_title("(a) the route (arrow: the goal's heading)")
    ax_e.set_xlabel("time after the route ends  [s]")
    ax_e.set_ylabel("distance from the goal  [m]")
    ax_e.set_title("(b) position at the goal")
    ax_h.set_xlabel("time after the route ends  [s]")
    ax_h.set_ylabel("|heading - goal heading|  [degrees]")
    ax_h.set_title("(c) heading at the goal")
    for ax in (ax_p, ax_e, ax_h):
        ax.grid(True, which="both", alpha=0.3)
    ax_p.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def margin_groups(rows) -> list[str]:
    """The groups of a margins study's rows, in order: effect at rate (with sensors).

    Parameters
    ----------
    rows : sequence of mapping
        :func:`agvsmc.studies.margins.margins` rows.

    Returns
    -------
    list of str
    """
    out: dict[str, None] = {}
    for r in rows:
        label = f"{r['axis']} at {r['rate_hz']:g} Hz"
        out[label + ("" if r["sensors"] == "exact" else f", {r['sensors']}")] = None
    return list(out)


def plot_margins(rows, axes: Mapping, *, title: str | None = None) -> Figure:
    """Each controller's margins as bars, one panel per controller: the value of each
    effect held nearest its boundary (the largest; for a floor's friction the smallest),
    as a share of the range searched from the case's value (hatched: the bound itself
    held; a cross: lost at the case's own value), labelled with the value and its unit.

    Parameters
    ----------
    rows : sequence of mapping
        :func:`agvsmc.studies.margins.margins` rows.
    axes : mapping
        Per effect its ``unit`` (the study's ``axes``).
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    import math

    from ..studies.verdicts import margin_name

    groups = margin_groups(rows)
    controllers = list(dict.fromkeys(margin_name(r) for r in rows))
    n = len(controllers)
    cols = min(n, 4)
    lines = -(-n // cols)
    fig = Figure(figsize=(3.6 * cols, 0.32 * len(groups) * lines + 1.2 * lines + 0.8),
                 layout="constrained")  # fmt: skip
    panels = fig.subplots(lines, cols, squeeze=False, sharex=True)
    rates = sorted({(r["rate_hz"], r["sensors"]) for r in rows})
    colour = {key: f"C{j}" for j, key in enumerate(rates)}
    for j, name in enumerate(controllers):
        ax = panels[j // cols, j % cols]
        mine = {}
        for r in rows:
            if margin_name(r) == name:
                label = f"{r['axis']} at {r['rate_hz']:g} Hz"
                mine[label + ("" if r["sensors"] == "exact" else f", {r['sensors']}")] = r
        for i, label in enumerate(groups):
            r = mine.get(label)
            if r is None:
                continue
            span = r["bound"] - r["base"]
            unit = axes[r["axis"]]["unit"]
            c = colour[(r["rate_hz"], r["sensors"])]
            if r["held"] is None:
                ax.plot([0.0], [i], "x", color=c, ms=7)
                ax.text(0.04, i, "lost at the case's value", va="center", fontsize=7)
                continue
            share = (r["held"] - r["base"]) / span if span != 0 else math.nan
            censored = r["lost"] is None
            ax.barh(i, share, color=c, hatch="//" if censored else None, edgecolor="k",
                    linewidth=0.4)  # fmt: skip
            bound = "<= " if r.get("downward") else ">= "
            value = f"{bound if censored else ''}{r['held']:.3g} {unit}".strip()
            ax.text(min(share, 0.98) + 0.01, i, value, va="center", fontsize=7,
                    ha="left" if share < 0.6 else "right")  # fmt: skip
        ax.set_yticks(range(len(groups)), groups if j % cols == 0 else [""] * len(groups),
                      fontsize=7)  # fmt: skip
        ax.set_ylim(len(groups) - 0.5, -0.5)
        ax.set_xlim(0.0, 1.0)
        ax.set_title(name, fontsize=9)
        ax.grid(True, axis="x", alpha=0.3)
    for j in range(n, lines * cols):
        panels[j // cols, j % cols].set_visible(False)
    for ax in panels[-1]:
        ax.set_xlabel("held, share of the range searched")
    if title:
        fig.suptitle(title)
    return fig
