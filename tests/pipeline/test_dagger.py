"""DAgger (flock train --stage dagger): the mixture policy, the rounds' datasets and policies, resume, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from flock.config import Config, apply_overrides
from flock.data.loader import load
from flock.data.reader import iter_episodes, scan
from flock.errors import FlockError
from flock.pipeline.dagger import round_folder, run_dagger
from flock.rollout import MixturePolicy, StatelessPolicy

from support.cli import invoke, one_line
from support.resume import same_outputs

TINY = ["dagger.rounds=3", "dagger.episodes=10", "dagger.eval_episodes=10", "bc.epochs=2", "evaluate.episodes=20"]


class Always(StatelessPolicy):
    """Always the same discrete action (or velocity)."""

    def __init__(self, action, kind="discrete"):
        self.action, self.action_kind, self.name = action, kind, "always"

    def act(self, obs, info):
        return np.repeat(np.asarray(self.action)[None], len(obs), axis=0)


def test_the_mixture_takes_the_expert_with_probability_beta():
    info = {"expert_action": np.full(4000, 3), "expert_velocity": np.ones((4000, 2))}
    obs = np.zeros((4000, 11), np.float32)
    assert (MixturePolicy(Always(5), 1.0, seed=0).act(obs, info) == 3).all()
    assert (MixturePolicy(Always(5), 0.0, seed=0).act(obs, info) == 5).all()
    share = (MixturePolicy(Always(5), 0.3, seed=0).act(obs, info) == 3).mean()
    assert 0.27 < share < 0.33
    cont = MixturePolicy(Always(np.array([-1.0, 0.0], np.float32), "continuous"), 0.5, seed=1)
    out = cont.act(obs, info)
    assert out.shape == (4000, 2) and out.dtype == np.float32
    assert set(np.unique(out[:, 0])) == {-1.0, 1.0}
    a, b = MixturePolicy(Always(5), 0.5), MixturePolicy(Always(5), 0.5)
    a.reseed(7), b.reseed(7)
    assert (a.act(obs, info) == b.act(obs, info)).all()
    with pytest.raises(ValueError, match="beta 1.5"):
        MixturePolicy(Always(5), 1.5)


def test_the_beta_schedule_falls_linearly_to_zero():
    d = Config().dagger
    assert [d.beta(r) for r in (0, 3, 15, 19)] == [1.0, 1.0 - 3 / 15, 0.0, 0.0]


def test_rounds_label_the_visited_states_on_fresh_worlds(tmp_path):
    cfg = apply_overrides(Config(), TINY)
    metrics = run_dagger(cfg, tmp_path / "run", progress=False)
    out = tmp_path / "run"
    firsts, behaviours = [], []
    for r in range(3):
        info = scan(round_folder(out, r) / "dataset")[0]
        meta = info.metadata
        assert int(meta["seed"]) == cfg.dagger.world_seed
        firsts.append(info.first_episode)
        behaviours.append(meta["behaviour_policy"])
        assert json.loads(meta["config"])["dagger"]["round"] == r
        assert json.loads(meta["config"])["dagger"]["beta"] == pytest.approx(cfg.dagger.beta(r))
        rows = load(round_folder(out, r) / "dataset")
        assert len(rows) == 10 * cfg.env.episode_steps
        if r == 0:
            assert (rows.actions == rows.expert_actions).all()  # round 0: a* alone
        else:
            assert (rows.actions != rows.expert_actions).any()  # the policy acted, and is not a*
    assert firsts == [0, 10, 20]  # episode i starts from world world_seed + i: no world, no number twice
    seeds = [ep.seed for r in range(3) for ep in iter_episodes(round_folder(out, r) / "dataset", world=False)]
    assert seeds == list(range(cfg.dagger.world_seed, cfg.dagger.world_seed + 30))
    assert behaviours[0] == "expert" and "round_01" in behaviours[2] and "0.866667" in behaviours[2]
    assert metrics["labels"] == 3 * 10 * cfg.env.episode_steps
    assert [row["labels"] for row in metrics["rounds"]] == [500, 1000, 1500]
    assert (out / "model.pt").read_bytes() == (round_folder(out, 2) / "bc" / "model.pt").read_bytes()
    assert len((out / "curve.csv").read_text().splitlines()) == 4 and (out / "curve.png").is_file()
    assert json.loads((out / "evaluation.json").read_text())["episodes"] == 20


@pytest.mark.parametrize("algo", ["bc", "cbc", "rbc"])
def test_a_warm_start_begins_from_the_last_rounds_weights(tmp_path, algo):
    from flock.learn import algos

    cfg = apply_overrides(Config(), [*TINY, "dagger.rounds=1", "bc.epochs=1"])
    run_dagger(cfg, tmp_path / "d", algo=algo, progress=False)
    last = round_folder(tmp_path / "d", 0) / "bc" / "model.pt"
    tr, val = load(round_folder(tmp_path / "d", 0) / "dataset", val_fraction=0.1, seed=1)
    other = apply_overrides(cfg, ["bc.seed=1"])  # another seed: other initial weights
    cls = algos.get(algo, "bc")
    warm = cls.from_config(other, "bc", device=torch.device("cpu"), train=tr, val=val, targets=None, init=last)
    fresh = cls.from_config(other, "bc", device=torch.device("cpu"), train=tr, val=val, targets=None)
    saved = torch.load(last, weights_only=True)["model"]
    state = warm.member(0).state_dict()
    assert state.keys() == saved.keys()
    assert all(torch.equal(state[k], saved[k]) for k in saved)
    assert not all(torch.equal(fresh.member(0).state_dict()[k], saved[k]) for k in saved)


def test_continuous_dagger_clones_a_star_c(tmp_path):
    cfg = apply_overrides(Config(), [*TINY, "dagger.rounds=2"])
    metrics = run_dagger(cfg, tmp_path / "c", algo="cbc", progress=False)
    rows = load(round_folder(tmp_path / "c", 1) / "dataset")
    assert rows.action_kind == "continuous"
    assert metrics["evaluation"]["action_kind"] == "continuous"


def test_a_killed_run_resumes_to_the_same_datasets_and_weights(tmp_path):
    args = [sys.executable, "-m", "flock.cli", "train", "--stage", "dagger", "--no-progress"]
    args += [a for s in [*TINY, "dagger.rounds=4"] for a in ("--set", s)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    subprocess.run([*args, "--out", str(straight)], check=True, capture_output=True, env=env, cwd=tmp_path)
    proc = subprocess.Popen([*args, "--out", str(killed)], env=env, cwd=tmp_path, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while not (round_folder(killed, 2) / "dataset").exists():  # round 2 has begun
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (killed / "model.pt").exists(), "the run finished before it could be killed"
    subprocess.run([*args, "--out", str(killed), "--resume"], check=True, capture_output=True, env=env, cwd=tmp_path)
    for r in range(4):
        a, b = round_folder(straight, r), round_folder(killed, r)
        shards = sorted(p.name for p in (a / "dataset").iterdir())
        assert shards == sorted(p.name for p in (b / "dataset").iterdir())
        for name in shards:
            assert (a / "dataset" / name).read_bytes() == (b / "dataset" / name).read_bytes(), (r, name)
        same_outputs(a / "bc", b / "bc")
    assert (straight / "metrics.json").read_bytes() == (killed / "metrics.json").read_bytes()
    assert (straight / "curve.csv").read_bytes() == (killed / "curve.csv").read_bytes()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--set", "dagger.beta_start=1.5"], "dagger.beta_start: must lie in [0, 1], got 1.5"),
        (["--set", "dagger.rounds=0"], "dagger.rounds: must be >= 1, got 0"),
        (["--algo", "ddqn"], "--stage dagger --algo ddqn: DAgger clones with bc, cbc, rbc"),
        (["--data", "somewhere"], "--stage dagger rolls out and labels its own datasets; drop --data"),
        (["--steps", "10"], "--steps is for offline and online; dagger runs for bc.epochs (and dagger.rounds)"),
    ],
)
def test_bad_dagger_options_are_one_line(tmp_path, extra, message):
    line = one_line(invoke("train", "--stage", "dagger", "--out", tmp_path / "d", "--no-progress", *extra))
    assert line == f"flock: error: {message}"


def test_resume_refuses_a_run_of_another_configuration(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no params.yaml: the defaults, as run_dagger's
    cfg = apply_overrides(Config(), [*TINY, "dagger.rounds=1"])
    run_dagger(cfg, tmp_path / "d", progress=False)
    other = apply_overrides(cfg, ["dagger.episodes=12"])
    with pytest.raises(FlockError, match=r"a DAgger run of another configuration \(dagger.episodes differ\)"):
        run_dagger(other, tmp_path / "d", resume=True, progress=False)
    with pytest.raises(FlockError, match="not empty; use --resume"):
        run_dagger(cfg, tmp_path / "d", progress=False)
    line = one_line(invoke("train", "--stage", "dagger", "--out", tmp_path / "d", "--resume", "--no-progress",
                           *[a for s in [*TINY, "dagger.rounds=1", "dagger.episodes=12"] for a in ("--set", s)]))  # fmt: skip
    assert "another configuration (dagger.episodes differ)" in line


def test_datasets_that_share_episode_numbers_cannot_be_matched_to_their_worlds(tmp_path):
    from flock.data.outcomes import outcomes_for_rows
    from flock.pipeline.generate import generate

    cfg = apply_overrides(Config(), ["generate.episodes=3", "generate.shard_episodes=3"])
    a, b = tmp_path / "a", tmp_path / "b"
    generate(cfg, a, progress=False)
    generate(apply_overrides(cfg, ["generate.seed=100"]), b, progress=False)
    with pytest.raises(FlockError, match=r"^episode 0 is in more than one of the given datasets"):
        outcomes_for_rows([a, b], load([a, b]), cfg.env)
    generate(apply_overrides(cfg, ["generate.seed=100"]), tmp_path / "c", progress=False, first_episode=3)
    rewards, _ = outcomes_for_rows([a, tmp_path / "c"], load([a, tmp_path / "c"]), cfg.env)
    assert rewards.shape == (6 * cfg.env.episode_steps, 9)
