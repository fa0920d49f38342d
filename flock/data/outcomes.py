"""Every action's outcome for stored states: the dataset side of :func:`flock.world.expert.action_outcomes`.

Datasets store the full world at every step and the dynamics are deterministic,
so the reward and next observation of any action can be recomputed later.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from flock.config import EnvConfig
from flock.data.dataset import Transitions, iter_episodes
from flock.errors import FlockError
from flock.world.expert import action_outcomes


def dataset_action_outcomes(
    paths: str | Path | Iterable[str | Path], cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`action_outcomes` of every stored state: ``(episode, step, rewards, next_obs)``, in the loader's order."""
    episodes, steps, rewards, next_obs = [], [], [], []
    for ep in iter_episodes(paths, world=True):
        t = ep.num_steps
        r, o = action_outcomes(ep.positions[:t], ep.velocities[:t], cfg)
        rewards.append(r)
        next_obs.append(o)
        episodes.append(np.full(t, ep.episode, np.int64))
        steps.append(ep.step)
    return np.concatenate(episodes), np.concatenate(steps), np.concatenate(rewards), np.concatenate(next_obs)


def outcomes_for_rows(
    paths: str | Path | Iterable[str | Path], rows: Transitions, cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`action_outcomes` of these loaded rows (any split or order), matched by (episode, step)."""
    episode, step, rewards, next_obs = dataset_action_outcomes(paths, cfg)
    span = int(step.max(initial=0)) + 1
    keys = episode * span + step
    order = np.argsort(keys, kind="stable")
    want = rows.episode * span + rows.step
    at = np.searchsorted(keys[order], want)
    if at.max(initial=0) >= len(keys) or not np.array_equal(keys[order][at], want):
        raise FlockError("the dataset's world states do not cover its transitions")
    return rewards[order][at], next_obs[order][at]
