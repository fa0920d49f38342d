"""Rollouts and the flocking metrics."""

import numpy as np
import pytest

from flock import metrics
from flock.config import EnvConfig
from flock.envs.boids import FlockEnv
from flock.pipeline.common import make_policy
from flock.rollout import ExpertPolicy, Policy, RandomPolicy, rollout


def test_rollout_arrays_replay_in_flockenv():
    cfg = EnvConfig()
    r = rollout(RandomPolicy(0), [7, 8, 9], cfg)
    assert r.obs.shape == (51, 3, 11) and r.positions.shape == (51, 3, 10, 2)
    assert r.actions.shape == r.rewards.shape == (50, 3)
    for e, s in enumerate([7, 8, 9]):
        env = FlockEnv(cfg)
        obs, _ = env.reset(seed=s)
        np.testing.assert_array_equal(obs, r.obs[0, e])
        for t in range(50):
            obs, rew, *_ = env.step(int(r.actions[t, e]))
            np.testing.assert_allclose(rew, r.rewards[t, e], atol=1e-12)
            np.testing.assert_allclose(env.positions, r.positions[t + 1, e], atol=1e-12)
        np.testing.assert_array_equal(obs, r.obs[50, e])


def test_expert_agrees_with_itself_and_beats_random():
    cfg = EnvConfig()
    expert = rollout(ExpertPolicy(), 100, cfg)
    rand = rollout(RandomPolicy(1), 100, cfg)
    assert metrics.expert_agreement(expert) == 1.0
    assert metrics.expert_agreement(rand) < 0.3
    # docs/spec.md, section 4 calibration: random about -1050, a* about -80 over 20 worlds, standard deviations
    # of 100 to 600 (1000 worlds here: random -900, expert -55)
    assert -1300 < rand.returns.mean() < -600
    assert -120 < expert.returns.mean() < -15
    m_e, m_r = metrics.flocking_metrics(expert, cfg), metrics.flocking_metrics(rand, cfg)
    assert set(m_e) == set(metrics.METRIC_KEYS)
    assert m_e["neighbour_fraction"] > m_r["neighbour_fraction"]
    assert m_e["alignment"] > m_r["alignment"]
    assert 0 <= m_e["polarization"] <= 1 and 0 <= m_e["separation_violations"] <= 1
    assert metrics.normalized_score(m_e["mean_reward"], m_r["mean_reward"], m_e["mean_reward"]) == 1.0


def test_epsilon_replaces_actions_reproducibly():
    a = rollout(ExpertPolicy(), 10, epsilon=0.5, seed=3)
    b = rollout(ExpertPolicy(), 10, epsilon=0.5, seed=3)
    np.testing.assert_array_equal(a.actions, b.actions)
    assert 0.4 < metrics.expert_agreement(a) < 0.7
    with pytest.raises(ValueError, match="epsilon"):
        rollout(ExpertPolicy(), 2, epsilon=1.5)


def test_metric_definitions_on_a_hand_made_rollout():
    cfg = EnvConfig()
    r = rollout(RandomPolicy(0), 1, cfg)
    r.obs[1:, 0, 2:4] = [1.0, 0.0]  # agent velocity
    r.obs[1:, 0, 4:6] = [0.0, 2.0]  # neighbours' mean velocity: orthogonal
    r.obs[1:, 0, 10] = 0
    r.obs[1:11, 0, 10] = 2
    assert metrics.neighbour_fraction(r) == pytest.approx(10 / 50)
    assert metrics.alignment(r) == pytest.approx(0.0)
    r.velocities[1:] = [1.0, 0.0]
    assert metrics.polarization(r) == pytest.approx(1.0)
    r.positions[1:, 0, :] = 25.0
    r.positions[1:, 0, 1:] = 40.0
    r.positions[5, 0, 3] = [25.5, 25.0]
    assert metrics.separation_violations(r, cfg) == pytest.approx(1 / 50)


def test_make_policy():
    assert isinstance(make_policy("expert"), Policy)
    assert make_policy("random", seed=1).name == "random"
    with pytest.raises(Exception, match="nor an existing checkpoint"):
        make_policy("no/such/file.pt")
