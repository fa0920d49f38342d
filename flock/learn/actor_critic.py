"""Actor and critic networks for continuous velocities, as ensembles: one member per training seed.

Every network here is M small MLPs side by side (:class:`Stack`): weights stored as
(M, n_in, n_out), one ``baddbmm`` per layer, so S seeds train in one pass, as
:class:`flock.learn.nets.QEnsemble` does for the Q-network. A single-seed run is an
ensemble of one and runs the same code. The actor is the Table 2 layer sizes with
LeakyReLU and a tanh to the velocity in [-1, 1]^2 (no BatchNorm: a deterministic
policy's gradient through batch statistics couples the rows of a minibatch); the
critics map (observation, velocity) to Q, with optional LayerNorm, C of them per seed
(two for TD3's twin critics, one for DDPG). Observations are standardised by a mean and
std stored as buffers, so they travel in the checkpoint.

:class:`ActorCritic` is one member's actor and critics, the network a model file holds
(``--init`` of a fine-tuning run needs both); :class:`ContinuousPolicy` acts with an actor.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from flock.learn.losses import policy_set_choice
from flock.rollout import StatelessPolicy
from flock.world.spaces import OBS_DIM

#: The velocity's dimensions.
ACT_DIM = 2


class Stack(nn.Module):
    """M MLPs side by side: (M, B, widths[0]) -> (M, B, widths[-1]), LeakyReLU between layers.

    ``layer_norm`` adds LayerNorm (per-member affine) after every hidden layer. Every
    parameter and buffer has the member axis first, which :meth:`Members.cat` and
    :meth:`Members.member` rely on.
    """

    def __init__(
        self, members: int, widths: tuple[int, ...], negative_slope: float, layer_norm: bool
    ) -> None:
        super().__init__()
        self.widths, self.negative_slope, self.layer_norm = tuple(widths), negative_slope, layer_norm
        pairs = list(zip(widths[:-1], widths[1:]))
        self.weights = nn.ParameterList(nn.Parameter(torch.empty(members, a, b)) for a, b in pairs)
        self.biases = nn.ParameterList(nn.Parameter(torch.empty(members, 1, b)) for _, b in pairs)
        hidden = [b for _, b in pairs[:-1]] if layer_norm else []
        self.ln_weights = nn.ParameterList(nn.Parameter(torch.ones(members, 1, h)) for h in hidden)
        self.ln_biases = nn.ParameterList(nn.Parameter(torch.zeros(members, 1, h)) for h in hidden)
        with (
            torch.no_grad()
        ):  # torch.nn.Linear's default: U(-1/sqrt(fan_in), 1/sqrt(fan_in)), member by member
            for m in range(members):
                for w, b in zip(self.weights, self.biases):
                    bound = 1.0 / math.sqrt(w.shape[1])
                    w[m].uniform_(-bound, bound)
                    b[m].uniform_(-bound, bound)

    def _layers(self) -> list[tuple[torch.Tensor, ...]]:
        # The Parameter objects, listed once: indexing a ParameterList costs more than the small matmuls.
        cached = self.__dict__.get("_cached_layers")
        if cached is None:
            norms = list(zip(self.ln_weights, self.ln_biases)) + [()]
            if not self.layer_norm:
                norms = [()] * len(self.weights)
            cached = [(w, b, *n) for w, b, n in zip(self.weights, self.biases, norms)]
            self.__dict__["_cached_layers"] = cached
        return cached

    def forward(self, x: torch.Tensor, detach: bool = False, every: int = 1) -> torch.Tensor:
        """``detach``: the weights as constants (gradients flow to ``x`` only, as an actor's loss needs);
        ``every``: only every ``every``-th member (x holds their rows)."""
        layers = self._layers()
        last = len(layers) - 1
        slope = self.negative_slope
        for i, layer in enumerate(layers):
            if detach:
                layer = tuple(t.detach() for t in layer)
            if every > 1:
                layer = tuple(t[::every] for t in layer)
            x = torch.baddbmm(layer[1], x, layer[0])
            if i < last:
                if len(layer) == 4:
                    x = torch.addcmul(layer[3], F.layer_norm(x, (x.shape[-1],)), layer[2])
                x = F.leaky_relu(x, slope)
        return x


class Members(nn.Module):
    """A network whose every tensor has a leading member axis of ``members * per`` rows (``per`` per seed)."""

    members: int
    per: int = 1

    def spec(self) -> dict[str, Any]:
        """The constructor's keywords, for a network of the same shape."""
        raise NotImplementedError

    @classmethod
    def cat(cls, nets: list[Members]) -> Any:
        """One ensemble of every member of ``nets``, in order (copies of their weights and statistics)."""
        spec = {**nets[0].spec(), "members": sum(n.members for n in nets)}
        out = cls(**spec)
        states = [n.state_dict() for n in nets]
        out.load_state_dict({k: torch.cat([s[k] for s in states]) for k in states[0]})
        return out.to(nets[0].obs_mean.device)

    @torch.no_grad()
    def member(self, k: int) -> Any:
        """Seed ``k``'s network, an ensemble of one (a copy)."""
        out = type(self)(**{**self.spec(), "members": 1}).to(self.obs_mean.device)
        out.load_state_dict(
            {n: t[k * t.shape[0] // self.members : (k + 1) * t.shape[0] // self.members].clone()
             for n, t in self.state_dict().items()}
        )  # fmt: skip
        return out

    @torch.no_grad()
    def set_normalization(self, mean: np.ndarray, std: np.ndarray) -> None:
        """Standardise observations with this mean and std (obs_dim,) in every member; near-constant columns get std 1."""
        std_t = torch.as_tensor(np.asarray(std), dtype=torch.float32)
        self.obs_mean.copy_(torch.as_tensor(np.asarray(mean), dtype=torch.float32).expand_as(self.obs_mean))
        self.obs_std.copy_(torch.where(std_t > 1e-6, std_t, torch.ones_like(std_t)).expand_as(self.obs_std))


class Actor(Members):
    """Observations (S, B, obs_dim) -> velocities (S, B, 2) in [-1, 1]^2, one deterministic policy per member.

    ``obs_dim`` is 11, or 13 with ``env.observe_radii``.
    """

    def __init__(
        self, members: int = 1, hidden: tuple[int, ...] = (64, 32, 16), negative_slope: float = 0.01,
        obs_dim: int = OBS_DIM,
    ) -> None:  # fmt: skip
        super().__init__()
        self.members, self.hidden, self.negative_slope = members, tuple(hidden), negative_slope
        self.obs_dim = int(obs_dim)
        self.register_buffer("obs_mean", torch.zeros(members, 1, self.obs_dim))
        self.register_buffer("obs_std", torch.ones(members, 1, self.obs_dim))
        self.net = Stack(members, (self.obs_dim, *self.hidden, ACT_DIM), negative_slope, False)

    def spec(self) -> dict[str, Any]:
        return {"members": self.members, "hidden": self.hidden, "negative_slope": self.negative_slope,
                "obs_dim": self.obs_dim}  # fmt: skip

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net((obs - self.obs_mean) / self.obs_std))


class Critic(Members):
    """(observations (S, B, obs_dim), velocities (S, B, 2)) -> Q (S, C, B): C critics per member.

    The S * C critics are one :class:`Stack`; each member's C critics see the same rows.
    """

    def __init__(
        self, members: int = 1, critics: int = 2, hidden: tuple[int, ...] = (64, 64),
        negative_slope: float = 0.01, layer_norm: bool = False, obs_dim: int = OBS_DIM,
    ) -> None:  # fmt: skip
        super().__init__()
        self.members, self.per, self.hidden = members, critics, tuple(hidden)
        self.negative_slope, self.layer_norm = negative_slope, layer_norm
        self.obs_dim = int(obs_dim)
        self.register_buffer("obs_mean", torch.zeros(members, 1, self.obs_dim))
        self.register_buffer("obs_std", torch.ones(members, 1, self.obs_dim))
        self.net = Stack(
            members * critics, (self.obs_dim + ACT_DIM, *self.hidden, 1), negative_slope, layer_norm
        )

    def spec(self) -> dict[str, Any]:
        return {"members": self.members, "critics": self.per, "hidden": self.hidden,
                "negative_slope": self.negative_slope, "layer_norm": self.layer_norm,
                "obs_dim": self.obs_dim}  # fmt: skip

    def forward(
        self, obs: torch.Tensor, actions: torch.Tensor, detach: bool = False, first: bool = False
    ) -> torch.Tensor:
        """Q of every critic (S, C, B); ``first``: of each member's first critic only (S, 1, B)."""
        s, b = obs.shape[0], obs.shape[1]
        x = torch.cat([(obs - self.obs_mean) / self.obs_std, actions], -1)
        if first:
            return self.net(x, detach, self.per).reshape(s, 1, b)
        if self.per > 1:
            x = x.unsqueeze(1).expand(s, self.per, b, x.shape[-1]).reshape(s * self.per, b, x.shape[-1])
        return self.net(x, detach).reshape(s, self.per, b)


class ActorCritic(nn.Module):
    """One seed's actor and (optionally) critics: what a continuous model file holds.

    A policy set (``td3.finetune_method`` pex) also holds ``start``, the frozen actor it was fine-tuned
    from; its policy is then :class:`PolicySet`, which the critics choose for.
    """

    def __init__(self, actor: Actor, critic: Critic | None = None, start: Actor | None = None) -> None:
        super().__init__()
        self.actor = actor
        self.critic = critic
        self.start = start


def parts(state: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The entries of a model state dict under ``prefix.`` (``actor`` or ``critic``), prefix removed."""
    return {k[len(prefix) + 1 :]: v for k, v in state.items() if k.startswith(prefix + ".")}


def flat_view(module: nn.Module, pad: int = 64) -> torch.Tensor:
    """Make the module's parameters views of one flat tensor (padded as LeanAdam pads); returns it.

    A target network's Polyak update is then one ``lerp_`` against its online
    network's LeanAdam buffer, which holds the same parameters in the same order.
    """
    params = list(module.parameters())
    flat = torch.cat([p.detach().reshape(-1) for p in params])
    flat = torch.cat([flat, flat.new_zeros(-len(flat) % pad)])
    offset = 0
    for p in params:
        n = p.numel()
        p.data = flat[offset : offset + n].view_as(p)
        p.requires_grad_(False)
        offset += n
    return flat


def set_velocities(
    critic: Critic, obs: torch.Tensor, start: torch.Tensor, new: torch.Tensor, margin: float
) -> torch.Tensor:
    """A policy set's velocities at ``obs`` (S, B, obs_dim): its choice between the start actor's and the
    learned one's (S, B, 2) by the smaller of each member's critics, as TD3's target takes them."""
    q_start, q_new = (critic(obs, a).min(-2).values for a in (start, new))
    return policy_set_choice(start, new, q_start, q_new, margin)


class ContinuousPolicy(StatelessPolicy):
    """The deterministic policy of an actor's members, one per block of worlds: obs (S * W, obs_dim) -> (S * W, 2)."""

    action_kind = "continuous"

    def __init__(self, actor: Actor, name: str = "actor", device: str | torch.device = "cpu") -> None:
        self.actor, self.name, self.device = actor.to(device), name, torch.device(device)
        #: Observation values the actor takes (11, or 13 with env.observe_radii): checked by rollouts.
        self.obs_dim = actor.obs_dim

    @torch.inference_mode()
    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        return self.actor(x.reshape(self.actor.members, -1, self.obs_dim)).reshape(-1, ACT_DIM).cpu().numpy()


class PolicySet(ContinuousPolicy):
    """A policy set's greedy policy: per state, the learned actor's velocity where the critics value it
    more than ``margin`` above the frozen start actor's, the start's elsewhere (docs/finetuning.md)."""

    def __init__(
        self, actor: Actor, start: Actor, critic: Critic, margin: float, name: str = "policy set",
        device: str | torch.device = "cpu",
    ) -> None:  # fmt: skip
        super().__init__(actor, name, device)
        self.start, self.critic, self.margin = start.to(device), critic.to(device), float(margin)

    @torch.inference_mode()
    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        x = x.reshape(self.actor.members, -1, self.obs_dim)
        chosen = set_velocities(self.critic, x, self.start(x), self.actor(x), self.margin)
        return chosen.reshape(-1, ACT_DIM).cpu().numpy()
