"""The hashes of a seeded vector-env trajectory of the world as it was, and the function that computes them.

``tests/world/test_world_golden.py`` says how they were made; the envs and the generic actions are held to them too.
"""

from __future__ import annotations

import hashlib

import numpy as np

from flock.envs.boids import FlockVectorEnv

GOLDEN = {
    ("numba", False): "d54c1cba1c2aa0ac5f5a006e1af221536e5af72a904473a057a40b4af5df8217",
    ("numba", True): "9b9c245a04ed5f5b4262cf3849e644f2526a5b4b83ea2f609e879a7195e2557f",
    ("numpy", False): "d54c1cba1c2aa0ac5f5a006e1af221536e5af72a904473a057a40b4af5df8217",
    ("numpy", True): "9b9c245a04ed5f5b4262cf3849e644f2526a5b4b83ea2f609e879a7195e2557f",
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
