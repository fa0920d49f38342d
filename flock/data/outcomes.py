"""Every action's outcome for stored states: the dataset side of :func:`flock.world.expert.action_outcomes`.

Datasets store the full world at every step and the dynamics are deterministic,
so the reward and next observation of any action can be recomputed later.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flock.config import EnvConfig
from flock.data.loader import Transitions, dataset_learners
from flock.data.reader import iter_episodes
from flock.errors import FlockError
from flock.records import VelocityOutcomes
from flock.world.dynamics import Dynamics
from flock.world.expert import action_outcomes, learner_outcomes
from flock.world.spaces import ACTIONS, OBS_DIM


def dataset_action_outcomes(
    paths: str | Path | Iterable[str | Path], cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`action_outcomes` of every stored state: ``(episode, step, rewards, next_obs)``, in the loader's order.

    In a dataset of k learners a state is one learner's at one step: its nine actions are stepped
    with every other learner keeping the action it took (:func:`learner_outcomes`).
    """
    episode, _, step, rewards, next_obs = _state_outcomes(paths, cfg)
    return episode, step, rewards, next_obs


def _state_outcomes(
    paths: str | Path | Iterable[str | Path], cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(episode, learner, step, rewards, next_obs)`` of every stored state, in the loader's order."""
    if dataset_learners(paths) == 1:
        episodes, steps, rewards, next_obs = [], [], [], []
        for ep in iter_episodes(paths, world=True):
            t = ep.num_steps
            r, o = action_outcomes(
                ep.positions[:t], ep.velocities[:t], cfg, radii=ep.radii
            )  # each step's radii
            rewards.append(r)
            next_obs.append(o)
            episodes.append(np.full(t, ep.episode, np.int64))
            steps.append(ep.step)
        episode = np.concatenate(episodes)
        return (
            episode,
            np.zeros_like(episode),
            np.concatenate(steps),
            np.concatenate(rewards),
            np.concatenate(next_obs),
        )
    s = _row_states(paths, cfg)
    rewards, next_obs = learner_outcomes(
        s.positions, s.velocities, s.learner_vel, s.learner, ACTIONS, cfg, s.radii
    )
    return s.episode, s.learner, s.step, rewards, next_obs


def outcomes_for_rows(
    paths: str | Path | Iterable[str | Path], rows: Transitions, cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`action_outcomes` of these loaded rows (any split or order), matched by (episode, learner, step)."""
    episode, learner, step, rewards, next_obs = _state_outcomes(paths, cfg)
    at = _match(episode, learner, step, rows)
    return rewards[at], next_obs[at]


def _match(episode: np.ndarray, learner: np.ndarray, step: np.ndarray, rows: Transitions) -> np.ndarray:
    """For each of ``rows``, its index among stored states keyed by (episode, learner, step).

    FlockError if one is missing, or if two stored states share a key (datasets whose episode numbers overlap).
    """
    span = int(max(step.max(initial=0), rows.step.max(initial=0))) + 1
    k = int(max(learner.max(initial=0), rows.learner.max(initial=0))) + 1
    keys = (episode * k + learner) * span + step
    order = np.argsort(keys, kind="stable")
    same = np.flatnonzero(keys[order][1:] == keys[order][:-1])
    if len(same):
        raise FlockError(
            f"episode {int(keys[order][same[0]] // (span * k))} is in more than one of the given datasets, so their "
            "stored worlds cannot be matched to their rows; give datasets whose episode numbers do not overlap"
        )
    want = (rows.episode * k + rows.learner) * span + rows.step
    at = np.searchsorted(keys[order], want)
    at = np.minimum(at, max(len(keys) - 1, 0))
    if len(keys) == 0 or not np.array_equal(keys[order][at], want):
        raise FlockError("the dataset's world states do not cover its transitions")
    return order[at]


@dataclass(frozen=True)
class _States:
    """Every stored state: its key, the world it started from, and the velocities the learners took there."""

    episode: np.ndarray  # (M,)
    learner: np.ndarray  # (M,)
    step: np.ndarray  # (M,)
    positions: np.ndarray  # (M, N, 2)
    velocities: np.ndarray  # (M, N, 2)
    radii: np.ndarray  # (M, 2)
    learner_vel: np.ndarray  # (M, k, 2): a learner's velocity after a step is the one it took


def _row_states(paths: str | Path | Iterable[str | Path], cfg: EnvConfig) -> _States:
    k = dataset_learners(paths)
    parts: dict[str, list[np.ndarray]] = {name: [] for name in _States.__dataclass_fields__}
    for ep in iter_episodes(paths, world=True):
        t = ep.num_steps
        own = getattr(ep, "radii", None)
        parts["episode"].append(np.full(t, ep.episode, np.int64))
        parts["learner"].append(np.full(t, ep.learner, np.int64))
        parts["step"].append(ep.step)
        parts["positions"].append(ep.positions[:t])
        parts["velocities"].append(ep.velocities[:t])
        parts["radii"].append(np.broadcast_to(
            np.asarray(own if own is not None else (cfg.inner_radius, cfg.outer_radius), np.float64), (t, 2)
        ))  # fmt: skip
        parts["learner_vel"].append(ep.velocities[1 : t + 1, :k])
    return _States(**{name: np.concatenate(x) for name, x in parts.items()})


def _states_of_rows(paths: str | Path | Iterable[str | Path], rows: Transitions, cfg: EnvConfig) -> _States:
    """The stored state of each of ``rows``, in their order (contiguous copies)."""
    s = _row_states(paths, cfg)
    at = _match(s.episode, s.learner, s.step, rows)
    return _States(
        **{name: np.ascontiguousarray(getattr(s, name)[at]) for name in _States.__dataclass_fields__}
    )


def row_worlds(
    paths: str | Path | Iterable[str | Path], rows: Transitions, cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stored world each of ``rows`` started from: positions and velocities (M, N, 2), radii (M, 2)."""
    s = _states_of_rows(paths, rows, cfg)
    return s.positions, s.velocities, s.radii


def velocity_outcomes(
    paths: str | Path | Iterable[str | Path], rows: Transitions, velocities: np.ndarray, cfg: EnvConfig
) -> VelocityOutcomes:
    """The reward (M, K) and next observation (M, K, 11, float32) of the agent moving by each of ``velocities``
    (M, K, 2) from the stored world of each of ``rows`` (any velocity's outcome, not just the one taken),
    with those worlds."""
    m, k = velocities.shape[:2]
    if velocities.shape != (len(rows), k, 2):
        raise ValueError(f"velocities: expected ({len(rows)}, K, 2), got {velocities.shape}")
    s = _states_of_rows(paths, rows, cfg)
    pos, vel, rad = s.positions, s.velocities, s.radii
    if s.learner_vel.shape[1] > 1:  # several learners: the others keep the velocities they took
        rewards, next_obs = learner_outcomes(pos, vel, s.learner_vel, s.learner, velocities, cfg, rad)
        return VelocityOutcomes(velocities, rewards, next_obs, pos, vel, rad)
    dyn = Dynamics(cfg)
    outs = [dyn.transition_velocities(pos, vel, velocities[:, j], rad) for j in range(k)]
    rewards = np.stack([o.reward for o in outs], 1) if k else np.zeros((m, 0))
    next_obs = np.stack([o.obs for o in outs], 1) if k else np.zeros((m, 0, OBS_DIM))
    return VelocityOutcomes(velocities, rewards, next_obs.astype(np.float32), pos, vel, rad)
