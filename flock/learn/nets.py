"""The Q-network shared by every stage, its losses, and checkpoints.

The network is the paper's Table 2: ``Linear -> BatchNorm1d -> LeakyReLU(0.01)``
blocks of 64, 32 and 16 units, then ``Linear`` to the 9 Q-values (or, for
behaviour cloning, the 9 logits that initialise the later stages). Inputs are
standardised by a mean and standard deviation stored as buffers, so they travel
in the checkpoint. The losses live in :mod:`flock.learn.losses`, checkpoints in
:mod:`flock.learn.checkpoint`.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from flock.config import DQNConfig
from flock.rollout import StatelessPolicy
from flock.world.sim import N_ACTIONS, OBS_DIM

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
