"""Double DQN (van Hasselt et al. 2016) with the paper's Table 2 network: offline and online.

The online net picks the next action and the target net evaluates it
(:meth:`DoubleDQN.td_target`). Offline it trains on a dataset, either backing up
all nine actions of every stored state (their rewards and next observations
recomputed from the stored worlds, ``ddqn.offline_all_actions``) or the dataset's own
actions with an optional discrete CQL penalty. Online it explores epsilon-greedily
in the vector env; fine-tuning from a checkpoint uses the ``ddqn.finetune_*``
settings, since a pre-trained Q collapses under the from-scratch ones.

Every number is the ``ddqn`` section's (Table 2), with its ``offline_*`` or ``finetune_*``
overlay applied (:func:`flock.config.for_stage`); the run's length and cadence are the
stage's driver section (``offline`` or ``online``). They stay in :mod:`flock.config`
because ``params.yaml`` is read before torch is imported.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import torch

from flock.config import DDQNConfig
from flock.errors import FlockError
from flock.learn.algorithm import Algorithm, Setup
from flock.learn.checkpoint import init_from
from flock.learn.losses import all_actions_loss, all_actions_target, cql_penalty, double_dqn_target, td_loss
from flock.learn.nets import EnsemblePolicy, QEnsemble, QNetwork, QPolicy, SingleQ, build_network
from flock.learn.optim import LeanAdam, apply_loss
from flock.world.sim import N_ACTIONS


def epsilon_at(step: int, start: float, end: float, decay_steps: int) -> float:
    """Linear decay from ``start`` to ``end`` over ``decay_steps``, then constant."""
    return end + (start - end) * max(0.0, 1.0 - step / decay_steps)


def new_q(cfg: DDQNConfig, init: str | Path | None, mean: np.ndarray, std: np.ndarray) -> QNetwork:
    """The Table 2 network with this input normalisation, or the weights (and normalisation) of ``init``.

    Its input width is the normalisation's: 11, or 13 with ``env.observe_radii``.
    """
    net = build_network(cfg, len(mean))
    net.set_normalization(mean, std)
    if init is not None:
        init_from(net, init)
    return net


class DoubleDQN(Algorithm):
    """Double DQN on the Table 2 Q-network, for the offline and the online driver."""

    name = "ddqn"
    #: Its section of the config.
    section = "ddqn"
    stages = ("offline", "online")
    compiled_steps = ("_dqn_update", "_all_actions_update")

    def prepare(self, setup: Setup) -> None:
        own = self.own
        self.ensemble = setup.ensemble  # a list of seeds: stacked members, even of one
        self.gamma, self.cql_alpha, self.train_bn = own.gamma, own.cql_alpha, not own.freeze_bn
        self.batch_size, self.target_update = own.batch_size, own.target_update
        self.all_actions, self.eps_start, self.train_freq = own.all_actions, own.eps_start, own.train_freq
        if own.all_actions and (self.outcomes is None or len(self.outcomes[0]) != len(self.data.obs)):
            raise FlockError(
                "ddqn.offline_all_actions: needs every stored state's nine outcomes (pass outcomes)"
            )
        self.epsilon: float | None = None
        self._online_next: torch.Tensor | None = None
        self._target_next: torch.Tensor | None = None
        self._done = 0

    def new_member(self, init: str | Path | None, setup: Setup) -> QNetwork:
        return new_q(self.own, init, setup.obs_mean, setup.obs_std)

    def assemble(self, members: list[QNetwork], setup: Setup) -> None:
        net = QEnsemble.stack(members) if self.ensemble else SingleQ(members[0])
        self.net: QEnsemble | SingleQ = net.to(self.device).train()
        self.target = copy.deepcopy(self.net)
        self.lean = LeanAdam(self.net, self.own.lr, pad=self.ensemble)

    def modules(self) -> dict[str, Any]:
        return {"net": self.net, "target": self.target, "optimizer": self.lean.opt}

    def ready(self) -> None:
        # TorchScript views share the parameters: fewer Python dispatches per update. An
        # ensemble runs eagerly: TorchScript's rounding would depend on the number of members.
        if self.ensemble:
            self.fast, self.fast_target = self.net, self.target
        else:
            self.fast, self.fast_target = self.net.compiled(), self.target.compiled()
        self._greedy = EnsemblePolicy(self.fast, len(self.seeds), self.stage)
        self._target_view = self.fast_target  # the target net's values while acting
        if self.compiled:  # the compiled steps trace the modules themselves
            self.fast, self.fast_target = self.net, self.target

    def member(self, k: int) -> QNetwork:
        return self.net.member(k)

    def policy(self, name: str, k: int = 0) -> QPolicy:
        return QPolicy(self.member(k).eval(), name, self.device)

    def log_values(self) -> dict[str, float]:
        return {} if self.epsilon is None else {"epsilon": self.epsilon}

    # -- the maths --------------------------------------------------------------------

    def td_target(
        self,
        online_next: torch.Tensor,
        target_next: torch.Tensor,
        rewards: torch.Tensor,
        terminated: torch.Tensor,
    ) -> torch.Tensor:
        """The one-action target: the online net picks, the target net evaluates."""
        return double_dqn_target(online_next, target_next, rewards, terminated, self.gamma)

    def all_target(
        self, online_next: torch.Tensor, target_next: torch.Tensor, rewards: torch.Tensor
    ) -> torch.Tensor:
        """The target of every action of a state (B, 9) from each action's next-state values (B, 9, 9)."""
        return all_actions_target(online_next, target_next, rewards, self.gamma)

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        if self.all_actions:
            return {"loss": self._all_actions_update(batch)}
        online_next = self._online_next if self._done == 0 else None
        rows = slice(self._done * self.batch_size, (self._done + 1) * self.batch_size)
        target_next = None if self._target_next is None else self._target_next[:, rows]
        self._done += 1
        if self.compiled:  # one graph: the online net's next-state values inside, the target's given
            if target_next is None:
                with torch.no_grad():
                    target_next = self._target_view(batch[3], False)
            return {"loss": self._dqn_update(batch, None, target_next)}
        return {"loss": self._dqn_update(batch, online_next, target_next)}

    def _dqn_update(
        self,
        batch: tuple[torch.Tensor, ...],
        online_next: torch.Tensor | None = None,
        target_next: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """One step on (obs, actions, rewards, next_obs, terminated), plus CQL when alpha > 0.

        ``online_next``/``target_next``: the two nets' next-state values, when already computed.
        """
        obs, actions, rewards, next_obs, terminated = batch
        with torch.no_grad():
            if online_next is None:
                online_next = self.fast(next_obs, False)
            if target_next is None:
                target_next = self.fast_target(next_obs, False)
            y = self.td_target(online_next, target_next, rewards, terminated)
        q_all = self.fast(obs, self.train_bn)
        loss = td_loss(q_all, actions, y)
        if self.cql_alpha > 0:
            loss = loss + self.cql_alpha * cql_penalty(q_all, actions)
        return apply_loss(self.lean, loss)

    def _all_actions_update(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """One step backing up all nine actions: batch (obs, actions, rewards (S, B, 9), next_obs (S, B, 9, 11))."""
        obs, actions, rewards, next_obs = batch
        flat = next_obs.reshape(next_obs.shape[0], -1, next_obs.shape[-1])
        shape = (*rewards.shape, -1)
        with torch.no_grad():
            y = self.all_target(
                self.fast(flat, False).reshape(shape), self.fast_target(flat, False).reshape(shape), rewards
            )
        q_all = self.fast(obs, True)
        loss = all_actions_loss(q_all, y)
        if self.cql_alpha > 0:
            loss = loss + self.cql_alpha * cql_penalty(q_all, actions)
        return apply_loss(self.lean, loss)

    def on_step(self, step: int) -> None:
        if step % self.target_update == 0:
            self.target.load_state_dict(self.net.state_dict())
            self._target_next = None

    # -- offline ------------------------------------------------------------------------

    def offline_arrays(self) -> tuple[torch.Tensor, ...]:
        d, dev = self.data, self.device
        obs = torch.as_tensor(d.obs, dtype=torch.float32, device=dev)
        actions = torch.as_tensor(d.actions, dtype=torch.int64, device=dev)
        if self.all_actions:
            rewards, next_obs = self.outcomes  # type: ignore[misc]
            return (
                obs, actions,
                torch.as_tensor(rewards, dtype=torch.float32, device=dev),
                torch.as_tensor(next_obs, dtype=torch.float32, device=dev),
            )  # fmt: skip
        return (
            obs, actions,
            torch.as_tensor(d.rewards, dtype=torch.float32, device=dev),
            torch.as_tensor(d.next_obs, dtype=torch.float32, device=dev),
            torch.as_tensor(d.terminated, dtype=torch.bool, device=dev),
        )  # fmt: skip

    # -- online ---------------------------------------------------------------------------

    def act(
        self,
        obs: np.ndarray,
        step: int,
        rngs: list[np.random.Generator],
        upcoming: tuple[torch.Tensor, ...] | None,
    ) -> np.ndarray:
        """Epsilon-greedy actions, each member in its own block of worlds (``rngs``: one per member).

        With ``upcoming`` minibatches (S, rows, ...), one forward pass of the online net
        (BatchNorm on running statistics: rows independent) gives the greedy actions and the
        first update's next-state values, and one pass of the target net (fixed until its next
        sync) serves every update of this vector step."""
        eps = epsilon_at(step, self.eps_start, self.own.eps_end, self.own.eps_decay_steps)
        self.epsilon = eps
        self._done, self._online_next, self._target_next = 0, None, None
        s = len(self.seeds)
        if upcoming is not None and not self.compiled:
            b = self.batch_size
            x = torch.from_numpy(obs).reshape(s, -1, obs.shape[-1])
            with torch.no_grad():
                q = self.fast(torch.cat([upcoming[3][:, :b], x], 1), False)
                self._target_next = self.fast_target(upcoming[3], False)
            self._online_next = q[:, :b]
            actions = q[:, b:].argmax(-1).reshape(-1).numpy()
        else:
            actions = self._greedy(obs)
            if upcoming is not None:
                with torch.no_grad():
                    self._target_next = self._target_view(upcoming[3], False)
        worlds = len(obs) // s
        explore, random = np.empty(len(obs), bool), np.empty(len(obs), np.int64)
        for k, rng in enumerate(rngs):
            block = slice(k * worlds, (k + 1) * worlds)
            explore[block] = rng.random(worlds) < eps
            random[block] = rng.integers(0, N_ACTIONS, worlds)
        return np.where(explore, random, actions)

    def state(self) -> dict[str, Any]:
        return {"epsilon": self.epsilon}

    def load_state(self, state: dict[str, Any]) -> None:
        self.epsilon = state.get("epsilon")
