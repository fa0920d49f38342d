"""What an algorithm is to the drivers: a small protocol, and a base class with its defaults.

An algorithm holds its networks and optimizers and knows its maths; the drivers
(:mod:`flock.learn.drivers`) own everything around it: stepping worlds, replay,
minibatch draws, evaluation cadence, progress, NaN guards, checkpoints and exact
resume. One algorithm is one file in :mod:`flock.learn.algos` plus one registry line.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
import torch

from flock.config import Config
from flock.rollout import Policy


class Algorithm:
    """The interface the drivers call, with defaults for the optional parts.

    Required: :meth:`modules`, :meth:`member`, :meth:`policy` and :meth:`update`.
    The offline driver also calls :meth:`offline_arrays`; the online driver calls
    :meth:`act`.

    An algorithm trains one member per seed of :attr:`seeds` at once (an ensemble:
    stacked weights, per-member statistics and optimizer state), each member as a
    single-seed run of its seed would. Batches carry a leading member axis (S, B, ...)
    and :meth:`update` returns each loss per member (S,). An algorithm that cannot be
    batched sets :attr:`batched` to False and runs one seed at a time.
    """

    #: Registry name, written into every checkpoint.
    name: ClassVar[str] = ""
    #: The config section holding its numbers (``ddqn``, ``drqn``, ``td3``, ``cloning``).
    section: ClassVar[str] = ""
    #: Which actions it emits and learns from.
    action: ClassVar[Literal["discrete", "continuous"]] = "discrete"
    #: Whether its policy keeps state per world.
    recurrent: ClassVar[bool] = False
    #: The stages it can run: ``bc`` and ``offline`` use the offline driver, ``online`` the online one.
    stages: ClassVar[tuple[str, ...]] = ()
    #: The names of the losses :meth:`update` returns, in curve order.
    loss_names: ClassVar[tuple[str, ...]] = ("loss",)

    #: The methods that are whole update steps (tensors in, tensors out, module state changed in
    #: place): with ``<stage>.compile`` the driver compiles each (:mod:`flock.learn.compile`).
    compiled_steps: ClassVar[tuple[str, ...]] = ()
    #: Whether ``<stage>.compile: auto`` compiles long runs of this algorithm: False where the compiled
    #: step measured slower than the eager one (``on`` still compiles it).
    compile_pays: ClassVar[bool] = True
    #: Set by the driver before :meth:`ready`: whether the steps above are compiled.
    compiled: bool = False

    #: Whether one instance can train several seeds at once.
    batched: ClassVar[bool] = True
    #: Online with a dataset: the share of every minibatch drawn from it (RLPD's symmetric
    #: sampling: 0.5); 0 seeds the replay buffer with the dataset instead.
    offline_fraction: float = 0.0
    #: Online: environment steps between updates.
    train_freq: int = 1

    cfg: Config
    #: The training seeds, one member each.
    seeds: list[int]
    #: Minibatch size of one update.
    batch_size: int
    #: Total steps (online), or epochs / steps (offline), of this run.
    total: int

    def modules(self) -> dict[str, Any]:
        """Everything a checkpoint must hold, by name: objects with ``state_dict``/``load_state_dict``."""
        raise NotImplementedError

    def member(self, k: int) -> torch.nn.Module:
        """Member ``k``'s policy network, as its model file holds it."""
        raise NotImplementedError

    def policy(self, name: str, k: int = 0) -> Policy:
        """Member ``k``'s greedy policy, for evaluation and recording."""
        raise NotImplementedError

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        """One gradient step on a minibatch of every member; returns the named losses, per member (S,)."""
        raise NotImplementedError

    @classmethod
    def policy_from_checkpoint(cls, ckpt: dict[str, Any], path: Any, device: str) -> Policy:
        """Rebuild the greedy policy a checkpoint of this algorithm holds (default: the Table 2 Q-network)."""
        from pathlib import Path

        from flock.learn.checkpoint import network_from_checkpoint
        from flock.learn.nets import QPolicy

        net = network_from_checkpoint(ckpt, path)
        net.eval()
        return QPolicy(net, name=f"{ckpt['stage']}:{Path(path).name}", device=device)

    # -- optional hooks -------------------------------------------------------------

    def ready(self) -> None:
        """Called once the modules hold their final (initial or resumed) weights, before training."""

    def on_step(self, step: int) -> None:
        """After the update (if any) of ``step``: target syncs and schedules."""

    def log_values(self) -> dict[str, float]:
        """Extra values for the curve rows at an evaluation (after the losses), the same for every member."""
        return {}

    def state(self) -> dict[str, Any]:
        """Resumable state beyond :meth:`modules` (tensors and plain values)."""
        return {}

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state` returned."""

    # -- offline driver -------------------------------------------------------------

    #: ``"steps"``: ``total`` uniform minibatches, evaluated every ``eval_every``;
    #: ``"epochs"``: ``total`` passes in a fresh random order, evaluated after each.
    schedule: ClassVar[Literal["steps", "epochs"]] = "steps"
    eval_every: int = 1

    def offline_arrays(self) -> tuple[torch.Tensor, ...]:
        """The training rows as tensors, indexed together to form a minibatch."""
        raise NotImplementedError

    @classmethod
    def candidates(cls, cfg: Config, rows: Any) -> np.ndarray | None:
        """Velocities (M, K, 2) per dataset row whose outcomes, recomputed from the stored worlds, the
        offline stage should receive as ``outcomes`` (continuous algorithms); None: none needed."""
        return None

    def end_round(self, step: int, values: dict[str, float]) -> bool:
        """After the evaluation of a round (``values`` is its curve row); True stops training."""
        return False

    def round_values(self) -> dict[str, float]:
        """Values measured before a round's evaluation (a validation metric, say; unbatched algorithms)."""
        return {}

    def finish(self, step: int) -> tuple[int, dict[str, Any]]:
        """Final touches before saving the policy; returns its step and extra metrics."""
        return step, {}

    # -- online driver ----------------------------------------------------------------

    def reset(self, mask: np.ndarray) -> None:
        """Episodes start in the worlds where ``mask`` is true: a recurrent actor clears their state."""

    def act(
        self,
        obs: np.ndarray,
        step: int,
        rngs: list[np.random.Generator],
        upcoming: tuple[torch.Tensor, ...] | None,
    ) -> np.ndarray:
        """Exploring actions for a vector step starting after ``step``.

        ``obs`` holds member k's worlds in its k-th block of rows; ``rngs`` one generator
        per member. ``upcoming`` holds this vector step's minibatches (drawn before
        acting, stacked: (S, count * B, ...)), or None when no update follows: an
        algorithm may share work between acting and its updates.
        """
        raise NotImplementedError
