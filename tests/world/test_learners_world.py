"""The world with k learners: the numba kernels against the numpy reference, and k = 1 against today's world."""

from __future__ import annotations

import numpy as np
import pytest

from flock.config import ConfigError, EnvConfig
from flock.world import learners, sim
from flock.world.dynamics import Dynamics

from support.worlds import dense_worlds

TOL = 1e-12


def _radii(kind: str, e: int, seed: int = 5) -> np.ndarray | None:
    """None (the config's, fixed) or one (inner, outer) pair a world, drawn as per-episode radii are."""
    if kind == "fixed":
        return None
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(2.0, 4.0, e), rng.uniform(6.0, 14.0, e)]


def _close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    assert np.abs(a - b).max() <= TOL


@pytest.mark.parametrize("k", [3, 10])
@pytest.mark.parametrize("radii", ["fixed", "per_episode"])
@pytest.mark.parametrize("actions", ["discrete", "continuous"])
def test_kernels_equal_the_numpy_reference(cfg: EnvConfig, k: int, radii: str, actions: str) -> None:
    e = 12
    pos, vel = dense_worlds(e, cfg, seed=k)
    r = _radii(radii, e)
    rng = np.random.default_rng(11)
    if actions == "discrete":
        lv = sim.ACTIONS[rng.integers(0, sim.N_ACTIONS, (e, k))]
    else:
        lv = rng.uniform(-1.0, 1.0, (e, k, 2))
    fast, ref = Dynamics(cfg, "numba"), Dynamics(cfg, "numpy")
    a, b = fast.transition_learners(pos, vel, lv, r), ref.transition_learners(pos, vel, lv, r)
    for name in ("positions", "velocities", "obs", "reward", "eps_f", "eps_g"):
        _close(getattr(a, name), getattr(b, name))
    assert a.obs.shape == (e, k, sim.OBS_DIM) and a.reward.shape == (e, k)
    la, lb = fast.label_learners(pos, vel, k, r), ref.label_learners(pos, vel, k, r)
    for name in ("reynolds_velocity", "rewards", "eps_f", "eps_g", "obs"):
        _close(getattr(la, name), getattr(lb, name))
    np.testing.assert_array_equal(la.expert_action, lb.expert_action)
    assert la.expert_action.shape == (e, k)
    if actions == "continuous":  # a*_c,i: 1089 worlds per learner in the reference, so fewer worlds
        few = slice(0, 3)
        rf = None if r is None else r[few]
        ca = fast.label_learners_continuous(pos[few], vel[few], k, rf)
        cb = ref.label_learners_continuous(pos[few], vel[few], k, rf)
        _close(ca.reward, cb.reward)
        _close(ca.reynolds_velocity, cb.reynolds_velocity)
        np.testing.assert_array_equal(ca.index, cb.index)
        np.testing.assert_array_equal(ca.velocity, cb.velocity)
        np.testing.assert_array_equal(ca.expert_action, cb.expert_action)
        np.testing.assert_array_equal(ca.expert_action, la.expert_action[few])
        assert (ca.reward >= la.rewards[few].max(-1) - TOL).all()  # the grid holds the nine actions


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("radii", ["fixed", "per_episode"])
def test_one_learner_is_the_single_agent_world_bit_for_bit(cfg: EnvConfig, backend: str, radii: str) -> None:
    e = 16
    pos, vel = dense_worlds(e, cfg, seed=2)
    r = _radii(radii, e)
    dyn = Dynamics(cfg, backend)
    av = np.random.default_rng(3).uniform(-1.0, 1.0, (e, 2))
    one, many = dyn.transition_velocities(pos, vel, av, r), dyn.transition_learners(pos, vel, av[:, None], r)
    for name in ("positions", "velocities"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name))
    for name in ("obs", "reward", "eps_f", "eps_g"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name)[:, 0])
    lab, labs = dyn.label(pos, vel, r), dyn.label_learners(pos, vel, 1, r)
    for name in ("expert_action", "reynolds_velocity", "rewards", "eps_f", "eps_g", "obs"):
        np.testing.assert_array_equal(getattr(lab, name), getattr(labs, name)[:, 0])
    few = slice(0, 4)
    rf = None if r is None else r[few]
    c1, ck = (
        dyn.label_continuous(pos[few], vel[few], rf),
        dyn.label_learners_continuous(pos[few], vel[few], 1, rf),
    )
    for name in ("velocity", "index", "reward", "expert_action", "reynolds_velocity"):
        np.testing.assert_array_equal(getattr(c1, name), getattr(ck, name)[:, 0])


def test_the_generic_continuous_kernel_with_one_learner_matches_the_fast_pass(cfg: EnvConfig) -> None:
    from flock.world import kernels

    pos, vel = dense_worlds(6, cfg, seed=9)
    dyn = Dynamics(cfg)
    fast = dyn.label_continuous(pos, vel)
    out = (np.empty((6, 1, 2)), np.empty((6, 1), np.int64), np.empty((6, 1)), np.empty((6, 1), np.int64))
    rv = np.empty((6, 1, 2))
    kernels.learners_continuous_label_kernel(pos, vel, dyn._radii(6, None), dyn._prm, *out, rv)
    np.testing.assert_array_equal(out[1][:, 0], fast.index)
    np.testing.assert_array_equal(out[3][:, 0], fast.expert_action)
    _close(out[2][:, 0], fast.reward)


def test_a_label_is_the_reward_with_every_other_learner_at_its_reynolds_velocity(cfg: EnvConfig) -> None:
    e, k = 8, 4
    pos, vel = dense_worlds(e, cfg, seed=4)
    dyn = Dynamics(cfg)
    lab = dyn.label_learners(pos, vel, k)
    for i in range(k):
        for a in (0, 4, 8):
            lv = lab.reynolds_velocity.copy()
            lv[:, i] = sim.ACTIONS[a]
            tr = dyn.transition_learners(pos, vel, lv)
            _close(tr.reward[:, i], lab.rewards[:, i, a])


def test_a_learner_at_its_reynolds_velocity_scores_zero_flocking_error(cfg: EnvConfig) -> None:
    e, k = 8, 5
    pos, vel = dense_worlds(e, cfg, seed=6)
    dyn = Dynamics(cfg)
    rng = np.random.default_rng(0)
    lv = rng.uniform(-1.0, 1.0, (e, k, 2))
    rv = dyn.label_learners(pos, vel, k).reynolds_velocity
    lv[:, 2] = rv[:, 2]
    tr = dyn.transition_learners(pos, vel, lv)
    assert (tr.eps_f[:, 2] == 0).all()
    assert (tr.eps_f[:, [0, 1, 3, 4]] < 0).any()


def test_synchronous_learners_at_their_reynolds_velocities_move_as_boids() -> None:
    cfg = EnvConfig(update="synchronous")
    pos, vel = dense_worlds(10, cfg, seed=8)
    dyn = Dynamics(cfg)
    k = cfg.population
    rv = dyn.label_learners(pos, vel, k).reynolds_velocity
    tr = dyn.transition_learners(pos, vel, rv)
    boids_pos, boids_vel = sim.step_worlds(pos, vel, learners.reynolds_velocities(pos, vel, cfg, 1), cfg)
    np.testing.assert_allclose(tr.velocities, boids_vel, rtol=0, atol=TOL)
    np.testing.assert_allclose(tr.positions, boids_pos, rtol=0, atol=TOL)


def test_sequential_learners_move_before_the_boids_see_them() -> None:
    cfg = EnvConfig(update="sequential")
    pos, vel = dense_worlds(10, cfg, seed=8)
    dyn = Dynamics(cfg)
    lv = np.zeros((10, 3, 2))  # the learners stand still: the boids' alignment must see zeros
    tr = dyn.transition_learners(pos, vel, lv)
    assert (tr.velocities[:, :3] == 0).all()
    new_vel = vel.copy()
    new_vel[:, :3] = 0.0
    terms = sim.rule_terms(pos, vel, cfg)
    for i in range(3, cfg.population):
        new_vel[:, i] = sim._boid_velocity(vel[:, i], terms, i, new_vel, cfg)
    np.testing.assert_allclose(tr.velocities, new_vel, rtol=0, atol=TOL)


@pytest.mark.parametrize("k", [0, 11])
def test_env_learners_outside_one_to_population_is_a_config_error(k: int) -> None:
    with pytest.raises(ConfigError, match="env.learners"):
        EnvConfig(learners=k)


def test_a_learner_count_outside_the_world_is_refused() -> None:
    cfg = EnvConfig()
    pos, vel = dense_worlds(2, cfg)
    with pytest.raises(ValueError, match="learners"):
        Dynamics(cfg).label_learners(pos, vel, 0)
    with pytest.raises(ValueError, match="learner velocities"):
        Dynamics(cfg).transition_learners(pos, vel, np.zeros((2, 11, 2)))
