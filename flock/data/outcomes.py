"""Every action's outcome for stored states: the dataset side of :func:`flock.world.expert.action_outcomes`.

Datasets store the full world at every step and the dynamics are deterministic,
so the reward and next observation of any action can be recomputed later.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from flock.config import EnvConfig
from flock.data.loader import Transitions
from flock.data.reader import iter_episodes
from flock.errors import FlockError
from flock.records import VelocityOutcomes
from flock.world.dynamics import Dynamics
from flock.world.expert import action_outcomes
from flock.world.spaces import OBS_DIM


def dataset_action_outcomes(
    paths: str | Path | Iterable[str | Path], cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`action_outcomes` of every stored state: ``(episode, step, rewards, next_obs)``, in the loader's order."""
    episodes, steps, rewards, next_obs = [], [], [], []
    for ep in iter_episodes(paths, world=True):
        t = ep.num_steps
        r, o = action_outcomes(ep.positions[:t], ep.velocities[:t], cfg, radii=ep.radii)  # each step's radii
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
    at = _match(episode, step, rows)
    return rewards[at], next_obs[at]


def _match(episode: np.ndarray, step: np.ndarray, rows: Transitions) -> np.ndarray:
    """For each of ``rows``, its index among stored states keyed by (episode, step).

    FlockError if one is missing, or if two stored states share a key (datasets whose episode numbers overlap).
    """
    span = int(max(step.max(initial=0), rows.step.max(initial=0))) + 1
    keys = episode * span + step
    order = np.argsort(keys, kind="stable")
    same = np.flatnonzero(keys[order][1:] == keys[order][:-1])
    if len(same):
        raise FlockError(
            f"episode {int(keys[order][same[0]] // span)} is in more than one of the given datasets, so their "
            "stored worlds cannot be matched to their rows; give datasets whose episode numbers do not overlap"
        )
    want = rows.episode * span + rows.step
    at = np.searchsorted(keys[order], want)
    at = np.minimum(at, max(len(keys) - 1, 0))
    if len(keys) == 0 or not np.array_equal(keys[order][at], want):
        raise FlockError("the dataset's world states do not cover its transitions")
    return order[at]


def row_worlds(
    paths: str | Path | Iterable[str | Path], rows: Transitions, cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stored world each of ``rows`` started from: positions and velocities (M, N, 2), radii (M, 2)."""
    episodes, steps, positions, vels, radii = [], [], [], [], []
    for ep in iter_episodes(paths, world=True):
        t = ep.num_steps
        positions.append(ep.positions[:t])
        vels.append(ep.velocities[:t])
        episodes.append(np.full(t, ep.episode, np.int64))
        steps.append(ep.step)
        own = getattr(ep, "radii", None)
        radii.append(np.broadcast_to(
            np.asarray(own if own is not None else (cfg.inner_radius, cfg.outer_radius), np.float64), (t, 2)
        ))  # fmt: skip
    at = _match(np.concatenate(episodes), np.concatenate(steps), rows)
    pos, vel, rad = (np.ascontiguousarray(np.concatenate(x)[at]) for x in (positions, vels, radii))
    return pos, vel, rad


def velocity_outcomes(
    paths: str | Path | Iterable[str | Path], rows: Transitions, velocities: np.ndarray, cfg: EnvConfig
) -> VelocityOutcomes:
    """The reward (M, K) and next observation (M, K, 11, float32) of the agent moving by each of ``velocities``
    (M, K, 2) from the stored world of each of ``rows`` (any velocity's outcome, not just the one taken),
    with those worlds."""
    m, k = velocities.shape[:2]
    if velocities.shape != (len(rows), k, 2):
        raise ValueError(f"velocities: expected ({len(rows)}, K, 2), got {velocities.shape}")
    pos, vel, rad = row_worlds(paths, rows, cfg)
    dyn = Dynamics(cfg)
    outs = [dyn.transition_velocities(pos, vel, velocities[:, j], rad) for j in range(k)]
    rewards = np.stack([o.reward for o in outs], 1) if k else np.zeros((m, 0))
    next_obs = np.stack([o.obs for o in outs], 1) if k else np.zeros((m, 0, OBS_DIM))
    return VelocityOutcomes(velocities, rewards, next_obs.astype(np.float32), pos, vel, rad)
