"""The Reynolds experts a* (docs/spec.md, section 4) and a*_c (docs/spec.md, section 7) as batched pure functions, and the labels learners take.

For a batch of worlds ``(E, N, 2)`` :func:`label` gives every action's one-step
reward, the continuous Reynolds velocity and a* (best reward; ties to the action
nearest the Reynolds velocity, then the lowest index); :func:`continuous_expert`
gives a*_c, the same rule over the 33 x 33 velocity grid, with a* beside it. Datasets store the full
world at every step, so any of these can be recomputed from a dataset later:
:func:`action_outcomes` gives every action's reward and next observation, the
source of behaviour cloning's soft targets and of the all-action backups.
Every function takes ``radii``, each world's (inner, outer) radii (an array that
broadcasts to ``(E, 2)``; default: the config's for every world).
"""

from __future__ import annotations

import numpy as np

from flock.config import EnvConfig
from flock.world.dynamics import Backend, Dynamics
from flock.world.sim import N_ACTIONS, ContinuousLabels, Labels, check_radii, world_radii
from flock.world.spaces import OBS_DIM


def label(
    positions: np.ndarray,
    velocities: np.ndarray,
    cfg: EnvConfig,
    backend: Backend = "numba",
    radii: np.ndarray | None = None,
) -> Labels:
    """Every action's next world and one-step reward, the Reynolds velocity and a*, for (E, N, 2) worlds."""
    return Dynamics(cfg, backend).label(positions, velocities, _checked(radii, len(positions)))


def continuous_expert(
    positions: np.ndarray,
    velocities: np.ndarray,
    cfg: EnvConfig,
    backend: Backend = "numba",
    radii: np.ndarray | None = None,
) -> ContinuousLabels:
    """a*_c for (E, N, 2) worlds: the grid velocity with the best one-step reward (docs/spec.md, section 7).

    The grid is :data:`flock.world.spaces.GRID_VELOCITIES` (h = 1/16, 1089 points, the
    nine actions among them), so a*_c never scores below a*. Ties within 1e-12 go to
    the velocity nearest the Reynolds velocity, then the lowest grid index. The result
    also holds a* and the Reynolds velocity, so one call labels a continuous dataset.
    """
    return Dynamics(cfg, backend).label_continuous(positions, velocities, _checked(radii, len(positions)))


def expert_action(
    positions: np.ndarray, velocities: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None
) -> np.ndarray:
    """a* (E,) for a batch of worlds."""
    return label(positions, velocities, cfg, radii=radii).expert_action


def _checked(radii: np.ndarray | None, num_worlds: int) -> np.ndarray | None:
    return None if radii is None else check_radii(radii, num_worlds)


def soft_targets(rewards: np.ndarray, temperature: float) -> np.ndarray:
    """Action probabilities ``softmax((r_k - max r) / temperature)`` over the 9 one-step rewards.

    Near-ties share the probability, so a learner is not pushed hard between actions
    that are worth the same; ``temperature -> 0`` gives a one-hot a* (up to ties).
    """
    if temperature <= 0:
        raise ValueError(f"temperature: must be > 0, got {temperature}")
    z = (rewards - rewards.max(-1, keepdims=True)) / temperature
    p = np.exp(z)
    return p / p.sum(-1, keepdims=True)


def action_outcomes(
    positions: np.ndarray, velocities: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Every action's one-step reward (M, 9) and next observation (M, 9, 11, float32) from (M, N, 2) worlds.

    The dynamics are deterministic, so a stored world state gives the outcome of
    every action, not just the one taken: behaviour cloning's soft targets and the
    all-action backups of the offline and fine-tuning stages are built from these.
    """
    labels = Dynamics(cfg).label(positions, velocities, _checked(radii, len(positions)))
    return labels.rewards, labels.obs.astype(np.float32)


def learner_outcomes(
    positions: np.ndarray,
    velocities: np.ndarray,
    learner_vel: np.ndarray,
    learner: np.ndarray,
    candidates: np.ndarray,
    cfg: EnvConfig,
    radii: np.ndarray | None = None,
    backend: Backend = "numba",
    chunk: int = 2048,
) -> tuple[np.ndarray, np.ndarray]:
    """One learner's reward (M, K) and next observation (M, K, 11, float32) under each of K velocities,
    from (M, N, 2) worlds of k learners in which every other learner keeps its own velocity.

    ``learner_vel`` (M, k, 2): the velocities the k learners took in each world; ``learner`` (M,):
    whose outcomes a row asks for; ``candidates`` (K, 2) or (M, K, 2): the velocities it tries
    (:data:`flock.world.spaces.ACTIONS` for the nine actions). This is the many-learner form of
    :func:`action_outcomes` (docs/many_learners.md, "Learning as a flock"): with one learner it
    gives the same rewards and observations.
    """
    pos = np.asarray(positions, np.float64)
    m, k = len(pos), np.shape(learner_vel)[1]
    cand = np.broadcast_to(np.asarray(candidates, np.float64), (m, *np.shape(candidates)[-2:]))
    n_cand = cand.shape[1]
    who = np.asarray(learner, np.int64)
    rad = world_radii(cfg, m, radii)
    dyn = Dynamics(cfg, backend)
    rewards = np.empty((m, n_cand))
    obs = np.empty((m, n_cand, OBS_DIM), np.float32)
    for lo in range(0, m, chunk):
        rows = slice(lo, min(lo + chunk, m))
        c = rows.stop - lo
        worlds = np.repeat(np.asarray(learner_vel[rows], np.float64)[:, None], n_cand, axis=1)  # (c, K, k, 2)
        worlds[np.arange(c), :, who[rows]] = cand[rows]
        tr = dyn.transition_learners(
            np.repeat(pos[rows], n_cand, axis=0),
            np.repeat(np.asarray(velocities[rows], np.float64), n_cand, axis=0),
            worlds.reshape(c * n_cand, k, 2),
            np.repeat(rad[rows], n_cand, axis=0),
        )
        mine = np.repeat(who[rows], n_cand)
        at = np.arange(c * n_cand)
        rewards[rows] = tr.reward[at, mine].reshape(c, n_cand)
        obs[rows] = tr.obs[at, mine].reshape(c, n_cand, -1)
    return rewards, obs


def lookahead_values(
    positions: np.ndarray,
    velocities: np.ndarray,
    cfg: EnvConfig,
    depth: int,
    gamma: float,
    chunk: int = 64,
    radii: np.ndarray | None = None,
) -> np.ndarray:
    """Each first action's best ``depth``-step discounted reward (M, 9) from (M, N, 2) worlds, by exhaustive search.

    ``depth = 1`` gives the one-step rewards a* maximises. A greedy policy on deeper
    values plans on the full world state, which no policy on the 11-feature
    observation sees: it bounds how far above the expert a learner could go
    (``benchmarks/bench_ceiling.py``). The cost is ``9 ** depth`` world steps per
    state, so worlds are searched ``chunk`` at a time. A world keeps its radii
    along the search.
    """
    if depth < 1:
        raise ValueError(f"depth: must be >= 1, got {depth}")
    dyn = Dynamics(cfg)
    m = len(positions)
    if m == 0:
        return np.empty((0, N_ACTIONS))
    radii = world_radii(cfg, m, radii)

    def search(pos: np.ndarray, vel: np.ndarray, rad: np.ndarray, d: int) -> np.ndarray:
        lab = dyn.label(pos, vel, rad)
        if d == 1:
            return lab.rewards
        m, k, n = lab.positions.shape[:3]
        later = search(
            lab.positions.reshape(m * k, n, 2),
            lab.velocities.reshape(m * k, n, 2),
            np.repeat(rad, k, axis=0),
            d - 1,
        )
        return lab.rewards + gamma * later.max(-1).reshape(m, k)

    return np.concatenate(
        [
            search(positions[i : i + chunk], velocities[i : i + chunk], radii[i : i + chunk], depth)
            for i in range(0, m, chunk)
        ]
    )
