"""Controllers: the contract and registry (:mod:`.base`), the outer position loop (Eq 5-16,
:mod:`.outer_loop`), the inner sliding mode loop (Eq 45-50 and the discrete-time design,
:mod:`.inner_loop`) and the double closed-loop SMC built from them (:mod:`.smc`)."""

from .base import (
    CONTROLLERS,
    ControlOutput,
    Controller,
    ControllerChoice,
    ControllerSpec,
    MAX_RATE_HZ,
    NoOptions,
    MIN_RATE_HZ,
    check_state,
    controller_spec,
    make_controller,
    option_fields,
    register_controller,
)
from .._jit import inlined_twin, twin
from .design_rule import inner_bandwidth, rule_gains
from .robust import Envelope, RobustTuning, disturbance_bounds
from .smc import (
    Gains,
    NominalDrive,
    SMCController,
    SMCDesign,
    SMCMemory,
    SMCOptions,
    ZOHModel,
    smc_step,
)
from .baseline import BaselineOptions, BaselineTuning
from .kanayama import KanayamaController
from .pure_pursuit import PurePursuitController
from .lqr import LQRController
from . import conventional  # noqa: F401 - registers smc-sign and smc-boundary

__all__ = [
    "CONTROLLERS",
    "ControlOutput",
    "Controller",
    "ControllerSpec",
    "MAX_RATE_HZ",
    "MIN_RATE_HZ",
    "check_state",
    "controller_spec",
    "option_fields",
    "make_controller",
    "register_controller",
    "Gains",
    "inner_bandwidth",
    "rule_gains",
    "SMCMemory",
    "NominalDrive",
    "SMCController",
    "RobustTuning",
    "Envelope",
    "disturbance_bounds",
    "SMCDesign",
    "ZOHModel",
    "smc_step",
    "twin",
    "inlined_twin",
    "BaselineTuning",
    "KanayamaController",
    "PurePursuitController",
    "LQRController",
    "SMCOptions",
    "BaselineOptions",
    "ControllerChoice",
    "NoOptions",
]
