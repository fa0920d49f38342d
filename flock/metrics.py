"""Flocking metrics of a rollout (docs/spec.md, section 6), beside the reward.

Each metric is a function of a :class:`~flock.rollout.Rollout`, averaged over
every step of every world; step t is measured on the state after the agent's
t-th action (``obs[1:]``, ``positions[1:]``).
"""

from __future__ import annotations

import numpy as np

from flock.config import EnvConfig
from flock.records import Rollout, nearest_discrete
from flock.world import sim

METRIC_KEYS = (
    "mean_reward",
    "expert_agreement",
    "neighbour_fraction",
    "isolated_fraction",
    "alignment",
    "centre_distance",
    "separation_violations",
    "polarization",
)


def neighbour_fraction(r: Rollout) -> float:
    """Fraction of steps with at least one neighbour within R_o."""
    return float((r.obs[1:, :, 10] > 0).mean())


def alignment(r: Rollout) -> float:
    """Mean cosine between the agent's velocity and its neighbours' mean velocity.

    Over the steps with neighbours and both vectors non-zero; NaN when there are none.
    """
    v, a = r.obs[1:, :, 2:4].astype(np.float64), r.obs[1:, :, 4:6].astype(np.float64)
    nv, na = np.linalg.norm(v, axis=-1), np.linalg.norm(a, axis=-1)
    ok = (r.obs[1:, :, 10] > 0) & (nv > 0) & (na > 0)
    if not ok.any():
        return float("nan")
    return float(((v * a).sum(-1)[ok] / (nv[ok] * na[ok])).mean())


def centre_distance(r: Rollout) -> float:
    """Mean distance from the agent to the centre of mass of its neighbours (steps with neighbours)."""
    has = r.obs[1:, :, 10] > 0
    if not has.any():
        return float("nan")
    return float(np.linalg.norm(r.obs[1:, :, 6:8].astype(np.float64), axis=-1)[has].mean())


def separation_violations(r: Rollout, cfg: EnvConfig) -> float:
    """Fraction of steps with another member closer to the agent than R_i / 3 (each world's own R_i)."""
    d = np.linalg.norm(r.positions[1:, :, 1:] - r.positions[1:, :, :1], axis=-1)
    inner = r.radii[..., 0] if r.radii.size else cfg.inner_radius
    return float((d.min(-1) < inner / 3).mean())


def isolated_fraction(r: Rollout) -> float:
    """Fraction of steps without a neighbour within R_o: where only memory can help (docs/spec.md, section 8)."""
    return 1.0 - neighbour_fraction(r)


def expert_agreement(r: Rollout) -> float:
    """Fraction of steps where the action taken is a*.

    For continuous actions: where the discrete action nearest to the velocity taken
    (:func:`flock.records.nearest_discrete`) is a*.
    """
    taken = nearest_discrete(r.actions) if r.action_kind == "continuous" else r.actions
    return float((taken == r.expert_actions).mean())


def polarization(r: Rollout) -> float:
    """Mean over steps of |mean of the members' unit velocities| (1 = all aligned)."""
    return float(np.linalg.norm(sim.normalize(r.velocities[1:]).mean(-2), axis=-1).mean())


def flocking_metrics(r: Rollout, cfg: EnvConfig) -> dict[str, float]:
    """Every metric of :data:`METRIC_KEYS` for one rollout."""
    return {
        "mean_reward": float(r.returns.mean()),
        "expert_agreement": expert_agreement(r),
        "neighbour_fraction": neighbour_fraction(r),
        "isolated_fraction": isolated_fraction(r),
        "alignment": alignment(r),
        "centre_distance": centre_distance(r),
        "separation_violations": separation_violations(r, cfg),
        "polarization": polarization(r),
    }


def normalized_score(reward: float, random_reward: float, expert_reward: float) -> float:
    """Expert-normalised score (R - R_random) / (R_expert - R_random): 0 random, 1 expert."""
    span = expert_reward - random_reward
    if span == 0:
        raise ValueError("normalized_score: expert and random rewards are equal")
    return (reward - random_reward) / span
