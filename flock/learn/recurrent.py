"""The recurrent Q-network of docs/spec.md, section 9 (DRQN, Hausknecht & Stone 2015) and its greedy policy with memory.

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

from flock.config import DRQNConfig, config_from_saved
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

    def _rnn(self, x: torch.Tensor, state: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        if state is None:  # the recurrent layer's own zero state
            out, final = self.rnn(x)
            return out, torch.cat(final) if self.cell == "lstm" else final
        if self.cell == "lstm":
            out, (h, c) = self.rnn(x, (state[0:1].contiguous(), state[1:2].contiguous()))
            return out, torch.cat([h, c])
        out, h = self.rnn(x, state.contiguous())
        return out, h

    def unroll(
        self, obs: torch.Tensor, state: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The recurrent layer's outputs (B, T, H) over ``obs`` (B, T, D) from ``state`` (zero when None), and the final state.

        A GRU unrolled from zero with gradients goes through :class:`GRUSequence`, whose backward
        pass is written out; :meth:`forward` is autograd through the layer, the reference.
        """
        x = self.embed(obs)
        if self.cell == "gru" and state is None and torch.is_grad_enabled():
            r = self.rnn
            out = GRUSequence.apply(x, r, r.weight_ih_l0, r.weight_hh_l0, r.bias_ih_l0, r.bias_hh_l0)
            return out, out[:, -1].unsqueeze(0)
        return self._rnn(x, state)

    def forward(
        self, obs: torch.Tensor, state: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Unroll over ``obs`` (B, T, D) from ``state`` (zero when None): Q (B, T, 9) and the final state."""
        out, state = self._rnn(self.embed(obs), state)
        return self.values(out), state

    def states(self, obs: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
        """The state after each step of ``obs`` (B, T, D) unrolled from zero: (L, B, T, H).

        ``out``: the recurrent outputs of that unroll (:meth:`unroll`), when already at hand. A
        GRU's outputs are its states. An LSTM returns its cell state ``c`` only at the end, so
        ``c_t`` is rebuilt from the outputs: every step's gates come from one matrix product of
        the inputs and the previous outputs, and ``c_t = f_t c_{t-1} + i_t g_t`` is a linear
        recurrence, solved by a parallel scan (:func:`linear_scan`). :meth:`states_reference`
        steps the LSTM once per time step instead.
        """
        x = self.embed(obs)
        if out is None:
            out, _ = self.rnn(x)
        if self.cell == "gru":
            return out.unsqueeze(0)
        r, hid = self.rnn, self.memory_size
        prev = F.pad(out[:, :-1], (0, 0, 1, 0))  # h_{t-1}, zero before the first step
        gates = torch.addmm(r.bias_ih_l0 + r.bias_hh_l0, x.flatten(0, 1), r.weight_ih_l0.t())
        gates = gates.addmm_(prev.flatten(0, 1), r.weight_hh_l0.t()).view(*out.shape[:2], 4 * hid)
        i_f = torch.sigmoid(gates[..., : 2 * hid])
        g = torch.tanh(gates[..., 2 * hid : 3 * hid])
        c = linear_scan(i_f[..., hid:], i_f[..., :hid] * g)
        return torch.stack([out, c])

    def states_reference(self, obs: torch.Tensor) -> torch.Tensor:
        """:meth:`states` by stepping the recurrent layer once per time step: the readable reference."""
        x = self.embed(obs)
        state = self.initial_state(obs.shape[0], obs.device)
        steps = []
        for t in range(obs.shape[1]):
            _, state = self._rnn(x[:, t : t + 1], state)
            steps.append(state)
        return torch.stack(steps, 2)

    def step_from(self, obs: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        """Q of one more step from each of many states: ``obs`` (N, D), ``states`` (L, N, H) -> (N, 9)."""
        out, _ = self._rnn(self.embed(obs).unsqueeze(1), states)
        return self.values(out[:, 0])

    def next_values(self, next_obs: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        """Q of one more step from each state for each of its next observations: (B, T, A, 9).

        ``next_obs`` (B, T, A, D) are ``A`` next observations of every state ``states[:, b, t]``
        (L, B, T, H). Equal to :meth:`step_from` on the states repeated ``A`` times, but the
        state's share of the gates (``W_hh h + b_hh``) is computed once per state and broadcast
        over its ``A`` observations, and the cell is written out so that no state is copied.
        Sigmoids stand for the tanh of the ``A``-fold wide gates (``tanh x = 2 sigmoid(2x) - 1``):
        torch's float32 sigmoid is 6-7x faster than its tanh on a 2-core AMD EPYC (AVX-512), torch
        2.13. The cell works in place, so it takes no gradient: it is for targets, under
        ``torch.no_grad()``.
        """
        r, hid = self.rnn, self.memory_size
        b, t, a, _ = next_obs.shape
        x = self.embed(next_obs).view(b * t * a, -1)
        h = states[0].unsqueeze(2)  # (B, T, 1, H)
        # every operation after the input product works in place on its output (B, T, A, G H),
        # so no further tensor of that size is allocated and filled
        if self.cell == "gru":
            gh = F.linear(h, r.weight_hh_l0, r.bias_hh_l0)  # (B, T, 1, 3H)
            gi = torch.addmm(r.bias_ih_l0, x, r.weight_ih_l0.t()).view(b, t, a, 3 * hid)
            rz = gi[..., : 2 * hid].add_(gh[..., : 2 * hid]).sigmoid_()
            n = _tanh_(gi[..., 2 * hid :].addcmul_(rz[..., :hid], gh[..., 2 * hid :]))
            new = torch.sub(h, n).mul_(rz[..., hid:]).add_(n)  # (1 - z) n + z h
        else:
            # the g gate's rows doubled, so one sigmoid gives all four gates (g = 2 sigmoid - 1)
            scale = torch.ones(4 * hid, dtype=x.dtype, device=x.device)
            scale[2 * hid : 3 * hid] = 2.0
            gh = F.linear(h, r.weight_hh_l0 * scale[:, None], (r.bias_ih_l0 + r.bias_hh_l0) * scale)
            gates = torch.mm(x, (r.weight_ih_l0 * scale[:, None]).t()).view(b, t, a, 4 * hid)
            i, f, g, o = gates.add_(gh).sigmoid_().split(hid, -1)
            c = f.mul_(states[1].unsqueeze(2)).addcmul_(i, g.mul_(2.0).sub_(1.0))
            new = o.mul_(_tanh_(c))
        return self.values(new)

    @torch.no_grad()
    def set_normalization(self, mean: np.ndarray, std: np.ndarray) -> None:
        """Standardise inputs with this mean and std (D,); near-constant columns get std 1."""
        std_t = torch.as_tensor(std, dtype=torch.float32)
        self.obs_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.obs_std.copy_(torch.where(std_t > 1e-6, std_t, torch.ones_like(std_t)))


def build_recurrent(cfg: DRQNConfig, obs_dim: int = OBS_DIM) -> RecurrentQNetwork:
    """The network of docs/spec.md, section 9, for a config."""
    return RecurrentQNetwork(obs_dim, cfg.input_size, cfg.memory_size, cfg.head, cfg.cell, cfg.negative_slope)


def recurrent_from_checkpoint(ckpt: dict[str, Any], path: str | Path = "checkpoint") -> RecurrentQNetwork:
    """Rebuild a recurrent checkpoint's network from its own config; a mismatch is one line."""
    if not ckpt.get("recurrent", False):
        raise FlockError(
            f"{path}: a feed-forward checkpoint (--algo {ckpt['algo']}); a recurrent one is expected "
            "(--algo rbc or drqn)"
        )
    from flock.learn.checkpoint import load_weights, saved_obs_dim

    cfg = config_from_saved(ckpt["config"])
    return load_weights(
        build_recurrent(cfg.drqn, saved_obs_dim(ckpt["model"])), ckpt, path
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


def linear_scan(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``x_t = a_t x_{t-1} + b_t`` from ``x_{-1} = 0`` along dim 1 of ``a``, ``b`` (B, T, ...).

    A Hillis-Steele scan: ``ceil(log2 T)`` rounds of whole-tensor operations in place of ``T``
    dependent steps (each round composes every step with the one ``d`` steps before it).
    """
    d, steps = 1, a.shape[1]
    pad = [0, 0] * (a.dim() - 2)
    while d < steps:
        # x_{t-d}, zero before the first step; the products of a, one before it
        b = torch.addcmul(b, a, F.pad(b[:, :-d], [*pad, d, 0]))
        if 2 * d < steps:
            a = a * F.pad(a[:, :-d], [*pad, d, 0], value=1.0)
        d *= 2
    return b


def _tanh_(x: torch.Tensor) -> torch.Tensor:
    """``tanh x`` in place, as ``2 sigmoid(2x) - 1``: torch's float32 tanh on a CPU is several
    times slower than its sigmoid (see :meth:`RecurrentQNetwork.next_values`)."""
    return x.mul_(2.0).sigmoid_().mul_(2.0).sub_(1.0)


class GRUSequence(torch.autograd.Function):
    """The outputs (B, T, H) of a one-layer GRU unrolled from zero over ``x`` (B, T, I), with its
    backward pass written out.

    Autograd through ``nn.GRU`` on a CPU records every time step's dozen operations and replays
    them backwards one by one. Here the forward pass is the layer's own, without a graph; the
    backward pass recomputes every step's gates at once from the saved outputs (one product each
    for the input and the previous output), so that only the gradient's recurrence
    ``dh_{t-1} = dout_{t-1} + z_t dh_t + (dh_t * C_t) W_hh`` runs step by step, and the weights'
    gradients are one product each over all steps. ``apply(x, layer)``; the reference is
    autograd through the layer (``tests/learn/test_recurrent_step.py`` holds them equal).
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, rnn: nn.GRU, *weights: torch.Tensor) -> torch.Tensor:
        out, _ = rnn(x)
        ctx.save_for_backward(x, out, *weights)
        return out

    @staticmethod
    def backward(ctx: Any, dout: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, out, w_ih, w_hh, b_ih, b_hh = ctx.saved_tensors
        b, t, hid = out.shape
        prev = F.pad(out[:, :-1], (0, 0, 1, 0))  # h_{t-1}, zero before the first step
        gi = F.linear(x, w_ih, b_ih)
        gh = F.linear(prev, w_hh, b_hh)
        rz = torch.sigmoid(gi[..., : 2 * hid] + gh[..., : 2 * hid])
        r, z = rz[..., :hid], rz[..., hid:]
        n = torch.tanh(gi[..., 2 * hid :] + r * gh[..., 2 * hid :])
        # d/dh_t of each gate's pre-activation, per unit: (B, T, 3, H); the n row is the hidden
        # side's (times r), the input side's is dn
        dn = (1 - z) * (1 - n * n)
        coef = torch.stack([dn * gh[..., 2 * hid :] * r * (1 - r), (prev - n) * z * (1 - z), dn * r], 2)
        dh_all = torch.empty_like(out)
        carry = torch.zeros_like(out[:, 0])
        for s in range(t - 1, -1, -1):
            dh = dh_all[:, s]
            torch.add(dout[:, s], carry, out=dh)
            if s:
                dgh = (dh.unsqueeze(1) * coef[:, s]).view(b, 3 * hid)
                carry = torch.addmm(dh * z[:, s], dgh, w_hh)
        dgh = (dh_all.unsqueeze(2) * coef).view(b, t, 3 * hid)
        dgi = torch.cat([dgh[..., : 2 * hid], dh_all * dn], -1)
        dgi2, dgh2 = dgi.flatten(0, 1), dgh.flatten(0, 1)
        dx = (dgi2 @ w_ih).view_as(x) if ctx.needs_input_grad[0] else None
        return (
            dx, None,
            dgi2.t() @ x.flatten(0, 1), dgh2.t() @ prev.flatten(0, 1), dgi2.sum(0), dgh2.sum(0),
        )  # fmt: skip
