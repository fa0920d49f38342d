"""The Q-network shared by every stage, its losses, and checkpoints.

The network is the paper's Table 2: ``Linear -> BatchNorm1d -> LeakyReLU(0.01)``
blocks of 64, 32 and 16 units, then ``Linear`` to the 9 Q-values (or, for
behaviour cloning, the 9 logits that initialise the later stages). Inputs are
standardised by a mean and standard deviation stored as buffers, so they travel
in the checkpoint. The loss functions here are pure torch maths; the training
loops live in :mod:`flock.learn.train`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from flock.config import Config, DQNConfig
from flock.errors import FlockError
from flock.files import replacing
from flock.rollout import StatelessPolicy
from flock.world.sim import N_ACTIONS, OBS_DIM

CHECKPOINT_FORMAT = "flock-checkpoint"
CHECKPOINT_VERSION = 1
BN_MOMENTUM = 0.1
BN_EPS = 1e-5


class Block(nn.Module):
    """``Linear -> BatchNorm1d -> LeakyReLU``, with BatchNorm's mode passed in."""

    def __init__(self, n_in: int, n_out: int, negative_slope: float) -> None:
        super().__init__()
        self.linear = nn.Linear(n_in, n_out)
        self.norm = nn.BatchNorm1d(n_out, eps=BN_EPS, momentum=BN_MOMENTUM)
        self.negative_slope = negative_slope
        self.momentum = BN_MOMENTUM
        self.eps = BN_EPS

    def forward(self, x: torch.Tensor, train_bn: bool) -> torch.Tensor:
        n = self.norm
        x = F.batch_norm(
            self.linear(x), n.running_mean, n.running_var, n.weight, n.bias, train_bn, self.momentum, self.eps
        )
        return F.leaky_relu(x, self.negative_slope)


class QNetwork(nn.Module):
    """Observation (B, 11) -> one value per action (B, 9).

    BatchNorm's mode is an argument of :meth:`forward` (``train_bn``) rather than
    the module's train/eval state, so a training step can evaluate the next states
    with running statistics without toggling modes on every update.
    """

    def __init__(self, hidden: tuple[int, ...] = (64, 32, 16), negative_slope: float = 0.01) -> None:
        super().__init__()
        self.hidden = tuple(hidden)
        self.register_buffer("obs_mean", torch.zeros(OBS_DIM))
        self.register_buffer("obs_std", torch.ones(OBS_DIM))
        widths = (OBS_DIM, *self.hidden)
        self.blocks = nn.ModuleList(Block(a, b, negative_slope) for a, b in zip(widths[:-1], widths[1:]))
        self.head = nn.Linear(widths[-1], N_ACTIONS)

    def forward(self, obs: torch.Tensor, train_bn: bool = False) -> torch.Tensor:
        x = (obs - self.obs_mean) / self.obs_std
        for block in self.blocks:
            x = block(x, train_bn)
        return self.head(x)

    @torch.no_grad()
    def set_normalization(self, mean: np.ndarray, std: np.ndarray) -> None:
        """Standardise inputs with this mean and std (11,); near-constant columns get std 1."""
        std_t = torch.as_tensor(std, dtype=torch.float32)
        self.obs_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.obs_std.copy_(torch.where(std_t > 1e-6, std_t, torch.ones_like(std_t)))

    def compiled(self) -> torch.nn.Module:
        """A TorchScript view sharing these parameters: fewer Python dispatches per update."""
        return torch.jit.script(self)


def build_network(cfg: DQNConfig) -> QNetwork:
    """The Table 2 network for a config."""
    return QNetwork(cfg.hidden, cfg.negative_slope)


# -- losses: pure functions of tensors ---------------------------------------


def bc_loss(logits: torch.Tensor, expert_actions: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the logits against a* (class indices) or soft targets (probabilities)."""
    return F.cross_entropy(logits, expert_actions)


def double_dqn_target(
    online_next: torch.Tensor,
    target_next: torch.Tensor,
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a)).

    Truncation is not termination: a time-limited step bootstraps (SPEC section 5).
    """
    best = online_next.argmax(1, keepdim=True)
    return rewards + gamma * (1.0 - terminated.float()) * target_next.gather(1, best).squeeze(1)


def all_actions_target(
    online_next: torch.Tensor, target_next: torch.Tensor, rewards: torch.Tensor, gamma: float
) -> torch.Tensor:
    """The Double DQN target of every action of a state: ``y[b, a]`` (B, 9).

    ``rewards`` (B, 9) are the nine one-step rewards and ``online_next``/``target_next``
    (B, 9, 9) the two nets' values of each action's next state. Nothing terminates in
    the flock world (episodes end by truncation), so every action bootstraps.
    """
    best = online_next.argmax(2, keepdim=True)
    return rewards + gamma * target_next.gather(2, best).squeeze(2)


def td_loss(q_all: torch.Tensor, actions: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Huber loss between Q(s, a) and the target (PFRL's DoubleDQN default)."""
    q = q_all.gather(1, actions[:, None]).squeeze(1)
    return F.smooth_l1_loss(q, target)


def all_actions_loss(q_all: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Huber loss between every Q(s, a) (B, 9) and its all-action target (B, 9)."""
    return F.smooth_l1_loss(q_all, target)


def cql_penalty(q_all: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Discrete CQL: mean of logsumexp_a Q(s, a) - Q(s, a_data); pushes down unseen actions."""
    return (torch.logsumexp(q_all, 1) - q_all.gather(1, actions[:, None]).squeeze(1)).mean()


# -- acting --------------------------------------------------------------------


class QPolicy(StatelessPolicy):
    """Greedy policy of a Q-network (or BC logits): argmax over the 9 actions."""

    def __init__(self, net: QNetwork, name: str = "q", device: str | torch.device = "cpu") -> None:
        self.net = net.to(device)
        self.name = name
        self.device = torch.device(device)

    @torch.inference_mode()
    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        return self.net(x).argmax(1).cpu().numpy().astype(np.int64)


# -- checkpoints -----------------------------------------------------------------


def _atomic_save(obj: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as tmp:
        torch.save(obj, tmp)


def save_checkpoint(
    path: str | Path, *, net: QNetwork, config: Config, stage: str, step: int, **extra: Any
) -> None:
    """Write a checkpoint atomically: weights, the whole config, the step, plus ``extra`` state.

    Everything is tensors and plain Python values, so it loads with
    ``torch.load(path, weights_only=True)``.
    """
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "stage": stage,
        "step": int(step),
        "config": config.to_dict(),
        "model": net.state_dict(),
        **extra,
    }
    _atomic_save(payload, Path(path))


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> dict[str, Any]:
    """Read and validate a checkpoint; a damaged or foreign file gets a clear :class:`FlockError`."""
    p = Path(path)
    if not p.is_file():
        raise FlockError(f"{p}: no such checkpoint")
    try:
        ckpt = torch.load(p, map_location=device, weights_only=True)
    except Exception as exc:  # torch raises many types for damaged files
        raise FlockError(f"{p}: not a readable checkpoint ({exc.__class__.__name__})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise FlockError(f"{p}: not a flock checkpoint")
    if ckpt.get("version") != CHECKPOINT_VERSION:
        raise FlockError(
            f"{p}: checkpoint version {ckpt.get('version')}, this flock reads {CHECKPOINT_VERSION}"
        )
    return ckpt


def network_from_checkpoint(ckpt: dict[str, Any], path: str | Path = "checkpoint") -> QNetwork:
    """Rebuild the checkpoint's network from its own config; architecture mismatches are errors."""
    cfg = Config.from_dict(ckpt["config"])
    net = build_network(cfg.dqn)
    try:
        net.load_state_dict(ckpt["model"])
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise FlockError(f"{path}: weights do not fit the network of its config ({first})") from None
    return net


def init_from(net: QNetwork, path: str | Path) -> dict[str, Any]:
    """Copy a checkpoint's weights (and input normalisation) into ``net``; shapes must match."""
    ckpt = load_checkpoint(path)
    own = net.state_dict()
    theirs = ckpt["model"]
    if set(own) != set(theirs) or any(own[k].shape != theirs[k].shape for k in own):
        raise FlockError(
            f"{path}: --init checkpoint has another architecture than dqn.hidden={list(net.hidden)}"
        )
    net.load_state_dict(theirs)
    return ckpt


def load_policy(path: str | Path, device: str = "cpu") -> QPolicy:
    """The greedy policy of a checkpoint of any stage."""
    ckpt = load_checkpoint(path, device)
    net = network_from_checkpoint(ckpt, path)
    net.eval()
    return QPolicy(net, name=f"{ckpt['stage']}:{Path(path).name}", device=device)
