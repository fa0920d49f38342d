"""What the continuous algorithms share: the a*_c labels of a dataset and the actor a checkpoint holds.

Continuous BC (:mod:`flock.learn.algos.cbc`) and TD3 / DDPG / TD3+BC
(:mod:`flock.learn.algos.td3`) both import these; neither imports the other.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from flock.config import config_from_saved
from flock.errors import FlockError
from flock.learn.actor_critic import Actor, ContinuousPolicy, parts
from flock.learn.checkpoint import checkpoint_action, load_checkpoint, saved_obs_dim


def expert_velocities(rows: Any, what: str) -> np.ndarray:
    """The a*_c labels of dataset rows (M, 2), or one clear line when the dataset has none."""
    labels = getattr(rows, "expert_velocity", None)
    if labels is None or not np.isfinite(labels).all():
        raise FlockError(
            f"{what}: the dataset holds no a*_c labels (expert_velocity); write it again with flock generate"
        )
    return np.asarray(labels, np.float32)


def actor_from_checkpoint(ckpt: dict[str, Any], path: str | Path) -> Actor:
    """The actor a continuous checkpoint holds, built from its own config."""
    cfg = config_from_saved(ckpt["config"])
    state = parts(ckpt["model"], "actor")
    actor = Actor(1, cfg.td3.actor_hidden, cfg.td3.negative_slope, saved_obs_dim(state))
    try:
        actor.load_state_dict(state)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise FlockError(f"{path}: weights do not fit the actor of its config ({first})") from None
    return actor


def continuous_policy_from_checkpoint(ckpt: dict[str, Any], path: Any, device: str) -> ContinuousPolicy:
    """The greedy policy of a continuous checkpoint (cbc, td3bc, td3, ddpg): its actor."""
    actor = actor_from_checkpoint(ckpt, path).eval()
    return ContinuousPolicy(actor, name=f"{ckpt['stage']}:{Path(path).name}", device=device)


def check_continuous_init(path: str | Path, algo: str) -> dict[str, Any]:
    """``--init``'s checkpoint, which must hold a continuous policy: one clear line otherwise."""
    ckpt = load_checkpoint(path)
    if checkpoint_action(ckpt) != "continuous":
        raise FlockError(
            f"--init {path}: a checkpoint of discrete actions (--algo {ckpt['algo']}); --algo {algo} "
            "starts from a continuous one (cbc, td3bc, td3, ddpg)"
        )
    return ckpt
