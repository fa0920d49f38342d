"""Checkpoints: written atomically, read back with ``weights_only=True``, versioned.

A checkpoint is a dict of tensors and plain values. Version 3 (this flock) holds:

- ``format``, ``version``, ``algo`` (the registry name that wrote it), ``action``
  (``discrete`` or ``continuous``; absent in older checkpoints, which are discrete), ``stage``,
  ``step`` and ``config`` (the whole config);
- ``model``: the policy network's weights, all a policy or ``--init`` needs;
- ``modules``: the state of everything else the algorithm holds (target nets,
  optimizers, ...), by name;
- resumable checkpoints add ``resume``: the driver's state for every seed trained
  together (seeds, configs, RNG states, curve rows, running losses and returns,
  replay, worlds), so a resumed run writes the same bytes as an uninterrupted one;
  ``model`` is then the first seed's policy.

Version 2 differs only in its resume state (one seed, no ensemble in ``modules``):
its policies load, its runs cannot be resumed.

Version 1 checkpoints (flock 0.1 before the algorithm registry) still load as
policies and for ``--init``; their algorithm follows from their stage.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from flock.config import Config, config_from_saved
from flock.errors import FlockError
from flock.files import replacing
from flock.learn.nets import QNetwork, build_network
from flock.world.spaces import OBS_DIM, OBS_DIM_WITH_RADII

CHECKPOINT_FORMAT = "flock-checkpoint"
CHECKPOINT_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
#: The algorithm of a version-1 checkpoint, by its stage.
V1_ALGOS = {"bc": "bc", "offline": "ddqn", "online": "ddqn"}


def atomic_save(obj: Any, path: Path) -> None:
    """``torch.save`` to a temporary name, then rename into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as tmp:
        torch.save(obj, tmp)


def save_checkpoint(
    path: str | Path,
    *,
    net: torch.nn.Module,
    config: Config,
    stage: str,
    step: int,
    algo: str | None = None,
    modules: dict[str, Any] | None = None,
    action: str = "discrete",
    **extra: Any,
) -> None:
    """Write a checkpoint atomically: the policy's weights, config, step, the algorithm's modules and ``extra``.

    ``modules`` maps names to objects with a ``state_dict()`` (networks, optimizers).
    """
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "algo": algo or V1_ALGOS.get(stage, stage),
        "action": action,
        "stage": stage,
        "step": int(step),
        "config": config.to_dict(),
        "model": net.state_dict(),
        "modules": {name: m.state_dict() for name, m in (modules or {}).items()},
        **extra,
    }
    atomic_save(payload, Path(path))


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> dict[str, Any]:
    """Read and validate a checkpoint; a damaged or foreign file gets a clear :class:`FlockError`.

    A version-1 checkpoint comes back with its ``algo`` filled in from its stage.
    """
    p = Path(path)
    if not p.is_file():
        raise FlockError(f"{p}: no such checkpoint")
    try:
        ckpt = torch.load(p, map_location=device, weights_only=True)
    except Exception as exc:  # torch raises many types for damaged files
        raise FlockError(f"{p}: not a readable checkpoint ({exc.__class__.__name__})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise FlockError(f"{p}: not a flock checkpoint")
    version = ckpt.get("version")
    if version not in READABLE_VERSIONS:
        raise FlockError(
            f"{p}: checkpoint version {version}, this flock reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    if version == 1:
        ckpt = {**ckpt, "algo": V1_ALGOS.get(ckpt.get("stage"), "ddqn"), "modules": {}}
    return ckpt


def checkpoint_action(ckpt: dict[str, Any]) -> str:
    """The kind of actions a checkpoint's policy emits: ``discrete`` (also every checkpoint older than the key)."""
    return str(ckpt.get("action", "discrete"))


def saved_obs_dim(state: dict[str, Any], default: int = OBS_DIM) -> int:
    """The input width of the network whose weights are ``state``: the length of its saved ``obs_mean``
    (11, or 13 when it was trained with ``env.observe_radii``); ``default`` if it has none."""
    mean = state.get("obs_mean")
    return default if mean is None else int(mean.shape[-1])


def check_init_width(path: str | Path, theirs: int, own: int) -> None:
    """``--init`` must hold a network of the run's input width: one clear line naming env.observe_radii otherwise."""
    if theirs != own:
        raise FlockError(
            f"--init {path}: its network takes {theirs} observation values, this run's takes {own} "
            f"(env.observe_radii must be {'true' if theirs == OBS_DIM_WITH_RADII else 'false'}, as when it "
            "was trained)"
        )


def network_from_checkpoint(ckpt: dict[str, Any], path: str | Path = "checkpoint") -> QNetwork:
    """Rebuild the checkpoint's Q-network from its own config, on the input width its weights hold
    (the saved ``obs_mean``'s length); architecture mismatches are errors."""
    cfg = config_from_saved(ckpt["config"])
    return load_weights(build_network(cfg.ddqn, saved_obs_dim(ckpt["model"])), ckpt, path)


def load_weights(net: torch.nn.Module, ckpt: dict[str, Any], path: str | Path) -> Any:
    """``net`` holding the checkpoint's weights; weights that do not fit its architecture are one line."""
    try:
        net.load_state_dict(ckpt["model"])
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise FlockError(f"{path}: weights do not fit the network of its config ({first})") from None
    return net


def warm_start(net: Any, init: str | Path | None) -> Any:
    """``net`` holding the weights of ``init``, a checkpoint of the same algorithm and network (None: as it is).

    Behaviour cloning starts from its last weights this way when DAgger warm-starts its rounds.
    """
    return net if init is None else load_weights(net, load_checkpoint(init), init)


def init_from(net: QNetwork, path: str | Path) -> dict[str, Any]:
    """Copy a checkpoint's weights (and input normalisation) into ``net``; input width and shapes must match."""
    ckpt = load_checkpoint(path)
    if checkpoint_action(ckpt) != "discrete":
        raise FlockError(
            f"--init {path}: a checkpoint of continuous actions (--algo {ckpt['algo']}); a discrete "
            "algorithm starts from a discrete one (bc, ddqn, dqn)"
        )
    if ckpt.get("recurrent", False):
        raise FlockError(
            f"--init {path}: a recurrent checkpoint (--algo {ckpt['algo']}); a feed-forward algorithm "
            "starts from a feed-forward one (bc, ddqn, dqn); a recurrent one continues with --algo drqn"
        )
    own = net.state_dict()
    theirs = ckpt["model"]
    width = saved_obs_dim(own)
    check_init_width(path, saved_obs_dim(theirs, width), width)
    if set(own) != set(theirs) or any(own[k].shape != theirs[k].shape for k in own):
        raise FlockError(
            f"{path}: --init checkpoint has another architecture than ddqn.hidden={list(net.hidden)}"
        )
    net.load_state_dict(theirs)
    return ckpt
