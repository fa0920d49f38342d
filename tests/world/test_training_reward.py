"""The training reward (docs/rewards.md): the world's by default, the paper's reweighted, or ``flocking``."""

from __future__ import annotations

import numpy as np
import pytest

from flock.config import ConfigError, EnvConfig, RewardConfig
from flock.envs import FlockEnv, FlockVectorEnv, LearnersVectorEnv
from flock.world.reward import flocking_terms, is_world_reward, training_reward

from support.cli import invoke, one_line

ENV = EnvConfig()


def obs(p=(25.0, 25.0), v=(1.0, 0.0), a=(0.0, 0.0), c=(0.0, 0.0), s=(0.0, 0.0), n=0.0) -> np.ndarray:
    return np.array([*p, *v, *a, *c, *s, n])


def steps(reward: RewardConfig | None, worlds: int = 16, label: bool = False) -> dict[str, np.ndarray]:
    """Random actions in ``worlds`` worlds for one episode: every step's reward, world reward, terms, next obs."""
    env = FlockVectorEnv(worlds, reward=reward, autoreset_mode="SameStep", label_expert=label)
    _, info = env.reset(seed=3)
    rng = np.random.default_rng(0)
    out: dict[str, list] = {"reward": [], "world": [], "eps_f": [], "eps_g": [], "obs": []}
    for _ in range(ENV.episode_steps):
        action = info["expert_action"] if label else rng.integers(0, 9, worlds)
        next_obs, r, _, truncated, info = env.step(action)
        out["reward"].append(r)
        out["world"].append(info.get("world_reward", r))
        out["eps_f"].append(info["eps_f"])
        out["eps_g"].append(info["eps_g"])
        out["obs"].append(np.where(truncated[:, None], info.get("final_obs", next_obs), next_obs))
    return {k: np.stack(v) for k, v in out.items()}


def test_the_default_is_the_worlds_reward_bit_for_bit():
    assert is_world_reward(RewardConfig(), ENV)
    assert not is_world_reward(RewardConfig(), EnvConfig(w_f=2.0))
    plain, default = steps(None), steps(RewardConfig())
    assert np.array_equal(plain["reward"], default["reward"])
    world = np.arange(3.0)
    assert training_reward(RewardConfig(), ENV, world, world, world, np.zeros((3, 11))) is world


def test_a_reweighted_paper_reward_weights_the_worlds_terms():
    only_f = steps(RewardConfig(w_g=0.0))
    assert np.array_equal(only_f["reward"], only_f["eps_f"])
    only_g = steps(RewardConfig(w_f=0.0, w_g=2.0))
    assert np.array_equal(only_g["reward"], 2.0 * only_g["eps_g"])
    assert np.array_equal(only_f["world"], steps(None)["reward"])  # the world's reward rides in info
    assert (only_g["eps_g"] < 0).any() and (only_f["eps_f"] < 0).any()


def test_each_flocking_term_by_hand():
    ro, ri = ENV.outer_radius, ENV.inner_radius
    alone = flocking_terms(obs(p=(28.0, 29.0)), ENV)
    assert alone["isolation"] == pytest.approx(-(ENV.grouping_offset + 5.0))
    assert alone["alignment"] == alone["cohesion"] == alone["separation"] == 0.0
    with_one = flocking_terms(obs(v=(1.0, 0.0), a=(-0.5, 0.0), c=(3.0, 4.0), n=1.0), ENV)
    assert with_one["alignment"] == pytest.approx(-2.0)  # heading against the neighbours
    assert with_one["cohesion"] == pytest.approx(-5.0 / ro)
    assert with_one["separation"] == 0.0 and with_one["isolation"] == 0.0
    crowded = flocking_terms(obs(v=(1.0, 1.0), a=(0.3, 0.3), s=(ri / 2, 0.0), n=2.0), ENV)
    assert crowded["alignment"] == pytest.approx(0.0, abs=1e-12)
    assert crowded["separation"] == pytest.approx(-0.5)
    still = flocking_terms(obs(v=(0.0, 0.0), a=(1.0, 0.0), n=1.0), ENV)
    assert still["alignment"] == -1.0  # no heading: cos counts as 0


def test_the_flocking_reward_is_the_weighted_terms_of_the_next_observation():
    cfg = RewardConfig(kind="flocking", alignment=0.5, cohesion=2.0, separation=3.0, isolation=0.25)
    got = steps(cfg)
    t = flocking_terms(got["obs"], ENV)
    want = 0.5 * t["alignment"] + 2.0 * t["cohesion"] + 3.0 * t["separation"] + 0.25 * t["isolation"]
    np.testing.assert_allclose(got["reward"], want, rtol=1e-5, atol=1e-5)  # from the float32 observations
    assert not np.allclose(got["reward"], got["world"])


def test_a_star_flocks_on_the_flocking_reward():
    flocking = RewardConfig(kind="flocking")
    expert, random = steps(flocking, 64, label=True), steps(flocking, 64)
    assert expert["reward"].sum(0).mean() > 3 * random["reward"].sum(0).mean()  # both negative


def test_the_single_env_returns_the_same_reward():
    cfg = RewardConfig(kind="flocking")
    env, venv = FlockEnv(reward=cfg), FlockVectorEnv(1, reward=cfg)
    env.reset(seed=5), venv.reset(seed=5)
    for a in (0, 4, 8, 2):
        _, r, _, _, info = env.step(a)
        _, rv, _, _, infov = venv.step(np.array([a]))
        assert r == pytest.approx(rv[0]) and info["world_reward"] == pytest.approx(infov["world_reward"][0])


def test_several_learners_refuse_another_reward_in_one_line():
    with pytest.raises(ConfigError, match=r"reward.kind: flocking .* is built for one learner, got env.learners 3"):
        LearnersVectorEnv(2, learners=3, reward=RewardConfig(kind="flocking"))
    LearnersVectorEnv(2, learners=3, reward=RewardConfig())  # the world's reward is theirs
    one = LearnersVectorEnv(2, learners=1, reward=RewardConfig(w_g=0.0))
    one.reset(seed=0)
    _, r, _, _, info = one.step(np.zeros((2, 1), np.int64))
    assert np.array_equal(r, info["eps_f"])


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--set", "reward.kind=imitation"], "reward.kind: must be paper or flocking, got 'imitation'"),
        (["--set", "reward.w_f=-1"], "reward.w_f: must be >= 0, got -1.0"),
        (["--set", "reward.cohesion=-0.5"], "reward.cohesion: must be >= 0, got -0.5"),
        (
            ["--set", "reward.kind=flocking", "--set", "env.learners=3"],
            "reward.kind: flocking (alignment 1, cohesion 1, separation 1, isolation 1) is built for one learner, "
            "got env.learners 3; several learners train on the world's reward (reward.kind paper with env.w_f and "
            "env.w_g)",
        ),
    ],
)
def test_bad_rewards_are_one_line(tmp_path, extra, message):
    line = one_line(invoke("train", "--stage", "online", "--out", tmp_path / "o", "--no-progress", *extra))
    assert line == f"flock: error: {message}"
