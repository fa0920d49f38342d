"""The algorithm registry: one file per algorithm in this folder, one line per algorithm here.

A checkpoint records its algorithm's name; :func:`load_policy` dispatches on it. Importing
the registry imports every algorithm (and torch): callers that only need ``flock --help``
import it inside the function that trains or loads.
"""

from __future__ import annotations

from pathlib import Path

from flock.errors import FlockError
from flock.learn.algorithm import Algorithm
from flock.learn.algos.bc import BC
from flock.learn.algos.cbc import ContinuousBC
from flock.learn.algos.ddqn import DoubleDQN
from flock.learn.algos.dqn import DQN
from flock.learn.algos.drqn import DRQN
from flock.learn.algos.rbc import RecurrentBC
from flock.learn.algos.td3 import DDPG, TD3, TD3BC
from flock.rollout import Policy

#: name -> the class that runs it.
ALGORITHMS: dict[str, type[Algorithm]] = {
    "bc": BC,
    "ddqn": DoubleDQN,
    "dqn": DQN,
    "cbc": ContinuousBC,
    "td3bc": TD3BC,
    "td3": TD3,
    "ddpg": DDPG,
    "rbc": RecurrentBC,
    "drqn": DRQN,
}
#: The algorithm each stage runs unless ``--algo`` says otherwise.
DEFAULT_ALGOS = {"bc": "bc", "offline": "ddqn", "online": "ddqn"}


def get(name: str, stage: str | None = None) -> type[Algorithm]:
    """The class registered as ``name``; with ``stage``, one that can run it. Bad names get one line."""
    if name not in ALGORITHMS:
        raise FlockError(f"--algo {name}: choose one of {', '.join(ALGORITHMS)}")
    cls = ALGORITHMS[name]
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
