"""Recurrent behaviour cloning: the recurrent network of docs/spec.md, section 9, learns a* at every step of whole episodes.

Each minibatch holds ``cloning.batch_size`` transitions as whole episodes (256 // 50 = 5), unrolled from a zero state; the
loss is the cross-entropy on a* (or the soft targets of ``cloning.label_temperature``) over every
step. Early stopping on validation agreement with a*, as :mod:`flock.learn.algos.bc` does; its
logits initialise offline DRQN (``--init``). Settings: the ``cloning`` section, the ``bc`` driver section and the network of ``drqn``.
"""

from __future__ import annotations

import torch

from flock.learn.algorithm import Setup
from flock.learn.algos.bc import BC
from flock.learn.algos.drqn import episodes_of
from flock.learn.checkpoint import warm_start
from flock.learn.losses import bc_loss
from flock.learn.optim import LeanAdam, apply_loss
from flock.learn.recurrent import RecurrentPolicies, RecurrentQNetwork, build_recurrent
from flock.world.sim import N_ACTIONS


class RecurrentBC(RecurrentPolicies, BC):
    """Supervised learning of a* on whole episodes by epochs; early stopping and checkpoints are BC's."""

    name = "rbc"
    network_section = "drqn"
    recurrent = True
    compile_pays = False  # as DRQN's: the unrolled recurrent step is slower compiled

    def prepare(self, setup: Setup) -> None:
        super().prepare(setup)
        self.steps = setup.env.episode_steps
        # cloning.batch_size transitions, in whole episodes
        self.batch_size = max(1, self.own.batch_size // self.steps)

    def new_member(self, init: str | None, setup: Setup) -> RecurrentQNetwork:
        net = build_recurrent(setup.network, setup.train.obs.shape[1])
        net.set_normalization(setup.train.obs.mean(0), setup.train.obs.std(0))
        return warm_start(net, init)

    def assemble(self, members: list[RecurrentQNetwork], setup: Setup) -> None:
        train, val, targets, dev, t = setup.train, setup.val, setup.targets, self.device, self.steps
        self.net = members[0].to(dev).train()
        self.lean = LeanAdam(self.net, self.own.lr)
        obs = episodes_of(train, t)[:, :-1]
        self.x = torch.as_tensor(obs, dtype=torch.float32, device=dev)
        e = len(obs)
        self.y = (
            torch.as_tensor(train.expert_actions.reshape(e, t), dtype=torch.int64, device=dev)
            if targets is None
            else torch.as_tensor(targets.reshape(e, t, N_ACTIONS), dtype=torch.float32, device=dev)
        )
        self.xv = torch.as_tensor(episodes_of(val, t)[:, :-1], dtype=torch.float32, device=dev)
        self.yv = torch.as_tensor(val.expert_actions.reshape(-1), dtype=torch.int64, device=dev)

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        x, y = batch
        logits, _ = self.net(x)
        loss = bc_loss(logits.reshape(-1, N_ACTIONS), y.reshape(-1, *y.shape[2:]))
        return {"loss": apply_loss(self.lean, loss.reshape(1))}

    def round_values(self) -> dict[str, float]:
        with torch.no_grad():
            logits, _ = self.net(self.xv)
            agree = (logits.reshape(-1, N_ACTIONS).argmax(1) == self.yv).float().mean()
        return {"val_agreement": float(agree)}
