"""The reward a learner trains on: the world's, the paper's reweighted, or ``flocking`` (docs/rewards.md).

The world always computes the paper's terms ``eps_f`` and ``eps_g`` (docs/spec.md,
section 3) and its own reward ``env.w_f * eps_f + env.w_g * eps_g``: that reward
defines a*, is what datasets store, and is what every score measures.
:func:`training_reward` turns a step's terms and next observation into the reward
of the ``reward`` section. It is a pure function of them, so the same numbers come
out online, from a dataset's stored rows, or from recomputed outcomes.
"""

from __future__ import annotations

import numpy as np

from flock.config import EnvConfig, RewardConfig


def is_world_reward(reward: RewardConfig, env: EnvConfig) -> bool:
    """True when ``reward`` is the world's own reward: the paper's, with the world's weights."""
    return reward.kind == "paper" and (reward.w_f, reward.w_g) == (env.w_f, env.w_g)


def describe(reward: RewardConfig) -> str:
    """One phrase naming a reward and its weights, for messages."""
    if reward.kind == "paper":
        return f"paper (w_f {reward.w_f:g}, w_g {reward.w_g:g})"
    return (
        f"flocking (alignment {reward.alignment:g}, cohesion {reward.cohesion:g}, "
        f"separation {reward.separation:g}, isolation {reward.isolation:g})"
    )


def flocking_terms(obs_next: np.ndarray, env: EnvConfig) -> dict[str, np.ndarray]:
    """The four terms of the ``flocking`` reward from next observations (..., 11): each is <= 0.

    - ``alignment``: ``cos(v', a') - 1`` with a neighbour (a zero velocity counts as cos 0), else 0;
    - ``cohesion``: ``-|c'| / R_o`` with a neighbour, else 0;
    - ``separation``: ``-(1 - |s'| / R_i)``, clipped to [-1, 0], with a neighbour inside ``R_i``
      (``s' != 0``), else 0;
    - ``isolation``: the paper's ``eps_g = -(grouping_offset + |p' - centre|)`` with no neighbour, else 0.

    ``R_i`` and ``R_o`` are the config's radii, so the reward is a function of the observation alone.
    """
    o = np.asarray(obs_next, dtype=np.float64)
    p, v, a, c, s, n = o[..., 0:2], o[..., 2:4], o[..., 4:6], o[..., 6:8], o[..., 8:10], o[..., 10]
    near = n > 0
    vn, an = np.linalg.norm(v, axis=-1), np.linalg.norm(a, axis=-1)
    both = (vn > 0) & (an > 0)
    cos = np.where(both, (v * a).sum(-1) / np.where(both, vn * an, 1.0), 0.0)
    s_len = np.linalg.norm(s, axis=-1)
    inner = s_len > 0
    ri = max(env.inner_radius, np.finfo(np.float64).tiny)
    dist = np.linalg.norm(p - env.size / 2.0, axis=-1)
    return {
        "alignment": np.where(near, cos - 1.0, 0.0),
        "cohesion": np.where(near, -np.linalg.norm(c, axis=-1) / env.outer_radius, 0.0),
        "separation": np.where(inner, -np.clip(1.0 - s_len / ri, 0.0, 1.0), 0.0),
        "isolation": np.where(near, 0.0, -(env.grouping_offset + dist)),
    }


def training_reward(
    reward: RewardConfig,
    env: EnvConfig,
    world_reward: np.ndarray,
    eps_f: np.ndarray,
    eps_g: np.ndarray,
    obs_next: np.ndarray,
) -> np.ndarray:
    """The reward of ``reward`` for steps with these terms and next observations (float64, the terms' shape).

    The world's own reward comes back unchanged (``world_reward`` itself), so the default
    trains on exactly the stored numbers.
    """
    if is_world_reward(reward, env):
        return world_reward
    if reward.kind == "paper":
        return reward.w_f * np.asarray(eps_f, np.float64) + reward.w_g * np.asarray(eps_g, np.float64)
    return flocking_reward(reward, obs_next, env)


def flocking_reward(reward: RewardConfig, obs_next: np.ndarray, env: EnvConfig) -> np.ndarray:
    """The ``flocking`` reward of next observations (..., 11): :func:`flocking_terms` with ``reward``'s weights."""
    t = flocking_terms(obs_next, env)
    return (
        reward.alignment * t["alignment"] + reward.cohesion * t["cohesion"]
        + reward.separation * t["separation"] + reward.isolation * t["isolation"]
    )  # fmt: skip
