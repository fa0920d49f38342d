"""Flocking metrics of a rollout (docs/spec.md, section 6), beside the reward.

Each metric is a function of a :class:`~flock.rollout.Rollout`, averaged over
every step of every world; step t is measured on the state after the agent's
t-th action (``obs[1:]``, ``positions[1:]``).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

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


#: Keys of :func:`flock_metrics`: measures of the whole flock, every member alike (docs/many_learners.md).
FLOCK_METRIC_KEYS = (
    "flock_polarization",
    "largest_cluster_fraction",
    "nearest_neighbour_distance",
    "flock_isolated_fraction",
    "flock_separation_violations",
)


def largest_clusters(within: np.ndarray) -> np.ndarray:
    """Size of the largest connected component of each graph ``within`` (M, N, N) bool (symmetric).

    The M graphs are one block-diagonal sparse graph, so one scipy call labels them all.
    """
    m, n = within.shape[:2]
    g, i, j = np.nonzero(within)
    graph = coo_matrix((np.ones(len(g), np.int8), (g * n + i, g * n + j)), shape=(m * n, m * n))
    _, labels = connected_components(graph, directed=False)
    labels = labels.reshape(m, n)
    labels -= labels.min(-1, keepdims=True)  # components are numbered block by block
    counts = np.zeros((m, n), np.int64)
    np.add.at(counts, (np.repeat(np.arange(m), n), labels.ravel()), 1)
    return counts.max(-1)


def flock_metrics(positions: np.ndarray, velocities: np.ndarray, radii: np.ndarray) -> dict[str, float]:
    """The flock measures of docs/many_learners.md over every member, averaged over every state given.

    ``positions``, ``velocities`` (S, E, N, 2) and each world's (inner, outer) ``radii``
    (S, E, 2), for S states of E worlds (a rollout's states after each step):

    - ``flock_polarization``: ``|mean of the members' unit velocities|`` (1 = all aligned);
    - ``largest_cluster_fraction``: the largest connected component of the graph "within
      R_o of each other", as a fraction of the population;
    - ``nearest_neighbour_distance``: each member's distance to its nearest other member;
    - ``flock_isolated_fraction``: members with no other member within R_o;
    - ``flock_separation_violations``: members with another member closer than R_i / 3.
    """
    s, e, n = positions.shape[:3]
    pos = positions.reshape(s * e, n, 2)
    d = np.sqrt(((pos[:, :, None] - pos[:, None]) ** 2).sum(-1))
    d[:, np.arange(n), np.arange(n)] = np.inf
    r = radii.reshape(s * e, 1, 1, 2)
    within = d <= r[..., 1]
    nearest = d.min(-1)
    return {
        "flock_polarization": float(np.linalg.norm(sim.normalize(velocities).mean(-2), axis=-1).mean()),
        "largest_cluster_fraction": float(largest_clusters(within).mean() / n),
        "nearest_neighbour_distance": float(nearest.mean()),
        "flock_isolated_fraction": float((~within.any(-1)).mean()),
        "flock_separation_violations": float((nearest < r[..., 0, 0] / 3).mean()),
    }
