"""The recurrent Q-network of SPEC 9 (DRQN, Hausknecht & Stone 2015) and its greedy policy with memory.

``Linear 64 -> LeakyReLU -> LSTM 64 (or GRU) -> Linear 32 -> LeakyReLU -> Linear 16 -> LeakyReLU
-> Linear 9``, without BatchNorm: batch statistics would mix the time steps of a sequence. Inputs
are standardised as in the feed-forward network, with the mean and standard deviation stored as
buffers. The recurrent state is one tensor ``(L, B, H)``: ``L = 2`` for an LSTM (``h`` then
``c``), ``L = 1`` for a GRU, so a policy can keep, slice and zero it per world without knowing
the cell.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from flock.config import Config, DRQNConfig
from flock.errors import FlockError
from flock.world.sim import N_ACTIONS, OBS_DIM


class RecurrentQNetwork(nn.Module):
    """Observation sequences (B, T, D) and a state (L, B, H) -> Q-values (B, T, 9) and the next state."""

    def __init__(
        self,
        obs_dim: int = OBS_DIM,
        input_size: int = 64,
        memory_size: int = 64,
        head: tuple[int, ...] = (32, 16),
        cell: str = "lstm",
        negative_slope: float = 0.01,
    ) -> None:
        super().__init__()
        if cell not in ("lstm", "gru"):
            raise ValueError(f"cell: lstm or gru, got {cell!r}")
        self.cell, self.obs_dim, self.memory_size = cell, obs_dim, memory_size
        self.negative_slope = negative_slope
        self.layers = 2 if cell == "lstm" else 1
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        self.inp = nn.Linear(obs_dim, input_size)
        rnn = nn.LSTM if cell == "lstm" else nn.GRU
        self.rnn = rnn(input_size, memory_size, batch_first=True)
        widths = (memory_size, *head)
        self.head = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.out = nn.Linear(widths[-1], N_ACTIONS)

    def initial_state(self, batch: int, device: torch.device | str | None = None) -> torch.Tensor:
        """The zero state of ``batch`` sequences, (L, B, H)."""
        return torch.zeros(self.layers, batch, self.memory_size, device=device or self.obs_mean.device)

    def embed(self, obs: torch.Tensor) -> torch.Tensor:
        """The input layer: standardise, Linear, LeakyReLU; any leading shape."""
        return F.leaky_relu(self.inp((obs - self.obs_mean) / self.obs_std), self.negative_slope)

    def values(self, memory: torch.Tensor) -> torch.Tensor:
        """The head: the recurrent layer's outputs (..., H) -> Q-values (..., 9)."""
        x = memory
        for layer in self.head:
            x = F.leaky_relu(layer(x), self.negative_slope)
        return self.out(x)

    def _rnn(self, x: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.cell == "lstm":
            out, (h, c) = self.rnn(x, (state[0:1].contiguous(), state[1:2].contiguous()))
            return out, torch.cat([h, c])
        out, h = self.rnn(x, state.contiguous())
        return out, h

    def forward(
        self, obs: torch.Tensor, state: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Unroll over ``obs`` (B, T, D) from ``state`` (zero when None): Q (B, T, 9) and the final state."""
        if state is None:
            state = self.initial_state(obs.shape[0], obs.device)
        out, state = self._rnn(self.embed(obs), state)
        return self.values(out), state

    def states(self, obs: torch.Tensor) -> torch.Tensor:
        """The state after each step of ``obs`` (B, T, D) unrolled from zero: (L, B, T, H).

        A GRU's outputs are its states; an LSTM's cell state is only returned at the end, so
        the LSTM is stepped once per time step.
        """
        x = self.embed(obs)
        state = self.initial_state(obs.shape[0], obs.device)
        if self.cell == "gru":
            out, _ = self._rnn(x, state)
            return out.unsqueeze(0)
        steps = []
        for t in range(obs.shape[1]):
            _, state = self._rnn(x[:, t : t + 1], state)
            steps.append(state)
        return torch.stack(steps, 2)

    def step_from(self, obs: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        """Q of one more step from each of many states: ``obs`` (N, D), ``states`` (L, N, H) -> (N, 9)."""
        out, _ = self._rnn(self.embed(obs).unsqueeze(1), states)
        return self.values(out[:, 0])

    @torch.no_grad()
    def set_normalization(self, mean: np.ndarray, std: np.ndarray) -> None:
        """Standardise inputs with this mean and std (D,); near-constant columns get std 1."""
        std_t = torch.as_tensor(std, dtype=torch.float32)
        self.obs_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.obs_std.copy_(torch.where(std_t > 1e-6, std_t, torch.ones_like(std_t)))


def build_recurrent(cfg: DRQNConfig, negative_slope: float, obs_dim: int = OBS_DIM) -> RecurrentQNetwork:
    """The SPEC 9 network for a config."""
    return RecurrentQNetwork(obs_dim, cfg.input_size, cfg.memory_size, cfg.head, cfg.cell, negative_slope)


def recurrent_from_checkpoint(ckpt: dict[str, Any], path: str | Path = "checkpoint") -> RecurrentQNetwork:
    """Rebuild a recurrent checkpoint's network from its own config; a mismatch is one line."""
    if not ckpt.get("recurrent", False):
        raise FlockError(
            f"{path}: a feed-forward checkpoint (--algo {ckpt['algo']}); a recurrent one is expected "
            "(--algo rbc or drqn)"
        )
    from flock.learn.checkpoint import load_weights, saved_obs_dim

    cfg = Config.from_dict(ckpt["config"])
    return load_weights(
        build_recurrent(cfg.drqn, cfg.dqn.negative_slope, saved_obs_dim(ckpt["model"])), ckpt, path
    )


def init_recurrent(net: RecurrentQNetwork, path: str | Path) -> dict[str, Any]:
    """Copy a recurrent checkpoint's weights (and input normalisation) into ``net``; one line on a mismatch."""
    from flock.learn.checkpoint import checkpoint_action, load_checkpoint

    ckpt = load_checkpoint(path)
    if checkpoint_action(ckpt) != "discrete":
        raise FlockError(f"--init {path}: a checkpoint of continuous actions (--algo {ckpt['algo']})")
    if not ckpt.get("recurrent", False):
        raise FlockError(
            f"--init {path}: a feed-forward checkpoint (--algo {ckpt['algo']}); a recurrent algorithm "
            "starts from a recurrent one (rbc, drqn)"
        )
    own, theirs = net.state_dict(), ckpt["model"]
    if set(own) != set(theirs) or any(own[k].shape != theirs[k].shape for k in own):
        raise FlockError(
            f"--init {path}: another recurrent network than this config's (drqn.cell={net.cell}, "
            f"memory {net.memory_size}, {net.obs_dim} inputs)"
        )
    net.load_state_dict(theirs)
    return ckpt


class RecurrentQPolicy:
    """Greedy actions of a recurrent Q-network (or recurrent BC logits), one state per world.

    ``reset(mask)`` zeroes the state of the worlds where an episode starts; a mask of another
    length than the current state starts a fresh batch of worlds.
    """

    def __init__(
        self, net: RecurrentQNetwork, name: str = "drqn", device: str | torch.device = "cpu"
    ) -> None:
        self.net = net.to(device).eval()
        self.name = name
        self.device = torch.device(device)
        self.state: torch.Tensor | None = None

    def reset(self, mask: np.ndarray) -> None:
        mask = np.asarray(mask, dtype=bool)
        if self.state is None or self.state.shape[1] != len(mask):
            self.state = self.net.initial_state(len(mask), self.device)
        elif mask.any():
            keep = torch.from_numpy(~mask).to(self.device)[None, :, None]
            self.state = self.state * keep

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q (E, 9) of one step in every world, advancing each world's state."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        if x.shape[-1] != self.net.obs_dim:
            raise FlockError(
                f"policy {self.name}: its network takes {self.net.obs_dim} observation values, the env "
                f"gives {x.shape[-1]} (env.observe_radii must match the training config)"
            )
        if self.state is None or self.state.shape[1] != len(x):
            self.state = self.net.initial_state(len(x), self.device)
        q, self.state = self.net(x.unsqueeze(1), self.state)
        return q[:, 0].cpu().numpy()

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        return self.q_values(obs).argmax(1).astype(np.int64)

    def __call__(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        return self.act(obs, info)


class RecurrentPolicies:
    """The policies of a recurrent learner (its ``net`` on its ``device``): one mixin for rbc and drqn."""

    net: RecurrentQNetwork
    device: torch.device

    def policy(self, name: str, k: int = 0) -> RecurrentQPolicy:
        """A frozen copy of the network, acting greedily with one state per world."""
        import copy

        return RecurrentQPolicy(copy.deepcopy(self.net), name, self.device)

    @classmethod
    def policy_from_checkpoint(cls, ckpt: dict[str, Any], path: Any, device: str) -> RecurrentQPolicy:
        """The greedy policy of a saved recurrent network (``flock evaluate --policy``)."""
        net = recurrent_from_checkpoint(ckpt, path)
        return RecurrentQPolicy(net, name=f"{ckpt['stage']}:{Path(path).name}", device=device)
