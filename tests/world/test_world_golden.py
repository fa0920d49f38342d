"""Bit-identity with the world as it was before per-world radii and generic actions.

The hashes were computed with the world as it was before that change (discrete actions, one
shared parameter vector): a seeded 50-step trajectory of a 16-world
FlockVectorEnv, with and without expert labels, on both backends. Any change in
any produced number (positions, velocities, observations, rewards, reward terms,
labels) changes a hash.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from support.golden import GOLDEN, trajectory_hash

#: Dynamics.transition and Dynamics.label on 64 dense worlds, per update order (both backends agree).
GOLDEN_DYNAMICS = {
    "sequential": "3f117486bfd93beab50c89454e3c40f345397ebb01cdb98c1dd508c313b0f65d",
    "synchronous": "9b87989b615884ef54120a89395453112be6ee36aedf4ac417eff31a666109e0",
}


def dynamics_hash(backend: str, update: str) -> str:
    """sha256 over a transition and a label of 64 dense worlds."""
    from flock.config import EnvConfig
    from flock.world.dynamics import Dynamics

    from support.worlds import dense_worlds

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
