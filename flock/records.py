"""The records that rollouts, datasets, replay and recordings share: one field table, three records.

The field table (:data:`FIELDS`, in :mod:`flock.record_fields` and re-exported here)
gives every per-step field its name, its shape per step (or per state), its dtype
and what it holds, in which units; which fields are world state (every member's,
stored apart by datasets) and which only stored records carry. Three records carry
those fields, with different leading axes:

- :class:`Rollout`: ``(T, E)`` per step, ``(T+1, E)`` per state, E worlds;
  ``seeds`` and every field that is not ``stored``.
- :class:`Episode`: ``(T,)`` per step, ``(T+1,)`` per state, one stored episode;
  ``episode``, ``seed``, every field, ``episode_return``, ``path`` and ``learner``.
- :class:`Transitions`: ``(M,)``, one row a step of some episode; every field but
  the world state, ``obs`` cut into ``obs`` and ``next_obs``, ``episode`` and ``learner``.

A :class:`LearnersRollout` (k learners a world, docs/many_learners.md) is stored as k
episodes a world, one per learner (:func:`learners_rollout_to_episodes`,
:func:`episodes_to_learners_rollout`).

The records are written out as dataclasses (readable, and checked by type
checkers); ``tests/test_records.py`` fails if one of them and the table drift
apart. The conversions between them (:func:`rollout_to_episodes`,
:func:`episodes_to_rollout`, :func:`episodes_to_transitions`,
:func:`rollout_to_transitions`) are pure numpy.

**Actions** are of one of two kinds (:data:`ACTION_KINDS`): ``"discrete"``, an
index int64 with shape ``()`` per step, or ``"continuous"``, the agent's velocity
float32 with shape ``(2,)`` per step (:data:`ACTION_FIELDS`). A record's
``action_kind`` is read off the shape of its ``actions``, so it cannot
disagree with them. ``expert_actions`` is the discrete a* and ``expert_velocity`` the
continuous a*_c (docs/spec.md, section 7) in both kinds, so discrete and continuous datasets carry the same labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from dataclasses import fields as dataclass_fields
from pathlib import Path
from typing import Any

import numpy as np

from flock.record_fields import (
    ACTION_FIELDS,
    ACTION_KINDS,
    FIELDS,
    FIELDS_BY_NAME,
    ActionKind,
    Field,
    action_kind_of,
    action_velocities,
    fields_for,
    nearest_discrete,
)
from flock.world.spaces import OBS_DIM, OBS_DIM_WITH_RADII

__all__ = [
    "ACTION_FIELDS",
    "ACTION_KINDS",
    "FIELDS",
    "FIELDS_BY_NAME",
    "WORLD_WIDE",
    "ActionKind",
    "Episode",
    "Field",
    "LearnersRollout",
    "Rollout",
    "Transitions",
    "action_kind_of",
    "action_velocities",
    "check_rollout",
    "episodes_to_learners_rollout",
    "episodes_to_rollout",
    "episodes_to_transitions",
    "fields_for",
    "learners_rollout_to_episodes",
    "nearest_discrete",
    "rollout_to_episodes",
    "rollout_to_transitions",
    "truncation_flags",
    "without_observed_radii",
]


# -- the records ------------------------------------------------------------------------


@dataclass
class Rollout:
    """One episode in each of E worlds; T = episode steps, index t is the state before step t.

    Shapes and dtypes are those of :data:`FIELDS` with leading ``(T, E)`` (or ``(T+1, E)``).
    """

    seeds: np.ndarray  # (E,) int64, world e starts as FlockEnv().reset(seed=seeds[e])
    obs: np.ndarray  # (T+1, E, 11) float32; (T+1, E, 13) with env.observe_radii: the radii appended
    actions: np.ndarray  # (T, E) int64 (discrete) or (T, E, 2) float32 (continuous), the action taken
    expert_actions: np.ndarray  # (T, E) int64, a* of obs[t]
    reynolds_velocity: np.ndarray  # (T, E, 2) float64
    expert_velocity: np.ndarray  # (T, E, 2) float64, a*_c of obs[t]
    radii: np.ndarray  # (T, E, 2) float64, each world's (inner, outer)
    rewards: np.ndarray  # (T, E) float64
    eps_f: np.ndarray  # (T, E) float64
    eps_g: np.ndarray  # (T, E) float64
    positions: np.ndarray  # (T+1, E, N, 2) float64
    velocities: np.ndarray  # (T+1, E, N, 2) float64

    @property
    def num_steps(self) -> int:
        return self.actions.shape[0]

    @property
    def num_worlds(self) -> int:
        return self.actions.shape[1]

    @property
    def action_kind(self) -> ActionKind:
        """``"discrete"`` for (T, E) actions, ``"continuous"`` for (T, E, 2)."""
        return action_kind_of(self.actions, 2)

    @property
    def returns(self) -> np.ndarray:
        """Episodic reward (E,)."""
        return self.rewards.sum(0)


@dataclass
class LearnersRollout:
    """One episode in each of E worlds of k learners (docs/many_learners.md); index t is the state before step t.

    The fields of :class:`Rollout` with a learner axis after the worlds' where they
    are per learner; the world state and radii are per world. Learner i is member i.
    """

    seeds: np.ndarray  # (E,) int64
    obs: np.ndarray  # (T+1, E, k, 11) float32 (13 with env.observe_radii)
    actions: np.ndarray  # (T, E, k) int64 or (T, E, k, 2) float32
    expert_actions: np.ndarray  # (T, E, k) int64, a*_i of obs[t]
    reynolds_velocity: np.ndarray  # (T, E, k, 2) float64
    expert_velocity: np.ndarray  # (T, E, k, 2) float64, a*_c,i (NaN where not labelled)
    radii: np.ndarray  # (T, E, 2) float64
    rewards: np.ndarray  # (T, E, k) float64
    eps_f: np.ndarray  # (T, E, k)
    eps_g: np.ndarray  # (T, E, k)
    positions: np.ndarray  # (T+1, E, N, 2) float64
    velocities: np.ndarray  # (T+1, E, N, 2) float64

    @property
    def num_steps(self) -> int:
        return self.actions.shape[0]

    @property
    def num_worlds(self) -> int:
        return self.actions.shape[1]

    @property
    def learners(self) -> int:
        return self.actions.shape[2]

    @property
    def action_kind(self) -> ActionKind:
        """``"discrete"`` for (T, E, k) actions, ``"continuous"`` for (T, E, k, 2)."""
        return action_kind_of(self.actions, 3)

    @property
    def returns(self) -> np.ndarray:
        """Episodic reward of every learner (E, k)."""
        return self.rewards.sum(0)

    def per_learner(self) -> Rollout:
        """The same episodes as a :class:`Rollout` of E * k worlds, world ``e * k + i`` seen by learner i.

        In world ``e * k + i`` learner i is member 0 (members 0 and i swap places in the
        world state), so every single-agent metric applies to each learner as it is.
        """
        t1, e, k = self.obs.shape[:3]
        n = self.positions.shape[2]
        order = np.tile(np.arange(n), (k, 1))
        order[np.arange(k), 0] = np.arange(k)
        order[np.arange(k), np.arange(k)] = 0

        def flat(x: np.ndarray) -> np.ndarray:
            return x.reshape(x.shape[0], e * k, *x.shape[3:])

        def world(x: np.ndarray) -> np.ndarray:
            return x[:, :, order].reshape(x.shape[0], e * k, n, 2)

        return Rollout(
            seeds=np.repeat(self.seeds, k),
            obs=flat(self.obs),
            actions=flat(self.actions),
            expert_actions=flat(self.expert_actions),
            reynolds_velocity=flat(self.reynolds_velocity),
            expert_velocity=flat(self.expert_velocity),
            radii=np.repeat(self.radii, k, axis=1),
            rewards=flat(self.rewards),
            eps_f=flat(self.eps_f),
            eps_g=flat(self.eps_g),
            positions=world(self.positions),
            velocities=world(self.velocities),
        )


@dataclass
class Episode:
    """One stored episode, T steps, N members (fresh, writable arrays): :data:`FIELDS` with leading (T,) or (T+1,).

    Read without the world state, ``positions`` and ``velocities`` are empty ``(0, N, 2)``.
    """

    episode: int  # index of the episode in its dataset
    seed: int
    obs: np.ndarray  # (T+1, 11) float32
    actions: np.ndarray  # (T,) int64 or (T, 2) float32
    expert_actions: np.ndarray  # (T,) int64
    reynolds_velocity: np.ndarray  # (T, 2) float64
    expert_velocity: np.ndarray  # (T, 2) float64, a*_c
    radii: np.ndarray  # (T, 2) float64, (inner, outer)
    rewards: np.ndarray  # (T,) float64
    eps_f: np.ndarray  # (T,)
    eps_g: np.ndarray  # (T,)
    terminated: np.ndarray  # (T,) bool
    truncated: np.ndarray  # (T,) bool
    step: np.ndarray  # (T,) int64
    positions: np.ndarray  # (T+1, N, 2) float64
    velocities: np.ndarray  # (T+1, N, 2) float64
    episode_return: float
    path: Path | None = None  # the file it was read from
    learner: int = 0  # the learner (member index) whose view it holds; 0 in single-learner datasets

    @property
    def num_steps(self) -> int:
        return len(self.actions)

    @property
    def next_obs(self) -> np.ndarray:
        return self.obs[1:]

    @property
    def action_kind(self) -> ActionKind:
        return action_kind_of(self.actions, 1)


@dataclass
class Transitions:
    """Transitions of stored episodes, M rows; ``next_obs[i]`` follows ``obs[i]``."""

    obs: np.ndarray  # (M, 11) float32
    actions: np.ndarray  # (M,) int64 or (M, 2) float32, the behaviour policy's action
    expert_actions: np.ndarray  # (M,) int64, a*
    reynolds_velocity: np.ndarray  # (M, 2) float64
    expert_velocity: np.ndarray  # (M, 2) float64, a*_c (NaN in datasets of schema versions 1 and 2)
    radii: np.ndarray  # (M, 2) float64, (inner, outer) of the row's world
    rewards: np.ndarray  # (M,) float64
    eps_f: np.ndarray  # (M,) float64
    eps_g: np.ndarray  # (M,) float64
    terminated: np.ndarray  # (M,) bool
    truncated: np.ndarray  # (M,) bool
    next_obs: np.ndarray  # (M, 11) float32
    episode: np.ndarray  # (M,) int64, episode index in its dataset
    step: np.ndarray  # (M,) int64, step index in its episode
    learner: np.ndarray  # (M,) int64, the learner (member index) whose step it is; 0 with one learner

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def num_episodes(self) -> int:
        """Episodes (with several learners, each learner's), counted by their step 0."""
        return int((self.step == 0).sum())

    @property
    def action_kind(self) -> ActionKind:
        return action_kind_of(self.actions, 1)

    def select(self, mask: np.ndarray) -> Any:
        """The rows where ``mask`` is true (or the rows of an index array), as the same class."""
        return type(self)(**{f.name: getattr(self, f.name)[mask] for f in dataclass_fields(self)})

    @classmethod
    def concatenate(cls, parts: Sequence[Transitions]) -> Any:
        """The rows of ``parts`` one after the other (an instance of ``cls``)."""
        if not parts:
            raise ValueError("concatenate: no transitions")
        return cls(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclass_fields(cls)}
        )


# -- checks and conversions ------------------------------------------------------------------


#: The fields of a :class:`LearnersRollout` that are per world, not per learner.
WORLD_WIDE = ("radii", "positions", "velocities")


def check_rollout(r: Rollout | LearnersRollout) -> None:
    """Raise ValueError unless every array of ``r`` has the shape and dtype :data:`FIELDS` gives it.

    ``obs`` may also hold 13 values a state (a rollout with ``env.observe_radii``). A
    :class:`LearnersRollout` has a learner axis after the worlds' on every field but :data:`WORLD_WIDE`.
    """
    kind = r.action_kind
    if r.positions.ndim != 4:
        raise ValueError(f"positions: expected (T+1, E, N, 2), got shape {r.positions.shape}")
    t, e, n = r.num_steps, r.num_worlds, r.positions.shape[2]
    k = (r.learners,) if isinstance(r, LearnersRollout) else ()
    if np.shape(r.seeds) != (e,):
        raise ValueError(f"seeds: expected shape ({e},), got {np.shape(r.seeds)}")
    for f in fields_for(kind):
        if f.stored:
            continue
        a = getattr(r, f.name)
        want = (f.rows(t), e, *(() if f.name in WORLD_WIDE else k), *f.step_shape(n))
        if f.name == "obs" and a.shape[-1:] == (OBS_DIM_WITH_RADII,):
            want = (*want[:-1], OBS_DIM_WITH_RADII)  # env.observe_radii: the radii appended
        if a.shape != want or a.dtype != np.dtype(f.dtype):
            raise ValueError(f"{f.name}: expected {want} {f.dtype} ({kind} actions), got {a.shape} {a.dtype}")


def without_observed_radii(r: Rollout | LearnersRollout) -> Any:
    """``r`` with the 11-value observations datasets store: a rollout of ``env.observe_radii`` loses its
    last two obs columns (the radii, which datasets keep in ``radii``); any other rollout comes back as is.

    The dropped columns must equal the world's radii (float32) at every state, or this is a
    ValueError: only the observed radii may be dropped.
    """
    if r.obs.shape[-1] != OBS_DIM_WITH_RADII:
        return r
    extra = r.obs[..., OBS_DIM:]
    # One row a state; the last state (after the last step) is still the last step's world.
    states = np.concatenate([r.radii, r.radii[-1:]]).astype(np.float32)
    if isinstance(r, LearnersRollout):  # every learner observes its world's radii
        states = np.repeat(states[:, :, None], r.learners, axis=2)
    if extra.shape != states.shape or not np.array_equal(extra, states):
        raise ValueError("obs: 13 values a state, but the last two are not the world's radii")
    return replace(r, obs=np.ascontiguousarray(r.obs[..., :OBS_DIM]))


def truncation_flags(t: int) -> tuple[np.ndarray, np.ndarray]:
    """``terminated``, ``truncated`` of one episode: episodes end by truncation only (docs/spec.md, section 2)."""
    truncated = np.zeros(t, bool)
    truncated[-1:] = True
    return np.zeros(t, bool), truncated


def _stored_episode(
    fields: dict[str, np.ndarray], episode: int, seed: int, episode_return: float, learner: int = 0
) -> Episode:
    """An :class:`Episode` of a rollout's per-step ``fields``, with the flags and step counter a dataset adds."""
    t = len(fields["actions"])
    terminated, truncated = truncation_flags(t)
    return Episode(
        episode=episode, seed=seed, **fields, terminated=terminated, truncated=truncated,
        step=np.arange(t, dtype=np.int64), episode_return=episode_return, learner=learner,
    )  # fmt: skip


def rollout_to_episodes(r: Rollout, first_episode: int = 0) -> list[Episode]:
    """World e of ``r`` as :class:`Episode` ``first_episode + e`` (copies), as a dataset stores it."""
    returns = r.returns
    return [
        _stored_episode(
            {f.name: np.array(getattr(r, f.name)[:, e]) for f in FIELDS if not f.stored},
            first_episode + e,
            int(r.seeds[e]),
            float(returns[e]),
        )
        for e in range(r.num_worlds)
    ]


def episodes_to_rollout(episodes: Sequence[Episode]) -> Rollout:
    """Episodes of one length, population and action kind as a :class:`Rollout`, one world each, in order.

    Raises ValueError if they cannot be stacked.
    """
    if not episodes:
        raise ValueError("episodes_to_rollout: no episodes")
    shapes = {(e.num_steps, e.positions.shape[1], e.action_kind) for e in episodes}
    if len(shapes) > 1:
        raise ValueError(
            f"episodes differ in length, population or action kind {sorted(shapes)}: cannot stack them"
        )
    return Rollout(
        seeds=np.array([e.seed for e in episodes], np.int64),
        **{f.name: np.stack([getattr(e, f.name) for e in episodes], axis=1) for f in FIELDS if not f.stored},
    )


def episodes_to_transitions(episodes: Sequence[Episode], cls: type[Transitions] = Transitions) -> Any:
    """Every step of ``episodes``, in order, as ``cls`` (:class:`Transitions` or a subclass)."""
    if not episodes:
        raise ValueError("episodes_to_transitions: no episodes")
    lengths = np.array([e.num_steps for e in episodes], np.int64)

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(e, name) for e in episodes])

    step_fields = {f.name: cat(f.name) for f in FIELDS if not f.world and not f.states}
    return cls(
        obs=np.concatenate([e.obs[:-1] for e in episodes]),
        next_obs=np.concatenate([e.obs[1:] for e in episodes]),
        episode=np.repeat(np.array([e.episode for e in episodes], np.int64), lengths),
        learner=np.repeat(np.array([e.learner for e in episodes], np.int64), lengths),
        **step_fields,
    )


def rollout_to_transitions(r: Rollout, first_episode: int = 0, cls: type[Transitions] = Transitions) -> Any:
    """The steps of ``r``, episode-major (world 0's T steps first), as the dataset loader returns them."""
    return episodes_to_transitions(rollout_to_episodes(r, first_episode), cls)


def learners_rollout_to_episodes(r: LearnersRollout, first_episode: int = 0) -> list[Episode]:
    """World e's k learners of ``r`` as k episodes ``first_episode + e`` (:class:`Episode`, copies), learner 0 first.

    Episode i of world e holds learner i's view (``learner=i``) and the world state of
    world e in its own member order (learner i is member i), as a dataset of k learners stores it.
    """
    returns = r.returns
    out = []
    for e in range(r.num_worlds):
        for i in range(r.learners):
            at = {f.name: (e,) if f.name in WORLD_WIDE else (e, i) for f in FIELDS if not f.stored}
            own = {name: np.array(getattr(r, name)[(slice(None), *where)]) for name, where in at.items()}
            out.append(_stored_episode(own, first_episode + e, int(r.seeds[e]), float(returns[e, i]), i))
    return out


def episodes_to_learners_rollout(episodes: Sequence[Episode]) -> LearnersRollout:
    """The inverse of :func:`learners_rollout_to_episodes`: runs of k episodes, learners 0..k-1 of one
    world each (the same index and seed), as a :class:`LearnersRollout` of one world per run.

    The world state and radii are the first learner's. Raises ValueError if the episodes do
    not come in such runs, or cannot be stacked.
    """
    if not episodes:
        raise ValueError("episodes_to_learners_rollout: no episodes")
    k = 1 + max(e.learner for e in episodes)
    runs = [episodes[j : j + k] for j in range(0, len(episodes), k)]
    for run in runs:
        if [e.learner for e in run] != list(range(k)) or len({(e.episode, e.seed) for e in run}) != 1:
            raise ValueError(f"episode {run[0].episode}: not its world's {k} learners 0..{k - 1} in order")
    worlds = [episodes_to_rollout(run) for run in runs]  # one run: its learners as worlds

    def stack(name: str) -> np.ndarray:
        if name in WORLD_WIDE:
            return np.stack([getattr(w, name)[:, 0] for w in worlds], axis=1)
        return np.stack([getattr(w, name) for w in worlds], axis=1)

    return LearnersRollout(
        seeds=np.array([run[0].seed for run in runs], np.int64),
        **{f.name: stack(f.name) for f in FIELDS if not f.stored},
    )


@dataclass(frozen=True)
class VelocityOutcomes:
    """What the continuous offline stage knows beyond its rows: sampled velocities and the stored worlds.

    ``velocities`` (M, K, 2) per row, their recomputed ``rewards`` (M, K) and
    ``next_obs`` (M, K, obs width); the world each row's step started from,
    ``positions`` and ``world_velocities`` (M, N, 2) and ``radii`` (M, 2), from
    which the outcome of any other velocity can be stepped (docs/spec.md, section 7).
    """

    velocities: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    positions: np.ndarray
    world_velocities: np.ndarray
    radii: np.ndarray
