"""Exact resume of every stage: killed at a checkpoint, resumed, the outputs equal an uninterrupted run's.

Each stage is crashed right after its k-th checkpoint (k = 1, 2), resumed with
``resume=True``, and compared with a run that never stopped: the policy's weights
tensor by tensor, ``metrics.json`` and ``curve.csv`` byte for byte. One more test
kills ``flock train`` with SIGKILL, as a user's crash would, and resumes it from
the command line.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

from flock.config import load_config
from flock.errors import FlockError
from flock.learn import drivers, train

from support.resume import run_straight_and_killed, same_outputs

torch.set_num_threads(1)


class Killed(BaseException):
    """Stands for a kill: nothing in flock catches it."""


def cfg(*extra: str):
    return load_config(
        None,
        [
            "bc.eval_episodes=3", "offline.eval_episodes=3", "online.eval_episodes=3", "evaluate.episodes=3", "bc.epochs=5", "bc.patience=10",
            "offline.steps=90", "offline.eval_every=30", "ddqn.offline_batch_size=32", "td3.offline_batch_size=32",
            "online.steps=300", "online.num_envs=7", "online.learning_starts=40",
            "online.checkpoint_every=70", "online.eval_every=50", "ddqn.target_update=60", "drqn.target_update=60",
            "ddqn.eps_decay_steps=200", "drqn.eps_decay_steps=200", *extra,
        ],
    )  # fmt: skip


def run_stage(stage: str, out: Path, data, outcomes, resume: bool = False):
    c = cfg()
    if stage == "bc":
        idx = data.episode < 22
        return train.train_bc(c, data.select(idx), data.select(~idx), out, resume=resume)
    if stage == "offline":
        return train.train_offline(c, data, out, outcomes=outcomes, resume=resume)
    return train.train_online(c, out, resume=resume)


@pytest.fixture(scope="module")
def straight(tmp_path_factory, tiny_data, tiny_outcomes):
    root = tmp_path_factory.mktemp("straight")
    return {
        s: (run_stage(s, root / s, tiny_data, tiny_outcomes), root / s)[1]
        for s in ("bc", "offline", "online")
    }


@pytest.mark.parametrize("stage", ["bc", "offline", "online"])
@pytest.mark.parametrize("crash_after", [1, 2])
def test_a_crashed_run_resumes_to_the_same_bytes(
    stage, crash_after, tmp_path, monkeypatch, straight, tiny_data, tiny_outcomes
):
    real = drivers.save_checkpoint
    calls = {"n": 0}

    def crash(path, **kw):
        real(path, **kw)
        if Path(path).name == "checkpoint.pt":
            calls["n"] += 1
            if calls["n"] == crash_after:
                raise Killed

    monkeypatch.setattr(drivers, "save_checkpoint", crash)
    out = tmp_path / stage
    with pytest.raises(Killed):
        run_stage(stage, out, tiny_data, tiny_outcomes)
    monkeypatch.undo()
    assert not (out / "model.pt").exists() and not (out / "metrics.json").exists()
    run_stage(stage, out, tiny_data, tiny_outcomes, resume=True)
    same_outputs(straight[stage], out)


def test_the_comparison_can_fail(tmp_path, straight, tiny_data, tiny_outcomes):
    """A run that differs (another seed) is caught by the same comparison."""
    other = cfg("offline.seed=1")
    train.train_offline(other, tiny_data, tmp_path / "o", outcomes=tiny_outcomes)
    with pytest.raises(AssertionError):
        same_outputs(straight["offline"], tmp_path / "o")


def test_resume_refuses_another_algorithm(tmp_path, tiny_data, tiny_outcomes):
    c = cfg()
    train.train_offline(c, tiny_data, tmp_path / "o", outcomes=tiny_outcomes)
    with pytest.raises(FlockError, match="--algo ddqn, cannot resume --algo dqn"):
        train.train_offline(c, tiny_data, tmp_path / "o", outcomes=tiny_outcomes, algo="dqn", resume=True)


def test_sigkill_then_resume_from_the_command_line(tmp_path):
    sets = [
        "bc.eval_episodes=3", "offline.eval_episodes=3", "online.eval_episodes=3", "evaluate.episodes=3", "online.steps=4000", "online.num_envs=4",
        "online.learning_starts=100", "online.checkpoint_every=400", "online.eval_every=500",
        "ddqn.eps_decay_steps=2000", "drqn.eps_decay_steps=2000",
    ]  # fmt: skip
    args = [sys.executable, "-m", "flock.cli", "train", "--stage", "online", "--no-progress", "--no-record"]
    for s in sets:
        args += ["--set", s]
    straight, killed = run_straight_and_killed(args, tmp_path, wait_s=120)
    same_outputs(straight, killed)
