"""flock: teach an agent to flock, from Reynolds-expert data to Double DQN.

Importing flock registers the gymnasium environments ``flock/Flock-v0`` (the nine discrete
actions) and ``flock/FlockContinuous-v0`` (the agent's velocity in ``Box(-1, 1, (2,))``, docs/spec.md, section 7;
gymnasium's ``LunarLanderContinuous`` convention: the same env with ``continuous=True``).
"""

from __future__ import annotations

import os
from importlib.metadata import PackageNotFoundError, version

# MKL's matrix products may round differently with their operands' memory alignment, so a
# seed's member of an ensemble could drift from the same seed run alone (seen with AVX2 on
# AMD EPYC). Strict conditional numerical reproducibility keeps the bits; MKL reads it at
# its first call, so it must be set before flock runs any torch maths. A user's own value wins.
os.environ.setdefault("MKL_CBWR", "AUTO,STRICT")

import gymnasium as gym

try:
    __version__ = version("flock")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

ENV_ID = "flock/Flock-v0"
CONTINUOUS_ENV_ID = "flock/FlockContinuous-v0"

for _id, _kwargs in ((ENV_ID, {}), (CONTINUOUS_ENV_ID, {"continuous": True})):
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="flock.envs.boids:FlockEnv",
            vector_entry_point="flock.envs.boids:FlockVectorEnv",
            max_episode_steps=50,
            kwargs=_kwargs,
        )

__all__ = ["CONTINUOUS_ENV_ID", "ENV_ID", "__version__"]
