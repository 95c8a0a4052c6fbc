"""Figures of reaching laws (:meth:`ReachingTrajectory.plot`). Each function returns a
:class:`matplotlib.figure.Figure`, built on the object-oriented API (no pyplot state,
never shown).
"""

from __future__ import annotations

from typing import Sequence

from matplotlib.figure import Figure

__all__ = ["plot_reaching"]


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
