"""Gymnasium environments over the boids world: one world, and a natively batched vector env."""

from flock.envs.boids import FlockEnv, FlockVectorEnv, observation_space

__all__ = ["FlockEnv", "FlockVectorEnv", "observation_space"]
