"""The paper's experiments and ours, as studies that compute and return data.

Each module registers one experiment (:mod:`.fig4`, :mod:`.fig5`, :mod:`.fig6`,
:mod:`.sampling`, :mod:`.robustness`, :mod:`.sensing`, :mod:`.compare`); :mod:`.base` is the registry and :mod:`.paper` the
paper's setup. Rendering (figures, tables, verdicts) is in :mod:`agvsmc.report`.
"""

from .base import (EXPERIMENTS, Experiment, Option, StudyResult, register_experiment,
                   resolve_options, run_experiment)
from . import fig4, fig5, fig6, sampling, robustness, sensing, compare  # noqa: F401  (registration)

__all__ = ["EXPERIMENTS", "Experiment", "Option", "StudyResult", "register_experiment",
           "resolve_options", "run_experiment"]
