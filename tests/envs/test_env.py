"""The gymnasium API: registration, check_env, seeding, vector env equivalence and autoreset."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import flock
from flock.config import EnvConfig
from flock.envs.boids import AutoresetMode, FlockEnv, FlockVectorEnv

from support.worlds import dense_worlds


def run(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(int(a))
        out.append(np.concatenate([obs, [r, info["eps_f"], info["eps_g"], term, trunc]]))
    return np.concatenate(out)


def test_registered_with_time_limit_and_vector_entry_point():
    spec = gym.spec(flock.ENV_ID)
    assert spec.max_episode_steps == 50
    assert spec.vector_entry_point == "flock.envs.boids:FlockVectorEnv"
    venv = gym.make_vec(flock.ENV_ID, num_envs=3)
    assert isinstance(venv.unwrapped, FlockVectorEnv) and venv.num_envs == 3


def test_continuous_env_is_registered_as_its_own_id():
    spec = gym.spec(flock.CONTINUOUS_ENV_ID)
    assert spec.max_episode_steps == 50 and spec.kwargs == {"continuous": True}
    env = gym.make(flock.CONTINUOUS_ENV_ID)
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert env.unwrapped.continuous and not gym.make(flock.ENV_ID).unwrapped.continuous
    check_env(env.unwrapped, skip_render_check=True)
    venv = gym.make_vec(flock.CONTINUOUS_ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, FlockVectorEnv) and venv.unwrapped.continuous
    assert venv.action_space.shape == (3, 2)
    # the same world as the discrete env, stepped with a table velocity
    env.reset(seed=5)
    d = gym.make(flock.ENV_ID)
    d.reset(seed=5)
    for k in (0, 4, 8, 3):
        a, b = env.step(np.array(flock.world.spaces.ACTIONS[k])), d.step(k)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [0.0, 0.0, 0.0], [0.5]])
def test_continuous_env_refuses_bad_actions_with_one_line(bad):
    env = gym.make(flock.CONTINUOUS_ENV_ID)
    env.reset(seed=0)
    before = env.unwrapped.positions.copy()
    with pytest.raises(ValueError) as err:
        env.step(np.array(bad))
    assert "\n" not in str(err.value) and ("finite" in str(err.value) or "shape" in str(err.value))
    np.testing.assert_array_equal(env.unwrapped.positions, before)


def test_discrete_env_refuses_an_out_of_range_action():
    env = gym.make(flock.ENV_ID)
    env.reset(seed=0)
    for bad in (9, -1):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_check_env_passes(backend):
    check_env(FlockEnv(backend=backend), skip_render_check=True)
    check_env(gym.make(flock.ENV_ID).unwrapped, skip_render_check=True)


def test_episode_is_50_steps_and_ends_by_truncation():
    env = gym.make(flock.ENV_ID)
    env.reset(seed=0)
    for t in range(50):
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert not term and trunc == (t == 49)


def test_same_seed_same_trajectory_bit_for_bit():
    actions = np.random.default_rng(0).integers(0, 9, 120)
    a = run(gym.make(flock.ENV_ID), 123, actions[:50])
    b = run(gym.make(flock.ENV_ID), 123, actions[:50])
    c = run(gym.make(flock.ENV_ID), 124, actions[:50])
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)


def test_reset_options_set_the_world_and_are_validated():
    cfg = EnvConfig()
    pos, vel = dense_worlds(1, cfg, seed=0)
    env = FlockEnv(cfg)
    obs, _ = env.reset(options={"positions": pos[0], "velocities": vel[0]})
    np.testing.assert_array_equal(env.unwrapped.positions, pos[0])
    np.testing.assert_array_equal(env.velocities, vel[0])
    np.testing.assert_allclose(obs[:2], pos[0, 0], rtol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        env.reset(options={"positions": pos[0, :3], "velocities": vel[0]})
    with pytest.raises(ValueError, match="both"):
        env.reset(options={"positions": pos[0]})
    with pytest.raises(ValueError, match="lie in"):
        env.reset(options={"positions": pos[0] + 100, "velocities": vel[0]})
    with pytest.raises(ValueError, match="action"):
        env.step(9)


def test_bad_config_fails_at_construction():
    with pytest.raises(ValueError, match="env.population"):
        FlockEnv(population=1)
    with pytest.raises(ValueError, match="env.update"):
        FlockVectorEnv(2, update="parallel")
    with pytest.raises(ValueError, match="num_envs"):
        FlockVectorEnv(0)


@pytest.mark.parametrize("label", [False, True])
def test_vector_world_equals_flockenv_seeded_s_plus_e(label):
    e_count, seed = 6, 40
    venv = FlockVectorEnv(e_count, label_expert=label)
    envs = [FlockEnv() for _ in range(e_count)]
    obs, info = venv.reset(seed=seed)
    single = np.array([env.reset(seed=seed + e)[0] for e, env in enumerate(envs)])
    np.testing.assert_array_equal(obs, single)
    rng = np.random.default_rng(1)
    ended = np.zeros(e_count, bool)
    for _ in range(130):  # two autoresets
        actions = rng.integers(0, 9, e_count)
        obs, rew, term, trunc, info = venv.step(actions)
        for e, env in enumerate(envs):
            if ended[e]:  # NEXT_STEP: this step is the reset
                o, r = env.reset()[0], 0.0
                assert not trunc[e] and rew[e] == 0
            else:
                o, r, _, t, i = env.step(int(actions[e]))
                assert trunc[e] == t
                assert abs(info["eps_f"][e] - i["eps_f"]) <= 1e-12
            np.testing.assert_allclose(venv.positions[e], env.positions, atol=1e-12, rtol=0)
            np.testing.assert_allclose(venv.velocities[e], env.velocities, atol=1e-12, rtol=0)
            np.testing.assert_allclose(obs[e], o, atol=1e-6)
            assert abs(rew[e] - r) <= 1e-12
        ended = trunc.copy()


def test_same_step_autoreset_returns_final_obs_in_info():
    venv = FlockVectorEnv(3, autoreset_mode=AutoresetMode.SAME_STEP)
    ref = FlockVectorEnv(3)
    venv.reset(seed=5)
    ref.reset(seed=5)
    actions = np.full(3, 4)
    for _ in range(49):
        venv.step(actions)
        ref.step(actions)
    obs, _, _, trunc, info = venv.step(actions)
    last, _, _, ref_trunc, _ = ref.step(actions)
    assert trunc.all() and ref_trunc.all()
    np.testing.assert_array_equal(info["final_obs"], last)
    assert info["_final_obs"].all()
    first, *_ = ref.step(actions)  # NEXT_STEP reset step gives the next episode's start
    np.testing.assert_array_equal(obs, first)


def test_labelled_env_gives_expert_action_and_same_dynamics():
    a, b = FlockVectorEnv(16, label_expert=True), FlockVectorEnv(16)
    oa, ia = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    assert set(ia) == {"expert_action", "reynolds_velocity", "action_rewards", "action_obs", "radii"}
    rng = np.random.default_rng(0)
    resetting = np.zeros(16, bool)  # NEXT_STEP: the step after an episode's end only resets
    for _ in range(60):
        act = np.where(rng.random(16) < 0.5, ia["expert_action"], rng.integers(0, 9, 16))
        before = ia
        oa, ra, _, trunc, ia = a.step(act)
        ob, rb, _, _, _ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        # every action's outcome is labelled; the one taken is what the step returned
        moved = ~resetting
        np.testing.assert_array_equal(before["action_rewards"][np.arange(16), act][moved], ra[moved])
        np.testing.assert_array_equal(before["action_obs"][np.arange(16), act][moved], oa[moved])
        resetting = trunc


def test_vector_env_state_round_trips_with_labels():
    env = FlockVectorEnv(4, label_expert=True, autoreset_mode="SameStep")
    env.reset(seed=5)
    for _ in range(30):
        env.step(np.full(4, 2))
    saved = env.get_state()
    after = [env.step(np.full(4, k % 9)) for k in range(25)]
    other = FlockVectorEnv(4, label_expert=True, autoreset_mode="SameStep")
    other.reset(seed=99)
    info = other.set_state(saved)
    assert set(info) >= {"expert_action", "action_obs"}
    for k, (obs, rew, _, trunc, _) in enumerate(after):
        o2, r2, _, t2, _ = other.step(np.full(4, k % 9))
        np.testing.assert_array_equal(obs, o2)
        np.testing.assert_array_equal(rew, r2)
        np.testing.assert_array_equal(trunc, t2)


def test_vector_step_validates_actions():
    venv = FlockVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        venv.step(np.array([0, 9]))
    with pytest.raises(ValueError, match="actions"):
        venv.step(np.array([0]))
