"""Generic actions: discrete indices and continuous velocities run through the same world (docs/spec.md, section 7)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces as gym_spaces
from gymnasium.utils.env_checker import check_env

import flock
from flock.envs.boids import FlockEnv, FlockVectorEnv, action_space
from flock.world import sim, spaces
from flock.world.dynamics import Dynamics

from support.golden import GOLDEN, trajectory_hash
from support.worlds import dense_worlds, random_worlds


def test_the_layout_lives_in_spaces_and_sim_re_exports_it():
    for name in (
        "ACTIONS",
        "N_ACTIONS",
        "OBS_DIM",
        "OBS_FIELDS",
        "OBS_NAMES",
        "FLOCKING_TERMS",
        "ActionKind",
    ):
        assert getattr(sim, name) is getattr(spaces, name)
    assert spaces.N_ACTIONS == 9 and spaces.OBS_DIM == len(spaces.OBS_NAMES) == 11
    for k, (vx, vy) in enumerate(spaces.ACTIONS):
        assert k == 3 * (vx + 1) + (vy + 1)
    assert [spaces.OBS_NAMES[i] for i in range(11)] == [
        f"{f}_{c}" if f != "n" else "n"
        for f, s in spaces.OBS_FIELDS.items()
        for c in "xy"[: s.stop - s.start]
    ]
    assert not spaces.ACTIONS.flags.writeable


def test_agent_velocities_of_both_kinds():
    idx = np.array([0, 4, 8, 5])
    np.testing.assert_array_equal(spaces.agent_velocities(idx), spaces.ACTIONS[idx])
    out = spaces.agent_velocities(idx, "discrete", 4)
    assert out.dtype == np.float64 and out.shape == (4, 2) and out.flags.writeable
    v = np.array([[0.25, -0.5], [3.0, -7.0], [-1.0, 1.0]], np.float32)
    np.testing.assert_array_equal(
        spaces.agent_velocities(v, "continuous"), [[0.25, -0.5], [1.0, -1.0], [-1, 1]]
    )
    np.testing.assert_array_equal(spaces.agent_velocities(np.array([[2, 0]]), "continuous"), [[1.0, 0.0]])
    for bad in (np.array([0, 9]), np.array([-1, 0])):
        with pytest.raises(ValueError, match=r"must lie in \[0, 9\)"):
            spaces.agent_velocities(bad)
    with pytest.raises(ValueError, match="integers"):
        spaces.agent_velocities(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="expected 3 integers"):
        spaces.agent_velocities(idx, "discrete", 3)
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="finite"):
            spaces.agent_velocities(np.array([[0.0, 0.0], [bad, 0.5]]), "continuous")
    with pytest.raises(ValueError, match="shape"):
        spaces.agent_velocities(np.zeros((3, 3)), "continuous")
    with pytest.raises(ValueError, match=r"\(2, 2\)"):
        spaces.agent_velocities(np.zeros((3, 2)), "continuous", 2)
    with pytest.raises(ValueError, match="kind"):
        spaces.agent_velocities(idx, "hybrid")


@pytest.mark.parametrize(("backend", "label"), list(GOLDEN))
def test_continuous_table_velocities_give_exactly_the_discrete_trajectory(backend, label):
    assert trajectory_hash(backend, label, continuous=True) == GOLDEN[(backend, label)]


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_continuous_flockenv_equals_discrete_flockenv_on_table_velocities(backend):
    actions = np.random.default_rng(5).integers(0, 9, 50)
    d, c = FlockEnv(backend=backend), FlockEnv(backend=backend, continuous=True)
    np.testing.assert_array_equal(d.reset(seed=8)[0], c.reset(seed=8)[0])
    for k in actions:
        od, rd, td, ud, idd = d.step(int(k))
        oc, rc, tc, uc, ic = c.step(spaces.ACTIONS[k].astype(np.float32))
        np.testing.assert_array_equal(od, oc)
        assert (rd, td, ud) == (rc, tc, uc) and idd.keys() == ic.keys()
        for key in idd:
            np.testing.assert_array_equal(idd[key], ic[key])
        np.testing.assert_array_equal(d.positions, c.positions)
        np.testing.assert_array_equal(d.velocities, c.velocities)


@pytest.mark.parametrize("worlds", [random_worlds, dense_worlds])
def test_continuous_kernels_equal_the_reference(cfg, worlds):
    pos, vel = worlds(100, cfg, seed=4)
    v = np.random.default_rng(1).uniform(-1, 1, (100, 2))
    a = Dynamics(cfg, "numba").transition(pos, vel, v, kind="continuous")
    b = Dynamics(cfg, "numpy").transition(pos, vel, v, kind="continuous")
    for name in ("positions", "velocities", "obs", "reward", "eps_f", "eps_g"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12, rtol=0, err_msg=name)
    np.testing.assert_array_equal(a.velocities[:, 0], v)  # the agent's velocity is its action
    np.testing.assert_array_equal(b.positions, sim.step_worlds(pos, vel, v, cfg)[0])
    # the discrete entry point is the table lookup of the same code
    idx = np.arange(100) % 9
    np.testing.assert_array_equal(
        Dynamics(cfg).transition(pos, vel, idx).obs,
        Dynamics(cfg).transition(pos, vel, spaces.ACTIONS[idx], kind="continuous").obs,
    )


def test_out_of_box_velocities_are_clipped():
    env = FlockEnv(continuous=True)
    ref = FlockEnv(continuous=True)
    env.reset(seed=3)
    ref.reset(seed=3)
    for a, clipped in [((3.0, -7.0), (1.0, -1.0)), ((0.5, 1.5), (0.5, 1.0)), ((-2.0, 0.25), (-1.0, 0.25))]:
        o1, r1, *_ = env.step(np.array(a, np.float32))
        o2, r2, *_ = ref.step(np.array(clipped, np.float32))
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
        np.testing.assert_array_equal(env.velocities[0], clipped)
    venv = FlockVectorEnv(3, continuous=True)
    vref = FlockVectorEnv(3, continuous=True)
    venv.reset(seed=1)
    vref.reset(seed=1)
    big = np.array([[5.0, 0.0], [-0.3, -9.0], [0.1, 0.2]])
    o1, r1, *_ = venv.step(big)
    o2, r2, *_ = vref.step(np.clip(big, -1, 1))
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)


def test_non_finite_continuous_actions_raise_and_leave_the_world_alone():
    env = FlockEnv(continuous=True)
    env.reset(seed=0)
    before = env.positions.copy()
    for bad in ([np.nan, 0.0], [0.0, np.inf], [-np.inf, -np.inf]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad, np.float32))
    np.testing.assert_array_equal(env.positions, before)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, np.float32))
    venv = FlockVectorEnv(2, continuous=True)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match="actions"):
        venv.step(np.array([0, 1]))  # discrete indices are not velocities


def test_action_spaces():
    assert action_space() == gym_spaces.Discrete(9)
    box = action_space(continuous=True)
    assert box == gym_spaces.Box(-1, 1, (2,), np.float32)
    assert FlockEnv(continuous=True).action_space == box
    venv = FlockVectorEnv(5, continuous=True)
    assert venv.single_action_space == box and venv.action_space.shape == (5, 2)
    assert venv.action_kind == "continuous" and venv.continuous
    assert FlockVectorEnv(5).action_space == gym_spaces.MultiDiscrete([9] * 5)
    assert FlockEnv().action_kind == "discrete"
    with pytest.raises(ValueError, match="continuous"):
        FlockEnv(continuous="yes")


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_check_env_passes_for_continuous(backend):
    check_env(FlockEnv(backend=backend, continuous=True), skip_render_check=True)
    env = gym.make(flock.ENV_ID, continuous=True)
    assert env.action_space == action_space(continuous=True)
    check_env(env.unwrapped, skip_render_check=True)


def test_continuous_vector_env_keeps_the_discrete_expert_labels():
    a = FlockVectorEnv(6, label_expert=True, continuous=True)
    b = FlockVectorEnv(6, continuous=True)
    _, ia = a.reset(seed=2)
    b.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(55):
        assert ia["expert_action"].dtype == np.int64 and ia["action_rewards"].shape == (6, 9)
        act = rng.uniform(-1.2, 1.2, (6, 2)).astype(np.float32)
        oa, ra, _, _, ia = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
    venv = gym.make_vec(flock.ENV_ID, num_envs=2, continuous=True)
    assert venv.unwrapped.continuous


def test_discrete_env_still_refuses_velocities():
    env = FlockEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([1.0, 0.0], np.float32))
