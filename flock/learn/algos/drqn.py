"""DRQN (Hausknecht & Stone 2015): Double DQN on the recurrent Q-network of docs/spec.md, section 9, offline and online.

Replay holds whole episodes and every update unrolls each from its first step with a zero state
(bootstrapped sequential updates): flock's episodes last 50 steps, so no stored state and no
burn-in are needed. Every step of a sequence gets the Double DQN target: the online net, unrolled
over the same episode, picks the next action and the target net evaluates it
(:func:`sequence_targets`). Offline, every step backs up all nine actions, as the feed-forward
offline stage does: their rewards and next observations are recomputed from the stored worlds, and
each next observation is fed for one more step from the state the sequence had reached.

Settings: every number is the ``drqn`` section's (network, discount, episodes per update, epsilon,
target sync), with its ``offline_*`` or ``finetune_*`` overlay (:func:`flock.config.for_stage`); the
run's length, cadence and replay are the stage's driver section. One seed per run: ``--seeds``
trains them one by one.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import torch

from flock.config import DRQNConfig
from flock.errors import FlockError
from flock.learn.algorithm import Algorithm, Setup
from flock.learn.algos.ddqn import epsilon_at
from flock.learn.losses import (
    all_actions_loss,
    all_actions_target,
    cql_penalty,
    double_dqn_target,
    mc_returns,
    td_loss,
)
from flock.learn.optim import LeanAdam, apply_loss
from flock.learn.recurrent import RecurrentPolicies, RecurrentQNetwork, build_recurrent, init_recurrent
from flock.world.sim import N_ACTIONS


def sequence_targets(
    online_next: torch.Tensor,
    target_next: torch.Tensor,
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """The Double DQN target of every step of a sequence: ``y[b, t]`` (B, T).

    ``online_next``/``target_next`` (B, T, 9) are the two nets' values of ``obs[t + 1]``, each
    unrolled over the episode (so the state at ``t + 1`` has seen ``obs[0..t+1]``).
    """
    return double_dqn_target(online_next, target_next, rewards, terminated, gamma)


def episodes_of(rows: Any, steps: int) -> np.ndarray:
    """Transitions in stored order as whole episodes' observations (E, T + 1, D), the final one last.

    A dataset whose rows are not whole episodes of ``steps`` steps in order is one line.
    """
    n = len(rows.obs)
    if n % steps or not np.array_equal(rows.step, np.tile(np.arange(steps), n // steps)):
        raise FlockError(
            f"recurrent learners need whole episodes of env.episode_steps = {steps} steps in order"
        )
    e = n // steps
    obs = rows.obs.reshape(e, steps, -1)
    nxt = rows.next_obs.reshape(e, steps, -1)
    if not np.array_equal(obs[:, 1:], nxt[:, :-1]):
        raise FlockError("recurrent learners need each episode's transitions in step order")
    return np.concatenate([obs, nxt[:, -1:]], 1)


def new_recurrent(
    cfg: DRQNConfig, init: str | Path | None, mean: np.ndarray, std: np.ndarray
) -> RecurrentQNetwork:
    """The network of docs/spec.md, section 9, with this input normalisation, or the weights (and normalisation) of ``init``."""
    net = build_recurrent(cfg, len(mean))
    net.set_normalization(mean, std)
    if init is not None:
        init_recurrent(net, init)
    return net


class DRQN(RecurrentPolicies, Algorithm):
    """Double DQN on whole episodes with the recurrent Q-network, for the offline and the online driver."""

    name = "drqn"
    section = "drqn"
    recurrent = True
    stages = ("offline", "online")
    batched = False
    compiled_steps = ("_sequence_update", "_all_actions_update")
    #: calql: fine-tuning's CQL term floored at each episode's Monte-Carlo returns (whole episodes hold them).
    finetune_methods = ("dataset", "wsrl", "calql")
    #: Its unrolled LSTM compiles into a slower step than the eager one (docs/performance.md).
    compile_pays = False

    def prepare(self, setup: Setup) -> None:
        own = self.own
        self.gamma, self.cql_alpha, self.eps_start = own.gamma, own.cql_alpha, own.eps_start
        self.batch_size, self.train_freq, self.steps = (
            own.batch_episodes,
            own.train_every,
            setup.env.episode_steps,
        )
        self.target_update, self.all_actions = own.target_update, own.all_actions
        self.calibrated = self.finetune_method == "calql"
        if setup.stage == "offline":
            if self.data is None or len(self.data.obs) == 0:
                raise FlockError("offline: the dataset has no transitions")
            self.episode_obs = episodes_of(self.data, self.steps)
        if own.all_actions and (self.outcomes is None or len(self.outcomes[0]) != len(self.data.obs)):
            raise FlockError(
                "drqn.offline_all_actions: needs every stored state's nine outcomes (pass outcomes)"
            )
        self.epsilon: float | None = None
        self.hidden: torch.Tensor | None = None  # the acting state of every training world (online)

    def new_member(self, init: str | Path | None, setup: Setup) -> RecurrentQNetwork:
        return new_recurrent(self.own, init, setup.obs_mean, setup.obs_std)

    def assemble(self, members: list[RecurrentQNetwork], setup: Setup) -> None:
        self.net = members[0].to(self.device).train()
        self.target = copy.deepcopy(self.net)
        self.lean = LeanAdam(self.net, self.own.lr)

    def modules(self) -> dict[str, Any]:
        return {"net": self.net, "target": self.target, "optimizer": self.lean.opt}

    def member(self, k: int) -> RecurrentQNetwork:
        return self.net

    def log_values(self) -> dict[str, float]:
        return {} if self.epsilon is None else {"epsilon": self.epsilon}

    # -- the maths ----------------------------------------------------------------------

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        if self.all_actions:
            return {"loss": self._all_actions_update(batch)}
        return {"loss": self._sequence_update(batch)}

    def _sequence_update(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """Whole episodes (1, B, T + 1, D), actions, rewards, terminated (1, B, T): one Double DQN step."""
        obs, actions, rewards, terminated = (x[0] for x in batch)
        q, _ = self.net(obs)  # (B, T + 1, 9): the last step only feeds the targets
        with torch.no_grad():
            target_q, _ = self.target(obs)
            y = sequence_targets(q[:, 1:].detach(), target_q[:, 1:], rewards, terminated, self.gamma)
        flat = q[:, :-1].reshape(1, -1, N_ACTIONS)
        a = actions.reshape(1, -1)
        loss = td_loss(flat, a, y.reshape(1, -1))
        if self.cql_alpha > 0:
            floor = mc_returns(rewards, self.gamma).reshape(1, -1) if self.calibrated else None
            loss = loss + self.cql_alpha * cql_penalty(flat, a, floor)
        return apply_loss(self.lean, loss)

    def _all_actions_update(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """Episodes (1, B, T + 1, D) and each step's nine rewards (1, B, T, 9) and next observations (1, B, T, 9, D)."""
        obs, actions, rewards, next_obs = (x[0] for x in batch)
        seq = obs[:, :-1]
        memory, _ = self.net.unroll(seq)
        q = self.net.values(memory)
        with torch.no_grad():
            # the states that saw obs[0..t] (L, B, T, H); the online net's from its own unroll
            online = self.net.next_values(next_obs, self.net.states(seq, memory.detach()))
            target = self.target.next_values(next_obs, self.target.states(seq))
            y = all_actions_target(online, target, rewards, self.gamma)
        loss = all_actions_loss(q.reshape(1, -1, N_ACTIONS), y.reshape(1, -1, N_ACTIONS))
        if self.cql_alpha > 0:
            loss = loss + self.cql_alpha * cql_penalty(q.reshape(1, -1, N_ACTIONS), actions.reshape(1, -1))
        return apply_loss(self.lean, loss)

    def on_step(self, step: int) -> None:
        if step % self.target_update == 0:
            self.target.load_state_dict(self.net.state_dict())

    # -- offline ------------------------------------------------------------------------------

    def offline_arrays(self) -> tuple[torch.Tensor, ...]:
        d, dev, e, t = self.data, self.device, len(self.episode_obs), self.steps
        obs = torch.as_tensor(self.episode_obs, dtype=torch.float32, device=dev)
        actions = torch.as_tensor(d.actions.reshape(e, t), dtype=torch.int64, device=dev)
        if self.all_actions:
            rewards, next_obs = self.outcomes  # type: ignore[misc]
            return (
                obs, actions,
                torch.as_tensor(rewards.reshape(e, t, N_ACTIONS), dtype=torch.float32, device=dev),
                torch.as_tensor(next_obs.reshape(e, t, N_ACTIONS, -1), dtype=torch.float32, device=dev),
            )  # fmt: skip
        return (
            obs, actions,
            torch.as_tensor(d.rewards.reshape(e, t), dtype=torch.float32, device=dev),
            torch.as_tensor(d.terminated.reshape(e, t), dtype=torch.bool, device=dev),
        )  # fmt: skip

    # -- online -------------------------------------------------------------------------------

    def reset(self, mask: np.ndarray) -> None:
        mask = np.asarray(mask, bool)
        if self.hidden is None or self.hidden.shape[1] != len(mask):
            self.hidden = self.net.initial_state(len(mask), self.device)
        elif mask.any():
            self.hidden[:, torch.from_numpy(mask)] = 0.0

    def act(
        self,
        obs: np.ndarray,
        step: int,
        rngs: list[np.random.Generator],
        upcoming: tuple[torch.Tensor, ...] | None,
    ) -> np.ndarray:
        """Epsilon-greedy actions; every world's state advances on its observation whatever the action."""
        eps = epsilon_at(step, self.eps_start, self.own.eps_end, self.own.eps_decay_steps)
        self.epsilon = eps
        x = torch.as_tensor(obs, dtype=torch.float32, device=self.device).unsqueeze(1)
        if self.hidden is None or self.hidden.shape[1] != len(obs):
            self.hidden = self.net.initial_state(len(obs), self.device)
        with torch.no_grad():
            q, self.hidden = self.net(x, self.hidden)
        greedy = q[:, 0].argmax(-1).cpu().numpy()
        rng = rngs[0]
        explore = rng.random(len(obs)) < eps
        random = rng.integers(0, N_ACTIONS, len(obs))
        return np.where(explore, random, greedy)

    def state(self) -> dict[str, Any]:
        return {"epsilon": self.epsilon, "hidden": self.hidden}

    def load_state(self, state: dict[str, Any]) -> None:
        self.epsilon = state.get("epsilon")
        self.hidden = state.get("hidden")
