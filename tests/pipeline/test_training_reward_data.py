"""Stored rewards against the training reward (docs/rewards.md): recomputed from the rows, or one line."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from flock.config import Config, apply_overrides
from flock.data.loader import load
from flock.data.outcomes import outcomes_for_rows
from flock.errors import FlockError
from flock.pipeline.generate import generate
from flock.pipeline.rewards import outcomes_reward, stored_weights, with_training_reward
from flock.world.reward import flocking_terms

from support.cli import invoke, one_line

SMALL = ["generate.episodes=4", "generate.epsilon=0.3", "generate.shard_episodes=4"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("rewards") / "d"
    generate(apply_overrides(Config(), SMALL), out, progress=False)
    return out


@pytest.fixture(scope="module")
def reweighted(tmp_path_factory):
    """A dataset written by a world whose own reward weights eps_f twice."""
    out = tmp_path_factory.mktemp("rewards") / "w"
    generate(apply_overrides(Config(), [*SMALL, "env.w_f=2.0"]), out, progress=False)
    return out


def test_a_dataset_records_the_reward_it_stores(dataset, reweighted):
    assert stored_weights([dataset]) == {(1.0, 1.0)}
    assert stored_weights([reweighted]) == {(2.0, 1.0)}
    rows = load(reweighted)
    np.testing.assert_array_equal(rows.rewards, 2.0 * rows.eps_f + rows.eps_g)


def test_the_stored_rewards_are_kept_when_they_are_the_training_reward(dataset):
    rows = load(dataset)
    assert with_training_reward(rows, [dataset], Config()) is rows


def test_another_reward_is_recomputed_from_the_stored_rows(dataset, reweighted):
    rows = load(dataset)
    only_f = with_training_reward(rows, [dataset], apply_overrides(Config(), ["reward.w_g=0"]))
    np.testing.assert_array_equal(only_f.rewards, rows.eps_f)
    flocking = with_training_reward(rows, [dataset], apply_overrides(Config(), ["reward.kind=flocking"]))
    t = flocking_terms(rows.next_obs, Config().env)
    np.testing.assert_allclose(flocking.rewards, sum(t.values()))
    assert not np.allclose(flocking.rewards, rows.rewards)
    other = load(reweighted)  # written with env.w_f 2, trained on this config's world reward (w_f 1)
    np.testing.assert_array_equal(with_training_reward(other, [reweighted], Config()).rewards, other.eps_f + other.eps_g)


def test_every_actions_outcomes_take_the_flocking_reward(dataset):
    rows = load(dataset)
    outcomes = outcomes_for_rows([dataset], rows, Config().env)
    assert outcomes_reward(outcomes, Config(), "offline") is outcomes
    rewards, next_obs = outcomes_reward(outcomes, apply_overrides(Config(), ["reward.kind=flocking"]), "offline")
    assert rewards.shape == (len(rows), 9) and next_obs is outcomes[1]
    np.testing.assert_allclose(rewards, sum(flocking_terms(next_obs, Config().env).values()))
    with pytest.raises(FlockError, match="cannot train on paper \\(w_f 1, w_g 0\\)"):
        outcomes_reward(outcomes, apply_overrides(Config(), ["reward.w_g=0"]), "offline")


def test_offline_backups_of_a_reweighted_reward_are_one_line(tmp_path, dataset):
    args = ["train", "--stage", "offline", "--data", dataset, "--out", tmp_path / "o", "--no-progress"]
    line = one_line(invoke(*args, "--set", "reward.w_g=0"))
    assert line.startswith("flock: error: reward: the offline stage backs up actions stepped again from the stored")
    assert not (tmp_path / "o" / "model.pt").exists()


def test_online_learning_trains_on_the_configured_reward(tmp_path):
    # With no update before the run ends, both runs act alike: only the reward they sum differs.
    common = ["--no-progress", "--no-record", "--set", "online.steps=500", "--set", "online.learning_starts=600",
              "--set", "online.eval_every=500", "--set", "online.eval_episodes=2", "--set", "evaluate.episodes=2",
              "--set", "online.num_envs=4"]  # fmt: skip
    returns = {}
    for name, extra in (("paper", []), ("eps_g", ["--set", "reward.w_f=0"])):
        out = tmp_path / name
        result = invoke("train", "--stage", "online", "--out", out, *common, *extra)
        assert result.exit_code == 0, result.output
        with open(out / "curve.csv", newline="") as f:
            returns[name] = float(list(csv.DictReader(f))[-1]["train_return"])
        assert "final" in json.loads((out / "metrics.json").read_text())
    assert returns["eps_g"] > returns["paper"]  # the paper's reward adds eps_f <= 0 to the same steps
