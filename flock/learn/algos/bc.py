"""Behaviour cloning of the Reynolds expert a*, on the Table 2 network (its logits initialise the later stages).

Cross-entropy on a* (or on soft targets from the nine one-step rewards,
``cloning.label_temperature``), with early stopping on validation agreement with a*:
the policy kept is the epoch with the best agreement. Settings: the ``cloning`` section (batch
size, learning rate), the ``bc`` driver section (epochs, split, patience, seed) and the network
of the ``ddqn`` section, whose ``--init`` it becomes.
"""

from __future__ import annotations

import copy
from typing import Any

import torch

from flock.errors import FlockError
from flock.learn.algorithm import Algorithm, Setup
from flock.learn.checkpoint import warm_start
from flock.learn.losses import bc_loss
from flock.learn.nets import QPolicy, build_network
from flock.learn.optim import LeanAdam, apply_loss
from flock.world.sim import N_ACTIONS


class BC(Algorithm):
    """Supervised learning of a* by epochs, for the offline driver."""

    name = "bc"
    section = "cloning"
    network_section = "ddqn"
    stages = ("bc",)
    schedule = "epochs"
    compiled_steps = ("update",)
    #: Seeds differ in their train/validation split (bc.seed) and stop at their own epoch,
    #: so their minibatch schedules differ: each seed is its own run.
    batched = False

    def prepare(self, setup: Setup) -> None:
        train, targets = setup.train, setup.targets
        if len(train.obs) == 0 or len(setup.val.obs) == 0:
            raise FlockError("bc: the dataset has no transitions to train or validate on")
        if targets is not None and targets.shape != (len(train.obs), N_ACTIONS):
            raise FlockError(f"bc: targets of shape {targets.shape} for {len(train.obs)} transitions")
        self.batch_size, self.patience = self.own.batch_size, self.run.patience
        self.best_acc, self.best_epoch, self.stale = -1.0, 0, 0
        self.best_state: dict[str, torch.Tensor] | None = None

    def new_member(self, init: str | None, setup: Setup) -> torch.nn.Module:
        net = build_network(setup.network, setup.train.obs.shape[1])  # 13 inputs with env.observe_radii
        net.set_normalization(setup.train.obs.mean(0), setup.train.obs.std(0))
        return warm_start(net, init)

    def assemble(self, members: list[torch.nn.Module], setup: Setup) -> None:
        train, val, targets, dev = setup.train, setup.val, setup.targets, self.device
        self.net = members[0].to(dev).train()
        self.lean = LeanAdam(self.net, self.own.lr)
        self.x = torch.as_tensor(train.obs, dtype=torch.float32, device=dev)
        self.y = (
            torch.as_tensor(train.expert_actions, dtype=torch.int64, device=dev)
            if targets is None
            else torch.as_tensor(targets, dtype=torch.float32, device=dev)
        )
        self.xv = torch.as_tensor(val.obs, dtype=torch.float32, device=dev)
        self.yv = torch.as_tensor(val.expert_actions, dtype=torch.int64, device=dev)

    def modules(self) -> dict[str, Any]:
        return {"net": self.net, "optimizer": self.lean.opt}

    def member(self, k: int) -> torch.nn.Module:
        return self.net

    def policy(self, name: str, k: int = 0) -> QPolicy:
        return QPolicy(self.net, name, self.device)

    def offline_arrays(self) -> tuple[torch.Tensor, ...]:
        return self.x, self.y

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        x, y = batch
        return {"loss": apply_loss(self.lean, bc_loss(self.net(x, train_bn=True), y).reshape(1))}

    def round_values(self) -> dict[str, float]:
        with torch.no_grad():
            return {"val_agreement": float((self.net(self.xv).argmax(1) == self.yv).float().mean())}

    def end_round(self, step: int, values: dict[str, float]) -> bool:
        acc = values["val_agreement"]
        if acc > self.best_acc:
            self.best_acc, self.best_epoch, self.stale = acc, step, 0
            self.best_state = copy.deepcopy(self.net.state_dict())
            return False
        self.stale += 1
        return self.stale >= self.patience

    def finish(self, step: int) -> tuple[int, dict[str, Any]]:
        self.net.load_state_dict(self.best_state)
        return self.best_epoch, {"best_epoch": self.best_epoch, "val_agreement": self.best_acc}

    def state(self) -> dict[str, Any]:
        return {"best_acc": self.best_acc, "best_epoch": self.best_epoch, "stale": self.stale,
                "best_state": self.best_state}  # fmt: skip

    def load_state(self, state: dict[str, Any]) -> None:
        self.best_acc, self.best_epoch, self.stale = state["best_acc"], state["best_epoch"], state["stale"]
        self.best_state = state["best_state"]
