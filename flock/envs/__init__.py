"""Gymnasium environments over the boids world: one world, and a natively batched vector env."""

from flock.envs.boids import AutoresetMode, FlockEnv, FlockVectorEnv, observation_dim, observation_space

__all__ = ["AutoresetMode", "FlockEnv", "FlockVectorEnv", "observation_dim", "observation_space"]
