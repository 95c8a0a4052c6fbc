"""The paper's setup (Sec IV), in one place: which laws its figures compare and which
references Fig 6 tracks. The law parameters are the laws' defaults (Sec IV-A:
``alpha = 1.02, beta = 0.9, k1 = 1.5, k2 = 1.2, c'1 = 1.2, c'2 = 1.4``)."""

from __future__ import annotations

from ..control.smc import Gains
from ..laws import DoublePowerLaw, ImprovedLaw, QuickPowerLaw, ReachingLaw

__all__ = ["paper_laws", "PAPER_REFERENCES", "FIG6_POSE", "PAPER_GAINS"]

#: The gains of the paper's figures (Fig 5, Fig 6, the sampling study): the ``paper``
#: preset (docs/design-rule.md), whatever the default.
PAPER_GAINS = Gains(preset="paper")

#: Fig 6's references: Eq 53 (line), Eq 54 (sine), Eq 55 (function).
PAPER_REFERENCES = ("line", "sine", "function")
#: Initial pose of Fig 6 (the paper gives none; docs/paper-notes.md, F5).
FIG6_POSE = (0.0, 0.0, 0.0)


def paper_laws() -> list[ReachingLaw]:
    """Eq 34, 35 and 36 with the paper's parameters, in the paper's order."""
    return [QuickPowerLaw(), DoublePowerLaw(), ImprovedLaw()]
