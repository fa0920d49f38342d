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
from flock.learn.actor_critic import Actor, ContinuousPolicy, Critic, PolicySet, parts
from flock.learn.checkpoint import checkpoint_action, load_checkpoint, saved_obs_dim


def expert_velocities(rows: Any, what: str) -> np.ndarray:
    """The a*_c labels of dataset rows (M, 2), or one clear line when the dataset has none."""
    labels = getattr(rows, "expert_velocity", None)
    if labels is None or not np.isfinite(labels).all():
        raise FlockError(
            f"{what}: the dataset holds no a*_c labels (expert_velocity); write it again with flock generate"
        )
    return np.asarray(labels, np.float32)


def _fit(net: Any, state: dict[str, Any], path: str | Path, what: str) -> Any:
    """``net`` holding ``state``; weights that do not fit are one line."""
    try:
        net.load_state_dict(state)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise FlockError(f"{path}: weights do not fit the {what} of its config ({first})") from None
    return net


def actor_from_checkpoint(ckpt: dict[str, Any], path: str | Path, prefix: str = "actor") -> Actor:
    """The actor a continuous checkpoint holds (``prefix`` start: a policy set's frozen one), built from its
    own config."""
    cfg = config_from_saved(ckpt["config"])
    state = parts(ckpt["model"], prefix)
    return _fit(Actor(1, cfg.td3.actor_hidden, cfg.td3.negative_slope, saved_obs_dim(state)), state, path, "actor")


def is_policy_set(ckpt: dict[str, Any]) -> bool:
    """Whether a checkpoint holds a policy set (``td3.finetune_method`` pex): a start actor beside its own."""
    return any(k.startswith("start.") for k in ckpt["model"])


def continuous_policy_from_checkpoint(ckpt: dict[str, Any], path: Any, device: str) -> ContinuousPolicy:
    """The greedy policy of a continuous checkpoint (cbc, td3bc, td3, ddpg): its actor, or for a policy set
    the choice its critics make between its two actors (:class:`PolicySet`)."""
    name = f"{ckpt['stage']}:{Path(path).name}"
    actor = actor_from_checkpoint(ckpt, path).eval()
    if not is_policy_set(ckpt):
        return ContinuousPolicy(actor, name=name, device=device)
    cfg = config_from_saved(ckpt["config"])
    state = parts(ckpt["model"], "critic")
    weights = sorted((k for k in state if k.startswith("net.weights.")), key=lambda k: int(k.rsplit(".", 1)[1]))
    if not weights:
        raise FlockError(f"{path}: a policy set without the critics that choose between its actors")
    shapes = [state[k].shape for k in weights]
    critic = Critic(
        1, int(shapes[0][0]), tuple(int(s[2]) for s in shapes[:-1]), cfg.td3.negative_slope,
        any(k.startswith("net.ln_weights.") for k in state), actor.obs_dim,
    )  # fmt: skip
    critic = _fit(critic, state, path, "critics").eval()
    start = actor_from_checkpoint(ckpt, path, "start").eval()
    return PolicySet(actor, start, critic, cfg.td3.pex_margin, name=name, device=device)


def check_continuous_init(path: str | Path, algo: str) -> dict[str, Any]:
    """``--init``'s checkpoint, which must hold a continuous policy: one clear line otherwise."""
    ckpt = load_checkpoint(path)
    if checkpoint_action(ckpt) != "continuous":
        raise FlockError(
            f"--init {path}: a checkpoint of discrete actions (--algo {ckpt['algo']}); --algo {algo} "
            "starts from a continuous one (cbc, td3bc, td3, ddpg)"
        )
    if is_policy_set(ckpt):
        raise FlockError(
            f"--init {path}: a policy set (td3.finetune_method pex: two actors and the critics that choose "
            "between them), not one actor to start from; start from the checkpoint it was fine-tuned from"
        )
    return ckpt
