"""Stored rewards against the reward a stage trains on (docs/rewards.md).

A dataset stores the world's reward of the config it was written with
(``env.w_f``, ``env.w_g``) and both of its terms, ``eps_f`` and ``eps_g``, beside every
next observation. A stage that trains on another reward recomputes it from those,
exactly; a stage whose backups step the stored worlds again and cannot recompute its
reward says so in one line.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from flock.config import Config
from flock.errors import FlockError
from flock.world.reward import describe, flocking_reward, is_world_reward, training_reward


def stored_weights(data: list[Path]) -> set[tuple[float, float]]:
    """The ``(w_f, w_g)`` each dataset's rewards were written with, from its metadata."""
    from flock.data.reader import scan

    out = set()
    for info in scan(data):
        env = json.loads(info.metadata["config"]).get("env", {})
        out.add((float(env.get("w_f", 1.0)), float(env.get("w_g", 1.0))))
    return out


def rows_reward(rows: Any, cfg: Config) -> np.ndarray:
    """The training reward of stored rows (Transitions), from their ``eps_f``, ``eps_g`` and ``next_obs``."""
    world = cfg.env.w_f * rows.eps_f + cfg.env.w_g * rows.eps_g
    return training_reward(cfg.reward, cfg.env, world, rows.eps_f, rows.eps_g, rows.next_obs)


def with_training_reward(rows: Any, data: list[Path], cfg: Config) -> Any:
    """``rows`` whose ``rewards`` are those of ``cfg.reward``: the stored ones when they already are."""
    if is_world_reward(cfg.reward, cfg.env) and stored_weights(data) <= {(cfg.env.w_f, cfg.env.w_g)}:
        return rows
    return dataclasses.replace(rows, rewards=rows_reward(rows, cfg))


def outcomes_reward(outcomes: Any, cfg: Config, stage: str) -> Any:
    """Recomputed outcomes with the training reward: the nine actions' under ``flocking``; else one line.

    Outcomes are stepped from the stored worlds with the world's reward. The ``flocking``
    reward needs only their next observations; a reweighted paper reward would need
    every action's ``eps_f``, and the continuous stage steps further velocities of its own.
    """
    if outcomes is None or is_world_reward(cfg.reward, cfg.env):
        return outcomes
    if cfg.reward.kind == "flocking" and isinstance(outcomes, tuple):
        return flocking_reward(cfg.reward, outcomes[1], cfg.env), outcomes[1]
    raise FlockError(
        f"reward: the {stage} stage backs up actions stepped again from the stored worlds, with the world's "
        f"reward, and cannot train on {describe(cfg.reward)}: train it on the world's reward, or turn those "
        "backups off (ddqn/drqn all_actions, td3 sampled_actions and actor_backups)"
    )
