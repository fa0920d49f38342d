"""Worlds with their own (inner, outer) radii: reference, kernels, experts and envs agree world by world."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from flock.config import EnvConfig
from flock.envs.boids import FlockEnv, FlockVectorEnv
from flock.world import expert, sim
from flock.world.dynamics import Dynamics

from support.worlds import dense_worlds, random_worlds

#: The evaluation grid of docs/spec.md, section 8, the paper's cell (3, 10) among them.
GRID = [(ri, ro) for ri in (2.0, 3.0, 4.0) for ro in (6.0, 10.0, 14.0)]


def mixed_radii(n_worlds, seed=0):
    """Radii drawn as the per-episode radii of docs/spec.md, section 8: inner on [2, 4], outer on [6, 14]."""
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(2, 4, n_worlds), rng.uniform(6, 14, n_worlds)], axis=1)


def grid_radii(n_worlds):
    return np.array([GRID[e % len(GRID)] for e in range(n_worlds)])


def cfg_with(cfg, r):
    return EnvConfig(**{**cfg.__dict__, "inner_radius": float(r[0]), "outer_radius": float(r[1])})


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("label", [False, True])
def test_vector_worlds_with_their_own_radii_equal_single_worlds_with_that_config(backend, label):
    e_count, seed = 10, 70
    radii = grid_radii(e_count)
    radii[9] = (2.5, 7.25)
    venv = FlockVectorEnv(e_count, backend=backend, label_expert=label, radii=radii)
    np.testing.assert_array_equal(venv.radii, radii)
    cfgs = [EnvConfig(inner_radius=ri, outer_radius=ro) for ri, ro in radii]
    envs = [FlockEnv(c, backend=backend) for c in cfgs]
    obs, info = venv.reset(seed=seed)
    np.testing.assert_array_equal(obs, [env.reset(seed=seed + e)[0] for e, env in enumerate(envs)])
    rng = np.random.default_rng(3)
    ended = np.zeros(e_count, bool)
    for _ in range(60):  # one autoreset (NEXT_STEP) included
        if label:
            for e, c in enumerate(cfgs):
                lab = Dynamics(c, backend).label(venv.positions[e : e + 1], venv.velocities[e : e + 1])
                assert info["expert_action"][e] == lab.expert_action[0]
                np.testing.assert_array_equal(info["action_rewards"][e], lab.rewards[0])
                np.testing.assert_array_equal(info["reynolds_velocity"][e], lab.reynolds_velocity[0])
        actions = rng.integers(0, 9, e_count)
        obs, rew, _, trunc, info = venv.step(actions)
        for e, env in enumerate(envs):
            if ended[e]:
                o, r, ef = env.reset()[0], 0.0, 0.0
            else:
                o, r, _, t, i = env.step(int(actions[e]))
                ef = i["eps_f"]
                assert trunc[e] == t
            np.testing.assert_array_equal(obs[e], o)
            assert rew[e] == r and info["eps_f"][e] == ef
            np.testing.assert_array_equal(venv.positions[e], env.positions)
            np.testing.assert_array_equal(venv.velocities[e], env.velocities)
        ended = trunc.copy()


@pytest.mark.parametrize("worlds", [random_worlds, dense_worlds])
def test_kernels_equal_the_reference_at_mixed_radii(cfg, worlds):
    pos, vel = worlds(120, cfg, seed=12)
    radii = mixed_radii(120, seed=1)
    radii[:9] = GRID
    fast, ref = Dynamics(cfg, "numba"), Dynamics(cfg, "numpy")
    actions = np.random.default_rng(2).integers(0, 9, 120)
    a, b = fast.transition(pos, vel, actions, radii), ref.transition(pos, vel, actions, radii)
    for name in ("positions", "velocities", "obs", "reward", "eps_f", "eps_g"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12, rtol=0, err_msg=name)
    la, lb = fast.label(pos, vel, radii), ref.label(pos, vel, radii)
    np.testing.assert_array_equal(la.expert_action, lb.expert_action)
    for name in ("reynolds_velocity", "rewards", "eps_f", "eps_g", "positions", "velocities", "obs"):
        np.testing.assert_allclose(getattr(la, name), getattr(lb, name), atol=1e-12, rtol=0, err_msg=name)
    # and each world is the world of a config with its radii
    for e in (0, 4, 8, 50, 119):
        one = Dynamics(cfg_with(cfg, radii[e]), "numpy").label(pos[e : e + 1], vel[e : e + 1])
        np.testing.assert_array_equal(lb.rewards[e], one.rewards[0])
        np.testing.assert_array_equal(lb.obs[e], one.obs[0])


def test_radii_matter():
    cfg = EnvConfig()
    pos, vel = dense_worlds(20, cfg, seed=2)
    base = Dynamics(cfg).label(pos, vel)
    other = Dynamics(cfg).label(pos, vel, (2.0, 6.0))
    assert np.abs(base.rewards - other.rewards).max() > 1e-3
    assert (base.obs[..., 10] != other.obs[..., 10]).any()


def test_reference_functions_take_per_world_radii():
    cfg = EnvConfig()
    pos, vel = dense_worlds(9, cfg, seed=5)
    radii = grid_radii(9)
    outer, inner = sim.neighbour_masks(pos, cfg, radii)
    obs = sim.observe(pos, vel, cfg, radii)
    rv = sim.reynolds_velocity(pos, vel, cfg, radii)
    stepped = sim.step_worlds(pos, vel, rv, cfg, radii=radii)
    for e in range(9):
        c = cfg_with(cfg, radii[e])
        o1, i1 = sim.neighbour_masks(pos[e : e + 1], c)
        np.testing.assert_array_equal(outer[e], o1[0])
        np.testing.assert_array_equal(inner[e], i1[0])
        np.testing.assert_array_equal(obs[e], sim.observe(pos[e : e + 1], vel[e : e + 1], c)[0])
        np.testing.assert_array_equal(rv[e], sim.reynolds_velocity(pos[e : e + 1], vel[e : e + 1], c)[0])
        p1, v1 = sim.step_worlds(pos[e : e + 1], vel[e : e + 1], rv[e : e + 1], c)
        np.testing.assert_array_equal(stepped[0][e], p1[0])
        np.testing.assert_array_equal(stepped[1][e], v1[0])
    # one (inner, outer) pair broadcasts over the worlds
    np.testing.assert_array_equal(
        sim.observe(pos, vel, cfg, (2.0, 6.0)), sim.observe(pos, vel, cfg_with(cfg, (2, 6)))
    )
    np.testing.assert_array_equal(sim.world_radii(cfg, 3), [[3.0, 10.0]] * 3)


@pytest.mark.parametrize(
    ("radii", "match"),
    [
        ([[3.0, 10.0]] * 3, "shape"),
        ([5.0, 4.0], "world 0"),
        ([[3.0, 10.0], [np.nan, 10.0]], "world 1"),
        ([[-1.0, 10.0], [3.0, 10.0]], "world 0"),
        ([[0.0, 0.0], [3.0, 10.0]], "world 0"),
    ],
)
def test_bad_radii_are_refused(radii, match):
    with pytest.raises(ValueError, match=match):
        sim.check_radii(radii, 2)
    with pytest.raises(ValueError, match="radii"):
        FlockVectorEnv(2, radii=radii)
    venv = FlockVectorEnv(2)
    with pytest.raises(ValueError, match="radii"):
        venv.set_radii(radii)
    np.testing.assert_array_equal(venv.radii, [[3.0, 10.0]] * 2)  # unchanged
    with pytest.raises(ValueError, match="radii"):
        Dynamics(EnvConfig()).label(*dense_worlds(2, EnvConfig()), np.ones((3, 2)))


def test_experts_pass_the_radii_through():
    cfg = EnvConfig()
    pos, vel = dense_worlds(9, cfg, seed=8)
    radii = grid_radii(9)
    lab = expert.label(pos, vel, cfg, radii=radii)
    rewards, next_obs = expert.action_outcomes(pos, vel, cfg, radii)
    np.testing.assert_array_equal(expert.expert_action(pos, vel, cfg, radii), lab.expert_action)
    values = expert.lookahead_values(pos, vel, cfg, depth=2, gamma=0.9, chunk=4, radii=radii)
    for e in range(9):
        c = cfg_with(cfg, radii[e])
        one = expert.label(pos[e : e + 1], vel[e : e + 1], c)
        np.testing.assert_array_equal(lab.rewards[e], one.rewards[0])
        assert lab.expert_action[e] == one.expert_action[0]
        r1, o1 = expert.action_outcomes(pos[e : e + 1], vel[e : e + 1], c)
        np.testing.assert_array_equal(rewards[e], r1[0])
        np.testing.assert_array_equal(next_obs[e], o1[0])
        v1 = expert.lookahead_values(pos[e : e + 1], vel[e : e + 1], c, depth=2, gamma=0.9)
        np.testing.assert_array_equal(values[e], v1[0])
    # the default radii are the config's
    np.testing.assert_array_equal(
        expert.lookahead_values(pos, vel, cfg, 2, 0.9),
        expert.lookahead_values(pos, vel, cfg, 2, 0.9, radii=(3, 10)),
    )


def test_flockenv_radii_equal_a_config_with_them():
    actions = np.random.default_rng(0).integers(0, 9, 50)
    a = FlockEnv(radii=(2.0, 14.0))
    b = FlockEnv(EnvConfig(inner_radius=2.0, outer_radius=14.0))
    assert a.radii == (2.0, 14.0) and b.radii == (2.0, 14.0) and FlockEnv().radii == (3.0, 10.0)
    assert a.observation_space == b.observation_space
    np.testing.assert_array_equal(a.reset(seed=4)[0], b.reset(seed=4)[0])
    for k in actions:
        oa, ra, *_ = a.step(int(k))
        ob, rb, *_ = b.step(int(k))
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
    check_env(FlockEnv(radii=(4.0, 14.0)), skip_render_check=True)


def test_set_radii_widens_the_observation_space_and_observations_stay_inside():
    venv = FlockVectorEnv(4, label_expert=True)
    venv.reset(seed=1)
    narrow = venv.single_observation_space
    obs, info = venv.set_radii([[4.0, 14.0], [2.0, 6.0], [3.0, 10.0], [3.5, 12.0]])
    assert venv.single_observation_space.high[6] == 14.0 and venv.single_observation_space.high[8] == 4.0
    assert narrow.high[6] == 10.0  # the old space was not changed in place
    assert venv.observation_space.shape == (4, 11)
    want = sim.observe(venv.positions, venv.velocities, venv.config, venv.radii).astype(np.float32)
    np.testing.assert_array_equal(obs, want)
    np.testing.assert_array_equal(
        info["expert_action"],
        Dynamics(venv.config).label(venv.positions, venv.velocities, venv.radii).expert_action,
    )
    with pytest.raises(ValueError):
        venv.radii[0, 0] = 1.0  # read-only: change radii through set_radii
    for _ in range(40):
        obs, *_ = venv.step(np.full(4, 4))
        assert venv.observation_space.contains(obs)
    space = venv.single_observation_space
    venv.set_radii((2.0, 6.0))  # narrower radii keep the wider space
    assert venv.single_observation_space is space


def test_radii_are_part_of_the_vector_state():
    radii = grid_radii(5)
    env = FlockVectorEnv(5, label_expert=True, radii=radii)
    env.reset(seed=5)
    for _ in range(20):
        env.step(np.full(5, 2))
    saved = env.get_state()
    np.testing.assert_array_equal(saved["radii"], radii)
    after = [env.step(np.full(5, k % 9)) for k in range(35)]
    other = FlockVectorEnv(5, label_expert=True)
    other.reset(seed=99)
    other.set_state(saved)
    np.testing.assert_array_equal(other.radii, radii)
    for k, (obs, rew, _, trunc, info) in enumerate(after):
        o2, r2, _, t2, i2 = other.step(np.full(5, k % 9))
        np.testing.assert_array_equal(obs, o2)
        np.testing.assert_array_equal(rew, r2)
        np.testing.assert_array_equal(trunc, t2)
        np.testing.assert_array_equal(info["action_rewards"], i2["action_rewards"])
    # a state saved before worlds had radii keeps the current ones
    old = {k: v for k, v in saved.items() if k != "radii"}
    third = FlockVectorEnv(5, radii=(2.0, 6.0))
    third.reset(seed=0)
    third.set_state(old)
    np.testing.assert_array_equal(third.radii, [[2.0, 6.0]] * 5)
