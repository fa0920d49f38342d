"""``flock data info``: a dataset's counts, return statistics, actions and metadata."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from flock import records
from flock.data.loader import _one_kind, _one_learners, _shard_transitions
from flock.data.reader import scan
from flock.data.schema import DATASET_KEYS
from flock.world import sim


def summarize(paths: str | Path | Iterable[str | Path]) -> dict[str, Any]:
    """Summary of a dataset (with pandas): counts, return statistics, actions, agreement with a*, metadata.

    ``action_kind`` says which actions the dataset holds. Discrete: ``action_histogram``
    (steps per action index) and ``expert_agreement``, the fraction of steps whose
    action is a*. Continuous: ``action_histogram`` is empty, ``action_velocity_mean``
    and ``action_velocity_std`` (population) give the velocity taken, per coordinate, and
    ``expert_agreement`` is the fraction of steps whose velocity is nearest to a*'s
    (:func:`flock.records.nearest_discrete`). ``expert_action_histogram`` counts a* in both.

    ``learners`` is k, the learners of each episode (FlockError if the datasets differ);
    ``episodes`` counts episodes, ``steps`` and every per-step figure count each learner's
    steps, the return statistics each learner's episodes.
    """
    import pandas as pd

    infos = scan(paths)
    kind = _one_kind(infos)
    learners = _one_learners(infos)
    frames = []
    velocities = []
    for info in infos:
        tr, lengths = _shard_transitions(info)
        if kind == "continuous":
            velocities.append(tr.actions)
        frames.append(
            pd.DataFrame(
                {
                    "dataset_id": info.dataset_id,
                    "episode": tr.episode,
                    "learner": tr.learner,
                    "reward": tr.rewards,
                    "eps_f": tr.eps_f,
                    "eps_g": tr.eps_g,
                    "action": tr.actions if kind == "discrete" else records.nearest_discrete(tr.actions),
                    "expert_action": tr.expert_actions,
                    "file": info.path.name,
                }
            )
        )
    df = pd.concat(frames, ignore_index=True)
    per_episode = df.groupby(["file", "episode", "learner"], sort=False)["reward"].sum()
    ehist = df["expert_action"].value_counts().reindex(range(sim.N_ACTIONS), fill_value=0)
    actions: dict[str, Any] = {"action_kind": kind}
    if kind == "discrete":
        hist = df["action"].value_counts().reindex(range(sim.N_ACTIONS), fill_value=0)
        actions["action_histogram"] = [int(x) for x in hist.to_numpy()]
    else:
        v = np.concatenate(velocities).astype(np.float64)
        actions["action_histogram"] = []
        actions["action_velocity_mean"] = [float(x) for x in v.mean(0)]
        actions["action_velocity_std"] = [float(x) for x in v.std(0)]
    datasets = []
    for key in dict.fromkeys(i.dataset_key for i in infos):
        info = next(i for i in infos if i.dataset_key == key)
        meta = info.metadata
        entry: dict[str, Any] = {k: meta[k] for k in DATASET_KEYS if k != "config"}
        entry["action_kind"] = info.action_kind
        entry["num_learners"] = info.learners
        entry["config"] = json.loads(meta["config"])
        entry["files"] = sum(1 for i in infos if i.dataset_key == key)
        datasets.append(entry)
    return {
        "files": len(infos),
        "episodes": int(len(per_episode)) // learners,
        "learners": learners,
        "steps": int(len(df)),
        "return_mean": float(per_episode.mean()),
        "return_std": float(per_episode.std(ddof=0)),
        "return_min": float(per_episode.min()),
        "return_max": float(per_episode.max()),
        "reward_per_step": float(df["reward"].mean()),
        "eps_f_per_step": float(df["eps_f"].mean()),
        "eps_g_per_step": float(df["eps_g"].mean()),
        "expert_agreement": float((df["action"] == df["expert_action"]).mean()),
        **actions,
        "expert_action_histogram": [int(x) for x in ehist.to_numpy()],
        "datasets": datasets,
    }
