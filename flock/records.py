"""The records that rollouts, datasets, replay and recordings share.

:class:`Rollout` is one episode in each of E worlds, every per-step array that
datasets, metrics and recordings need, with index t the state before step t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Rollout:
    """One episode in each of E worlds; T = episode steps, index t is the state before step t."""

    seeds: np.ndarray  # (E,)
    obs: np.ndarray  # (T+1, E, 11) float32
    actions: np.ndarray  # (T, E) int64, the action taken
    expert_actions: np.ndarray  # (T, E) int64, a* of obs[t]
    reynolds_velocity: np.ndarray  # (T, E, 2)
    rewards: np.ndarray  # (T, E)
    eps_f: np.ndarray  # (T, E)
    eps_g: np.ndarray  # (T, E)
    positions: np.ndarray  # (T+1, E, N, 2)
    velocities: np.ndarray  # (T+1, E, N, 2)

    @property
    def num_steps(self) -> int:
        return self.actions.shape[0]

    @property
    def num_worlds(self) -> int:
        return self.actions.shape[1]

    @property
    def returns(self) -> np.ndarray:
        """Episodic reward (E,)."""
        return self.rewards.sum(0)
