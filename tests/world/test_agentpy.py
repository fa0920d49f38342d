"""flock's world equals the paper's: AgentPy's boids flocking model, step for step."""

import numpy as np
import pytest

from support.worlds import dense_worlds, random_worlds

pytest.importorskip("agentpy", reason="agentpy is a test dependency: pip install flock[test]")

from flock.config import EnvConfig  # noqa: E402
from flock.envs.boids import FlockEnv, FlockVectorEnv  # noqa: E402
from flock.world import sim  # noqa: E402

from support.agentpy_ref import AgentPyFlockEnv, make_model  # noqa: E402


def trajectories(cfg, n_worlds, seed, worlds=random_worlds):
    pos, vel = worlds(n_worlds, cfg, seed=seed)
    rng = np.random.default_rng(seed)
    for e in range(n_worlds):
        yield pos[e], vel[e], rng.integers(0, 9, cfg.episode_steps)


@pytest.mark.parametrize("worlds", [random_worlds, dense_worlds])
def test_sequential_step_equals_agentpy_over_50_steps(worlds):
    cfg = EnvConfig(update="sequential")
    worst = 0.0
    for pos, vel, actions in trajectories(cfg, 25, seed=1, worlds=worlds):
        ref = AgentPyFlockEnv(cfg, pos, vel)
        env = FlockEnv(cfg)
        env.reset(options={"positions": pos, "velocities": vel})
        for a in actions:
            ref_obs, ref_r, ref_ef, ref_eg = ref.step(int(a))
            obs, r, _, _, info = env.step(int(a))
            p, v = ref.model.state()
            worst = max(worst, np.abs(p - env.positions).max(), np.abs(v - env.velocities).max())
            np.testing.assert_allclose(obs, ref_obs.astype(np.float32), atol=1e-5)
            np.testing.assert_allclose([r, info["eps_f"], info["eps_g"]], [ref_r, ref_ef, ref_eg], atol=1e-9)
    assert worst < 1e-9


def test_synchronous_equals_every_boid_updated_from_one_snapshot():
    cfg = EnvConfig(update="synchronous")
    for pos, vel, actions in trajectories(cfg, 10, seed=2, worlds=dense_worlds):
        model = make_model(cfg, pos, vel)
        p, v = pos[None], vel[None]
        for a in actions:
            model.agent_velocity = sim.ACTIONS[a]
            model.step()
            p, v = sim.step_worlds(p, v, sim.ACTIONS[[a]], cfg)
            mp, mv = model.state()
            np.testing.assert_allclose(mp, p[0], atol=1e-9)
            np.testing.assert_allclose(mv, v[0], atol=1e-9)


def test_sequential_and_synchronous_differ():
    pos, vel = dense_worlds(1, EnvConfig(), seed=5)
    a = sim.step_worlds(pos, vel, sim.ACTIONS[[0]], EnvConfig(update="sequential"))[1]
    b = sim.step_worlds(pos, vel, sim.ACTIONS[[0]], EnvConfig(update="synchronous"))[1]
    assert np.abs(a - b).max() > 1e-3


def test_expert_rewards_equal_a_lookahead_over_agentpy():
    cfg = EnvConfig()
    pos, vel = dense_worlds(8, cfg, seed=9)
    lab = sim.label(pos, vel, cfg)
    for e in range(8):
        best, rewards = AgentPyFlockEnv(cfg, pos[e], vel[e]).expert_step()
        np.testing.assert_allclose(lab.rewards[e], rewards, atol=1e-9)
        assert lab.rewards[e, lab.expert_action[e]] >= rewards.max() - 1e-9


@pytest.mark.parametrize("radii", [(2.0, 14.0), (4.0, 6.0), (2.5, 7.5)])
def test_worlds_with_their_own_radii_equal_agentpy_with_those_radius_parameters(radii):
    """A vector env of mixed radii: each world against AgentPy given that world's radii."""
    cfg = EnvConfig()
    mixed = np.array([radii, (3.0, 10.0), (radii[0], 10.0), (3.0, radii[1])])
    pos, vel = dense_worlds(4, cfg, seed=int(radii[0] * 10))
    pos[1::2] = random_worlds(2, cfg, seed=3)[0]
    venv = FlockVectorEnv(4, radii=mixed)
    venv.reset(options={"positions": pos, "velocities": vel})
    refs = [
        AgentPyFlockEnv(EnvConfig(inner_radius=ri, outer_radius=ro), pos[e], vel[e])
        for e, (ri, ro) in enumerate(mixed)
    ]
    actions = np.random.default_rng(4).integers(0, 9, (cfg.episode_steps, 4))
    worst = 0.0
    for a in actions:
        obs, rew, _, _, info = venv.step(a)
        for e, ref in enumerate(refs):
            ref_obs, ref_r, ref_ef, ref_eg = ref.step(int(a[e]))
            p, v = ref.model.state()
            worst = max(worst, np.abs(p - venv.positions[e]).max(), np.abs(v - venv.velocities[e]).max())
            np.testing.assert_allclose(obs[e], ref_obs.astype(np.float32), atol=1e-5)
            got = [rew[e], info["eps_f"][e], info["eps_g"][e]]
            np.testing.assert_allclose(got, [ref_r, ref_ef, ref_eg], atol=1e-9)
    assert worst < 1e-9


def test_expert_rewards_at_other_radii_equal_a_lookahead_over_agentpy():
    cfg = EnvConfig()
    pos, vel = dense_worlds(4, cfg, seed=10)
    radii = np.array([(2.0, 14.0), (4.0, 6.0), (2.0, 6.0), (4.0, 14.0)])
    lab = sim.label(pos, vel, cfg, radii)
    for e, (ri, ro) in enumerate(radii):
        _, rewards = AgentPyFlockEnv(
            EnvConfig(inner_radius=ri, outer_radius=ro), pos[e], vel[e]
        ).expert_step()
        np.testing.assert_allclose(lab.rewards[e], rewards, atol=1e-9)


def test_continuous_actions_equal_agentpy_given_the_velocity():
    cfg = EnvConfig()
    rng = np.random.default_rng(6)
    for pos, vel, _ in trajectories(cfg, 4, seed=6, worlds=dense_worlds):
        ref = AgentPyFlockEnv(cfg, pos, vel)
        env = FlockEnv(cfg, continuous=True)
        env.reset(options={"positions": pos, "velocities": vel})
        for _ in range(cfg.episode_steps):
            u = rng.uniform(-1.3, 1.3, 2).astype(np.float32)
            ref_obs, ref_r, _, _ = ref.step_velocity(np.clip(u.astype(np.float64), -1, 1))
            obs, r, *_ = env.step(u)
            np.testing.assert_allclose(obs, ref_obs.astype(np.float32), atol=1e-5)
            assert abs(r - ref_r) < 1e-9
        p, v = ref.model.state()
        assert np.abs(p - env.positions).max() < 1e-9 and np.abs(v - env.velocities).max() < 1e-9
