"""TD3 (Fujimoto et al. 2018), DDPG (Lillicrap et al. 2016) and TD3+BC (Fujimoto & Gu 2021): one implementation.

TD3 is DDPG with three changes, each a switch of the ``td3`` section:

- ``twin_critics``: two critics, the target takes their minimum (DDPG: one);
- ``policy_delay``: the actor and the targets move every d-th critic update (DDPG: 1);
- ``target_noise``: clipped Gaussian noise on the target action (DDPG: 0).

``--algo ddpg`` is this class with the three switched off (:class:`DDPG`), ``--algo td3``
with the section's values. ``--algo td3bc`` (:class:`TD3BC`) is the offline stage: the
actor loss adds a behaviour-cloning term, ``-lambda Q(s, pi(s)) + (pi(s) - a)^2`` with
``lambda = alpha / mean |Q|``; ``a`` is the dataset's a*_c label by default
(``td3.bc_target``). Since the stored worlds give the outcome of any velocity, the
offline critics also back up ``td3.sampled_actions`` velocities per stored state
(a*_c, then ``td3.sampled_uniform`` uniform on the box, the rest around a*_c and the
taken action), with their recomputed rewards and next states
(:meth:`TD3BC.candidates`, :func:`flock.data.outcomes.velocity_outcomes`), and, with
``td3.actor_backups``, the actor's own velocity at every minibatch state. For the first
``td3.critic_warmup`` updates only the critics learn (the ``--init`` actor's values).
Without the uniform samples and the warm-up, the critics extrapolate at velocities far
from the data, most of all where the agent sees no neighbour, and the actor follows them
away from a*_c there (0.69 against 0.99 for the cloned actor, one seed).

Online, from scratch (``online.steps``) or fine-tuned from a ``td3bc``/``td3``/``ddpg``
checkpoint (actor and critics; a ``cbc`` one gives the actor only) with the
``td3.finetune_*`` overlay (:func:`flock.config.for_stage`) for ``online.finetune_steps``;
offline, ``td3.offline_batch_size``; with ``--data`` fine-tuning
draws half of every minibatch from the dataset (RLPD's symmetric sampling,
``td3.symmetric_sampling``). Exploration noise comes from the driver's per-member
generators, target noise from per-member torch generators kept in the checkpoint, so
runs resume exactly and a member of a seed batch follows its single-seed run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from flock.config import TD3Config
from flock.errors import FlockError
from flock.learn.actor_critic import (
    Actor,
    ActorCritic,
    ContinuousPolicy,
    Critic,
    PolicySet,
    flat_view,
    parts,
    set_velocities,
)
from flock.learn.algorithm import Algorithm, Setup
from flock.learn.checkpoint import check_init_width, saved_obs_dim
from flock.learn.continuous import check_continuous_init, continuous_policy_from_checkpoint, expert_velocities
from flock.learn.losses import (
    actor_loss,
    critic_loss,
    smoothed_target_actions,
    td3_bc_actor_loss,
    td3_target,
)
from flock.learn.optim import LeanAdam, apply_loss
from flock.world.dynamics import Dynamics
from flock.world.spaces import append_radii


class TD3(Algorithm):
    """TD3 on the actor-critic ensembles of :mod:`flock.learn.actor_critic`, for the online driver."""

    name = "td3"
    section = "td3"
    action = "continuous"
    stages: ClassVar[tuple[str, ...]] = ("online",)
    loss_names = ("critic_loss", "actor_loss")
    compiled_steps = ("_critic_step", "_actor_step")
    finetune_methods = ("dataset", "wsrl", "pex")

    def prepare(self, setup: Setup) -> None:
        #: The ``td3`` section as this stage uses it (its ``offline_``/``finetune_`` overlay applied).
        self.t: TD3Config = self.own
        t = self.t
        self.gamma, self.policy_delay, self.tau, self.alpha = t.gamma, t.policy_delay, t.tau, t.alpha
        self.target_noise, self.noise_clip, self.batch_size = t.target_noise, t.noise_clip, t.batch_size
        self.explore, self.random_steps = t.explore_noise, t.random_steps
        self.finetune = setup.finetune
        #: Offline, the first updates fit only the critics (the warm-up) and the actor loss keeps its BC term;
        #: fine-tuning warms the critics up for td3.finetune_critic_warmup updates (critic_warmup, overlaid).
        offline = setup.stage == "offline"
        self.warmup = t.critic_warmup if offline or self.finetune else 0
        if self.finetune and self.warmup >= setup.total:
            raise FlockError(
                f"td3.finetune_critic_warmup ({self.warmup} updates) is not shorter than the run "
                f"({setup.total} steps): the actor would never move"
            )
        self.bc_weight = 1.0 if offline else t.bc_weight
        self.bc_anneal = 0 if offline else t.bc_anneal
        self._bc_weights: dict[float, torch.Tensor] = {}
        #: Fraction of every online minibatch drawn from the dataset (finetune_method dataset, --data): RLPD.
        self.offline_fraction = 0.5 if self.finetune_method == "dataset" and t.symmetric_sampling else 0.0
        #: finetune_method pex: the --init actor stays, frozen, beside the learning one (:func:`~flock.learn.losses.policy_set_choice`).
        self.policy_set, self.margin = self.finetune_method == "pex", t.pex_margin
        self.obs_mean, self.obs_std = setup.obs_mean, setup.obs_std

    def new_member(self, init: str | Path | None, setup: Setup) -> tuple[Actor, ...]:
        t, width = self.t, len(self.obs_mean)  # 13 with env.observe_radii
        actor = Actor(1, t.actor_hidden, t.negative_slope, width)
        critic = Critic(1, 2 if t.twin_critics else 1, t.critic_hidden, t.negative_slope, t.layer_norm, width)
        actor.set_normalization(self.obs_mean, self.obs_std)
        critic.set_normalization(self.obs_mean, self.obs_std)
        if init is not None:
            self._init_member(init, actor, critic)
        return (actor, critic, actor.member(0)) if self.policy_set else (actor, critic)

    def assemble(self, members: list[tuple[Actor, ...]], setup: Setup) -> None:
        actors, critics = [m[0] for m in members], [m[1] for m in members]
        dev, t = self.device, self.t
        self.actor, self.critic = Actor.cat(actors).to(dev).train(), Critic.cat(critics).to(dev).train()
        #: The policy set's frozen start actors (None unless finetune_method pex).
        self.start = Actor.cat([m[2] for m in members]).to(dev).requires_grad_(False) if self.policy_set else None
        self.actor_target, self.critic_target = Actor.cat(actors).to(dev), Critic.cat(critics).to(dev)
        self.actor_opt = LeanAdam(self.actor, t.actor_lr, pad=True)
        self.critic_opt = LeanAdam(self.critic, t.critic_lr, pad=True)
        self._actor_target_flat = flat_view(self.actor_target)
        self._critic_target_flat = flat_view(self.critic_target)
        self.gens = [torch.Generator(device=dev).manual_seed(seed) for seed in self.seeds]
        self.updates = 0

    def _init_member(self, path: str | Path, actor: Actor, critic: Critic) -> None:
        """Copy a continuous checkpoint's actor (and its critics, when it holds them) into one member."""
        ckpt = check_continuous_init(path, self.name)
        state = ckpt["model"]
        check_init_width(path, saved_obs_dim(parts(state, "actor"), actor.obs_dim), actor.obs_dim)
        try:
            actor.load_state_dict(parts(state, "actor"))
        except RuntimeError:
            raise FlockError(
                f"--init {path}: its actor has another architecture than td3.actor_hidden={list(actor.hidden)}"
            ) from None
        theirs = parts(state, "critic")
        if not theirs:  # a BC actor: fresh critics on the actor's normalisation
            critic.obs_mean.copy_(actor.obs_mean)
            critic.obs_std.copy_(actor.obs_std)
            return
        try:
            critic.load_state_dict(theirs)
        except RuntimeError:
            raise FlockError(
                f"--init {path}: its critics differ from td3.critic_hidden={list(critic.hidden)}, "
                f"layer_norm={str(critic.layer_norm).lower()}, {critic.per} critic(s)"
            ) from None

    # -- what the drivers hold --------------------------------------------------------------

    def modules(self) -> dict[str, Any]:
        return {
            "actor": self.actor, "critic": self.critic, "actor_target": self.actor_target,
            "critic_target": self.critic_target, "actor_optimizer": self.actor_opt.opt,
            "critic_optimizer": self.critic_opt.opt, **({"start_actor": self.start} if self.policy_set else {}),
        }  # fmt: skip

    def ready(self) -> None:
        self._explorer = self._policy(self.stage)

    def _policy(self, name: str, k: int | None = None) -> ContinuousPolicy:
        """The greedy policy of every member (``k`` None: the training networks themselves) or of seed ``k``
        alone (copies); a policy set's also takes its start actor and critics."""

        def net(m: Any) -> Any:
            return m if k is None else m.member(k).eval()

        if not self.policy_set:
            return ContinuousPolicy(net(self.actor), name, self.device)
        return PolicySet(net(self.actor), net(self.start), net(self.critic), self.margin, name, self.device)

    def member(self, k: int) -> ActorCritic:
        start = self.start.member(k) if self.policy_set else None
        return ActorCritic(self.actor.member(k), self.critic.member(k), start)

    def policy(self, name: str, k: int = 0) -> ContinuousPolicy:
        return self._policy(name, k)

    @classmethod
    def policy_from_checkpoint(cls, ckpt: dict[str, Any], path: Any, device: str) -> ContinuousPolicy:
        return continuous_policy_from_checkpoint(ckpt, path, device)

    def state(self) -> dict[str, Any]:
        return {"updates": self.updates, "gens": [g.get_state() for g in self.gens]}

    def load_state(self, state: dict[str, Any]) -> None:
        self.updates = int(state["updates"])
        for g, s in zip(self.gens, state["gens"]):
            g.set_state(s)

    # -- the maths ----------------------------------------------------------------------------

    def target_noise_draw(self, next_obs: torch.Tensor) -> torch.Tensor | None:
        """Each member's Gaussian noise for the target actions (S, B, 2), from its own generator; None without smoothing."""
        if self.target_noise == 0:
            return None
        shape = (next_obs.shape[1], 2)
        return torch.stack([torch.randn(shape, generator=g, device=next_obs.device) for g in self.gens])

    def target_actions(self, next_obs: torch.Tensor, noise: torch.Tensor | None) -> torch.Tensor:
        """The target actor's velocities (a policy set's: its choice by the target critics), smoothed with
        the members' clipped ``noise`` when there is any."""
        a = self.actor_target(next_obs)
        if self.policy_set:
            a = set_velocities(self.critic_target, next_obs, self.start(next_obs), a, self.margin)
        if noise is None:
            return a
        return smoothed_target_actions(a, noise * self.target_noise, self.noise_clip)

    def critic_rows(self, batch: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
        """(obs, actions, rewards, next_obs, terminated) the critics back up from a minibatch."""
        return batch[:5]

    def bc_reference(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """The velocities a BC term in the actor loss pulls towards: the replayed ones."""
        return batch[1]

    def actor_objective(
        self, q: torch.Tensor, pi: torch.Tensor, reference: torch.Tensor, weight: torch.Tensor
    ) -> torch.Tensor:
        """TD3's actor loss; fine-tuning with ``td3.finetune_bc_weight`` > 0 keeps TD3+BC's, towards
        ``reference``, with the BC term weighted by ``weight`` (:meth:`bc_weight_now`)."""
        if self.bc_weight == 0:
            return actor_loss(q)
        return td3_bc_actor_loss(q, pi, reference, self.alpha, weight)

    def bc_weight_now(self) -> torch.Tensor:
        """The BC term's weight at this update: ``bc_weight``, falling linearly to 0 over ``td3.bc_anneal``
        actor updates after the critic warm-up. A tensor, so that a compiled actor step takes every value."""
        w = self.bc_weight
        if self.bc_anneal > 0:
            done = max(0, self.updates - self.warmup) // self.policy_delay
            w = self.bc_weight * max(0.0, 1.0 - done / self.bc_anneal)
        if w not in self._bc_weights:
            self._bc_weights = {w: torch.tensor(w, dtype=torch.float32, device=self.device)}
        return self._bc_weights[w]

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        rows = self.critic_rows(batch)
        out = {"critic_loss": self._critic_step(*rows, self.target_noise_draw(rows[3]))}
        self.updates += 1
        if self.updates % self.policy_delay != 0:
            return out
        if self.updates > self.warmup:  # during a warm-up the critics learn the fixed actor's values
            out["actor_loss"] = self._actor_step(batch[0], self.bc_reference(batch), self.bc_weight_now())
            self._actor_target_flat.lerp_(self.actor_opt.flat.detach(), self.tau)
        self._critic_target_flat.lerp_(self.critic_opt.flat.detach(), self.tau)
        return out

    def _critic_step(
        self, obs: torch.Tensor, actions: torch.Tensor, rewards: torch.Tensor, next_obs: torch.Tensor,
        terminated: torch.Tensor, noise: torch.Tensor | None,
    ) -> torch.Tensor:  # fmt: skip
        """One step of the critics towards ``r + gamma * min_c Q_target_c(s', a')``; their losses (S,)."""
        with torch.no_grad():
            q_next = self.critic_target(next_obs, self.target_actions(next_obs, noise))
            y = td3_target(q_next, rewards, terminated, self.gamma)
        return apply_loss(self.critic_opt, critic_loss(self.critic(obs, actions), y))

    def _actor_step(self, states: torch.Tensor, reference: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """One step of the actor up the first critic (a constant function of the velocity); its losses (S,)."""
        pi = self.actor(states)
        q = self.critic(states, pi, detach=True, first=True)[:, 0]
        return apply_loss(self.actor_opt, self.actor_objective(q, pi, reference, weight))

    # -- online ----------------------------------------------------------------------------------

    def act(
        self,
        obs: np.ndarray,
        step: int,
        rngs: list[np.random.Generator],
        upcoming: tuple[torch.Tensor, ...] | None,
    ) -> np.ndarray:
        """Uniform velocities for the first ``random_steps``, then the actor's (a policy set's choice) plus
        Gaussian noise, clipped."""
        worlds = len(obs) // len(self.seeds)
        if step < self.random_steps:
            return np.concatenate([g.uniform(-1.0, 1.0, (worlds, 2)) for g in rngs]).astype(np.float32)
        noise = np.concatenate([g.normal(0.0, self.explore, (worlds, 2)) for g in rngs])
        return np.clip(self._explorer.act(obs) + noise, -1.0, 1.0).astype(np.float32)


class DDPG(TD3):
    """DDPG: TD3 with one critic, no policy delay and no target smoothing; ``--algo ddpg``."""

    name = "ddpg"
    switches: ClassVar[dict[str, Any]] = {"twin_critics": False, "policy_delay": 1, "target_noise": 0.0}


class TD3BC(TD3):
    """TD3+BC on a continuous dataset, for the offline driver; ``--algo td3bc``."""

    name = "td3bc"
    stages: ClassVar[tuple[str, ...]] = ("offline",)

    def prepare(self, setup: Setup) -> None:
        super().prepare(setup)
        if not self.t.normalize_states:  # by the observation bounds instead of the dataset's statistics
            from flock.envs import observation_space

            box = observation_space(setup.env)
            self.obs_mean, self.obs_std = (box.low + box.high) / 2, (box.high - box.low) / 2
        if self.t.bc_target == "expert":
            expert_velocities(self.data, "td3bc (td3.bc_target=expert)")
        if (self.t.sampled_actions > 0 or self.t.actor_backups) and self.outcomes is None:
            raise FlockError("td3.sampled_actions, td3.actor_backups: need the stored worlds (pass outcomes)")
        self._dynamics = Dynamics(setup.env)

    @classmethod
    def candidates(cls, own: Any, rows: Any) -> np.ndarray | None:
        """``td3.sampled_actions`` velocities per stored state (M, K, 2): a*_c itself, then Gaussians around
        the taken action and a*_c in turn, clipped to the box; the last ``td3.sampled_uniform`` of them
        uniform on the box instead. Part of the data: fixed streams, whatever the seed (``own``: the
        offline ``td3`` section)."""
        k = own.sampled_actions
        if k == 0:  # actor backups still need the stored worlds
            return np.zeros((len(rows.obs), 0, 2)) if own.actor_backups else None
        taken = np.asarray(rows.actions, np.float64)
        expert = getattr(rows, "expert_velocity", None)
        expert = taken if expert is None or not np.isfinite(expert).all() else np.asarray(expert, np.float64)
        centres = np.stack([expert if j % 2 == 0 else taken for j in range(k)], 1)
        noise = np.random.default_rng(20210612).normal(0.0, own.sample_noise, centres.shape)
        noise[:, 0] = 0.0
        out = np.clip(centres + noise, -1.0, 1.0)
        u = min(own.sampled_uniform, k - 1)
        if u:  # the last u anywhere in the box: the critics see real outcomes wherever the actor may go
            out[:, k - u :] = np.random.default_rng(20210613).uniform(-1.0, 1.0, (len(out), u, 2))
        return out

    def offline_arrays(self) -> tuple[torch.Tensor, ...]:
        d, dev = self.data, self.device

        def f32(x: Any) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x), dtype=torch.float32, device=dev)

        target = d.expert_velocity if self.t.bc_target == "expert" else d.actions
        arrays = [
            f32(d.obs), f32(d.actions), f32(d.rewards), f32(d.next_obs),
            torch.as_tensor(d.terminated, dtype=torch.bool, device=dev), f32(target),
        ]  # fmt: skip
        if self.outcomes is not None:  # the stored transition first, then the sampled velocities
            o = self.outcomes
            arrays += [
                torch.cat([arrays[1][:, None], f32(o.velocities)], 1),
                torch.cat([arrays[2][:, None], f32(o.rewards)], 1),
                torch.cat([arrays[3][:, None], f32(o.next_obs)], 1),
                torch.cat(
                    [arrays[4][:, None], torch.zeros(o.rewards.shape, dtype=torch.bool, device=dev)], 1
                ),
            ]
        if self.t.actor_backups:  # each row's index, to step its stored world with the actor's velocity
            arrays.append(torch.arange(len(d.obs), device=dev))
        return tuple(arrays)

    def critic_rows(self, batch: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
        """The stored transitions, the sampled velocities' and, with ``td3.actor_backups``, the actor's own."""
        if self.outcomes is None:
            rows = batch[:5]
        else:
            obs, vel, rew, nxt, term = batch[0], *batch[6:10]
            s, b, k = vel.shape[:3]
            rows = (
                obs.unsqueeze(2).expand(s, b, k, obs.shape[-1]).reshape(s, b * k, -1),
                vel.reshape(s, b * k, -1), rew.reshape(s, b * k), nxt.reshape(s, b * k, -1), term.reshape(s, b * k),
            )  # fmt: skip
        if not self.t.actor_backups:
            return rows
        own = self.actor_outcomes(batch[0], batch[-1])
        return tuple(torch.cat([a, c], 1) for a, c in zip(rows, own))

    def actor_outcomes(self, obs: torch.Tensor, idx: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(obs, pi(s), reward, next_obs, terminated) of every member's actor from the rows ``idx`` (S, B):
        each stored world stepped with the actor's velocity, so the critics learn the value of what the
        actor does, not an extrapolation of it (the stored worlds make this exact)."""
        o = self.outcomes
        with torch.no_grad():
            pi = self.actor(obs)
        rows = idx.reshape(-1).cpu().numpy()
        out = self._dynamics.transition_velocities(
            o.positions[rows],
            o.world_velocities[rows],
            pi.reshape(-1, 2).cpu().double().numpy(),
            o.radii[rows],
        )
        nxt = out.obs if obs.shape[-1] == out.obs.shape[-1] else append_radii(out.obs, o.radii[rows])
        shape = idx.shape
        dev = obs.device
        return (
            obs, pi, torch.as_tensor(out.reward, dtype=torch.float32, device=dev).reshape(shape),
            torch.as_tensor(nxt, dtype=torch.float32, device=dev).reshape(*shape, -1),
            torch.zeros(shape, dtype=torch.bool, device=dev),
        )  # fmt: skip

    def bc_reference(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """The BC term's velocities: the dataset's a*_c labels (or its actions, ``td3.bc_target``)."""
        return batch[5]

    def actor_objective(
        self, q: torch.Tensor, pi: torch.Tensor, reference: torch.Tensor, weight: torch.Tensor
    ) -> torch.Tensor:
        return td3_bc_actor_loss(q, pi, reference, self.alpha)
