"""The paper's experiments and ours, as studies that compute and return data.

Each module registers one experiment (:mod:`.fig4`, :mod:`.fig5`, :mod:`.fig6`,
:mod:`.sampling`, :mod:`.robustness`, :mod:`.sensing`, :mod:`.compare`, :mod:`.arrival`);
:mod:`.base` is the registry, :mod:`.paper` the paper's setup, :mod:`.parking` the
linearisation of the loop at rest and :mod:`.verdicts` the rules that decide the verdicts
on the claims (each experiment's ``metrics["verdict"]``). Rendering (figures, tables, the
verdicts in words) is in :mod:`agvsmc.report`.
"""

from .base import (
    EXPERIMENTS,
    Experiment,
    Option,
    StudyResult,
    register_experiment,
    resolve_options,
    run_experiment,
)

# each experiment's module registers it, in the order of the report
from . import fig4, fig5, fig6, sampling, robustness, sensing, compare, arrival, margins  # noqa: F401

__all__ = [
    "EXPERIMENTS",
    "Experiment",
    "Option",
    "StudyResult",
    "register_experiment",
    "resolve_options",
    "run_experiment",
]
