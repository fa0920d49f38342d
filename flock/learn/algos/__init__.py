"""The algorithm registry: one file per algorithm in this folder, one line per algorithm here.

A checkpoint records its algorithm's name; :func:`load_policy` dispatches on it.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from flock.errors import FlockError
from flock.learn.algorithm import Algorithm
from flock.rollout import Policy

#: name -> "module:Class", imported only when asked for (torch loads with them).
ALGORITHMS: dict[str, str] = {
    "bc": "flock.learn.algos.bc:BC",
    "ddqn": "flock.learn.algos.ddqn:DoubleDQN",
    "dqn": "flock.learn.algos.dqn:DQN",
    "cbc": "flock.learn.algos.cbc:ContinuousBC",
    "td3bc": "flock.learn.algos.td3:TD3BC",
    "td3": "flock.learn.algos.td3:TD3",
    "ddpg": "flock.learn.algos.td3:DDPG",
    "rbc": "flock.learn.algos.rbc:RecurrentBC",
    "drqn": "flock.learn.algos.drqn:DRQN",
}
#: The algorithm each stage runs unless ``--algo`` says otherwise.
DEFAULT_ALGOS = {"bc": "bc", "offline": "ddqn", "online": "ddqn"}


def get(name: str, stage: str | None = None) -> type[Algorithm]:
    """The class registered as ``name``; with ``stage``, one that can run it. Bad names get one line."""
    if name not in ALGORITHMS:
        raise FlockError(f"--algo {name}: choose one of {', '.join(ALGORITHMS)}")
    module, _, cls_name = ALGORITHMS[name].partition(":")
    cls = getattr(importlib.import_module(module), cls_name)
    if stage is not None and stage not in cls.stages:
        raise FlockError(
            f"--algo {name} runs stage{'s' * (len(cls.stages) > 1)} {', '.join(cls.stages)}, not --stage {stage}"
        )
    return cls


def load_policy(path: str | Path, device: str = "cpu") -> Policy:
    """The greedy policy of a checkpoint of any algorithm and stage: its algorithm rebuilds it."""
    from flock.learn.checkpoint import load_checkpoint

    ckpt = load_checkpoint(path, device)
    if ckpt["algo"] not in ALGORITHMS:
        raise FlockError(f"{path}: written by algorithm {ckpt['algo']!r}, which this flock does not know")
    return get(ckpt["algo"]).policy_from_checkpoint(ckpt, path, device)
