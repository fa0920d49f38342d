"""Evaluation on fixed worlds: mean episodic reward, expert-normalised score and flocking metrics.

Every policy is scored on the same evaluation worlds (seeds ``evaluate.seed + i``,
far from every training seed), beside a random policy and the Reynolds expert on
those same worlds, so that the normalised score ``(R - R_random) / (R_expert -
R_random)`` compares like with like (docs/spec.md, sections 5 and 6).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np

from flock.config import Config, EnvConfig
from flock.metrics import FLOCK_METRIC_KEYS, METRIC_KEYS, flock_metrics, flocking_metrics, normalized_score
from flock.records import LearnersRollout, Rollout
from flock.rollout import (
    ContinuousExpertPolicy,
    ExpertPolicy,
    Policy,
    RandomPolicy,
    ReynoldsPolicy,
    rollout,
    rollout_learners,
)

#: Keys of :func:`evaluate`'s result, in table order.
RESULT_KEYS = ("mean_reward", "std_reward", "normalized_score", *METRIC_KEYS[1:])


def evaluation_seeds(cfg: Config, episodes: int | None = None, seed: int | None = None) -> list[int]:
    """The evaluation worlds' seeds: ``seed + i`` for i < episodes (defaults from ``cfg.evaluate``)."""
    n = cfg.evaluate.episodes if episodes is None else episodes
    s = cfg.evaluate.seed if seed is None else seed
    if n < 1:
        raise ValueError(f"episodes: must be >= 1, got {n}")
    return [s + i for i in range(n)]


@lru_cache(maxsize=16)
def _reference_returns(env: EnvConfig, seeds: tuple[int, ...]) -> tuple[float, float]:
    random_r = rollout(RandomPolicy(seeds[0]), list(seeds), env).returns.mean()
    expert_r = rollout(ExpertPolicy(), list(seeds), env).returns.mean()
    return float(random_r), float(expert_r)


def reference_returns(cfg: Config, seeds: list[int]) -> tuple[float, float]:
    """Mean episodic reward of the random policy and of a* on these worlds (cached); per learner of
    ``env.learners`` random or a*-learners when there are several."""
    if cfg.env.learners > 1:
        return _learners_reference_returns(cfg.env, tuple(seeds), cfg.env.learners)
    return _reference_returns(cfg.env, tuple(seeds))


def training_levels(cfg: Config) -> tuple[float, float]:
    """Random and expert rewards on the worlds of the evaluations during training (online.eval_episodes)."""
    return reference_returns(cfg, evaluation_seeds(cfg, cfg.online.eval_episodes))


def evaluate(
    policy: Policy, cfg: Config, episodes: int | None = None, seed: int | None = None
) -> tuple[dict[str, float], Rollout]:
    """Roll ``policy`` out greedily on the evaluation worlds; returns (metrics, rollout).

    With ``env.learners`` k > 1 the policy acts for every learner (:func:`evaluate_learners`) and the
    rollout is each world as learner 0 sees it, so the stages that train as a flock are scored as one.
    """
    if cfg.env.learners > 1:
        result, lr = evaluate_learners(policy, cfg, cfg.env.learners, episodes, seed)
        return result, first_learner(lr)
    seeds = evaluation_seeds(cfg, episodes, seed)
    r = rollout(policy, seeds, cfg.env)
    m = flocking_metrics(r, cfg.env)
    random_r, expert_r = reference_returns(cfg, seeds)
    result = {
        "mean_reward": m["mean_reward"],
        "std_reward": float(np.std(r.returns)),
        "normalized_score": normalized_score(m["mean_reward"], random_r, expert_r),
        **{k: v for k, v in m.items() if k != "mean_reward"},
        "random_reward": random_r,
        "expert_reward": expert_r,
        "episodes": len(seeds),
        "action_kind": getattr(policy, "action_kind", "discrete"),
    }
    return result, r


def first_learner(r: LearnersRollout) -> Rollout:
    """The worlds of ``r`` as learner 0 (member 0) sees them: a one-learner :class:`Rollout` of the same worlds."""
    return Rollout(
        seeds=r.seeds, obs=r.obs[:, :, 0], actions=r.actions[:, :, 0], expert_actions=r.expert_actions[:, :, 0],
        reynolds_velocity=r.reynolds_velocity[:, :, 0], expert_velocity=r.expert_velocity[:, :, 0], radii=r.radii,
        rewards=r.rewards[:, :, 0], eps_f=r.eps_f[:, :, 0], eps_g=r.eps_g[:, :, 0], positions=r.positions,
        velocities=r.velocities,
    )  # fmt: skip


#: The evaluation grid of docs/spec.md, section 8: inner radius x outer radius; (3, 10) is the paper's cell.
GRID_INNER = (2.0, 3.0, 4.0)
GRID_OUTER = (6.0, 10.0, 14.0)
PAPER_CELL = (3.0, 10.0)


def evaluate_radii_grid(
    policy: Policy,
    cfg: Config,
    episodes: int | None = None,
    seed: int | None = None,
    inner: tuple[float, ...] = GRID_INNER,
    outer: tuple[float, ...] = GRID_OUTER,
) -> dict[str, object]:
    """``policy`` on every cell of the radii grid (docs/spec.md, section 8): the same evaluation worlds, each cell's radii fixed.

    Each cell is normalised by its own random and a* rewards on those worlds. Returns
    the cells (row-major, inner then outer), the mean and the worst normalised score
    over them, and the paper's cell.
    """
    cells = []
    for ri in inner:
        for ro in outer:
            env = dataclasses.replace(cfg.env, radii="fixed", inner_radius=ri, outer_radius=ro)
            result, _ = evaluate(policy, dataclasses.replace(cfg, env=env), episodes, seed)
            cells.append({"inner": ri, "outer": ro, **result})
    scores = np.array([c["normalized_score"] for c in cells])
    worst = cells[int(scores.argmin())]
    paper = next((c for c in cells if (c["inner"], c["outer"]) == PAPER_CELL), None)
    return {
        "inner": list(inner),
        "outer": list(outer),
        "cells": cells,
        "grid_mean": float(scores.mean()),
        "grid_worst": float(scores.min()),
        "worst_cell": [worst["inner"], worst["outer"]],
        "paper_cell": None if paper is None else paper["normalized_score"],
        "isolated_fraction_grid": float(np.mean([c["isolated_fraction"] for c in cells])),
        "episodes": cells[0]["episodes"],
        "action_kind": cells[0]["action_kind"],
    }


#: Keys of :func:`evaluate_learners`'s result, in table order: the score, each learner's metrics, the flock's.
LEARNERS_RESULT_KEYS = (*(k for k in RESULT_KEYS if k != "polarization"), *FLOCK_METRIC_KEYS)


@lru_cache(maxsize=16)
def _learners_reference_returns(env: EnvConfig, seeds: tuple[int, ...], learners: int) -> tuple[float, float]:
    random_r = rollout_learners(RandomPolicy(seeds[0]), list(seeds), env, learners=learners).returns.mean()
    expert_r = rollout_learners(ExpertPolicy(), list(seeds), env, learners=learners).returns.mean()
    return float(random_r), float(expert_r)


def learners_reference_returns(cfg: Config, seeds: list[int], learners: int) -> tuple[float, float]:
    """Mean episodic reward per learner of k random learners and of k a*-learners on these worlds (cached)."""
    return _learners_reference_returns(cfg.env, tuple(seeds), learners)


def _flock_of(r: Rollout | LearnersRollout) -> dict[str, float]:
    """The flock measures of a rollout's states after each step (docs/many_learners.md)."""
    return flock_metrics(r.positions[1:], r.velocities[1:], r.radii)


def evaluate_learners(
    policy: Policy,
    cfg: Config,
    learners: int,
    episodes: int | None = None,
    seed: int | None = None,
    label_continuous: bool | None = None,
) -> tuple[dict[str, float], LearnersRollout]:
    """``policy`` acting for each of ``learners`` learners of the evaluation worlds; returns (metrics, rollout).

    The score is the mean over learners of the episodic reward, normalised by k random
    learners (0) and k a*-learners (1) on the same worlds; one learner gives
    :func:`evaluate`'s score. Beside it: the single-learner metrics averaged over the
    learners (each against its own label a*_i) and the flock measures over every member.
    ``label_continuous``: label a*_c,i at every step (1089 one-step worlds per learner and step;
    default: only for a policy that reads it, a*_c itself or a mixture with it). No metric needs it.
    """
    seeds = evaluation_seeds(cfg, episodes, seed)
    env = dataclasses.replace(cfg.env, learners=learners)
    if label_continuous is None:
        label_continuous = reads_continuous_expert(policy)
    r = rollout_learners(policy, seeds, env, label_continuous=label_continuous)
    m = flocking_metrics(r.per_learner(), env)
    random_r, expert_r = _learners_reference_returns(env, tuple(seeds), learners)
    result = {
        "mean_reward": m["mean_reward"],
        "std_reward": float(np.std(r.returns.mean(-1))),
        "normalized_score": normalized_score(m["mean_reward"], random_r, expert_r),
        **{
            k: v for k, v in m.items() if k not in ("mean_reward", "polarization")
        },  # flock_polarization below
        **_flock_of(r),
        "random_reward": random_r,
        "expert_reward": expert_r,
        "episodes": len(seeds),
        "learners": learners,
        "action_kind": getattr(policy, "action_kind", "discrete"),
    }
    return result, r


def reads_continuous_expert(policy: Policy) -> bool:
    """Whether ``policy`` acts on the a*_c label (``info["expert_velocity"]``): a*_c, or a mixture with it."""
    return isinstance(policy, ContinuousExpertPolicy) or isinstance(
        getattr(policy, "expert", None), ContinuousExpertPolicy
    )


def evaluate_boids(
    cfg: Config, episodes: int | None = None, seed: int | None = None
) -> tuple[dict[str, float], Rollout]:
    """The all-Reynolds flock (every member a boid) on the evaluation worlds: the flock measures only.

    Member 0 moving with its Reynolds velocity (first, from the pre-step state) is
    exactly a boid in either update order, so the single-learner world with
    :class:`~flock.rollout.ReynoldsPolicy` is the flock of boids.
    """
    seeds = evaluation_seeds(cfg, episodes, seed)
    r = rollout_learners(
        ReynoldsPolicy(), seeds, dataclasses.replace(cfg.env, learners=1), label_continuous=False
    )
    result = {**_flock_of(r), "episodes": len(seeds), "learners": 0, "action_kind": "boids"}
    return result, r
