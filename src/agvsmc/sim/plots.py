"""Figures of closed-loop runs (:meth:`SimulationResult.plot`): one run's tracking, a Monte
Carlo's spread. Each function returns a :class:`matplotlib.figure.Figure`, built on the
object-oriented API (no pyplot state, never shown).
"""

from __future__ import annotations


from matplotlib.figure import Figure

__all__ = ["scenario", "plot_tracking", "plot_montecarlo"]


class _Decimated:
    """Every k-th sample of a SimulationResult's series (plots need no more than ~4000)."""

    def __init__(self, result, most: int):
        self._r = result
        self._k = max(1, len(result.t) // most)
        self.config = result.config

    def __getattr__(self, name):
        return getattr(self._r, name)[:: self._k]


_NOISE_UNITS = {
    "voltage": "V",
    "position": "m",
    "heading": "rad",
    "speed": "m/s",
    "acceleration": "m/s^2",
    "yaw_rate": "rad/s",
    "yaw_acceleration": "rad/s^2",
}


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
    controller = config.get("controller", {})
    if not isinstance(controller, dict):  # a name only
        controller = {"name": controller}
    law = (controller.get("options") or {}).get("law")
    parts = [
        str(ref.get("name", "reference")),
        str(controller.get("name", "")),
        f"{law.get('name', '')} law" if isinstance(law, dict) else "",
        f"{config.get('rate_hz', 0):g} Hz",
    ]
    if config.get("plant") not in (None, config.get("vehicle")):
        parts.append("true plant differs")
    rel = config.get("uncertainty", {}).get("rel", {})
    if rel and max(rel.values()) > 0:
        spread = sorted(set(rel.values()))
        parts.append(
            f"parameters +-{100 * spread[-1]:g} % "
            f"{config['uncertainty'].get('distribution', '')}".rstrip()
        )
    load = config.get("disturbance", {})
    if load.get("kind", "none") != "none":
        freq = f" at {load['frequency']:g} Hz" if load["kind"] == "sine" else ""
        parts.append(f"{load['kind']} load {load['amplitude']:g} N m{freq}")
    noise = {k: v for k, v in config.get("noise", {}).items() if v}
    if noise:
        parts.append(
            "noise "
            + ", ".join(f"{k} {v:g} {_NOISE_UNITS.get(k, '')}".rstrip() for k, v in noise.items())
        )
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
    ax_p, ax_s, ax_u = (
        fig.add_subplot(grid[0, 0]),
        fig.add_subplot(grid[1, 0]),
        fig.add_subplot(grid[1, 1]),
    )
    ax_e, ax_h, ax_v = (
        grid[0, 1].subgridspec(3, 1, hspace=0.08).subplots(sharex=True, squeeze=False)[:, 0]
    )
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

    from .metrics import METRIC_NAMES

    fig = Figure(figsize=(11.0, 4.5), layout="constrained")
    ax_e, ax_c = fig.subplots(1, 2)
    ok = ~result.diverged
    late = result.metric_table[ok, METRIC_NAMES.index("position_error_late_max")]
    chat = 0.5 * (
        result.metric_table[ok, METRIC_NAMES.index("chattering_left")]
        + result.metric_table[ok, METRIC_NAMES.index("chattering_right")]
    )
    for ax, values, label in (
        (ax_e, late, "late position error  [m]"),
        (ax_c, chat, "chattering index  [V/s]"),
    ):
        values = values[np.isfinite(values) & (values > 0)]
        if values.size:
            lo, hi = np.log10(values.min()), np.log10(values.max())
            bins = np.logspace(lo, hi if hi > lo else lo + 1, 40)
            ax.hist(values, bins=bins)
            ax.set_xscale("log")
            for q, style in ((0.5, "-"), (0.95, "--")):
                ax.axvline(
                    np.quantile(values, q),
                    color="k",
                    linestyle=style,
                    linewidth=1,
                    label=f"{int(100 * q)} %: {np.quantile(values, q):.3g}",
                )
            ax.legend(fontsize="small")
        ax.set_xlabel(label)
        ax.set_ylabel("vehicles")
        ax.grid(True, alpha=0.3)
    n_fail = int(np.count_nonzero(result.failed))
    fig.suptitle(
        title
        or f"{len(result.failed)} vehicles, {n_fail} failed (lost the path "
        f"or diverged)\n{scenario(result.config)}"
    )
    return fig
