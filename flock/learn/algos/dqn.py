"""Vanilla DQN (Mnih et al. 2015): Double DQN with the target net both picking and evaluating.

The comparison the paper implies: without decoupling selection from evaluation,
``max_a Q_target(s', a)`` overestimates. Everything else (network, replay,
exploration, settings) is :class:`~flock.learn.algos.ddqn.DoubleDQN`'s.
"""

from __future__ import annotations

import torch

from flock.learn.algos.ddqn import DoubleDQN


def dqn_target(
    target_next: torch.Tensor, rewards: torch.Tensor, terminated: torch.Tensor, gamma: float
) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * max_a Q_target(s', a): the target net picks and evaluates."""
    return rewards + gamma * (1.0 - terminated.float()) * target_next.max(-1).values


class DQN(DoubleDQN):
    """DQN on the Table 2 Q-network; ``--algo dqn``."""

    name = "dqn"

    def td_target(
        self,
        online_next: torch.Tensor,
        target_next: torch.Tensor,
        rewards: torch.Tensor,
        terminated: torch.Tensor,
    ) -> torch.Tensor:
        return dqn_target(target_next, rewards, terminated, self.gamma)

    def all_target(
        self, online_next: torch.Tensor, target_next: torch.Tensor, rewards: torch.Tensor
    ) -> torch.Tensor:
        return rewards + self.gamma * target_next.max(-1).values
