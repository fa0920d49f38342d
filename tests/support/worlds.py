"""Hand-built worlds: random ones drawn as FlockEnv draws them, and dense ones where every rule acts."""

from __future__ import annotations

import numpy as np

from flock.config import EnvConfig
from flock.world import sim


def random_worlds(n_worlds: int, cfg: EnvConfig, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(E, N, 2) positions and velocities drawn as FlockEnv draws them."""
    rng = np.random.default_rng(seed)
    pairs = [sim.initial_state(rng, cfg) for _ in range(n_worlds)]
    return np.stack([p for p, _ in pairs]), np.stack([v for _, v in pairs])


def dense_worlds(n_worlds: int, cfg: EnvConfig, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Worlds packed into a small square, so that every rule has neighbours to act on."""
    rng = np.random.default_rng(seed)
    pos = 20.0 + rng.random((n_worlds, cfg.population, 2)) * 8.0
    vel = sim.normalize(rng.random((n_worlds, cfg.population, 2)) - 0.5)
    return pos, vel
