"""Bit-identity with the world as it was before per-world radii and generic actions.

The hashes were computed with the code of commit 89105fd (discrete actions, one
shared parameter vector): a seeded 50-step trajectory of a 16-world
FlockVectorEnv, with and without expert labels, on both backends. Any change in
any produced number (positions, velocities, observations, rewards, reward terms,
labels) changes a hash.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from flock.envs.boids import FlockVectorEnv

GOLDEN = {
    ("numba", False): "d54c1cba1c2aa0ac5f5a006e1af221536e5af72a904473a057a40b4af5df8217",
    ("numba", True): "9b9c245a04ed5f5b4262cf3849e644f2526a5b4b83ea2f609e879a7195e2557f",
    ("numpy", False): "d54c1cba1c2aa0ac5f5a006e1af221536e5af72a904473a057a40b4af5df8217",
    ("numpy", True): "9b9c245a04ed5f5b4262cf3849e644f2526a5b4b83ea2f609e879a7195e2557f",
}
#: Dynamics.transition and Dynamics.label on 64 dense worlds, per update order (both backends agree).
GOLDEN_DYNAMICS = {
    "sequential": "3f117486bfd93beab50c89454e3c40f345397ebb01cdb98c1dd508c313b0f65d",
    "synchronous": "9b87989b615884ef54120a89395453112be6ee36aedf4ac417eff31a666109e0",
}


def trajectory_hash(backend: str, label: bool, continuous: bool = False) -> str:
    """sha256 over every array a seeded 16-world, 50-step run produces."""
    from flock.world import sim

    venv = FlockVectorEnv(
        16, backend=backend, label_expert=label, **({"continuous": True} if continuous else {})
    )
    h = hashlib.sha256()
    obs, info = venv.reset(seed=2024)
    h.update(obs.tobytes())
    h.update(venv.positions.tobytes())
    h.update(venv.velocities.tobytes())
    rng = np.random.default_rng(7)
    for _ in range(50):
        actions = rng.integers(0, sim.N_ACTIONS, 16)
        if label:
            actions = np.where(rng.random(16) < 0.5, info["expert_action"], actions)
        step_actions = sim.ACTIONS[actions].astype(np.float32) if continuous else actions
        obs, rew, term, trunc, info = venv.step(step_actions)
        for x in (obs, rew, term, trunc, venv.positions, venv.velocities, info["eps_f"], info["eps_g"]):
            h.update(np.ascontiguousarray(x).tobytes())
        if label:
            for key in ("expert_action", "reynolds_velocity", "action_rewards", "action_obs"):
                h.update(np.ascontiguousarray(info[key]).tobytes())
    return h.hexdigest()


def dynamics_hash(backend: str, update: str) -> str:
    """sha256 over a transition and a label of 64 dense worlds."""
    from conftest import dense_worlds

    from flock.config import EnvConfig
    from flock.world.dynamics import Dynamics

    cfg = EnvConfig(update=update)
    pos, vel = dense_worlds(64, cfg, seed=3)
    dyn = Dynamics(cfg, backend)
    tr = dyn.transition(pos, vel, np.arange(64) % 9)
    lab = dyn.label(pos, vel)
    h = hashlib.sha256()
    for x in (tr.positions, tr.velocities, tr.obs, tr.reward, tr.eps_f, tr.eps_g):
        h.update(np.ascontiguousarray(x).tobytes())
    for name in (
        "expert_action",
        "reynolds_velocity",
        "rewards",
        "eps_f",
        "eps_g",
        "positions",
        "velocities",
        "obs",
    ):
        h.update(np.ascontiguousarray(getattr(lab, name)).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize(("backend", "label"), list(GOLDEN))
def test_seeded_vector_trajectory_is_bit_identical_to_before(backend, label):
    assert trajectory_hash(backend, label) == GOLDEN[(backend, label)]


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("update", list(GOLDEN_DYNAMICS))
def test_dynamics_are_bit_identical_to_before(backend, update):
    assert dynamics_hash(backend, update) == GOLDEN_DYNAMICS[update]
