"""The plant: frames (Eq 1-2), the AGV with its DC motors (Eq 3-4, 17-33) and its exact
zero-order-hold propagation.

The plant contract (docs/plant.md): the state is a :class:`State` of 7 floats, the inputs
are the two armature voltages held over the sample period, and one step is
:func:`plant_step` on a :class:`DiscretePlant` built from a :class:`VehicleParams` and the
period. The simulator, the batch engine and a user's own loop all propagate the plant
with exactly this function.
"""

from .frames import vehicle_to_world, world_to_vehicle, wrap_angle, wrap_angle_scalar
from .vehicle import (
    MIN_ELECTRICAL_TIME_CONSTANT,
    PHYSICAL,
    STATE_NAMES,
    State,
    VehicleParams,
    attitude_inertia,
    linear_model,
    model_coefficients,
    speed_inertia,
    state_derivative,
)
from .discrete import DiscretePlant, expm_small, plant_coefficients, plant_step, quadrature_nodes
from .datasheet import Datasheet
from .effects import PlantEffects
from .slip import Slip

__all__ = [
    "wrap_angle",
    "wrap_angle_scalar",
    "world_to_vehicle",
    "vehicle_to_world",
    "VehicleParams",
    "State",
    "PHYSICAL",
    "STATE_NAMES",
    "MIN_ELECTRICAL_TIME_CONSTANT",
    "speed_inertia",
    "attitude_inertia",
    "model_coefficients",
    "linear_model",
    "state_derivative",
    "DiscretePlant",
    "Datasheet",
    "PlantEffects",
    "Slip",
    "plant_step",
    "plant_coefficients",
    "quadrature_nodes",
    "expm_small",
]
