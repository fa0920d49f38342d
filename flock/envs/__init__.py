"""Environments over the boids world: one learner (gymnasium, one world and a natively batched vector env)
and k learners (a natively batched vector env and a PettingZoo ``ParallelEnv``, docs/many_learners.md)."""

from typing import Any

from flock.envs.boids import AutoresetMode, FlockEnv, FlockVectorEnv, observation_dim, observation_space
from flock.envs.learners import FoldedLearnersEnv, LearnersVectorEnv

__all__ = [
    "AutoresetMode",
    "FlockEnv",
    "FlockParallelEnv",
    "FlockVectorEnv",
    "FoldedLearnersEnv",
    "LearnersVectorEnv",
    "observation_dim",
    "observation_space",
]


def __getattr__(name: str) -> Any:
    if name == "FlockParallelEnv":  # imports pettingzoo only when asked for
        from flock.envs.parallel import FlockParallelEnv

        return FlockParallelEnv
    raise AttributeError(f"module 'flock.envs' has no attribute {name!r}")
