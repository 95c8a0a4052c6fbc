"""Figures of the studies (a comparison, a sweep, a tuning: their ``plot()``). Each
function returns a :class:`matplotlib.figure.Figure`, built on the object-oriented API (no
pyplot state, never shown).
"""

from __future__ import annotations


from matplotlib.figure import Figure

#: How a sweep's figure labels a cell whose controller has no option of that axis.
NO_OPTION = "none"

__all__ = ["plot_comparison", "plot_sweep", "plot_tuning"]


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

    # (the ignore: the registry gives a Colormap; tab20 is a ListedColormap, with .colors)
    tab20 = colormaps["tab20"]
    palette = (
        [f"C{j}" for j in range(10)] if len(controllers) <= 10 else list(tab20.colors)  # type: ignore[attr-defined]
    )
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
            ax.loglog(
                chat,
                y,
                marker,
                color=color,
                markersize=7,
                markerfacecolor=color if filled or lost else "none",
                markeredgewidth=2.0 if r.tuning == "tuned" else 1.0,
                markeredgecolor="black" if r.tuning == "tuned" else color,
            )
        ax.set_xlabel("chattering: total variation rate of the voltages  [V/s]")
        ax.set_ylabel(
            "late error  [m]" if case == "nominal" else "late error, 95th percentile  [m]"
        )
        ax.set_title(
            "nominal vehicle"
            if case == "nominal"
            else f"Monte Carlo ({max(r.runs for r in rows)} vehicles)"
        )
        ax.grid(True, which="both", alpha=0.3)
    handles = [
        axes[0].plot([], [], "o", color=palette[j % len(palette)], label=name)[0]
        for j, name in enumerate(controllers)
    ]
    handles += [
        axes[0].plot(
            [], [], markers[j % len(markers)], color="grey", markerfacecolor="none", label=name
        )[0]
        for j, name in enumerate(paths)
    ]
    handles.append(axes[0].plot([], [], "x", color="grey", label="lost / diverged")[0])
    if any(r.tuning == "tuned" for r in rows):
        handles.append(
            axes[0].plot(
                [], [], "o", color="grey", markeredgecolor="black", markeredgewidth=2.0,
                label="black edge: tuned",
            )[0]
        )  # fmt: skip
    fig.legend(
        handles=handles,
        loc="outside right center",
        fontsize=8,
        title=f"filled: {top_rate:g} Hz",
        title_fontsize=8,
    )
    if title:
        fig.suptitle(title)
    return fig


def _axis_labels(values) -> tuple[list, bool]:
    """The distinct values of an axis in order, and whether they are numbers."""
    import numpy as np

    distinct = list(dict.fromkeys(values.tolist()))
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct)
    return (sorted(distinct) if numeric else distinct), numeric and len(distinct) > 1 and bool(
        np.all(np.isfinite(np.asarray(distinct, dtype=float)))
    )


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

    cells = sweep.cells.copy()
    found = sweep.found
    for a in sweep.axes:  # NaN: the cell's controller has no such option; a label instead
        column = cells[a]
        if column.dtype.kind == "f" and column.isna().any():
            cells[a] = [NO_OPTION if v != v else v for v in column.tolist()]
    best = cells.loc[sweep.best.name] if found else cells.iloc[0]  # (no finite value)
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
            ax.plot(
                [bx],
                [best["objective"]],
                "*",
                color="C3",
                markersize=16,
                label=f"best: {a} = {best[a]}",
            )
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
        norm = (
            LogNorm(finite.min(), finite.max())
            if positive and finite.size and finite.min() < finite.max()
            else None
        )
        image = ax.imshow(
            np.ma.masked_invalid(grid), origin="lower", aspect="auto", norm=norm, cmap="viridis"
        )
        fig.colorbar(image, ax=ax, label=label)
        ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, float) else str(x) for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, float) else str(y) for y in ys])
        if found:
            ax.plot(
                [xs.index(best[a])],
                [ys.index(best[b])],
                "*",
                color="C3",
                markersize=18,
                markeredgecolor="white",
                label="best cell",
            )
            ax.legend(loc="upper right")
        ax.set_xlabel(a)
        ax.set_ylabel(b)
    fixed = ", ".join(f"{a} = {best[a]}" for a in others)
    ax.set_title(title or (f"sweep: {label}" + (f" ({fixed})" if fixed else "")), fontsize=10)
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
        ax.plot(
            n[~feasible],
            value[~feasible],
            "o",
            color="C1",
            markerfacecolor="none",
            label="trial (violates a constraint)",
        )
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
    ax.set_title(
        title or f"tuning: {tuning.trials.shape[0]} trials on {tuning.runs} vehicles each",
        fontsize=10,
    )
    ax.legend()
    return fig
