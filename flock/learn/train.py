"""The three training stages as library functions: behaviour cloning, offline and online.

Each picks its algorithm from the registry (:mod:`flock.learn.algos`, ``algo=``),
seeds torch and numpy, builds the algorithm and hands it to its driver
(:mod:`flock.learn.drivers`). What a run folder holds: :mod:`flock.learn.run`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from flock.config import Config
from flock.envs import observation_space
from flock.errors import FlockError
from flock.learn import algos
from flock.learn.algos.ddqn import epsilon_at
from flock.learn.drivers import run_offline, run_online, seeded_run
from flock.learn.replay import TRANSITION_FIELDS, ReplayBuffer
from flock.learn.run import Logger, OnEval

__all__ = [
    "TRANSITION_FIELDS", "ReplayBuffer", "epsilon_at", "space_normalization",
    "train_bc", "train_offline", "train_online",
]  # fmt: skip


def space_normalization(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Input scaling from the observation bounds (centre and half-width): for runs without data."""
    box = observation_space(cfg.env)
    return (box.low + box.high) / 2, (box.high - box.low) / 2


def train_bc(
    cfg: Config,
    train: Any,
    val: Any,
    out: str | Path,
    *,
    algo: str = "bc",
    device: str = "cpu",
    resume: bool = False,
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
    targets: np.ndarray | None = None,
) -> dict[str, Any]:
    """Behaviour cloning: ``train`` and ``val`` are :class:`flock.data.dataset.Transitions` (split by episode).

    ``targets`` (len(train), 9), when given, are soft action probabilities to fit
    instead of the one-hot a* (see :func:`flock.world.expert.soft_targets`).
    """
    cls = algos.get(algo, "bc")
    run, rng = seeded_run("bc", cfg, out, cfg.bc.seed, logger)
    dev = torch.device(device)
    learner = cls(cfg, "bc", device=dev, train=train, val=val, targets=targets)
    return run_offline(learner, run, rng, device=dev, resume=resume, show_progress=progress, on_eval=on_eval)


def train_offline(
    cfg: Config,
    data: Any,
    out: str | Path,
    *,
    algo: str = "ddqn",
    init: str | Path | None = None,
    outcomes: tuple[np.ndarray, np.ndarray] | None = None,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
) -> dict[str, Any]:
    """Offline training on the dataset's transitions.

    With ``offline.all_actions`` each minibatch state backs up all nine actions:
    ``outcomes`` holds their rewards (M, 9) and next observations (M, 9, 11), recomputed
    from the stored worlds (:func:`flock.data.outcomes.outcomes_for_rows`).
    """
    cls = algos.get(algo, "offline")
    if len(data.obs) == 0:
        raise FlockError("offline: the dataset has no transitions")
    run, rng = seeded_run("offline", cfg, out, cfg.offline.seed, logger)
    dev = torch.device(device)
    learner = cls(
        cfg, "offline", device=dev, obs_mean=data.obs.mean(0), obs_std=data.obs.std(0), init=init,
        data=data, outcomes=outcomes,
    )  # fmt: skip
    return run_offline(learner, run, rng, device=dev, resume=resume, show_progress=progress, on_eval=on_eval)


def train_online(
    cfg: Config,
    out: str | Path,
    *,
    algo: str = "ddqn",
    init: str | Path | None = None,
    dataset: Any = None,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
) -> dict[str, Any]:
    """Online training in FlockVectorEnv with Table 2 settings, from scratch or from ``init``.

    ``dataset`` (Transitions) optionally seeds the replay buffer and the input normalisation.
    """
    cls = algos.get(algo, "online")
    run, rng = seeded_run("online", cfg, out, cfg.online.seed, logger)
    if dataset is not None and len(dataset.obs):
        mean, std = dataset.obs.mean(0), dataset.obs.std(0)
    else:
        mean, std = space_normalization(cfg)
    learner = cls(cfg, "online", device=torch.device(device), obs_mean=mean, obs_std=std, init=init)
    return run_online(
        learner, run, rng, dataset=dataset, resume=resume, show_progress=progress, on_eval=on_eval
    )
