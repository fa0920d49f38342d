"""Recurrent behaviour cloning: the recurrent network of docs/spec.md, section 9, learns a* at every step of whole episodes.

Each minibatch holds ``cloning.batch_size`` transitions as whole episodes (256 // 50 = 5), unrolled from a zero state; the
loss is the cross-entropy on a* (or the soft targets of ``cloning.label_temperature``) over every
step. Early stopping on validation agreement with a*, as :mod:`flock.learn.algos.bc` does; its
logits initialise offline DRQN (``--init``). Settings: the ``cloning`` section, the ``bc`` driver section and the network of ``drqn``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from flock.config import Config
from flock.errors import FlockError
from flock.learn.algos.bc import BC
from flock.learn.algos.drqn import episodes_of
from flock.learn.losses import bc_loss
from flock.learn.optim import LeanAdam, apply_loss
from flock.learn.recurrent import RecurrentPolicies, build_recurrent
from flock.world.sim import N_ACTIONS


class RecurrentBC(RecurrentPolicies, BC):
    """Supervised learning of a* on whole episodes by epochs; early stopping and checkpoints are BC's."""

    name = "rbc"
    recurrent = True
    compile_pays = False  # as DRQN's: the unrolled recurrent step is slower compiled

    def __init__(
        self, cfg: Config, stage: str, *, device: torch.device, train: Any, val: Any,
        targets: np.ndarray | None = None, **_: Any,
    ) -> None:  # fmt: skip
        bc, own, t = cfg.bc, cfg.cloning, cfg.env.episode_steps
        if len(train.obs) == 0 or len(val.obs) == 0:
            raise FlockError("bc: the dataset has no transitions to train or validate on")
        if targets is not None and targets.shape != (len(train.obs), N_ACTIONS):
            raise FlockError(f"bc: targets of shape {targets.shape} for {len(train.obs)} transitions")
        self.cfg, self.device, self.seeds = cfg, device, [bc.seed]
        self.total, self.patience = bc.epochs, bc.patience
        self.batch_size = max(1, own.batch_size // t)  # cloning.batch_size transitions, in whole episodes
        torch.manual_seed(bc.seed)
        self.net = build_recurrent(cfg.drqn, train.obs.shape[1])
        self.net.set_normalization(train.obs.mean(0), train.obs.std(0))
        self.net.to(device).train()
        self.lean = LeanAdam(self.net, own.lr)
        obs = episodes_of(train, t)[:, :-1]
        self.x = torch.as_tensor(obs, dtype=torch.float32, device=device)
        e = len(obs)
        self.y = (
            torch.as_tensor(train.expert_actions.reshape(e, t), dtype=torch.int64, device=device)
            if targets is None
            else torch.as_tensor(targets.reshape(e, t, N_ACTIONS), dtype=torch.float32, device=device)
        )
        self.xv = torch.as_tensor(episodes_of(val, t)[:, :-1], dtype=torch.float32, device=device)
        self.yv = torch.as_tensor(val.expert_actions.reshape(-1), dtype=torch.int64, device=device)
        self.best_acc, self.best_epoch, self.stale = -1.0, 0, 0
        self.best_state: dict[str, torch.Tensor] | None = None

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
