"""The conventional first-order SMC, a baseline (docs/baselines.md): the SMC's surfaces
with the constant reaching law plus the switching gain sized from the uncertainty bound,
``ds/dt = -(k + K) sgn(s)``, or with a boundary layer ``-(k + K) sat(s / phi)``. Two
registrations of :class:`~agvsmc.control.smc.SMCController` whose law is fixed."""

from __future__ import annotations

from ..laws.classic import ConstantLaw
from .base import register_controller
from .smc import SMCController

__all__: list[str] = []

register_controller(
    "smc-sign",
    SMCController,
    mode="continuous",
    switching="sign",
    law=ConstantLaw(),
    description="conventional first-order SMC: ds/dt = -(k + K) sgn(s) (baseline)",
)
register_controller(
    "smc-boundary",
    SMCController,
    mode="continuous",
    switching="boundary",
    law=ConstantLaw(),
    description="conventional first-order SMC with a boundary layer (baseline)",
)
