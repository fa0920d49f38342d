"""The three training stages as library functions: behaviour cloning, offline and online.

Each picks its algorithm from the registry (:mod:`flock.learn.algos`, ``algo=``),
builds it for its seeds and hands it to its driver (:mod:`flock.learn.drivers`).
What a run folder holds: :mod:`flock.learn.run`.

``seeds=None`` trains the stage's configured seed into ``out``; a list of seeds
trains them together (one ensemble, :mod:`flock.learn.drivers`) into
``out/seed_<k>/``, one ordinary run folder each, with the batch's resumable
checkpoint in ``out/checkpoint.pt``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from flock.config import Config, apply_overrides
from flock.envs import observation_space
from flock.errors import FlockError
from flock.learn import algos
from flock.learn.algos.ddqn import epsilon_at
from flock.learn.drivers import run_offline, run_online, seeded_runs
from flock.learn.replay import TRANSITION_FIELDS, ReplayBuffer
from flock.learn.run import Logger, OnEval

__all__ = [
    "TRANSITION_FIELDS", "ReplayBuffer", "epsilon_at", "space_normalization",
    "seed_folders", "train_bc", "train_offline", "train_online",
]  # fmt: skip


def space_normalization(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Input scaling from the observation bounds (centre and half-width): for runs without data."""
    box = observation_space(cfg.env)
    return (box.low + box.high) / 2, (box.high - box.low) / 2


def seed_folders(out: str | Path, seeds: list[int]) -> list[Path]:
    """The run folder of each seed of a seed batch: ``out/seed_<k>``."""
    return [Path(out) / f"seed_{seed}" for seed in seeds]


def _batch(stage: str, cfg: Config, out: str | Path, seeds: list[int] | None, logger: Logger | None) -> Any:
    """The seed runs of a stage: the configured seed in ``out``, or each of ``seeds`` in its seed folder."""
    if seeds is None:
        return seeded_runs(stage, [cfg], [out], logger=logger)
    if not seeds:
        raise FlockError("seeds: give at least one seed")
    if len(set(seeds)) != len(seeds):
        raise FlockError(f"seeds: {seeds} repeats a seed")
    cfgs = [apply_overrides(cfg, [f"{stage}.seed={s}"]) for s in seeds]
    return seeded_runs(stage, cfgs, seed_folders(out, seeds), Path(out) / "checkpoint.pt", logger)


def _result(metrics: list[dict[str, Any]], seeds: list[int] | None) -> Any:
    return metrics[0] if seeds is None else metrics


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
    """Behaviour cloning of ``cfg.bc.seed``: ``train`` and ``val`` are :class:`flock.data.dataset.Transitions`.

    ``targets`` (len(train), 9), when given, are soft action probabilities to fit
    instead of the one-hot a* (see :func:`flock.world.expert.soft_targets`). BC is
    not seed-batched (:class:`flock.learn.algos.bc.BC`): train seeds one by one.
    """
    cls = algos.get(algo, "bc")
    batch = _batch("bc", cfg, out, None, logger)
    dev = torch.device(device)
    learner = cls(cfg, "bc", device=dev, train=train, val=val, targets=targets)
    return run_offline(learner, batch, device=dev, resume=resume, show_progress=progress, on_eval=on_eval)[0]


def train_offline(
    cfg: Config,
    data: Any,
    out: str | Path,
    *,
    algo: str = "ddqn",
    init: str | Path | list[str | Path] | None = None,
    outcomes: tuple[np.ndarray, np.ndarray] | None = None,
    seeds: list[int] | None = None,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
) -> Any:
    """Offline training on the dataset's transitions; metrics (a list of them with ``seeds``).

    With ``offline.all_actions`` each minibatch state backs up all nine actions:
    ``outcomes`` holds their rewards (M, 9) and next observations (M, 9, 11), recomputed
    from the stored worlds (:func:`flock.data.outcomes.outcomes_for_rows`). ``init``
    may give one checkpoint per seed.
    """
    cls = algos.get(algo, "offline")
    if len(data.obs) == 0:
        raise FlockError("offline: the dataset has no transitions")
    batch = _batch("offline", cfg, out, seeds, logger)
    dev = torch.device(device)
    learner = cls(
        cfg, "offline", device=dev, obs_mean=data.obs.mean(0), obs_std=data.obs.std(0), init=init,
        data=data, outcomes=outcomes, seeds=None if seeds is None else [r.seed for r in batch.runs],
    )  # fmt: skip
    metrics = run_offline(learner, batch, device=dev, resume=resume, show_progress=progress, on_eval=on_eval)
    return _result(metrics, seeds)


def train_online(
    cfg: Config,
    out: str | Path,
    *,
    algo: str = "ddqn",
    init: str | Path | list[str | Path] | None = None,
    dataset: Any = None,
    seeds: list[int] | None = None,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
) -> Any:
    """Online training in FlockVectorEnv with Table 2 settings, from scratch or from ``init``.

    ``dataset`` (Transitions) optionally seeds the replay buffer and the input
    normalisation; ``init`` may give one checkpoint per seed.
    """
    cls = algos.get(algo, "online")
    batch = _batch("online", cfg, out, seeds, logger)
    if dataset is not None and len(dataset.obs):
        mean, std = dataset.obs.mean(0), dataset.obs.std(0)
    else:
        mean, std = space_normalization(cfg)
    learner = cls(
        cfg, "online", device=torch.device(device), obs_mean=mean, obs_std=std, init=init,
        seeds=None if seeds is None else [r.seed for r in batch.runs],
    )  # fmt: skip
    metrics = run_online(
        learner, batch, dataset=dataset, resume=resume, show_progress=progress, on_eval=on_eval
    )
    return _result(metrics, seeds)
