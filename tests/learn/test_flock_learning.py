"""Learning as a flock: k learners of one shared policy (docs/many_learners.md, "Learning as a flock")."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flock.config import EnvConfig
from flock.envs import AutoresetMode, FoldedLearnersEnv, LearnersVectorEnv
from flock.world.expert import action_outcomes, learner_outcomes
from flock.world.spaces import ACTIONS

from support.cli import invoke
from support.resume import run_straight_and_killed, same_outputs


def _worlds(k: int, e: int = 6, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    env = LearnersVectorEnv(e, EnvConfig(), learners=k)
    env.reset(seed=seed)
    for a in np.random.default_rng(seed).integers(0, 9, (3, e, k)):  # a few steps in: neighbours, walls
        env.step(a)
    return env.positions.copy(), env.velocities.copy()


def test_one_learners_outcomes_are_the_single_learner_outcomes() -> None:
    pos, vel = _worlds(1)
    rewards, obs = learner_outcomes(pos, vel, vel[:, :1], np.zeros(len(pos), np.int64), ACTIONS, EnvConfig())
    want_r, want_o = action_outcomes(pos, vel, EnvConfig())
    np.testing.assert_array_equal(rewards, want_r)
    np.testing.assert_array_equal(obs, want_o)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_a_learners_outcomes_keep_the_others_actions_and_give_the_step_taken(backend: str) -> None:
    cfg, k = EnvConfig(), 3
    pos, vel = _worlds(k)
    env = LearnersVectorEnv(len(pos), cfg, learners=k)
    env.reset(seed=0, options={"positions": pos, "velocities": vel})
    taken = np.random.default_rng(1).integers(0, 9, (len(pos), k))
    obs, reward, *_ = env.step(taken)
    rows = np.arange(len(pos))
    for i in range(k):
        r, o = learner_outcomes(pos, vel, ACTIONS[taken], np.full(len(pos), i), ACTIONS, cfg, backend=backend)
        np.testing.assert_allclose(r[rows, taken[:, i]], reward[:, i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(o[rows, taken[:, i]], obs[:, i], rtol=0, atol=1e-6)
        # another action of learner i moves learner i, not the others: its own next velocity differs
        other = (taken[:, i] + 1) % 9
        assert not np.allclose(o[rows, other], obs[:, i])


def test_outcomes_of_the_others_depend_on_their_stored_actions() -> None:
    cfg, k = EnvConfig(), 3
    pos, vel = _worlds(k)
    a = np.zeros((len(pos), k), np.int64)
    b = a.copy()
    b[:, 1] = 8  # learner 1 took another action
    ra, _ = learner_outcomes(pos, vel, ACTIONS[a], np.zeros(len(pos), np.int64), ACTIONS, cfg)
    rb, _ = learner_outcomes(pos, vel, ACTIONS[b], np.zeros(len(pos), np.int64), ACTIONS, cfg)
    assert not np.allclose(ra, rb)


def test_the_folded_env_is_the_learners_env_one_row_per_learner() -> None:
    cfg, k, e = EnvConfig(episode_steps=3, learners=3), 3, 4
    folded = FoldedLearnersEnv(e, cfg)
    plain = LearnersVectorEnv(e, cfg, learners=k, autoreset_mode=AutoresetMode.SAME_STEP)
    fo, _ = folded.reset(seed=list(range(e)))
    po, _ = plain.reset(seed=list(range(e)))
    assert folded.num_envs == e * k and fo.shape == (e * k, 11)
    np.testing.assert_array_equal(fo, po.reshape(e * k, -1))
    rng = np.random.default_rng(0)
    for _ in range(4):  # across an episode end
        a = rng.integers(0, 9, (e, k))
        fo, fr, ft, fu, finfo = folded.step(a.reshape(-1))
        po, pr, pt, pu, pinfo = plain.step(a)
        np.testing.assert_array_equal(fo, po.reshape(e * k, -1))
        np.testing.assert_array_equal(fr, pr.reshape(-1))
        np.testing.assert_array_equal(fu, np.repeat(pu, k))
        if pu.any():
            np.testing.assert_array_equal(finfo["final_obs"], pinfo["final_obs"].reshape(e * k, -1))


FEW_ONLINE = [
    "--set", "env.learners=3", "--set", "online.steps=480", "--set", "online.learning_starts=96",
    "--set", "online.eval_every=240", "--set", "online.eval_episodes=4", "--set", "evaluate.episodes=4",
    "--set", "online.num_envs=2", "--set", "online.checkpoint_every=96",
]  # fmt: skip


def test_online_training_with_three_learners_stores_every_learners_step_and_scores_as_a_flock(
    tmp_path,
) -> None:
    out = tmp_path / "run"
    r = invoke("train", "--stage", "online", "--out", out, "--no-progress", "--no-record", *FEW_ONLINE)
    assert r.exit_code == 0, r.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["final"]["learners"] == 3
    assert "flock_polarization" in metrics["final"]
    import torch

    ckpt = torch.load(out / "checkpoint.pt", weights_only=False)
    # 2 worlds of 3 learners: 6 rows a vector step, 480 learner-steps in all, every one stored
    assert ckpt["resume"]["buffer"]["obs"].shape[:2] == (1, 480)
    assert ckpt["resume"]["env"]["positions"].shape == (2, 10, 2)


def test_online_training_with_ten_learners_resumes_exactly_after_kill_9(tmp_path) -> None:
    import sys

    args = [sys.executable, "-m", "flock.cli", "train", "--stage", "online", "--no-progress", "--no-record",
            *FEW_ONLINE[:-2], "--set", "env.learners=10", "--set", "online.steps=2400",
            "--set", "online.eval_every=1200", "--set", "online.checkpoint_every=240"]  # fmt: skip
    straight, killed = run_straight_and_killed(args, tmp_path, wait_s=120)
    same_outputs(straight, killed)


@pytest.fixture(scope="module")
def three_learner_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("flock3")
    for name, extra in (("d3", []), ("c3", ["--actions", "continuous"])):
        r = invoke("generate", "--learners", "3", *extra, "--set", "generate.episodes=6", "--set",
                   "generate.shard_episodes=3", "--out", root / name, "--no-progress", "--no-record")  # fmt: skip
        assert r.exit_code == 0, r.output
    return root


def test_every_learners_backups_give_its_stored_step_at_the_action_it_took(three_learner_data) -> None:
    from flock.data.loader import load
    from flock.data.outcomes import outcomes_for_rows, velocity_outcomes

    tr = load(three_learner_data / "d3")
    assert np.bincount(tr.learner).tolist() == [300, 300, 300]
    rewards, next_obs = outcomes_for_rows(three_learner_data / "d3", tr, EnvConfig())
    rows = np.arange(len(tr))
    np.testing.assert_array_equal(rewards[rows, tr.actions], tr.rewards)
    np.testing.assert_array_equal(next_obs[rows, tr.actions], tr.next_obs)
    assert (rewards.max(1) > rewards.min(1)).mean() > 0.5  # the nine actions do differ
    ct = load(three_learner_data / "c3")
    taken = ct.actions.astype(np.float64)
    out = velocity_outcomes(three_learner_data / "c3", ct, np.stack([taken, -taken], 1), EnvConfig())
    np.testing.assert_array_equal(out.rewards[:, 0], ct.rewards)
    np.testing.assert_array_equal(out.next_obs[:, 0], ct.next_obs)


def test_a_flock_dataset_trains_bc_offline_and_td3bc_with_every_learners_rows(
    three_learner_data, tmp_path
) -> None:
    few = ["--set", "env.learners=3", "--set", "evaluate.episodes=4", "--no-progress", "--no-record"]
    d3, c3 = three_learner_data / "d3", three_learner_data / "c3"
    for args in (
        ["--stage", "bc", "--data", d3, "--out", tmp_path / "bc", "--set", "bc.epochs=1"],
        ["--stage", "offline", "--data", d3, "--init", tmp_path / "bc" / "model.pt", "--out", tmp_path / "off",
         "--set", "offline.steps=40", "--set", "offline.eval_every=40", "--set", "offline.eval_episodes=4"],
        ["--stage", "bc", "--algo", "cbc", "--data", c3, "--out", tmp_path / "cbc", "--set", "bc.epochs=1"],
        ["--stage", "offline", "--algo", "td3bc", "--data", c3, "--init", tmp_path / "cbc" / "model.pt",
         "--out", tmp_path / "td3bc", "--set", "offline.steps=20", "--set", "offline.eval_every=20",
         "--set", "offline.eval_episodes=4"],
    ):  # fmt: skip
        r = invoke("train", *args, *few)
        assert r.exit_code == 0, r.output
    final = json.loads((tmp_path / "off" / "metrics.json").read_text())["final"]
    assert final["learners"] == 3 and "largest_cluster_fraction" in final


def test_what_cannot_take_several_learners_yet_says_so_in_one_line(three_learner_data, tmp_path) -> None:
    from support.cli import one_line

    line = one_line(invoke("train", "--stage", "offline", "--algo", "td3bc", "--data", three_learner_data / "c3",
                           "--out", tmp_path / "x", "--set", "td3.actor_backups=true", "--no-progress"))  # fmt: skip
    assert "td3.actor_backups" in line and "3 learners" in line
    line = one_line(invoke("train", "--stage", "dagger", "--out", tmp_path / "y", "--set", "env.learners=3"))
    assert "--stage dagger" in line and "env.learners 3" in line
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
