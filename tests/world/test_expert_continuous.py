"""The continuous expert a*_c (docs/spec.md, section 7) against a brute force written here, on both backends."""

from __future__ import annotations

import numpy as np
import pytest

from flock.config import EnvConfig
from flock.world import expert, sim
from flock.world.dynamics import Dynamics
from flock.world.spaces import ACTIONS, GRID_SIDE, GRID_STEP, GRID_VELOCITIES

BACKENDS = ("numba", "numpy")


def brute_force(pos, vel, cfg, radii):
    """Every grid velocity's one-step reward (E, 1089), each world stepped once per grid velocity
    (as 1089 copies of it), and a*_c's grid index by the rule of docs/spec.md, section 7, written out with loops."""
    e, g = len(pos), len(GRID_VELOCITIES)
    radii = sim.world_radii(cfg, e, radii)
    rewards = np.empty((e, g))
    for w in range(e):
        copies = [np.repeat(x[w : w + 1], g, axis=0) for x in (pos, vel, radii)]
        rewards[w] = sim.transition_velocities(copies[0], copies[1], GRID_VELOCITIES, cfg, copies[2]).reward
    rv = sim.reynolds_velocity(pos, vel, cfg, radii)
    index = np.empty(e, np.int64)
    for w in range(e):
        best = rewards[w].max()
        tied = np.flatnonzero(rewards[w] >= best - 1e-12)
        dist = np.array([np.hypot(*(GRID_VELOCITIES[g] - rv[w])) for g in tied])
        index[w] = tied[np.flatnonzero(dist <= dist.min() + 1e-12)[0]]
    return rewards, index, rv


def robust(rewards, rv):
    """Rows whose choice no rounding can flip: no reward and no tied distance near a 1e-12 threshold."""
    best = rewards.max(1, keepdims=True)
    gap = best - rewards
    ok = ~((gap > 0.5e-12) & (gap < 2e-12)).any(1)
    dist = np.hypot(*(GRID_VELOCITIES[None] - rv[:, None]).transpose(2, 0, 1))
    dist = np.where(gap <= 1e-12, dist, np.inf)
    over = dist - dist.min(1, keepdims=True)
    return ok & ~((over > 0.5e-12) & (over < 2e-12)).any(1)


def worlds(cfg: EnvConfig, seed: int):
    """Random worlds, worlds advanced by a* until boids cluster, dense clusters and a corner
    cluster (clipping), each world with radii of its own."""
    rng = np.random.default_rng(seed)
    pairs = [sim.initial_state(rng, cfg) for _ in range(24)]
    pos = np.stack([p for p, _ in pairs])
    vel = np.stack([v for _, v in pairs])
    dyn = Dynamics(cfg)
    for _ in range(30):  # the second half clusters
        tr = dyn.transition(pos[12:], vel[12:], dyn.label(pos[12:], vel[12:]).expert_action)
        pos[12:], vel[12:] = tr.positions, tr.velocities
    dense = 20.0 + rng.random((6, cfg.population, 2)) * 8.0
    corner = rng.random((4, cfg.population, 2)) * 5.0
    corner[:, 0] = 0.0  # the agent in the corner: many velocities clip to the same place
    pos = np.concatenate([pos, dense, corner])
    vel = np.concatenate([vel, sim.normalize(rng.random((10, cfg.population, 2)) - 0.5)])
    radii = np.stack([rng.uniform(2, 4, len(pos)), rng.uniform(6, 14, len(pos))], axis=1)
    return pos, vel, radii


@pytest.fixture(scope="module", params=["sequential", "synchronous"])
def case(request):
    cfg = EnvConfig(update=request.param)
    pos, vel, radii = worlds(cfg, seed=3)
    return cfg, pos, vel, radii, *brute_force(pos, vel, cfg, radii)


def test_grid_holds_the_spec_velocities_and_the_nine_actions():
    assert GRID_VELOCITIES.shape == (1089, 2) and GRID_VELOCITIES.dtype == np.float64
    assert not GRID_VELOCITIES.flags.writeable
    assert GRID_STEP == 1 / 16 and GRID_SIDE == 33
    ix, iy = 5, 30
    np.testing.assert_array_equal(GRID_VELOCITIES[33 * ix + iy], [-1 + ix / 16, -1 + iy / 16])
    for k, (vx, vy) in enumerate(ACTIONS):
        ix, iy = int(16 * (vx + 1)), int(16 * (vy + 1))
        assert ix in (0, 16, 32) and iy in (0, 16, 32)
        np.testing.assert_array_equal(GRID_VELOCITIES[33 * ix + iy], ACTIONS[k])


@pytest.mark.parametrize("backend", BACKENDS)
def test_continuous_expert_matches_the_brute_force(case, backend):
    cfg, pos, vel, radii, rewards, index, rv = case
    got = expert.continuous_expert(pos, vel, cfg, backend=backend, radii=radii)
    rows = np.arange(len(pos))
    np.testing.assert_allclose(got.reward, rewards.max(1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(rewards[rows, got.index], rewards.max(1), rtol=0, atol=1e-9)  # near-best
    ok = robust(rewards, rv)
    assert ok.mean() > 0.9
    np.testing.assert_array_equal(got.index[ok], index[ok])
    np.testing.assert_array_equal(got.velocity, GRID_VELOCITIES[got.index])
    np.testing.assert_allclose(got.reynolds_velocity, rv, rtol=0, atol=1e-12)
    discrete = sim.label(pos, vel, cfg, radii)
    np.testing.assert_array_equal(got.expert_action, discrete.expert_action)
    assert got.index.dtype == np.int64 and got.expert_action.dtype == np.int64


def test_backends_agree_and_the_reward_is_the_step_reward(case):
    cfg, pos, vel, radii, *_ = case
    fast = Dynamics(cfg).label_continuous(pos, vel, radii)
    slow = Dynamics(cfg, "numpy").label_continuous(pos, vel, radii)
    np.testing.assert_allclose(fast.reward, slow.reward, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast.expert_action, Dynamics(cfg).label(pos, vel, radii).expert_action)
    stepped = Dynamics(cfg).transition_velocities(pos, vel, fast.velocity, radii)
    np.testing.assert_allclose(stepped.reward, fast.reward, rtol=0, atol=1e-12)


@pytest.mark.parametrize("update", ["sequential", "synchronous"])
def test_continuous_expert_is_never_worse_than_the_discrete_one(update):
    cfg = EnvConfig(update=update)
    pos, vel, radii = worlds(cfg, seed=11)
    got = Dynamics(cfg).label_continuous(pos, vel, radii)
    best_discrete = sim.label(pos, vel, cfg, radii).rewards.max(1)
    assert (got.reward >= best_discrete - 1e-12).all()
    assert (got.reward > best_discrete + 1e-6).mean() > 0.5  # the finer grid usually does better


def isolated(v0):
    """The agent alone at the centre, the boids far off in a corner: with w_g = 0 every
    grid velocity scores exactly 0, so the tie rule alone picks a*_c."""
    cfg = EnvConfig(w_g=0.0)
    pos = np.full((1, cfg.population, 2), 46.0)
    pos[0, 1:, 0] += np.arange(cfg.population - 1) * 0.3
    pos[0, 0] = 25.0
    vel = np.zeros((1, cfg.population, 2))
    vel[0, :, 0] = 1.0
    vel[0, 0] = v0
    return cfg, pos, vel


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_tie_goes_to_the_grid_point_nearest_the_reynolds_velocity(backend):
    cfg, pos, vel = isolated([0.6, 0.8])
    rewards, _, _ = brute_force(pos, vel, cfg, None)
    assert (rewards == 0.0).all()  # the whole grid is tied
    got = expert.continuous_expert(pos, vel, cfg, backend=backend)
    np.testing.assert_allclose(got.reynolds_velocity[0], [0.6, 0.8])
    np.testing.assert_array_equal(got.velocity[0], [0.625, 0.8125])
    assert got.index[0] == 33 * 26 + 29 and got.reward[0] == 0.0
    assert got.expert_action[0] == 8  # a*: (1, 1) is the action nearest (0.6, 0.8)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_tie_in_distance_goes_to_the_lowest_grid_index(backend):
    cfg, pos, vel = isolated([np.sqrt(1 - 1 / 1024), 1 / 32])  # midway between (1, 0) and (1, 1/16)
    got = expert.continuous_expert(pos, vel, cfg, backend=backend)
    gap = GRID_VELOCITIES[[33 * 32 + 16, 33 * 32 + 17]] - got.reynolds_velocity[0]
    d = np.hypot(gap[:, 0], gap[:, 1])
    assert abs(d[0] - d[1]) < 1e-12
    assert got.index[0] == 33 * 32 + 16
    np.testing.assert_array_equal(got.velocity[0], [1.0, 0.0])
    assert got.expert_action[0] == 7  # (1, 0)
