"""The expert's labels as learners use them: relabelling stored worlds, soft targets."""

import numpy as np
import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.config import EnvConfig, load_config
from flock.data import outcomes
from flock.data.dataset import load
from flock.errors import FlockError
from flock.pipeline.train import bc_targets
from flock.world import expert


def test_soft_targets_share_probability_between_near_ties():
    r = np.array([[0.0, -0.01, -5.0, -5.0, -5.0, -5.0, -5.0, -5.0, -5.0]])
    p = expert.soft_targets(r, 0.1)
    np.testing.assert_allclose(p.sum(), 1.0)
    assert p[0, 0] > p[0, 1] > 0.4 and p[0, 2] < 1e-20
    hard = expert.soft_targets(r, 1e-4)
    assert hard[0, 0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="temperature"):
        expert.soft_targets(r, 0.0)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "d"
    args = [
        "generate",
        "--episodes",
        "6",
        "--epsilon",
        "0.5",
        "--out",
        str(out),
        "--no-progress",
        "--no-record",
    ]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    return out


def test_relabelled_outcomes_agree_with_the_stored_transitions(dataset):
    cfg = EnvConfig()
    episode, step, rewards, next_obs = outcomes.dataset_action_outcomes(dataset, cfg)
    tr = load(dataset)
    np.testing.assert_array_equal(episode, tr.episode)
    np.testing.assert_array_equal(step, tr.step)
    rows = np.arange(len(tr))
    np.testing.assert_allclose(rewards[rows, tr.actions], tr.rewards, atol=1e-12)  # the action taken
    np.testing.assert_allclose(next_obs[rows, tr.actions], tr.next_obs, atol=1e-6)  # and where it led
    assert next_obs.shape == (len(tr), 9, 11) and next_obs.dtype == np.float32
    np.testing.assert_array_equal(rewards.argmax(1)[rewards.max(1) - np.sort(rewards, 1)[:, -2] > 1e-9],
                                  tr.expert_actions[rewards.max(1) - np.sort(rewards, 1)[:, -2] > 1e-9])  # fmt: skip


def test_outcomes_for_rows_follow_any_order_and_refuse_foreign_rows(dataset):
    tr = load(dataset)
    _, _, rewards, next_obs = outcomes.dataset_action_outcomes(dataset, EnvConfig())
    pick = np.random.default_rng(0).permutation(len(tr))[:50]
    sub = tr.select(pick)
    r, o = outcomes.outcomes_for_rows(dataset, sub, EnvConfig())
    np.testing.assert_array_equal(r, rewards[pick])
    np.testing.assert_array_equal(o, next_obs[pick])
    sub.step[0] = 10_000  # a row the dataset does not hold
    with pytest.raises(FlockError, match="do not cover"):
        outcomes.outcomes_for_rows(dataset, sub, EnvConfig())


def test_bc_targets_follow_the_training_rows_of_a_split(dataset):
    cfg = load_config(None, ["cloning.label_temperature=0.05"])
    tr, val = load(dataset, val_fraction=0.3, seed=1)
    targets = bc_targets([dataset], tr, cfg)
    assert targets.shape == (len(tr), 9)
    assert np.mean(targets.argmax(1) == tr.expert_actions) > 0.95


def test_lookahead_values_match_a_brute_force_search_on_the_reference_maths():
    from flock.world import sim

    cfg = EnvConfig()
    rng = np.random.default_rng(7)
    worlds = [sim.initial_state(rng, cfg) for _ in range(3)]
    pos, vel = np.stack([w[0] for w in worlds]), np.stack([w[1] for w in worlds])
    gamma = 0.9
    want = np.empty((3, 9))
    for a in range(9):
        first = sim.transition(pos, vel, np.full(3, a), cfg)
        best_next = np.max(
            [sim.transition(first.positions, first.velocities, np.full(3, b), cfg).reward for b in range(9)],
            axis=0,
        )
        want[:, a] = first.reward + gamma * best_next
    got = expert.lookahead_values(pos, vel, cfg, depth=2, gamma=gamma)
    np.testing.assert_allclose(got, want, atol=1e-9)
    np.testing.assert_array_equal(expert.lookahead_values(pos, vel, cfg, 2, gamma, chunk=1), got)
    np.testing.assert_allclose(
        expert.lookahead_values(pos, vel, cfg, 1, gamma), expert.label(pos, vel, cfg).rewards
    )
    with pytest.raises(ValueError, match="depth"):
        expert.lookahead_values(pos, vel, cfg, 0, gamma)
