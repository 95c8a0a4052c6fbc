"""agvsmc: trajectory-tracking sliding mode control of differential-drive AGVs.

Implements and verifies Han, Cheng, Xu, "Trajectory Tracking Control of AGV Based on
Sliding Mode Control With the Improved Reaching Law", IEEE Access 7 (2019).

Subpackages, by concept: :mod:`agvsmc.laws` (reaching laws, Eq 34-44),
:mod:`agvsmc.plant` (frames and the vehicle, Eq 1-4, 17-33), :mod:`agvsmc.control`
(controllers, Eq 5-16, 45-50), :mod:`agvsmc.paths` (references, Eq 53-55),
:mod:`agvsmc.sim` (simulation, batch engine, Monte Carlo), :mod:`agvsmc.studies` (the
paper's experiments) and :mod:`agvsmc.report` (figures and the report). The names below
are the public API.
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("agvsmc")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

from .errors import AgvsmcError, NumericalError, ParameterError  # noqa: E402
from .laws import (  # noqa: E402
    LAWS, ConstantLaw, DoublePowerLaw, ExponentialLaw, ImprovedLaw, PowerLaw,
    QuickPowerLaw, ReachingLaw, ReachingTrajectory, make_law, register_law,
)
from .plant import DiscretePlant, State, VehicleParams  # noqa: E402
from .paths import (Reference, Setpoint, Trajectory, WaypointPath,  # noqa: E402
                    make_trajectory)
from .control import (  # noqa: E402
    CONTROLLERS, ControlOutput, Controller, Gains, SMCController, make_controller,
    register_controller,
)
from .sim import (  # noqa: E402
    DivergenceError, Disturbance, Noise, RunConfig, SimulationResult, Uncertainty,
    run_batch, run_montecarlo, simulate,
)

__all__ = [
    "__version__", "AgvsmcError", "NumericalError", "ParameterError",
    "LAWS", "ReachingLaw", "ReachingTrajectory", "make_law", "register_law", "ConstantLaw",
    "ExponentialLaw", "PowerLaw", "QuickPowerLaw", "DoublePowerLaw", "ImprovedLaw",
    "VehicleParams", "State", "DiscretePlant",
    "Reference", "Setpoint", "Trajectory", "WaypointPath", "make_trajectory",
    "CONTROLLERS", "Controller", "ControlOutput", "Gains", "SMCController",
    "make_controller", "register_controller",
    "DivergenceError", "Disturbance", "Noise", "RunConfig", "SimulationResult",
    "Uncertainty", "run_batch", "run_montecarlo", "simulate",
]
