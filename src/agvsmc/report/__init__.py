"""Reports: figures (:mod:`.plots`), Markdown tables (:mod:`.tables`), one section per
experiment with the verdicts on the paper's claims in words (:mod:`.sections`; the
experiments decide them, :mod:`agvsmc.studies.verdicts`), and
:func:`reproduce`, which runs the experiments and writes everything at once."""

from .plots import (
    plot_montecarlo,
    plot_paths,
    plot_reaching,
    plot_responses,
    plot_robustness,
    plot_sampling,
    plot_tracking,
)
from .reproduce import output_names, render_report, reproduce, stage_reproduction
from .runs import run_summary
from .sections import SECTION_FIGURES, SECTIONS, Section
from .tables import markdown_table

__all__ = [
    "plot_montecarlo",
    "plot_paths",
    "plot_reaching",
    "plot_responses",
    "plot_robustness",
    "plot_sampling",
    "plot_tracking",
    "render_report",
    "reproduce",
    "stage_reproduction",
    "output_names",
    "run_summary",
    "SECTIONS",
    "SECTION_FIGURES",
    "Section",
    "markdown_table",
]
