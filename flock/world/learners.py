"""The world with k learners as pure numpy functions: the readable reference (docs/many_learners.md).

Members ``0..k-1`` are learners and act; the rest are Reynolds boids. Arrays are
batched over worlds: positions and velocities ``(E, N, 2)``, the learners'
velocities for a step ``(E, k, 2)``, and everything per learner has the axes
``(E, k, ...)``. ``k = 1`` gives exactly the single-learner world of
:mod:`flock.world.sim`.

- A step: the learners set their velocities first (each to its own action); then
  the boids follow the rule in the config's update order (:func:`flock.world.sim.step_worlds`).
- Learner ``i``'s reward compares its next observation in the actual next world
  with its next observation in the world where it alone takes its Reynolds
  velocity (computed from the pre-step state) and every other learner keeps its action.
- Learner ``i``'s expert label a*_i (a*_c,i) is the greedy action on that reward
  with every other learner taking its Reynolds velocity: it depends on the world
  alone, never on the other learners' policies.

Python loops here run over learners or chunks of worlds, for readability; the
compiled kernels (:mod:`flock.world.kernels`) are the hot path, and tests hold the
two equal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flock.config import EnvConfig
from flock.world.sim import (
    _boid_velocity,
    expert_choice,
    grid_choice,
    observe_learners,
    reward_terms,
    rule_terms,
    step_worlds,
    world_radii,
)
from flock.world.spaces import ACTIONS, GRID_VELOCITIES, N_ACTIONS


@dataclass
class LearnersTransition:
    """E worlds of k learners after one step: the next world and every learner's observation and reward."""

    positions: np.ndarray  # (E, N, 2)
    velocities: np.ndarray  # (E, N, 2)
    obs: np.ndarray  # (E, k, 11) float64
    reward: np.ndarray  # (E, k)
    eps_f: np.ndarray  # (E, k)
    eps_g: np.ndarray  # (E, k)


@dataclass
class LearnersLabels:
    """Every learner's expert label a*_i, its Reynolds velocity and the nine actions' one-step rewards."""

    expert_action: np.ndarray  # (E, k) int64
    reynolds_velocity: np.ndarray  # (E, k, 2)
    rewards: np.ndarray  # (E, k, 9)
    eps_f: np.ndarray  # (E, k, 9)
    eps_g: np.ndarray  # (E, k, 9)
    obs: np.ndarray  # (E, k, 9, 11) float64: learner i's next observation under each action


@dataclass
class LearnersContinuousLabels:
    """Every learner's continuous expert label a*_c,i, with a*_i and its Reynolds velocity."""

    velocity: np.ndarray  # (E, k, 2) a row of GRID_VELOCITIES
    index: np.ndarray  # (E, k) int64 grid index
    reward: np.ndarray  # (E, k) its one-step reward
    expert_action: np.ndarray  # (E, k) int64, a*_i
    reynolds_velocity: np.ndarray  # (E, k, 2)


def reynolds_velocities(
    pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, learners: int, terms: dict | None = None,
    radii: np.ndarray | None = None,
) -> np.ndarray:  # fmt: skip
    """The unit velocity (E, k, 2) the boid rule gives each learner from the pre-step state."""
    terms = rule_terms(pos, vel, cfg, radii) if terms is None else terms
    return np.stack([_boid_velocity(vel[:, i], terms, i, vel, cfg) for i in range(learners)], axis=1)


def _repeat(x: np.ndarray, times: int) -> np.ndarray:
    return np.repeat(x, times, axis=0)


def _own_rewards(
    pos: np.ndarray,
    vel: np.ndarray,
    radii: np.ndarray,
    terms: dict,
    cand_vel: np.ndarray,
    owner: np.ndarray,
    ref_obs: np.ndarray,
    cfg: EnvConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Reward terms of candidate next worlds, each scored for one learner against that learner's reference.

    ``cand_vel`` (E, C, k, 2): the learners' velocities in C candidate worlds of each world;
    ``owner`` (C,): the learner each candidate is scored for; ``ref_obs`` (E, C, 11): its
    reference observation. Returns (reward, eps_f, eps_g), each (E, C), and the owners'
    next observations (E, C, 11).
    """
    e, c, k = cand_vel.shape[:3]
    rep_terms = {name: _repeat(t, c) for name, t in terms.items()}
    new_pos, new_vel = step_worlds(
        _repeat(pos, c), _repeat(vel, c), cand_vel.reshape(e * c, k, 2), cfg, rep_terms
    )
    obs = observe_learners(new_pos, new_vel, cfg, _repeat(radii, c), k).reshape(e, c, k, -1)
    own = obs[:, np.arange(c), owner]
    return (*reward_terms(own, ref_obs, cfg), own)


def transition(
    pos: np.ndarray, vel: np.ndarray, learner_vel: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None
) -> LearnersTransition:
    """Step E worlds whose k learners move by ``learner_vel`` (E, k, 2), and score every learner.

    Learner i's reference world: the same step with learner i alone at its Reynolds
    velocity. ``radii`` (E, 2): each world's (inner, outer), default the config's.
    """
    learner_vel = np.asarray(learner_vel, dtype=np.float64)
    e, k = learner_vel.shape[:2]
    radii = world_radii(cfg, e, radii)
    terms = rule_terms(pos, vel, cfg, radii)
    new_pos, new_vel = step_worlds(pos, vel, learner_vel, cfg, terms)
    obs = observe_learners(new_pos, new_vel, cfg, radii, k)
    rv = reynolds_velocities(pos, vel, cfg, k, terms)
    mine = np.arange(k)
    ref_vel = np.repeat(learner_vel[:, None], k, axis=1)  # (E, k candidates, k learners, 2)
    ref_vel[:, mine, mine] = rv
    rep_terms = {name: _repeat(t, k) for name, t in terms.items()}
    ref_pos, ref_next = step_worlds(
        _repeat(pos, k), _repeat(vel, k), ref_vel.reshape(e * k, k, 2), cfg, rep_terms
    )
    ref_obs = observe_learners(ref_pos, ref_next, cfg, _repeat(radii, k), k).reshape(e, k, k, -1)[
        :, mine, mine
    ]
    reward, eps_f, eps_g = reward_terms(obs, ref_obs, cfg)
    return LearnersTransition(new_pos, new_vel, obs, reward, eps_f, eps_g)


def _all_reynolds(
    pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, learners: int, radii: np.ndarray
) -> tuple[dict, np.ndarray, np.ndarray]:
    """Rule terms, every learner's Reynolds velocity (E, k, 2) and its observation (E, k, 11) in the
    world where all learners take their Reynolds velocities: every label's reference."""
    terms = rule_terms(pos, vel, cfg, radii)
    rv = reynolds_velocities(pos, vel, cfg, learners, terms)
    ref_pos, ref_vel = step_worlds(pos, vel, rv, cfg, terms)
    return terms, rv, observe_learners(ref_pos, ref_vel, cfg, radii, learners)


def _candidates(rv: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Learner velocities (E, k * G, k, 2) of the worlds where learner i alone takes velocity g (G of them)
    and every other learner its Reynolds velocity; and the owner (k * G,) of each candidate."""
    e, k = rv.shape[:2]
    g = len(velocities)
    cand = np.repeat(np.repeat(rv[:, None], k, axis=1)[:, :, None], g, axis=2)  # (E, k, G, k, 2)
    mine = np.arange(k)
    cand[:, mine, :, mine] = velocities
    return cand.reshape(e, k * g, k, 2), np.repeat(mine, g)


def label(
    pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, learners: int, radii: np.ndarray | None = None
) -> LearnersLabels:
    """a*_i of every learner: the nine actions' one-step rewards, others at their Reynolds velocities."""
    e = pos.shape[0]
    k = learners
    radii = world_radii(cfg, e, radii)
    terms, rv, ref_obs = _all_reynolds(pos, vel, cfg, k, radii)
    cand, owner = _candidates(rv, ACTIONS)
    rewards, eps_f, eps_g, obs = (
        x.reshape(e, k, N_ACTIONS, *x.shape[2:])
        for x in _own_rewards(pos, vel, radii, terms, cand, owner, ref_obs[:, owner], cfg)
    )
    astar = expert_choice(rewards.reshape(e * k, N_ACTIONS), rv.reshape(e * k, 2)).reshape(e, k)
    return LearnersLabels(astar.astype(np.int64), rv, rewards, eps_f, eps_g, obs)


def label_continuous(
    pos: np.ndarray,
    vel: np.ndarray,
    cfg: EnvConfig,
    learners: int,
    radii: np.ndarray | None = None,
    chunk: int = 4,
) -> LearnersContinuousLabels:
    """a*_c,i of every learner by brute force: each learner's 1089 grid velocities, ``chunk`` worlds at a time."""
    pos = np.asarray(pos, dtype=np.float64)
    vel = np.asarray(vel, dtype=np.float64)
    e = pos.shape[0]
    k = learners
    radii = world_radii(cfg, e, radii)
    g = len(GRID_VELOCITIES)
    rewards = np.empty((e, k, g))
    rv = np.empty((e, k, 2))
    for start in range(0, e, chunk):
        part = slice(start, start + chunk)
        p, v, r = pos[part], vel[part], radii[part]
        terms, rv[part], ref_obs = _all_reynolds(p, v, cfg, k, r)
        cand, owner = _candidates(rv[part], GRID_VELOCITIES)
        rewards[part] = _own_rewards(p, v, r, terms, cand, owner, ref_obs[:, owner], cfg)[0].reshape(-1, k, g)
    index = grid_choice(rewards.reshape(e * k, g), rv.reshape(e * k, 2)).reshape(e, k)
    discrete = label(pos, vel, cfg, k, radii)
    return LearnersContinuousLabels(
        velocity=GRID_VELOCITIES[index],
        index=index.astype(np.int64),
        reward=np.take_along_axis(rewards, index[..., None], -1)[..., 0],
        expert_action=discrete.expert_action,
        reynolds_velocity=rv,
    )
