"""The losses and targets of every algorithm: pure functions of tensors, tested by hand.

Batches may carry leading member dimensions (an ensemble's (S, B, ...)): targets act
on the last axis, and losses average over the batch axis only, so each member gets
its own loss (S,) and summing them trains every member on its own gradient.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def bc_loss(logits: torch.Tensor, expert_actions: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the logits against a* (class indices) or soft targets (probabilities)."""
    return F.cross_entropy(logits, expert_actions)


def double_dqn_target(
    online_next: torch.Tensor,
    target_next: torch.Tensor,
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a)).

    Truncation is not termination: a time-limited step bootstraps (docs/spec.md, section 5).
    """
    best = online_next.argmax(-1, keepdim=True)
    return rewards + gamma * (1.0 - terminated.float()) * target_next.gather(-1, best).squeeze(-1)


def all_actions_target(
    online_next: torch.Tensor, target_next: torch.Tensor, rewards: torch.Tensor, gamma: float
) -> torch.Tensor:
    """The Double DQN target of every action of a state: ``y[b, a]`` (B, 9).

    ``rewards`` (B, 9) are the nine one-step rewards and ``online_next``/``target_next``
    (B, 9, 9) the two nets' values of each action's next state. Nothing terminates in
    the flock world (episodes end by truncation), so every action bootstraps.
    """
    best = online_next.argmax(-1, keepdim=True)
    return rewards + gamma * target_next.gather(-1, best).squeeze(-1)


def td_loss(q_all: torch.Tensor, actions: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Huber loss between Q(s, a) and the target (PFRL's DoubleDQN default)."""
    q = q_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    return F.smooth_l1_loss(q, target, reduction="none").mean(-1)


def all_actions_loss(q_all: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Huber loss between every Q(s, a) (B, 9) and its all-action target (B, 9)."""
    return F.smooth_l1_loss(q_all, target, reduction="none").flatten(-2).mean(-1)


def cql_penalty(q_all: torch.Tensor, actions: torch.Tensor, floor: torch.Tensor | None = None) -> torch.Tensor:
    """Discrete CQL: mean of logsumexp_a Q(s, a) - Q(s, a_data); pushes down unseen actions.

    With ``floor`` (Cal-QL, Nakamoto et al. 2023; one value per state) the push-down term uses
    max(Q(s, a), floor(s)): no action is pushed below the behaviour's Monte-Carlo return.
    """
    pushed = q_all if floor is None else torch.maximum(q_all, floor.unsqueeze(-1))
    return (torch.logsumexp(pushed, -1) - q_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1)).mean(-1)


def mc_returns(rewards: torch.Tensor, gamma: float) -> torch.Tensor:
    """Discounted returns-to-go of whole episodes (..., T): ``G_t = sum_{k >= t} gamma^(k - t) r_k``.

    The sequence is one episode to its end, so nothing is bootstrapped: an episode cut by the time
    limit gets a lower bound of the value of the policy that acted, which is what Cal-QL's floor needs.
    """
    t = torch.arange(rewards.shape[-1], device=rewards.device)
    lag = (t[:, None] - t[None, :]).to(rewards.dtype)  # [k, t] = k - t
    discount = torch.where(lag >= 0, gamma**lag, torch.zeros_like(lag))
    return rewards @ discount


# -- continuous actions (TD3, DDPG, TD3+BC, continuous BC) ----------------------------------


def smoothed_target_actions(actions: torch.Tensor, noise: torch.Tensor, noise_clip: float) -> torch.Tensor:
    """TD3's target policy smoothing: ``clip(a' + clip(noise, -c, c), -1, 1)``."""
    return (actions + noise.clamp(-noise_clip, noise_clip)).clamp(-1.0, 1.0)


def td3_target(
    q_next: torch.Tensor, rewards: torch.Tensor, terminated: torch.Tensor, gamma: float
) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * min_c Q_target_c(s', a'); ``q_next`` (S, C, B), C = 1 for DDPG."""
    return rewards + gamma * (1.0 - terminated.float()) * q_next.min(-2).values


def policy_set_choice(
    start: torch.Tensor, new: torch.Tensor, q_start: torch.Tensor, q_new: torch.Tensor, margin: float
) -> torch.Tensor:
    """PEX's choice between two policies' velocities (Zhang et al. 2023), made greedy and conservative:
    the new policy's velocity where its value exceeds the start's by more than ``margin``, the start's
    elsewhere. ``start``, ``new`` (S, B, 2); ``q_start``, ``q_new`` (S, B) -> (S, B, 2)."""
    return torch.where((q_new > q_start + margin).unsqueeze(-1), new, start)


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Each member's sum over its critics of the mean squared TD error: ``q`` (S, C, B), ``target`` (S, B) -> (S,)."""
    return (q - target.unsqueeze(-2)).square().mean(-1).sum(-1)


def actor_loss(q: torch.Tensor) -> torch.Tensor:
    """The deterministic policy gradient's loss, ``-mean Q_1(s, pi(s))``: ``q`` (S, B) -> (S,)."""
    return -q.mean(-1)


def td3_bc_actor_loss(
    q: torch.Tensor, pi: torch.Tensor, target: torch.Tensor, alpha: float, bc_weight: float | torch.Tensor = 1.0
) -> torch.Tensor:
    """TD3+BC (Fujimoto & Gu 2021): ``-lambda * mean Q(s, pi(s)) + bc_weight * mean (pi(s) - a)^2``.

    ``lambda = alpha / mean |Q|`` over each member's minibatch, a constant (no gradient).
    ``q`` (S, B), ``pi`` and ``target`` (S, B, 2) -> (S,).
    """
    lam = alpha / q.abs().mean(-1).detach().clamp_min(1e-8)
    return -lam * q.mean(-1) + bc_weight * (pi - target).square().flatten(-2).mean(-1)


def regression_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Continuous BC: mean squared error of the velocity, over the batch and both coordinates."""
    return (pred - target).square().flatten(-2).mean(-1)
