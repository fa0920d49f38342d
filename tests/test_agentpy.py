"""flock's world equals the paper's: AgentPy's boids flocking model, step for step."""

import numpy as np
import pytest
from conftest import dense_worlds, random_worlds

pytest.importorskip("agentpy", reason="agentpy is a test dependency: pip install flock[test]")

from agentpy_ref import AgentPyFlockEnv, make_model  # noqa: E402

from flock.config import EnvConfig  # noqa: E402
from flock.envs.boids import FlockEnv  # noqa: E402
from flock.world import sim  # noqa: E402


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
