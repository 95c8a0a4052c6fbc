"""Figures. Every function returns a :class:`matplotlib.figure.Figure`.

Figures are built on the object-oriented API (no pyplot state, never shown), so
they can be saved from scripts, servers and tests alike.
"""

from __future__ import annotations

from typing import Sequence

from matplotlib.figure import Figure

__all__ = ["plot_reaching", "plot_tracking", "plot_paths", "plot_responses", "plot_sampling",
           "plot_montecarlo", "plot_robustness", "plot_sensing", "plot_comparison", "scenario",
           "plot_arrival"]


def plot_reaching(trajectories: Sequence, *, title: str | None = None) -> Figure:
    """Plot ``s(t)``, ``|s(t)|`` on a log scale and ``ds/dt(t)`` of reaching trajectories.

    Parameters
    ----------
    trajectories : sequence of ReachingTrajectory
        One line per trajectory, labelled with its law's name; a dotted vertical
        line marks each exact reaching time.
    title : str, optional

    Returns
    -------
    Figure
    """
    import numpy as np

    fig = Figure(figsize=(7.0, 8.0), layout="constrained")
    ax_s, ax_log, ax_r = fig.subplots(3, 1, sharex=True)
    for tr in trajectories:
        (line,) = ax_s.plot(tr.t, tr.s, label=f"{tr.law.name} (t_r = {tr.reaching_time:.3f} s)")
        color = line.get_color()
        nonzero = tr.s != 0.0
        ax_log.semilogy(tr.t[nonzero], np.abs(tr.s[nonzero]), color=color)
        ax_r.plot(tr.t, tr.ds_dt, color=color, label=tr.law.name)
        for ax in (ax_s, ax_log, ax_r):
            ax.axvline(tr.reaching_time, color=color, linestyle=":", linewidth=1)
    ax_s.set_ylabel("s")
    ax_log.set_ylabel("|s|  (log scale)")
    ax_r.set_ylabel("ds/dt  [1/s]")
    ax_r.set_xlabel("t  [s]   (dotted: exact reaching time)")
    ax_s.legend()
    for ax in (ax_s, ax_log, ax_r):
        ax.grid(True, alpha=0.3)
    ax_s.set_title("(a) sliding variable s(t)" if title is None else title)
    ax_log.set_title("(b) |s(t)| on a log scale: finite-time reaching")
    ax_r.set_title("(c) reaching rate ds/dt(t)")
    return fig


class _Decimated:
    """Every k-th sample of a SimulationResult's series (plots need no more than ~4000)."""

    def __init__(self, result, most: int):
        self._r = result
        self._k = max(1, len(result.t) // most)
        self.config = result.config

    def __getattr__(self, name):
        return getattr(self._r, name)[:: self._k]


_NOISE_UNITS = {"voltage": "V", "position": "m", "heading": "rad", "speed": "m/s",
                "acceleration": "m/s^2", "yaw_rate": "rad/s", "yaw_acceleration": "rad/s^2"}


def scenario(config: dict) -> str:
    """One line naming a run's configuration: reference, controller, law, rate, and what
    differs from the nominal case (plant, load, noise, parameter draws, start pose).

    Parameters
    ----------
    config : dict
        ``SimulationResult.config`` (:meth:`agvsmc.sim.RunConfig.as_dict`).

    Returns
    -------
    str
        Empty for an empty configuration.
    """
    if not config:
        return ""
    ref = config.get("reference", {})
    law = config.get("law", {})
    parts = [str(ref.get("name", "reference")), str(config.get("controller", "")),
             f"{law.get('name', '')} law", f"{config.get('rate_hz', 0):g} Hz"]
    if config.get("plant") not in (None, config.get("vehicle")):
        parts.append("true plant differs")
    rel = config.get("uncertainty", {}).get("rel", {})
    if rel and max(rel.values()) > 0:
        spread = sorted(set(rel.values()))
        parts.append(f"parameters +-{100 * spread[-1]:g} % "
                     f"{config['uncertainty'].get('distribution', '')}".rstrip())
    load = config.get("disturbance", {})
    if load.get("kind", "none") != "none":
        freq = f" at {load['frequency']:g} Hz" if load["kind"] == "sine" else ""
        parts.append(f"{load['kind']} load {load['amplitude']:g} N m{freq}")
    noise = {k: v for k, v in config.get("noise", {}).items() if v}
    if noise:
        parts.append("noise " + ", ".join(f"{k} {v:g} {_NOISE_UNITS.get(k, '')}".rstrip()
                                          for k, v in noise.items()))
    if any(config.get("x0", [0.0, 0.0, 0.0])):
        parts.append("from ({:g}, {:g}, {:g})".format(*config["x0"]))
    return ", ".join(p for p in parts if p)


def plot_tracking(result, *, title: str | None = None) -> Figure:
    """One closed-loop run: path against reference, errors, sliding variables, voltages.

    Parameters
    ----------
    result : SimulationResult

    title : str, optional
        Figure title (default: the configuration, :func:`scenario`).

    Returns
    -------
    Figure
    """
    import numpy as np

    # a fixed layout: constrained layout would cost a second draw (this plot is on the
    # path of every `agvsmc simulate`)
    fig = Figure(figsize=(11.0, 8.0))
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.07, top=0.93, wspace=0.22, hspace=0.3)
    grid = fig.add_gridspec(2, 2)
    ax_p, ax_s, ax_u = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]), \
        fig.add_subplot(grid[1, 1])
    ax_e, ax_h, ax_v = grid[0, 1].subgridspec(3, 1, hspace=0.08).subplots(sharex=True)
    r = _Decimated(result, 4000)
    if np.all(np.isfinite(r.x_d)):
        ax_p.plot(r.x_d, r.y_d, "k--", linewidth=1, label="reference")
    ax_p.plot(r.x, r.y, label="AGV")
    ax_p.plot(r.x[:1], r.y[:1], "o", color="C0")
    ax_p.set_xlabel("X  [m]")
    ax_p.set_ylabel("Y  [m]")
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.legend()
    ax_p.set_title("(a) path")
    e_p = np.hypot(r.e_x, r.e_y)
    if np.all(np.isfinite(e_p)):
        ax_e.semilogy(r.t, np.maximum(e_p, 1e-12), color="C0")
    ax_e.set_ylabel("position\n[m]", fontsize="small")
    ax_h.semilogy(r.t, np.maximum(np.abs(r.e_theta), 1e-12), color="C1")
    ax_h.set_ylabel("heading\n[rad]", fontsize="small")
    ax_v.semilogy(r.t, np.maximum(np.abs(r.e_v), 1e-12), color="C2")
    ax_v.set_ylabel("speed\n[m/s]", fontsize="small")
    ax_v.set_xlabel("t  [s]")
    ax_e.set_title("(b) errors (absolute values)")
    ax_s.plot(r.t, r.s3, label="s3 (speed)")
    ax_s.plot(r.t, r.s4, label="s4 (attitude)")
    ax_s.set_xlabel("t  [s]")
    ax_s.legend()
    ax_s.set_title("(c) sliding variables")
    ax_u.plot(r.t, r.u_left, label="u_L")
    ax_u.plot(r.t, r.u_right, label="u_R")
    u_max = r.config.get("vehicle", {}).get("u_max")
    if u_max:
        for sign in (1, -1):
            ax_u.axhline(sign * u_max, color="grey", linestyle=":", linewidth=1)
    ax_u.set_xlabel("t  [s]")
    ax_u.set_ylabel("V")
    ax_u.legend()
    ax_u.set_title("(d) armature voltages")
    for ax in (ax_p, ax_e, ax_h, ax_v, ax_s, ax_u):
        ax.grid(True, alpha=0.3)
    title = title or scenario(result.config)
    if title:
        fig.suptitle(title)
    return fig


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
        ax_e.semilogy(run.t, np.maximum(np.hypot(run.e_x, run.e_y), 1e-12),
                      label="with feedforward")
        if naive is not None:
            ax.plot(naive.x, naive.y, alpha=0.7, label="without feedforward")
            ax_e.semilogy(naive.t, np.maximum(np.hypot(naive.e_x, naive.e_y), 1e-12),
                          alpha=0.7, label="without feedforward")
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
            kw = dict(linestyle=styles.get(mode, "-"), marker="o", color=f"C{j}",
                      label=f"{mode}, {law}")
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


def plot_montecarlo(result, *, title: str | None = None) -> Figure:
    """Histograms of the late position error and of the chattering index over the vehicles.

    Parameters
    ----------
    result : SimulationResult
        A Monte Carlo result.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    import numpy as np

    from ..sim.metrics import METRIC_NAMES

    fig = Figure(figsize=(11.0, 4.5), layout="constrained")
    ax_e, ax_c = fig.subplots(1, 2)
    ok = ~result.diverged
    late = result.metric_table[ok, METRIC_NAMES.index("position_error_late_max")]
    chat = 0.5 * (result.metric_table[ok, METRIC_NAMES.index("chattering_left")]
                  + result.metric_table[ok, METRIC_NAMES.index("chattering_right")])
    for ax, values, label in ((ax_e, late, "late position error  [m]"),
                              (ax_c, chat, "chattering index  [V/s]")):
        values = values[np.isfinite(values) & (values > 0)]
        if values.size:
            lo, hi = np.log10(values.min()), np.log10(values.max())
            bins = np.logspace(lo, hi if hi > lo else lo + 1, 40)
            ax.hist(values, bins=bins)
            ax.set_xscale("log")
            for q, style in ((0.5, "-"), (0.95, "--")):
                ax.axvline(np.quantile(values, q), color="k", linestyle=style, linewidth=1,
                           label=f"{int(100 * q)} %: {np.quantile(values, q):.3g}")
            ax.legend(fontsize="small")
        ax.set_xlabel(label)
        ax.set_ylabel("vehicles")
        ax.grid(True, alpha=0.3)
    n_fail = int(np.count_nonzero(result.failed))
    fig.suptitle(title or f"{len(result.failed)} vehicles, {n_fail} failed (lost the path "
                          f"or diverged)\n{scenario(result.config)}")
    return fig


def plot_robustness(late_by: dict, *, title: str | None = None,
                    reference: tuple[str, float] | None = None) -> Figure:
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
    ax.set_title((title + "\n" if title else "") + "box: quartiles and median, whiskers: 5-95 %",
                 fontsize="medium")
    return fig


def plot_sensing(metrics: dict, *, title: str | None = None) -> Figure:
    """The realistic case's median late RMS error against the fix rate and the fix noise,
    estimator on and off (log scales).

    Parameters
    ----------
    metrics : dict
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
    for ax, key, scale, unit in ((ax_r, "fix_rate", 1.0, "Hz"),
                                 (ax_n, "fix_noise", 1e3, "mm")):
        rows = metrics[key]["rows"]
        x = [r[key] * scale for r in rows]
        for j, method in enumerate(("on", "off")):
            y = [r[method]["late_rms"] for r in rows]
            ax.loglog(x, [max(v, 1e-9) if v is not None else float("nan") for v in y],
                      marker="o", color=f"C{j}", label=labels[method])
        ax.set_xlabel(("pose fix rate" if key == "fix_rate" else "pose fix position noise")
                      + f"  [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
    ax_n.loglog([r["fix_noise"] * 1e3 for r in metrics["fix_noise"]["rows"]],
                [r["fix_noise"] / 2 for r in metrics["fix_noise"]["rows"]], "k--", lw=1,
                label="half the fix noise (the target)")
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


def plot_comparison(comparison, *, title: str | None = None) -> Figure:
    """Late error against chattering, one marker per controller and case: the nominal
    vehicle (left) and the Monte Carlo's 95th percentile (right), log scales. Colour: the
    controller; marker: the path; filled: the highest rate, open: the others. A failed
    case (a vehicle lost or diverged) is drawn at the top edge with a cross; errors below
    1 nm are drawn at 1 nm.

    Parameters
    ----------
    comparison : Comparison
        :func:`agvsmc.studies.compare.compare_controllers` or the ``compare`` experiment.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    import math

    from ..sim.results import LOST_TRACKING

    rows = comparison.rows
    cases = [c for c in ("nominal", "monte carlo") if any(r.case == c for r in rows)]
    controllers = list(dict.fromkeys(r.controller for r in rows))
    paths = list(dict.fromkeys(r.path for r in rows))
    top_rate = max(r.rate_hz for r in rows)
    markers = "osD^vP*X"
    from matplotlib import colormaps

    palette = [f"C{j}" for j in range(10)] if len(controllers) <= 10 else list(
        colormaps["tab20"].colors)
    fig = Figure(figsize=(5.5 * len(cases) + 2.5, 5.0), layout="constrained")
    axes = fig.subplots(1, len(cases), squeeze=False)[0]
    ceiling = 10 * LOST_TRACKING
    for ax, case in zip(axes, cases):
        for r in rows:
            if r.case != case:
                continue
            err = r.error
            chat = r.chattering if math.isfinite(r.chattering) and r.chattering > 0 else 1e-3
            lost = r.failures > 0 or not math.isfinite(err)
            color = palette[controllers.index(r.controller) % len(palette)]
            marker = "x" if lost else markers[paths.index(r.path) % len(markers)]
            filled = r.rate_hz == top_rate
            y = min(max(err, 1e-9), ceiling) if math.isfinite(err) else ceiling
            ax.loglog(chat, y, marker,
                      color=color, markersize=7,
                      markerfacecolor=color if filled or lost else "none")
        ax.set_xlabel("chattering: total variation rate of the voltages  [V/s]")
        ax.set_ylabel("late error  [m]" if case == "nominal"
                      else "late error, 95th percentile  [m]")
        ax.set_title("nominal vehicle" if case == "nominal" else
                     f"Monte Carlo ({max(r.runs for r in rows)} vehicles)")
        ax.grid(True, which="both", alpha=0.3)
    handles = [axes[0].plot([], [], "o", color=palette[j % len(palette)], label=name)[0]
               for j, name in enumerate(controllers)]
    handles += [axes[0].plot([], [], markers[j % len(markers)], color="grey",
                             markerfacecolor="none", label=name)[0]
                for j, name in enumerate(paths)]
    handles.append(axes[0].plot([], [], "x", color="grey", label="lost / diverged")[0])
    fig.legend(handles=handles, loc="outside right center", fontsize=8,
               title=f"filled: {top_rate:g} Hz", title_fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def _axis_labels(values) -> tuple[list, bool]:
    """The distinct values of an axis in order, and whether they are numbers."""
    import numpy as np

    distinct = list(dict.fromkeys(values.tolist()))
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct)
    return (sorted(distinct) if numeric else distinct), numeric and len(distinct) > 1 and (
        np.all(np.isfinite(np.asarray(distinct, dtype=float))))


def plot_sweep(sweep, *, title: str | None = None) -> Figure:
    """A sweep's objective against its plot axes, the best cell marked.

    One axis: the objective against it (a line, log scale on the objective). Two axes: a
    heat map over both (log colour scale where every value is positive). Cells of other
    axes are those of the best cell. Cells without a finite objective (diverged vehicles
    where the statistic falls) are left blank; if no cell has one, nothing is marked.

    Parameters
    ----------
    sweep : SweepResult
        :func:`agvsmc.studies.sweep.run_sweep`.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    import numpy as np
    from matplotlib.colors import LogNorm

    cells = sweep.cells
    found = sweep.found
    best = sweep.best if found else cells.iloc[0]  # (nothing to mark: no finite value)
    plot_axes = list(sweep.plot_axes)
    others = [a for a in sweep.axes if a not in plot_axes]
    shown = cells
    for a in others:  # the slice through the best cell
        shown = shown[shown[a] == best[a]]
    label = f"{sweep.objective.metric}, {sweep.objective.statistic}"
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.subplots()
    values = shown["objective"].to_numpy(dtype=float)
    positive = bool(np.all(values[np.isfinite(values)] > 0)) and np.isfinite(values).any()
    if len(plot_axes) == 1:
        a = plot_axes[0]
        xs, numeric = _axis_labels(shown[a])
        ys = [float(shown.loc[shown[a] == x, "objective"].iloc[0]) for x in xs]
        pos = xs if numeric else list(range(len(xs)))
        ax.plot(pos, ys, "o-", color="C0")
        if found:
            bx = best[a] if numeric else xs.index(best[a])
            ax.plot([bx], [best["objective"]], "*", color="C3", markersize=16,
                    label=f"best: {a} = {best[a]}")
            ax.legend()
        if not numeric:
            ax.set_xticks(pos, [str(x) for x in xs])
        ax.set_xlabel(a)
        ax.set_ylabel(label)
        if positive:
            ax.set_yscale("log")
    else:
        a, b = plot_axes
        xs, _ = _axis_labels(shown[a])
        ys, _ = _axis_labels(shown[b])
        grid = np.full((len(ys), len(xs)), np.nan)
        for _, row in shown.iterrows():
            grid[ys.index(row[b]), xs.index(row[a])] = row["objective"]
        finite = grid[np.isfinite(grid)]
        norm = LogNorm(finite.min(), finite.max()) if positive and finite.size and \
            finite.min() < finite.max() else None
        image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto",
                          norm=norm, cmap="viridis")
        fig.colorbar(image, ax=ax, label=label)
        ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, float) else str(x)
                                       for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, float) else str(y)
                                       for y in ys])
        if found:
            ax.plot([xs.index(best[a])], [ys.index(best[b])], "*", color="C3",
                    markersize=18, markeredgecolor="white", label="best cell")
            ax.legend(loc="upper right")
        ax.set_xlabel(a)
        ax.set_ylabel(b)
    fixed = ", ".join(f"{a} = {best[a]}" for a in others)
    ax.set_title(title or (f"sweep: {label}" + (f" ({fixed})" if fixed else "")),
                 fontsize=10)
    return fig


def plot_tuning(tuning, *, title: str | None = None) -> Figure:
    """A tuning's objective against the trial (feasible trials filled, infeasible open)
    and the best feasible so far (a step line), log scale where positive.

    Parameters
    ----------
    tuning : TuningResult
        :func:`agvsmc.studies.tune.tune`.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
    """
    import numpy as np

    trials = tuning.trials
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.subplots()
    n = trials["trial"].to_numpy()
    value = trials["value"].to_numpy(dtype=float)
    feasible = trials["feasible"].to_numpy(dtype=bool)
    ax.plot(n[feasible], value[feasible], "o", color="C0", label="trial (feasible)")
    if (~feasible).any():
        ax.plot(n[~feasible], value[~feasible], "o", color="C1", markerfacecolor="none",
                label="trial (violates a constraint)")
    best = np.where(feasible & np.isfinite(value), value, np.inf)
    best = np.minimum.accumulate(best)
    shown = np.isfinite(best)
    ax.step(n[shown], best[shown], where="post", color="C3", label="best so far")
    default = tuning.default_value
    if np.isfinite(default):
        ax.axhline(default, color="0.4", linestyle="--", label="defaults")
    finite = value[np.isfinite(value)]
    if finite.size and np.all(finite > 0):
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel(f"{tuning.objective.metric}, {tuning.objective.statistic}")
    ax.set_title(title or f"tuning: {tuning.trials.shape[0]} trials on "
                          f"{tuning.runs} vehicles each", fontsize=10)
    ax.legend()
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
    ax_p.annotate("", (x_g + 0.8 * np.cos(th_g), y_g + 0.8 * np.sin(th_g)), (x_g, y_g),
                  arrowprops={"arrowstyle": "->", "color": "k"})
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
