"""The three training stages as library functions: behaviour cloning, offline and online.

Each picks its algorithm from the registry (:mod:`flock.learn.algos`, ``algo=``),
builds it for its seeds and hands it to its driver (:mod:`flock.learn.drivers`).
What a run folder holds: :mod:`flock.learn.run`.

``seeds=None`` trains the stage's configured seed into ``out``; a list of seeds
trains them together (one ensemble, :mod:`flock.learn.drivers`) into
``out/seed_<k>/``, one ordinary run folder each, with the batch's resumable
checkpoint in ``out/checkpoint.pt``; an algorithm that is not seed-batched
(``batched = False``: BC, DRQN) trains them one after the other into the same folders.

Datasets store the 11-value observation. With ``env.observe_radii`` every stage
first appends each row's radii to its observations (:func:`observed_rows`,
:func:`observed_outcomes`), so the networks, their input normalisation and the
replay see the 13 values the env gives.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from flock.config import Config
from flock.config.seeds import check_seeds, seed_folders, with_seed
from flock.envs import observation_space
from flock.errors import FlockError
from flock.learn import algos
from flock.learn.algos.ddqn import epsilon_at
from flock.learn.drivers import run_offline, run_online, seeded_runs
from flock.learn.replay import TRANSITION_FIELDS, ReplayBuffer
from flock.learn.run import Logger, OnEval
from flock.records import VelocityOutcomes
from flock.world.spaces import OBS_DIM, append_radii

__all__ = [
    "TRANSITION_FIELDS", "ReplayBuffer", "epsilon_at", "observed_outcomes", "observed_rows",
    "space_normalization", "seed_folders", "train_bc", "train_offline", "train_online",
]  # fmt: skip


def observed_rows(cfg: Config, rows: Any) -> Any:
    """Dataset rows (Transitions) as the agent of ``cfg`` observes them (docs/spec.md, section 8).

    With ``env.observe_radii`` each row's ``radii`` (M, 2) are appended to its ``obs``
    and ``next_obs`` (M, 13; an episode keeps its radii, so the next state shares
    them); otherwise, or when they already hold 13 values, the rows come back as they are.
    """
    if rows is None or not cfg.env.observe_radii or rows.obs.shape[-1] != OBS_DIM:
        return rows
    return dataclasses.replace(
        rows, obs=append_radii(rows.obs, rows.radii), next_obs=append_radii(rows.next_obs, rows.radii)
    )


def observed_outcomes(cfg: Config, rows: Any, outcomes: tuple[np.ndarray, ...] | None) -> Any:
    """Recomputed outcomes of ``rows`` as the agent of ``cfg`` observes them.

    ``outcomes`` holds the next observations (M, K, 11) of K actions or velocities
    per row (``(rewards, next_obs)`` of all nine actions, or a :class:`VelocityOutcomes`);
    with ``env.observe_radii`` each row's radii are appended to its K next
    observations (M, K, 13). Otherwise they come back as they are.
    """
    if outcomes is None or not cfg.env.observe_radii:
        return outcomes
    if isinstance(outcomes, VelocityOutcomes):
        if outcomes.next_obs.shape[-1] != OBS_DIM:
            return outcomes
        return dataclasses.replace(outcomes, next_obs=append_radii(outcomes.next_obs, rows.radii))
    if outcomes[-1].shape[-1] != OBS_DIM:
        return outcomes
    return (*outcomes[:-1], append_radii(outcomes[-1], rows.radii))


def space_normalization(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Input scaling from the observation bounds (centre and half-width): for runs without data."""
    box = observation_space(cfg.env)
    return (box.low + box.high) / 2, (box.high - box.low) / 2


def _batch(stage: str, cfg: Config, out: str | Path, seeds: list[int] | None, logger: Logger | None) -> Any:
    """The seed runs of a stage: the configured seed in ``out``, or each of ``seeds`` in its seed folder."""
    if seeds is None:
        return seeded_runs(stage, [cfg], [out], logger=logger)
    cfgs = [with_seed(cfg, stage, s) for s in check_seeds(seeds)]
    return seeded_runs(stage, cfgs, seed_folders(out, seeds), Path(out) / "checkpoint.pt", logger)


def _result(metrics: list[dict[str, Any]], seeds: list[int] | None) -> Any:
    return metrics[0] if seeds is None else metrics


def one_by_one(
    run: Any, stage: str, cfg: Config, out: str | Path, seeds: list[int], init: Any, resume: bool
) -> list:
    """Seeds of an algorithm that is not seed-batched, trained one after the other into their folders.

    ``init`` is one checkpoint for every seed or a list of one per seed; with ``resume``
    a seed whose folder already holds its metrics is read back, not retrained.
    """
    check_seeds(seeds)
    inits = init if isinstance(init, list) else [init] * len(seeds)
    metrics = []
    for seed, folder, init_k in zip(seeds, seed_folders(out, seeds), inits):
        done = folder / "metrics.json"
        if resume and done.is_file():
            metrics.append(json.loads(done.read_text()))
            continue
        metrics.append(run(with_seed(cfg, stage, seed), folder, init_k))
    return metrics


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
    init: str | Path | None = None,
) -> dict[str, Any]:
    """Behaviour cloning of ``cfg.bc.seed``: ``train`` and ``val`` are :class:`flock.data.loader.Transitions`.

    ``targets`` (len(train), 9), when given, are soft action probabilities to fit
    instead of the one-hot a* (see :func:`flock.world.expert.soft_targets`). BC is
    not seed-batched (:class:`flock.learn.algos.bc.BC`): train seeds one by one.
    With ``env.observe_radii`` the rows' radii join their observations (:func:`observed_rows`).
    ``init``: a checkpoint of the same algorithm to start from (DAgger's warm start).
    """
    cls = algos.get(algo, "bc")
    train, val = observed_rows(cfg, train), observed_rows(cfg, val)
    batch = _batch("bc", cfg, out, None, logger)
    dev = torch.device(device)
    learner = cls.from_config(cfg, "bc", device=dev, train=train, val=val, targets=targets, init=init)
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

    With ``ddqn.offline_all_actions`` each minibatch state backs up all nine actions:
    ``outcomes`` holds their rewards (M, 9) and next observations (M, 9, 11), recomputed
    from the stored worlds (:func:`flock.data.outcomes.outcomes_for_rows`). ``init``
    may give one checkpoint per seed. With ``env.observe_radii`` the rows' radii join
    their observations and their outcomes' (:func:`observed_rows`, :func:`observed_outcomes`).
    """
    cls = algos.get(algo, "offline")
    if len(data.obs) == 0:
        raise FlockError("offline: the dataset has no transitions")
    if seeds is not None and not cls.batched:
        kw = dict(algo=algo, outcomes=outcomes, device=device, resume=resume, progress=progress)
        return one_by_one(
            lambda c, o, i: train_offline(c, data, o, init=i, logger=logger, on_eval=on_eval, **kw),
            "offline", cfg, out, seeds, init, resume,
        )  # fmt: skip
    data, outcomes = observed_rows(cfg, data), observed_outcomes(cfg, data, outcomes)
    batch = _batch("offline", cfg, out, seeds, logger)
    dev = torch.device(device)
    learner = cls.from_config(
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
    normalisation (with ``env.observe_radii``, its radii appended: :func:`observed_rows`);
    ``init`` may give one checkpoint per seed.
    """
    cls = algos.get(algo, "online")
    if seeds is not None and not cls.batched:
        kw = dict(algo=algo, dataset=dataset, device=device, resume=resume, progress=progress)
        return one_by_one(
            lambda c, o, i: train_online(c, o, init=i, logger=logger, on_eval=on_eval, **kw),
            "online", cfg, out, seeds, init, resume,
        )  # fmt: skip
    dataset = observed_rows(cfg, dataset)
    batch = _batch("online", cfg, out, seeds, logger)
    if dataset is not None and len(dataset.obs):
        mean, std = dataset.obs.mean(0), dataset.obs.std(0)
    else:
        mean, std = space_normalization(cfg)
    learner = cls.from_config(
        cfg, "online", device=torch.device(device), obs_mean=mean, obs_std=std, init=init,
        seeds=None if seeds is None else [r.seed for r in batch.runs],
    )  # fmt: skip
    metrics = run_online(
        learner, batch, dataset=dataset, resume=resume, show_progress=progress, on_eval=on_eval
    )
    return _result(metrics, seeds)
