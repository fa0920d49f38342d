"""Continuous behaviour cloning: regression of the continuous expert a*_c (docs/spec.md, section 7) on the actor network.

Mean squared error between the actor's velocity and the dataset's a*_c labels
(``expert_velocity``), with early stopping on the validation error: the policy kept
is the epoch with the lowest. Its model file holds the actor alone, which
``--init`` of ``td3bc`` (or of ``td3``) starts from. Settings: the ``cloning`` section (batch
size, learning rate), the ``bc`` driver section (epochs, split, patience, seed) and the actor
of the ``td3`` section (``actor_hidden``, ``negative_slope``).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import torch

from flock.errors import FlockError
from flock.learn.actor_critic import Actor, ActorCritic, ContinuousPolicy
from flock.learn.algorithm import Algorithm, Setup
from flock.learn.checkpoint import warm_start
from flock.learn.continuous import continuous_policy_from_checkpoint, expert_velocities
from flock.learn.losses import regression_loss
from flock.learn.optim import LeanAdam, apply_loss


class ContinuousBC(Algorithm):
    """Supervised regression of a*_c by epochs, for the offline driver; ``--algo cbc``."""

    name = "cbc"
    section = "cloning"
    network_section = "td3"
    action = "continuous"
    stages = ("bc",)
    schedule = "epochs"
    compiled_steps = ("update",)
    #: As BC: seeds differ in their split and stop at their own epoch.
    batched = False

    def prepare(self, setup: Setup) -> None:
        if len(setup.train.obs) == 0 or len(setup.val.obs) == 0:
            raise FlockError("cbc: the dataset has no transitions to train or validate on")
        self.batch_size, self.patience = self.own.batch_size, self.run.patience
        self.best_mse, self.best_epoch, self.stale = float("inf"), 0, 0
        self.best_state: dict[str, torch.Tensor] | None = None

    def new_member(self, init: str | None, setup: Setup) -> Actor:
        net, train = setup.network, setup.train
        actor = Actor(1, net.actor_hidden, net.negative_slope, train.obs.shape[1])
        actor.set_normalization(train.obs.mean(0), train.obs.std(0))
        warm_start(ActorCritic(actor), init)  # its model file holds the actor as ActorCritic's
        return actor

    def assemble(self, members: list[Actor], setup: Setup) -> None:
        dev, train, val = self.device, setup.train, setup.val
        self.actor = members[0].to(dev).train()
        self.lean = LeanAdam(self.actor, self.own.lr, pad=True)
        self.x = torch.as_tensor(train.obs, dtype=torch.float32, device=dev)
        self.y = torch.as_tensor(expert_velocities(train, "cbc"), device=dev)
        self.xv = torch.as_tensor(val.obs, dtype=torch.float32, device=dev)[None]
        self.yv = torch.as_tensor(expert_velocities(val, "cbc"), device=dev)[None]

    def modules(self) -> dict[str, Any]:
        return {"actor": self.actor, "optimizer": self.lean.opt}

    def member(self, k: int) -> ActorCritic:
        return ActorCritic(copy.deepcopy(self.actor))

    def policy(self, name: str, k: int = 0) -> ContinuousPolicy:
        return ContinuousPolicy(self.actor, name, self.device)

    @classmethod
    def policy_from_checkpoint(cls, ckpt: dict[str, Any], path: Any, device: str) -> ContinuousPolicy:
        return continuous_policy_from_checkpoint(ckpt, Path(path), device)

    def offline_arrays(self) -> tuple[torch.Tensor, ...]:
        return self.x, self.y

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        x, y = batch
        return {"loss": apply_loss(self.lean, regression_loss(self.actor(x[None]), y[None]))}

    def round_values(self) -> dict[str, float]:
        with torch.no_grad():
            return {"val_mse": float(regression_loss(self.actor(self.xv), self.yv)[0])}

    def end_round(self, step: int, values: dict[str, float]) -> bool:
        mse = values["val_mse"]
        if mse < self.best_mse:
            self.best_mse, self.best_epoch, self.stale = mse, step, 0
            self.best_state = copy.deepcopy(self.actor.state_dict())
            return False
        self.stale += 1
        return self.stale >= self.patience

    def finish(self, step: int) -> tuple[int, dict[str, Any]]:
        if self.best_state is not None:
            self.actor.load_state_dict(self.best_state)
        return self.best_epoch, {"best_epoch": self.best_epoch, "val_mse": self.best_mse}

    def state(self) -> dict[str, Any]:
        return {"best_mse": self.best_mse, "best_epoch": self.best_epoch, "stale": self.stale,
                "best_state": self.best_state}  # fmt: skip

    def load_state(self, state: dict[str, Any]) -> None:
        self.best_mse, self.best_epoch, self.stale = state["best_mse"], state["best_epoch"], state["stale"]
        self.best_state = state["best_state"]
