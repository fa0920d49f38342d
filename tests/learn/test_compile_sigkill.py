"""A compiled ``flock train`` killed with SIGKILL and resumed from the command line equals an uninterrupted one.

Three processes share one compile cache (the first compiles, the others load the
graphs from it), so this also holds a cold-cache run equal to warm-cache runs.
"""

from __future__ import annotations

import json
import sys

import pytest

from flock.learn.compile import torch_can_compile

from support.resume import run_straight_and_killed, same_outputs

pytestmark = pytest.mark.skipif(not torch_can_compile(), reason="this torch cannot compile a training step")

SETS = [
    "online.compile=on", "online.eval_episodes=3", "td3.eval_episodes=3", "evaluate.episodes=3", "online.steps=4000", "online.num_envs=4",
    "online.learning_starts=100", "online.checkpoint_every=400", "online.eval_every=500", "ddqn.eps_decay_steps=2000",
]  # fmt: skip


@pytest.mark.parametrize("algo", ["ddqn", "td3"])
def test_sigkill_of_a_compiled_run_then_resume(tmp_path, algo):
    sets = [*SETS, f"online.compile_cache={tmp_path / 'cache'}"]
    if algo == "td3":
        sets += ["td3.random_steps=200", "td3.batch_size=16"]
    args = [sys.executable, "-m", "flock.cli", "train", "--stage", "online", "--algo", algo]
    args += ["--no-progress", "--no-record"]
    for s in sets:
        args += ["--set", s]
    straight, killed = run_straight_and_killed(args, tmp_path, wait_s=300)
    same_outputs(straight, killed)
    assert json.loads((killed / "timing.json").read_text())["compiled"] is True
