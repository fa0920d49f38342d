"""The Q-network shared by every stage, its losses, and checkpoints.

The network is the paper's Table 2: ``Linear -> BatchNorm1d -> LeakyReLU(0.01)``
blocks of 64, 32 and 16 units, then ``Linear`` to the 9 Q-values (or, for
behaviour cloning, the 9 logits that initialise the later stages). Inputs are
standardised by a mean and standard deviation stored as buffers, so they travel
in the checkpoint. The losses live in :mod:`flock.learn.losses`, checkpoints in
:mod:`flock.learn.checkpoint`.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from flock.config import DDQNConfig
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
    """Observation (B, obs_dim) -> one value per action (B, 9); ``obs_dim`` is 11, or 13 with ``env.observe_radii``.

    BatchNorm's mode is an argument of :meth:`forward` (``train_bn``) rather than
    the module's train/eval state, so a training step can evaluate the next states
    with running statistics without toggling modes on every update.
    """

    def __init__(
        self, hidden: tuple[int, ...] = (64, 32, 16), negative_slope: float = 0.01, obs_dim: int = OBS_DIM
    ) -> None:
        super().__init__()
        self.hidden = tuple(hidden)
        self.obs_dim = int(obs_dim)
        self.register_buffer("obs_mean", torch.zeros(self.obs_dim))
        self.register_buffer("obs_std", torch.ones(self.obs_dim))
        widths = (self.obs_dim, *self.hidden)
        self.blocks = nn.ModuleList(Block(a, b, negative_slope) for a, b in zip(widths[:-1], widths[1:]))
        self.head = nn.Linear(widths[-1], N_ACTIONS)

    def forward(self, obs: torch.Tensor, train_bn: bool = False) -> torch.Tensor:
        x = (obs - self.obs_mean) / self.obs_std
        for block in self.blocks:
            x = block(x, train_bn)
        return self.head(x)

    @torch.no_grad()
    def set_normalization(self, mean: np.ndarray, std: np.ndarray) -> None:
        """Standardise inputs with this mean and std (obs_dim,); near-constant columns get std 1."""
        std_t = torch.as_tensor(std, dtype=torch.float32)
        self.obs_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.obs_std.copy_(torch.where(std_t > 1e-6, std_t, torch.ones_like(std_t)))

    def compiled(self) -> torch.nn.Module:
        """A TorchScript view sharing these parameters: fewer Python dispatches per update."""
        return torch.jit.script(self)


class EnsembleBlock(nn.Module):
    """S ``Block``s side by side: (S, B, n_in) -> (S, B, n_out), each member on its own weights.

    The matmul is one ``baddbmm``; BatchNorm is written out with reductions over each
    member's own batch axis, so a member computes the same bits whatever the number of
    members. (``F.batch_norm`` over the S * n_out channels side by side does not: its
    rounding depends on the width, and the pre-BatchNorm bias, whose gradient is pure
    rounding noise that Adam scales up to full steps, then drifts apart. TorchScript
    does not keep the bits either, so an ensemble runs eagerly.) Weights are stored
    as (S, n_in, n_out) and per-unit values as (S, 1, n_out), the shapes the maths
    broadcasts, so a forward pass makes no views.
    """

    def __init__(self, members: int, n_in: int, n_out: int, negative_slope: float) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(members, n_in, n_out))
        self.bias = nn.Parameter(torch.zeros(members, 1, n_out))
        self.norm_weight = nn.Parameter(torch.ones(members, 1, n_out))
        self.norm_bias = nn.Parameter(torch.zeros(members, 1, n_out))
        self.register_buffer("running_mean", torch.zeros(members, 1, n_out))
        self.register_buffer("running_var", torch.ones(members, 1, n_out))
        self.negative_slope = negative_slope
        self.momentum = BN_MOMENTUM
        self.eps = BN_EPS

    def forward(self, x: torch.Tensor, train_bn: bool) -> torch.Tensor:
        h = torch.baddbmm(self.bias, x, self.weight)
        if train_bn:
            var, mean = torch.var_mean(h, 1, correction=0, keepdim=True)
            with torch.no_grad():
                n = h.shape[1]
                self.running_mean.lerp_(mean, self.momentum)
                self.running_var.lerp_(var * (n / max(n - 1, 1)), self.momentum)
        else:
            mean, var = self.running_mean, self.running_var
        scale = torch.rsqrt(var + self.eps) * self.norm_weight
        return F.leaky_relu(torch.addcmul(self.norm_bias, h - mean, scale), self.negative_slope)


class QEnsemble(nn.Module):
    """S independent Table 2 networks as one module: (S, B, obs_dim) -> (S, B, 9).

    The layout of critic ensembles in offline-RL libraries: stacked weights and
    batched matmuls, normalisation statistics per member, so S small networks train
    in one pass at little more than the cost of one (one seed per member). Built
    from, and split back into, ordinary :class:`QNetwork` s (:meth:`stack`,
    :meth:`member`), which is what model files hold.
    """

    def __init__(
        self, members: int, hidden: tuple[int, ...] = (64, 32, 16), negative_slope: float = 0.01,
        obs_dim: int = OBS_DIM,
    ) -> None:  # fmt: skip
        super().__init__()
        self.members = members
        self.hidden = tuple(hidden)
        self.negative_slope = negative_slope
        self.obs_dim = int(obs_dim)
        self.register_buffer("obs_mean", torch.zeros(members, 1, self.obs_dim))
        self.register_buffer("obs_std", torch.ones(members, 1, self.obs_dim))
        widths = (self.obs_dim, *self.hidden)
        self.blocks = nn.ModuleList(
            EnsembleBlock(members, a, b, negative_slope) for a, b in zip(widths[:-1], widths[1:])
        )
        self.head_weight = nn.Parameter(torch.zeros(members, widths[-1], N_ACTIONS))
        self.head_bias = nn.Parameter(torch.zeros(members, 1, N_ACTIONS))

    def forward(self, obs: torch.Tensor, train_bn: bool = False) -> torch.Tensor:
        x = (obs - self.obs_mean) / self.obs_std
        for block in self.blocks:
            x = block(x, train_bn)
        return torch.baddbmm(self.head_bias, x, self.head_weight)

    @classmethod
    def stack(cls, nets: list[QNetwork]) -> QEnsemble:
        """One member per network, holding a copy of its weights and statistics."""
        first = nets[0]
        ens = cls(len(nets), first.hidden, first.blocks[0].negative_slope, first.obs_dim)
        for k, net in enumerate(nets):
            ens.load_member(k, net)
        return ens.to(first.obs_mean.device)

    @torch.no_grad()
    def load_member(self, k: int, net: QNetwork) -> None:
        """Copy ``net`` into member ``k``."""
        for mine, theirs in self._pairs(net):
            mine[k].copy_(
                theirs.reshape(mine[k].shape) if mine.dim() == 3 and theirs.dim() == 1 else theirs.T
            )

    @torch.no_grad()
    def member(self, k: int) -> QNetwork:
        """Member ``k`` as an ordinary :class:`QNetwork` (a copy), the network a model file holds."""
        net = QNetwork(self.hidden, self.negative_slope, self.obs_dim).to(self.obs_mean.device)
        for mine, theirs in self._pairs(net):
            theirs.copy_(mine[k].reshape(theirs.shape) if theirs.dim() == 1 else mine[k].T)
        return net.train(self.training)

    def _pairs(self, net: QNetwork) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """(this ensemble's tensor, the network's) for every weight and statistic."""
        pairs = [(self.obs_mean, net.obs_mean), (self.obs_std, net.obs_std)]
        for mine, theirs in zip(self.blocks, net.blocks):
            pairs += [
                (mine.weight, theirs.linear.weight), (mine.bias, theirs.linear.bias),
                (mine.norm_weight, theirs.norm.weight), (mine.norm_bias, theirs.norm.bias),
                (mine.running_mean, theirs.norm.running_mean), (mine.running_var, theirs.norm.running_var),
            ]  # fmt: skip
        return [*pairs, (self.head_weight, net.head.weight), (self.head_bias, net.head.bias)]


class SingleQ(nn.Module):
    """One :class:`QNetwork` seen as an ensemble of one: (1, B, obs_dim) -> (1, B, 9).

    A run of one seed trains through this view, on TorchScript and ``F.batch_norm``:
    faster than a :class:`QEnsemble` of one, and the same bits as flock's runs before
    seed batching. Its results equal a one-member ensemble's to float tolerance.
    """

    members = 1

    def __init__(self, net: torch.nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, obs: torch.Tensor, train_bn: bool = False) -> torch.Tensor:
        return self.net(obs[0], train_bn).unsqueeze(0)

    def member(self, k: int) -> QNetwork:
        """A copy of the network (``k`` is 0)."""
        return copy.deepcopy(self.net)

    def compiled(self) -> SingleQ:
        """The same view over a TorchScript view of the network (sharing its parameters)."""
        return SingleQ(torch.jit.script(self.net))


def build_network(cfg: DDQNConfig, obs_dim: int = OBS_DIM) -> QNetwork:
    """The Table 2 network for a config, on ``obs_dim`` inputs (13 with ``env.observe_radii``)."""
    return QNetwork(cfg.hidden, cfg.negative_slope, obs_dim)


# -- acting --------------------------------------------------------------------


class EnsemblePolicy(StatelessPolicy):
    """The greedy policies of an ensemble's members, one per block of worlds: obs (S * W, obs_dim) -> (S * W,)."""

    def __init__(self, net: torch.nn.Module, members: int, name: str = "q") -> None:
        self.net, self.members, self.name = net, members, name

    @torch.inference_mode()
    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        x = torch.as_tensor(obs).reshape(self.members, -1, obs.shape[-1])
        return self.net(x, False).argmax(-1).reshape(-1).cpu().numpy().astype(np.int64)


class QPolicy(StatelessPolicy):
    """Greedy policy of a Q-network (or BC logits): argmax over the 9 actions."""

    def __init__(self, net: QNetwork, name: str = "q", device: str | torch.device = "cpu") -> None:
        self.net = net.to(device)
        self.name = name
        self.device = torch.device(device)
        #: Observation values the network takes (11, or 13 with env.observe_radii): checked by rollouts.
        self.obs_dim = int(net.obs_mean.shape[-1])

    @torch.inference_mode()
    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        return self.net(x).argmax(1).cpu().numpy().astype(np.int64)
