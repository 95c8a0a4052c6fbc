"""agvsmc: trajectory-tracking sliding mode control of differential-drive AGVs.

Implements and verifies Han, Cheng, Xu, "Trajectory Tracking Control of AGV Based
on Sliding Mode Control With the Improved Reaching Law", IEEE Access 7 (2019).
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("agvsmc")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

from .errors import AgvsmcError, NumericalError, ParameterError  # noqa: E402
from .reaching import (  # noqa: E402
    LAWS, ConstantLaw, DoublePowerLaw, ExponentialLaw, ImprovedLaw, PowerLaw,
    QuickPowerLaw, ReachingLaw, ReachingTrajectory, make_law,
)
from .vehicle import VehicleParams  # noqa: E402
from .controller import Gains, SMCController, Setpoint  # noqa: E402
from .trajectories import Trajectory, make_trajectory  # noqa: E402
from .simulator import DivergenceError, SimulationResult, simulate  # noqa: E402

__all__ = [
    "__version__", "AgvsmcError", "NumericalError", "ParameterError",
    "LAWS", "ReachingLaw", "ReachingTrajectory", "make_law", "ConstantLaw",
    "ExponentialLaw", "PowerLaw", "QuickPowerLaw", "DoublePowerLaw", "ImprovedLaw",
    "VehicleParams", "Gains", "SMCController", "Setpoint", "Trajectory", "make_trajectory",
    "DivergenceError", "SimulationResult", "simulate",
]
