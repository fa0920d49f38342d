"""flock: teach an agent to flock, from Reynolds-expert data to Double DQN.

Importing flock registers the gymnasium environment ``flock/Flock-v0``.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

import gymnasium as gym

try:
    __version__ = version("flock")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

ENV_ID = "flock/Flock-v0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="flock.envs.boids:FlockEnv",
        vector_entry_point="flock.envs.boids:FlockVectorEnv",
        max_episode_steps=50,
    )

__all__ = ["ENV_ID", "__version__"]
