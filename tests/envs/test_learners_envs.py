"""The envs of k learners: the batched vector env and the PettingZoo ParallelEnv."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from flock.config import ConfigError, EnvConfig
from flock.envs import AutoresetMode, FlockEnv, FlockParallelEnv, FlockVectorEnv, LearnersVectorEnv
from flock.world import sim

from support.golden import GOLDEN


def learners_trajectory_hash(backend: str, label: bool, continuous: bool = False) -> str:
    """support.golden.trajectory_hash, run by LearnersVectorEnv with one learner (its axis dropped)."""
    venv = LearnersVectorEnv(16, backend=backend, label_expert=label, learners=1, continuous=continuous)
    h = hashlib.sha256()
    obs, info = venv.reset(seed=2024)
    assert obs.shape == (16, 1, 11)
    h.update(obs[:, 0].tobytes())
    h.update(venv.positions.tobytes())
    h.update(venv.velocities.tobytes())
    rng = np.random.default_rng(7)
    for _ in range(50):
        actions = rng.integers(0, sim.N_ACTIONS, 16)
        if label:
            actions = np.where(rng.random(16) < 0.5, info["expert_action"][:, 0], actions)
        step = sim.ACTIONS[actions].astype(np.float32)[:, None] if continuous else actions[:, None]
        obs, rew, term, trunc, info = venv.step(step)
        for x in (obs[:, 0], rew[:, 0], term, trunc, venv.positions, venv.velocities):
            h.update(np.ascontiguousarray(x).tobytes())
        for x in (info["eps_f"][:, 0], info["eps_g"][:, 0]):
            h.update(np.ascontiguousarray(x).tobytes())
        if label:
            for key in ("expert_action", "reynolds_velocity", "action_rewards", "action_obs"):
                h.update(np.ascontiguousarray(info[key][:, 0]).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize(("backend", "label"), list(GOLDEN))
def test_one_learner_reproduces_the_golden_trajectory(backend: str, label: bool) -> None:
    assert learners_trajectory_hash(backend, label) == GOLDEN[(backend, label)]


@pytest.mark.parametrize("label", [False, True])
def test_one_learner_with_continuous_table_velocities_reproduces_the_golden_trajectory(label: bool) -> None:
    assert learners_trajectory_hash("numba", label, continuous=True) == GOLDEN[("numba", label)]


def _run(venv: LearnersVectorEnv, steps: int, seed: int = 3) -> list[tuple]:
    rng = np.random.default_rng(seed)
    out = []
    obs, info = venv.reset(seed=100)
    out.append((obs, venv.positions.copy(), info.get("expert_action")))
    for _ in range(steps):
        if venv.continuous:
            actions = rng.uniform(-1.2, 1.2, (venv.num_envs, venv.learners, 2))
        else:
            actions = rng.integers(0, sim.N_ACTIONS, (venv.num_envs, venv.learners))
        obs, rew, term, trunc, info = venv.step(actions)
        out.append((obs, rew, trunc, venv.positions.copy(), venv.velocities.copy(), info["eps_f"],
                    info.get("expert_action"), info.get("action_rewards"), info.get("expert_velocity")))  # fmt: skip
    return out


@pytest.mark.parametrize("k", [3, 10])
@pytest.mark.parametrize("update", ["sequential", "synchronous"])
def test_the_vector_env_equals_its_numpy_reference(k: int, update: str) -> None:
    kw = dict(learners=k, update=update, label_expert=True, radii="per_episode", max_episode_steps=7)
    fast = _run(LearnersVectorEnv(4, backend="numba", **kw), 16)
    ref = _run(LearnersVectorEnv(4, backend="numpy", **kw), 16)
    for a, b in zip(fast, ref):
        for x, y in zip(a, b):
            if x is None:
                assert y is None
            else:
                np.testing.assert_allclose(np.asarray(x, float), np.asarray(y, float), rtol=0, atol=1e-12)


def test_shapes_spaces_and_the_next_step_autoreset() -> None:
    e, k = 5, 4
    venv = LearnersVectorEnv(e, learners=k, max_episode_steps=3)
    assert venv.single_observation_space.shape == (k, 11)
    assert venv.observation_space.shape == (e, k, 11)
    assert venv.action_space.shape == (e, k)
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    for t in range(3):
        obs, rew, term, trunc, info = venv.step(np.full((e, k), 4))
        assert rew.shape == (e, k) and info["eps_f"].shape == (e, k) and trunc.shape == (e,)
        assert trunc.all() == (t == 2) and not term.any()
    obs, rew, term, trunc, info = venv.step(np.full((e, k), 4))
    assert (rew == 0).all() and not trunc.any()
    # world w restarts from its own generator, as FlockEnv seeded w would after one episode
    for w in range(e):
        single = FlockEnv(max_episode_steps=3)
        single.reset(seed=w)
        for _ in range(3):
            single.step(4)
        single.reset()
        np.testing.assert_array_equal(venv.positions[w], single.positions)


def test_same_step_autoreset_reports_the_final_observations() -> None:
    venv = LearnersVectorEnv(3, learners=2, max_episode_steps=2, autoreset_mode=AutoresetMode.SAME_STEP)
    venv.reset(seed=1)
    venv.step(np.zeros((3, 2), np.int64))
    obs, rew, term, trunc, info = venv.step(np.zeros((3, 2), np.int64))
    assert trunc.all() and info["final_obs"].shape == (3, 2, 11)
    assert (rew != 0).any() and not np.array_equal(info["final_obs"], obs)


def test_worlds_start_as_the_single_learner_worlds_of_the_same_seeds() -> None:
    venv = LearnersVectorEnv(3, learners=10)
    obs, _ = venv.reset(seed=40)
    for w in range(3):
        single = FlockEnv()
        first, _ = single.reset(seed=40 + w)
        np.testing.assert_array_equal(venv.positions[w], single.positions)
        np.testing.assert_array_equal(obs[w, 0], first)  # learner 0 sees what the single agent sees
        assert obs[w, 3, 10] == sim.observe_learners(single.positions[None], single.velocities[None],
                                                     EnvConfig(), None, 10)[0, 3, 10]  # fmt: skip


def test_observe_radii_appends_each_world_radii_for_every_learner() -> None:
    venv = LearnersVectorEnv(2, learners=3, observe_radii=True, radii=[[2.0, 7.0], [4.0, 12.0]])
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 3, 13)
    np.testing.assert_array_equal(obs[0, :, 11:], [[2.0, 7.0]] * 3)
    np.testing.assert_array_equal(obs[1, :, 11:], [[4.0, 12.0]] * 3)


def test_bad_actions_are_refused() -> None:
    venv = LearnersVectorEnv(2, learners=3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(2, 3\)"):
        venv.step(np.zeros((2,), np.int64))
    with pytest.raises(ValueError, match="must lie in"):
        venv.step(np.full((2, 3), 9))
    cont = LearnersVectorEnv(2, learners=3, continuous=True)
    cont.reset(seed=0)
    bad = np.zeros((2, 3, 2))
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        cont.step(bad)


@pytest.mark.parametrize("cls", [FlockEnv, FlockVectorEnv])
def test_single_learner_envs_refuse_several_learners(cls) -> None:
    args = () if cls is FlockEnv else (2,)
    with pytest.raises(ConfigError, match="env.learners: .* takes one learner, got 3"):
        cls(*args, learners=3)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"learners": 1},
        {"learners": 3},
        {"learners": 10, "continuous": True, "label_expert": True},
        {"learners": 4, "radii": "per_episode", "update": "synchronous", "observe_radii": True},
    ],
)
def test_the_parallel_env_passes_the_pettingzoo_api_and_seed_tests(kwargs: dict) -> None:
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    parallel_api_test(FlockParallelEnv(**kwargs), num_cycles=60)
    parallel_seed_test(lambda: FlockParallelEnv(**kwargs))


def test_the_parallel_env_is_one_world_of_the_vector_env() -> None:
    k = 3
    par = FlockParallelEnv(learners=k, label_expert=True)
    venv = LearnersVectorEnv(1, learners=k, label_expert=True)
    obs, infos = par.reset(seed=9)
    vobs, vinfo = venv.reset(seed=9)
    assert par.agents == ["learner_0", "learner_1", "learner_2"]
    rng = np.random.default_rng(0)
    for _ in range(50):
        for i, a in enumerate(par.agents):
            np.testing.assert_array_equal(obs[a], vobs[0, i])
            assert infos[a]["expert_action"] == vinfo["expert_action"][0, i]
        acts = rng.integers(0, 9, k)
        obs, rew, term, trunc, infos = par.step({f"learner_{i}": int(acts[i]) for i in range(k)})
        vobs, vrew, _, vtrunc, vinfo = venv.step(acts[None])
        assert [rew[f"learner_{i}"] for i in range(k)] == vrew[0].tolist()
        np.testing.assert_array_equal(par.positions, venv.positions[0])
    assert all(trunc.values()) and par.agents == []


def test_the_parallel_env_takes_a_given_world_and_radii() -> None:
    cfg = EnvConfig()
    rng = np.random.default_rng(1)
    pos = rng.random((cfg.population, 2)) * cfg.size
    vel = sim.normalize(rng.random((cfg.population, 2)) - 0.5)
    par = FlockParallelEnv(learners=10)
    obs, infos = par.reset(options={"positions": pos, "velocities": vel, "radii": (2.5, 8.0)})
    np.testing.assert_array_equal(par.positions, pos)
    np.testing.assert_array_equal(par.velocities, vel)
    assert par.radii == (2.5, 8.0) and tuple(infos["learner_4"]["radii"]) == (2.5, 8.0)
    want = sim.observe_learners(pos[None], vel[None], cfg, np.array([[2.5, 8.0]]), 10)[0].astype(np.float32)
    np.testing.assert_array_equal(np.stack([obs[a] for a in par.possible_agents]), want)
    with pytest.raises(ValueError, match="missing"):
        par.step({"learner_0": 0})
    obs, _ = par.reset(seed=0, options={"radii": (6.0, 20.0)})  # wider than the config's: the space widens
    assert all(par.observation_space(a).contains(obs[a]) for a in par.agents)
    assert par.observation_space("learner_0").high[6] >= 20.0
