"""The Reynolds expert a* (SPEC section 4) as batched pure functions, and the labels learners take.

For a batch of worlds ``(E, N, 2)`` :func:`label` gives every action's one-step
reward, the continuous Reynolds velocity and a* (best reward; ties to the action
nearest the Reynolds velocity, then the lowest index). Datasets store the full
world at every step, so any of these can be recomputed from a dataset later:
:func:`dataset_action_rewards` does that for behaviour cloning's soft targets.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from flock.config import EnvConfig
from flock.dynamics import Backend, Dynamics
from flock.sim import Labels


def label(
    positions: np.ndarray, velocities: np.ndarray, cfg: EnvConfig, backend: Backend = "numba"
) -> Labels:
    """Every action's next world and one-step reward, the Reynolds velocity and a*, for (E, N, 2) worlds."""
    return Dynamics(cfg, backend).label(positions, velocities)


def expert_action(positions: np.ndarray, velocities: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """a* (E,) for a batch of worlds."""
    return label(positions, velocities, cfg).expert_action


def soft_targets(rewards: np.ndarray, temperature: float) -> np.ndarray:
    """Action probabilities ``softmax((r_k - max r) / temperature)`` over the 9 one-step rewards.

    Near-ties share the probability, so a learner is not pushed hard between actions
    that are worth the same; ``temperature -> 0`` gives a one-hot a* (up to ties).
    """
    if temperature <= 0:
        raise ValueError(f"temperature: must be > 0, got {temperature}")
    z = (rewards - rewards.max(-1, keepdims=True)) / temperature
    p = np.exp(z)
    return p / p.sum(-1, keepdims=True)


def dataset_action_rewards(
    paths: str | Path | Iterable[str | Path], cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nine one-step rewards of every stored state: ``(episode, step, rewards (M, 9))``.

    Recomputed from the world states a dataset stores, in the loader's order.
    """
    from flock.data import iter_episodes

    episodes, steps, rewards = [], [], []
    dyn = Dynamics(cfg)
    for ep in iter_episodes(paths, world=True):
        t = ep.num_steps
        rewards.append(dyn.label(ep.positions[:t], ep.velocities[:t]).rewards)
        episodes.append(np.full(t, ep.episode, np.int64))
        steps.append(ep.step)
    return np.concatenate(episodes), np.concatenate(steps), np.concatenate(rewards)
