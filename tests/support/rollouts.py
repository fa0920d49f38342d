"""Rollouts turned into what the loader returns, and continuous rollouts built by hand."""

from __future__ import annotations

import numpy as np

from flock.config import EnvConfig


def transitions_from_rollout(r):
    """A rollout's steps as flock.data.dataset.Transitions, episode-major (as the loader returns them)."""
    from flock.data.dataset import Transitions

    t_max, e = r.actions.shape

    def flat(x):
        return np.swapaxes(x, 0, 1).reshape(e * t_max, *x.shape[2:])

    last = np.tile((np.arange(t_max) == t_max - 1)[:, None], (1, e))
    return Transitions(
        obs=flat(r.obs[:-1]),
        actions=flat(r.actions),
        expert_actions=flat(r.expert_actions),
        reynolds_velocity=flat(r.reynolds_velocity),
        expert_velocity=flat(r.expert_velocity),
        radii=flat(r.radii),
        rewards=flat(r.rewards),
        eps_f=flat(r.eps_f),
        eps_g=flat(r.eps_g),
        terminated=np.zeros(e * t_max, bool),
        truncated=flat(last),
        next_obs=flat(r.obs[1:]),
        episode=np.repeat(np.arange(e), t_max),
        step=np.tile(np.arange(t_max), e),
        learner=np.zeros(e * t_max, np.int64),
    )


def outcomes_from_rollout(r, cfg: EnvConfig | None = None):
    """Every action's reward and next observation for the rows of ``transitions_from_rollout(r)``."""
    from flock.world.expert import action_outcomes

    t_max, e = r.actions.shape
    pos = np.swapaxes(r.positions[:-1], 0, 1).reshape(e * t_max, *r.positions.shape[2:])
    vel = np.swapaxes(r.velocities[:-1], 0, 1).reshape(e * t_max, *r.velocities.shape[2:])
    return action_outcomes(pos, vel, cfg or EnvConfig())


def continuous_rollout(worlds: int, seed: int = 0, steps: int = 50, members: int = 10) -> object:
    """A continuous rollout built by hand: random velocities and random worlds."""
    from flock.records import Rollout

    rng = np.random.default_rng(seed)
    t, e, n = steps, worlds, members
    return Rollout(
        seeds=np.arange(100, 100 + e, dtype=np.int64),
        obs=rng.normal(size=(t + 1, e, 11)).astype(np.float32),
        actions=rng.uniform(-1, 1, (t, e, 2)).astype(np.float32),
        expert_actions=rng.integers(0, 9, (t, e)),
        reynolds_velocity=rng.normal(size=(t, e, 2)),
        expert_velocity=rng.uniform(-1, 1, (t, e, 2)),
        radii=np.broadcast_to(rng.uniform([2, 6], [4, 14], (1, e, 2)), (t, e, 2)).copy(),
        rewards=rng.normal(size=(t, e)),
        eps_f=rng.normal(size=(t, e)),
        eps_g=rng.normal(size=(t, e)),
        positions=rng.uniform(0, 50, (t + 1, e, n, 2)),
        velocities=rng.normal(size=(t + 1, e, n, 2)),
    )


def continuous_meta(**kw: object) -> dict[str, object]:
    """Shard metadata for hand-built continuous rollouts; ``kw`` overrides."""
    from flock.data import dataset as fd

    return (
        {k: "1" for k in fd.DATASET_KEYS}
        | {"schema_version": fd.SCHEMA_VERSION, "config": "{}", "num_members": 10}
        | kw
    )
