"""Gymnasium environments of the tracking task (the optional extra ``agvsmc[gym]``).

:class:`AGVTrackingEnv` is one AGV following a path, the action the two wheel voltages or
a correction to a registered controller's (``residual=True``);
:class:`AGVTrackingVectorEnv` is many of them stepped together by a compiled kernel.
Importing this package registers the environment with gymnasium as :data:`ENV_ID`
(``gymnasium.make(ENV_ID)``; ``gymnasium.make_vec(ENV_ID, num_envs=N)`` gives the vector
environment). docs/gym.md has the task, the contract and the numbers.

Only this package imports gymnasium; without it, importing it raises :class:`ImportError`.
"""

try:
    import gymnasium
except ImportError:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError("agvsmc.envs needs gymnasium: pip install agvsmc[gym]") from None

from .tracking import (
    DEFAULT_DURATION,
    DEFAULT_RATE_HZ,
    STATUS_NAMES,
    AGVTrackingEnv,
    observation_names,
)
from .vector import AGVTrackingVectorEnv

__all__ = [
    "ENV_ID",
    "AGVTrackingEnv",
    "AGVTrackingVectorEnv",
    "observation_names",
    "STATUS_NAMES",
    "DEFAULT_RATE_HZ",
    "DEFAULT_DURATION",
]

#: The registered id: ``gymnasium.make(ENV_ID, **options)``.
ENV_ID = "agvsmc/AGVTracking-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="agvsmc.envs.tracking:AGVTrackingEnv",
        vector_entry_point="agvsmc.envs.vector:AGVTrackingVectorEnv",
    )
