"""Unit tests of the boid rules, observation, reward and expert, and of the kernels against the reference."""

import math

import numpy as np
import pytest

from flock.config import EnvConfig
from flock.world import sim
from flock.world.dynamics import Dynamics

from support.worlds import dense_worlds, random_worlds

ONLY = dict(alignment_strength=0.0, cohesion_strength=0.0, separation_strength=0.0, border_strength=0.0)


def one(pos, vel):
    return np.array(pos, float)[None], np.array(vel, float)[None]


def step(cfg, pos, vel, agent_vel):
    p, v = one(pos, vel)
    new_p, new_v = sim.step_worlds(p, v, np.array([agent_vel], float), cfg)
    return new_p[0], new_v[0]


def unit(x):
    x = np.asarray(x, float)
    return x / np.linalg.norm(x)


def test_cohesion_pulls_towards_the_centre_of_mass():
    cfg = EnvConfig(**{**ONLY, "cohesion_strength": 0.005})
    pos = [[25, 25], [30, 25], [30, 31]]
    vel = [[0, 0], [0, 1], [0, 1]]
    _, v = step(cfg, pos, vel, [0, 0])
    # boid 1 sees members 0 and 2 (distances 5 and 6)
    centre = (np.array([25, 25]) + np.array([30, 31])) / 2
    np.testing.assert_allclose(v[1], unit(np.array([0, 1]) + 0.005 * (centre - [30, 25])), atol=1e-15)


def test_separation_is_a_sum_not_a_mean():
    cfg = EnvConfig(**{**ONLY, "separation_strength": 0.1})
    pos = [[25, 25], [26, 25], [25, 26.5]]  # boid 1 has both others within R_i = 3
    vel = [[0, 0], [0, 1], [1, 0]]
    _, v = step(cfg, pos, vel, [0, 0])
    away = (np.array([26, 25]) - [25, 25]) + (np.array([26, 25]) - [25, 26.5])
    np.testing.assert_allclose(v[1], unit(np.array([0, 1]) + 0.1 * away), atol=1e-15)


@pytest.mark.parametrize("update", ["sequential", "synchronous"])
def test_alignment_sees_updated_velocities_only_in_sequential_order(update):
    cfg = EnvConfig(**{**ONLY, "alignment_strength": 0.3, "update": update})
    pos = [[20, 20], [25, 20], [25, 24]]  # boid 1 and boid 2 both see the agent and each other
    vel = [[0, 1], [1, 0], [0, -1]]
    action = [-1, 0]
    _, v = step(cfg, pos, vel, action)
    seen_agent = action if update == "sequential" else vel[0]
    v1 = unit(np.array(vel[1]) + 0.3 * ((np.array(seen_agent) + vel[2]) / 2 - vel[1]))
    seen_1 = v1 if update == "sequential" else vel[1]
    v2 = unit(np.array(vel[2]) + 0.3 * ((np.array(seen_agent) + seen_1) / 2 - vel[2]))
    np.testing.assert_allclose(v[1], v1, atol=1e-15)
    np.testing.assert_allclose(v[2], v2, atol=1e-15)


def test_border_push_is_strict_and_per_coordinate():
    cfg = EnvConfig(**{**ONLY, "border_strength": 0.5})
    pos = [[25, 25], [5, 45], [40, 10]]  # boid 2 sits exactly on both thresholds: no push
    vel = [[0, 0], [0, 0], [0, 1]]
    _, v = step(cfg, pos, vel, [0, 0])
    np.testing.assert_allclose(v[1], unit([0.5, -0.5]), atol=1e-15)
    np.testing.assert_allclose(v[2], [0, 1], atol=1e-15)


def test_positions_are_clipped_and_velocities_not_reflected():
    cfg = EnvConfig(**ONLY)
    pos = [[0.3, 49.8], [49.9, 0.5]]
    vel = [[0, 0], [1, 0]]
    p, v = step(cfg, pos, vel, [-1, 1])
    np.testing.assert_allclose(p, [[0, 50], [50, 0.5]])
    np.testing.assert_allclose(v, [[-1, 1], [1, 0]])


def test_agent_velocity_is_its_action_unnormalized():
    cfg = EnvConfig()
    p, v = step(cfg, [[25, 25], [45, 45]], [[0, 1], [1, 0]], [1, 1])
    np.testing.assert_allclose(p[0], [26, 26])
    np.testing.assert_allclose(v[0], [1, 1])
    p, v = step(cfg, [[25, 25], [45, 45]], [[0, 1], [1, 0]], [0, 0])
    np.testing.assert_allclose(p[0], [25, 25])


def test_radius_is_inclusive_and_a_member_at_the_same_place_counts():
    cfg = EnvConfig()
    pos = np.array([[[20, 20], [30, 20], [20, 23], [20, 20], [20, 30.000001]]], float)
    outer, inner = sim.neighbour_masks(pos, cfg)
    assert outer[0, 0].tolist() == [False, True, True, True, False]
    assert inner[0, 0].tolist() == [False, False, True, True, False]
    obs = sim.observe(pos, np.zeros_like(pos), cfg)[0]
    assert obs[10] == 3


def test_zero_vector_stays_zero():
    assert sim.normalize(np.zeros((3, 2))).tolist() == [[0, 0]] * 3
    cfg = EnvConfig()
    _, v = step(cfg, [[45, 5], [25, 25]], [[0, 0], [0, 0]], [0, 0])
    assert v[1].tolist() == [0, 0]  # alone, mid-world, standing still: stays still


def test_initial_state_matches_agentpy_distribution():
    cfg = EnvConfig()
    pos, vel = sim.initial_state(np.random.default_rng(0), cfg)
    assert pos.shape == vel.shape == (10, 2)
    assert ((pos >= 0) & (pos < 50)).all()
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), 1.0)
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(pos, rng.random((10, 2)) * 50)
    np.testing.assert_array_equal(vel, sim.normalize(rng.random((10, 2)) - 0.5))


def direct_observation(pos, vel, cfg):
    """docs/spec.md, section 2, written out member by member."""
    p, v = pos[0], vel[0]
    outer = [j for j in range(1, len(pos)) if math.dist(pos[j], p) <= cfg.outer_radius]
    inner = [j for j in range(1, len(pos)) if math.dist(pos[j], p) <= cfg.inner_radius]
    a = np.mean([vel[j] for j in outer], 0) if outer else np.zeros(2)
    c = np.mean([pos[j] for j in outer], 0) - p if outer else np.zeros(2)
    s = p - np.mean([pos[j] for j in inner], 0) if inner else np.zeros(2)
    return np.concatenate([p, v, a, c, s, [len(outer)]])


def direct_reward(obs, ref, cfg):
    """Equations 1-3 of the paper."""
    y = np.array([obs[4], obs[5], obs[8], obs[9], obs[6], obs[7]])
    y_hat = np.array([ref[4], ref[5], ref[8], ref[9], ref[6], ref[7]])
    eps_f = -(1 / 6) * sum((y - y_hat) ** 2)
    eps_g = -(10 + math.dist(obs[:2], (cfg.size / 2, cfg.size / 2))) if obs[10] == 0 else 0.0
    return cfg.w_f * eps_f + cfg.w_g * eps_g, eps_f, eps_g


@pytest.mark.parametrize("w", [(1.0, 1.0), (2.0, 0.5)])
def test_observation_and_reward_match_a_direct_implementation(w):
    cfg = EnvConfig(w_f=w[0], w_g=w[1])
    pos, vel = random_worlds(40, cfg, seed=3)
    pos[:20], vel[:20] = dense_worlds(20, cfg, seed=4)
    actions = np.arange(40) % 9
    tr = sim.transition(pos, vel, actions, cfg)
    rv = sim.reynolds_velocity(pos, vel, cfg)
    ref_pos, ref_vel = sim.step_worlds(pos, vel, rv, cfg)
    alone = 0
    for e in range(40):
        obs = direct_observation(tr.positions[e], tr.velocities[e], cfg)
        ref = direct_observation(ref_pos[e], ref_vel[e], cfg)
        np.testing.assert_allclose(tr.obs[e], obs, atol=1e-12)
        expected = direct_reward(obs, ref, cfg)
        np.testing.assert_allclose([tr.reward[e], tr.eps_f[e], tr.eps_g[e]], expected, atol=1e-12)
        alone += obs[10] == 0
    assert 0 < alone < 40  # both branches of eps_g exercised


def test_reynolds_velocity_is_the_boid_rule_applied_to_the_agent():
    cfg = EnvConfig(update="synchronous")
    pos, vel = dense_worlds(10, cfg, seed=1)
    # In synchronous order a boid's velocity is the rule on the pre-step state: swap the agent
    # into a boid's slot and the boid's new velocity must equal the agent's Reynolds velocity.
    swapped_p, swapped_v = pos[:, [1, 0, *range(2, 10)]], vel[:, [1, 0, *range(2, 10)]]
    _, new_v = sim.step_worlds(swapped_p, swapped_v, swapped_v[:, 0], cfg)
    np.testing.assert_allclose(sim.reynolds_velocity(pos, vel, cfg), new_v[:, 1], atol=1e-15)


def test_expert_choice_breaks_ties_by_reynolds_distance_then_index():
    rewards = np.array([[0.0] * 9, [-1.0] * 9, [-3, -1, -2, -1 + 1e-13, -5, -1, -9, -9, -9]])
    rv = np.array([[math.sqrt(0.75), 0.5], [0.0, 0.0], [-0.1, 0.99]])
    # row 0: (1,0)=7 and (1,1)=8 are equally near: lowest index. row 1: (0,0)=4.
    # row 2: actions 1, 3 and 5 tie on reward; (-1,0), (0,-1), (0,1): (0,1)=5 is nearest.
    assert sim.expert_choice(rewards, rv).tolist() == [7, 4, 5]


def test_expert_on_a_lone_agent_follows_its_reynolds_velocity():
    cfg = EnvConfig(w_g=0.0)  # alone everywhere: every action has reward 0
    pos = np.array([[[25, 25], [45, 45]]], float)
    for v0, expected in [((math.sqrt(0.75), 0.5), 7), ((0.6, 0.8), 8), ((0.0, 0.0), 4)]:
        vel = np.array([[v0, [1, 0]]], float)
        lab = sim.label(pos, vel, EnvConfig(**{**cfg.__dict__, "population": 2}))
        assert np.all(lab.rewards == 0)
        assert lab.expert_action[0] == expected


def test_expert_is_the_best_one_step_action(cfg):
    pos, vel = dense_worlds(30, cfg, seed=7)
    lab = sim.label(pos, vel, cfg)
    for k in range(9):
        tr = sim.transition(pos, vel, np.full(30, k), cfg)
        np.testing.assert_allclose(lab.rewards[:, k], tr.reward, atol=1e-12)
        np.testing.assert_allclose(lab.positions[:, k], tr.positions, atol=1e-12)
    best = lab.rewards[np.arange(30), lab.expert_action]
    assert np.all(best >= lab.rewards.max(1) - sim.TIE_TOL)


@pytest.mark.parametrize("worlds", [random_worlds, dense_worlds])
def test_numba_kernels_match_the_numpy_reference(cfg, worlds):
    pos, vel = worlds(200, cfg, seed=11)
    fast, ref = Dynamics(cfg, "numba"), Dynamics(cfg, "numpy")
    actions = np.random.default_rng(0).integers(0, 9, 200)
    a, b = fast.transition(pos, vel, actions), ref.transition(pos, vel, actions)
    for name in ("positions", "velocities", "obs", "reward", "eps_f", "eps_g"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12, err_msg=name)
    la, lb = fast.label(pos, vel), ref.label(pos, vel)
    np.testing.assert_array_equal(la.expert_action, lb.expert_action)
    for name in ("reynolds_velocity", "rewards", "eps_f", "eps_g", "positions", "velocities", "obs"):
        np.testing.assert_allclose(getattr(la, name), getattr(lb, name), atol=1e-12, err_msg=name)


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend"):
        Dynamics(EnvConfig(), "cuda")
