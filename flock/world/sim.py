"""The boids world as pure numpy functions: the readable reference.

Every function is batched over worlds: positions and velocities are float64
arrays ``(E, N, 2)``, member 0 is the learning agent. The rules, the update
orders, the observation and the reward are those of ``docs/spec.md``
sections 1-4. :mod:`flock.world.kernels` holds compiled versions of the same maths
for the hot paths; the tests check both against each other and against AgentPy.

The one loop here is over members in the ``sequential`` order, where each boid's
alignment sees the velocities already updated in this step; it is the
reference, not the hot path. :func:`label_continuous` (the continuous expert
a*_c of docs/spec.md, section 7) simply steps every world once per grid velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flock.config import EnvConfig
from flock.world.spaces import (  # noqa: F401  (re-exported: the layout used to live here)
    ACTIONS,
    FLOCKING_TERMS,
    GRID_VELOCITIES,
    N_ACTIONS,
    OBS_DIM,
    OBS_FIELDS,
    OBS_NAMES,
    ActionKind,
    agent_velocities,
)

#: Tolerance within which two rewards (or two distances) count as tied.
TIE_TOL = 1e-12


def normalize(v: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis; a zero vector stays zero."""
    norm = np.sqrt((v * v).sum(-1, keepdims=True))
    return np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)


def initial_state(rng: np.random.Generator, cfg: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """One random world ``(N, 2)``: positions uniform on [0, size)^2, unit velocities.

    Velocities are ``normalize(u)`` with ``u`` uniform on [-0.5, 0.5)^2, as in AgentPy.
    Positions are drawn first, then velocities, from the same generator.
    """
    n = cfg.population
    positions = rng.random((n, 2)) * cfg.size
    velocities = normalize(rng.random((n, 2)) - 0.5)
    return positions, velocities


def draw_radii(rng: np.random.Generator, cfg: EnvConfig) -> np.ndarray | None:
    """A new episode's (inner, outer) radii ``(2,)`` under ``env.radii: per_episode`` (docs/spec.md, section 8), else None.

    ``inner`` is uniform on ``env.inner_radius_range`` and ``outer`` on
    ``env.outer_radius_range``, two doubles drawn from ``rng`` after the world's
    positions and velocities; with ``fixed`` radii nothing is drawn, so fixed-radius
    worlds stay exactly as they were.
    """
    if cfg.radii != "per_episode":
        return None
    u = rng.random(2)
    (ilo, ihi), (olo, ohi) = cfg.inner_radius_range, cfg.outer_radius_range
    return np.array([ilo + (ihi - ilo) * u[0], olo + (ohi - olo) * u[1]])


def radii_bounds(cfg: EnvConfig) -> np.ndarray:
    """The largest (inner, outer) radii a world of ``cfg`` can have ``(1, 2)``: for observation bounds."""
    if cfg.radii == "per_episode":
        return np.array([[cfg.inner_radius_range[1], cfg.outer_radius_range[1]]])
    return np.array([[cfg.inner_radius, cfg.outer_radius]])


def check_radii(radii: np.ndarray, num_worlds: int) -> np.ndarray:
    """``radii`` as an ``(E, 2)`` float64 array of (inner, outer), validated.

    Anything that broadcasts to ``(E, 2)`` is accepted, e.g. one ``(inner, outer)``
    pair for every world. Each world needs finite radii with
    ``0 <= inner <= outer`` and ``outer > 0``, as the config's. Raises ValueError.
    """
    arr = np.asarray(radii, dtype=np.float64)
    try:
        arr = np.broadcast_to(arr, (num_worlds, 2))
    except ValueError:
        raise ValueError(
            f"radii: expected (inner, outer) of shape ({num_worlds}, 2), got shape {arr.shape}"
        ) from None
    inner, outer = arr[:, 0], arr[:, 1]
    bad = ~(np.isfinite(arr).all(-1) & (inner >= 0) & (outer > 0) & (inner <= outer))
    if bad.any():
        e = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"radii: each world needs finite 0 <= inner <= outer, outer > 0; world {e} has {arr[e].tolist()}"
        )
    return np.ascontiguousarray(arr)


def world_radii(cfg: EnvConfig, num_worlds: int, radii: np.ndarray | None = None) -> np.ndarray:
    """The (inner, outer) radii ``(E, 2)`` of every world: ``radii`` (validated), or the config's."""
    if radii is None:
        out = np.empty((num_worlds, 2))
        out[:, 0] = cfg.inner_radius
        out[:, 1] = cfg.outer_radius
        return out
    return check_radii(radii, num_worlds)


def _squared_radii(
    cfg: EnvConfig, num_worlds: int, radii: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """``inner**2`` and ``outer**2``, each ``(E,)``."""
    r2 = world_radii(cfg, num_worlds, radii) ** 2
    return r2[:, 0], r2[:, 1]


def neighbour_masks(
    pos: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean ``(E, N, N)`` masks: j is an outer / inner neighbour of i (inclusive, j != i).

    ``radii``: each world's (inner, outer) ``(E, 2)`` (default: the config's for every world).
    """
    diff = pos[:, None, :, :] - pos[:, :, None, :]
    d2 = (diff * diff).sum(-1)
    not_self = ~np.eye(pos.shape[1], dtype=bool)
    ri2, ro2 = _squared_radii(cfg, pos.shape[0], radii)
    outer = (d2 <= ro2[:, None, None]) & not_self
    inner = (d2 <= ri2[:, None, None]) & not_self
    return outer, inner


def _mean_over(mask: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``values`` (E, N, 2) over the members in ``mask`` (E, ..., N); 0 where empty."""
    count = mask.sum(-1)
    total = (mask[..., None] * values[:, None] if mask.ndim == 3 else mask[..., None] * values).sum(-2)
    mean = np.divide(total, count[..., None], out=np.zeros_like(total), where=count[..., None] > 0)
    return mean, count


def rule_terms(
    pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """The position-only parts of the boid rule for every member, from the pre-step state.

    Returns ``outer`` (E, N, N), ``count`` (E, N) and the ``cohesion``,
    ``separation`` and ``border`` vectors (E, N, 2). Alignment depends on
    velocities that change during a sequential step, so it is computed in
    :func:`step_worlds`.
    """
    outer, inner = neighbour_masks(pos, cfg, radii)
    centre, count = _mean_over(outer, pos)
    cohesion = np.where(count[..., None] > 0, cfg.cohesion_strength * (centre - pos), 0.0)
    away = (inner[..., None] * (pos[:, :, None, :] - pos[:, None, :, :])).sum(2)
    separation = cfg.separation_strength * away
    border = cfg.border_strength * (
        (pos < cfg.border_distance).astype(np.float64) - (pos > cfg.size - cfg.border_distance)
    )
    return {"outer": outer, "count": count, "cohesion": cohesion, "separation": separation, "border": border}


def _boid_velocity(
    vel_i: np.ndarray, terms: dict[str, np.ndarray], i: int, seen: np.ndarray, cfg: EnvConfig
) -> np.ndarray:
    """New velocity of member i given the velocities ``seen`` (E, N, 2) by its alignment rule."""
    mean_v, count = _mean_over(terms["outer"][:, i], seen)
    alignment = np.where(count[:, None] > 0, cfg.alignment_strength * (mean_v - vel_i), 0.0)
    return normalize(
        vel_i + (terms["cohesion"][:, i] + terms["separation"][:, i] + alignment + terms["border"][:, i])
    )


def reynolds_velocity(
    pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None
) -> np.ndarray:
    """The continuous unit velocity (E, 2) that the boid rule gives the agent from this state."""
    return _boid_velocity(vel[:, 0], rule_terms(pos, vel, cfg, radii), 0, vel, cfg)


def step_worlds(
    pos: np.ndarray,
    vel: np.ndarray,
    agent_vel: np.ndarray,
    cfg: EnvConfig,
    terms: dict | None = None,
    radii: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of every world: the agent moves with ``agent_vel`` (E, 2), boids follow the rule.

    ``sequential``: boids update in index order after the agent, each one's alignment
    seeing the velocities already updated in this step. ``synchronous``: every boid
    sees the pre-step velocities (the agent's old one included). Positions then move
    by the new velocities and are clipped to the world. ``agent_vel`` may also be
    ``(E, k, 2)``: the velocities of k learners, members ``0..k-1``, which then all
    move before the boids (docs/many_learners.md). ``terms`` (from
    :func:`rule_terms`) already hold the radii; otherwise ``radii`` (E, 2) are each
    world's (inner, outer), default the config's.
    """
    terms = rule_terms(pos, vel, cfg, radii) if terms is None else terms
    learner_vel = agent_vel[:, None] if agent_vel.ndim == 2 else agent_vel
    k = learner_vel.shape[1]
    new_vel = vel.copy()
    new_vel[:, :k] = learner_vel
    seen = new_vel if cfg.update == "sequential" else vel
    for i in range(k, pos.shape[1]):
        new_vel[:, i] = _boid_velocity(vel[:, i], terms, i, seen, cfg)
    new_pos = np.clip(pos + new_vel, 0.0, cfg.size)
    return new_pos, new_vel


def observe(pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None) -> np.ndarray:
    """The agent's observation (E, 11) float64: p, v, a, c, s, n (docs/spec.md, section 2), with each world's radii."""
    return observe_learners(pos, vel, cfg, radii, 1)[:, 0]


def observe_learners(
    pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None, learners: int = 1
) -> np.ndarray:
    """The observations (E, k, 11) float64 of members ``0..k-1``, each from its own position.

    Every other member, learner or boid, is a neighbour like any other
    (docs/many_learners.md); ``k = 1`` is :func:`observe`.
    """
    p = pos[:, :learners]
    d = pos[:, None, :, :] - p[:, :, None, :]
    d2 = (d * d).sum(-1)
    others = np.arange(pos.shape[1])[None, :] != np.arange(learners)[:, None]
    ri2, ro2 = _squared_radii(cfg, pos.shape[0], radii)
    outer = (d2 <= ro2[:, None, None]) & others
    inner = (d2 <= ri2[:, None, None]) & others
    a, n = _mean_over(outer, vel)
    c_centre, _ = _mean_over(outer, pos)
    s_centre, n_inner = _mean_over(inner, pos)
    c = np.where(n[..., None] > 0, c_centre - p, 0.0)
    s = np.where(n_inner[..., None] > 0, p - s_centre, 0.0)
    return np.concatenate([p, vel[:, :learners], a, c, s, n[..., None].astype(np.float64)], axis=-1)


def reward_terms(
    obs_next: np.ndarray, obs_reynolds: np.ndarray, cfg: EnvConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Equations 1-3: ``(reward, eps_f, eps_g)`` from the two next observations (..., 11)."""
    diff = obs_next[..., FLOCKING_TERMS] - obs_reynolds[..., FLOCKING_TERMS]
    eps_f = -(diff * diff).sum(-1) / 6.0
    to_centre = obs_next[..., 0:2] - cfg.size / 2.0
    dist = np.sqrt((to_centre * to_centre).sum(-1))
    eps_g = np.where(obs_next[..., 10] == 0, -(cfg.grouping_offset + dist), 0.0)
    return cfg.w_f * eps_f + cfg.w_g * eps_g, eps_f, eps_g


@dataclass
class Transition:
    """The result of stepping a batch of worlds: the action world and its reward."""

    positions: np.ndarray  # (E, N, 2)
    velocities: np.ndarray  # (E, N, 2)
    obs: np.ndarray  # (E, 11) float64
    reward: np.ndarray  # (E,)
    eps_f: np.ndarray  # (E,)
    eps_g: np.ndarray  # (E,)


def transition(
    pos: np.ndarray,
    vel: np.ndarray,
    actions: np.ndarray,
    cfg: EnvConfig,
    radii: np.ndarray | None = None,
    kind: ActionKind = "discrete",
) -> Transition:
    """Step with ``actions`` of ``kind`` (see :func:`flock.world.spaces.agent_velocities`) and score them."""
    return transition_velocities(pos, vel, agent_velocities(actions, kind, pos.shape[0]), cfg, radii)


def transition_velocities(
    pos: np.ndarray, vel: np.ndarray, agent_vel: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None
) -> Transition:
    """Step with the agent moving by ``agent_vel`` (E, 2) and score it against the Reynolds world.

    ``radii`` (E, 2): each world's (inner, outer), default the config's.
    """
    radii = world_radii(cfg, pos.shape[0], radii)
    terms = rule_terms(pos, vel, cfg, radii)
    new_pos, new_vel = step_worlds(pos, vel, np.asarray(agent_vel, dtype=np.float64), cfg, terms)
    rv = _boid_velocity(vel[:, 0], terms, 0, vel, cfg)
    ref_pos, ref_vel = step_worlds(pos, vel, rv, cfg, terms)
    obs = observe(new_pos, new_vel, cfg, radii)
    reward, eps_f, eps_g = reward_terms(obs, observe(ref_pos, ref_vel, cfg, radii), cfg)
    return Transition(new_pos, new_vel, obs, reward, eps_f, eps_g)


@dataclass
class Labels:
    """The Reynolds expert's view of a batch of states (docs/spec.md, section 4)."""

    expert_action: np.ndarray  # (E,) int64, a*
    reynolds_velocity: np.ndarray  # (E, 2)
    rewards: np.ndarray  # (E, 9) one-step reward of every action
    eps_f: np.ndarray  # (E, 9)
    eps_g: np.ndarray  # (E, 9)
    positions: np.ndarray  # (E, 9, N, 2) the next world of every action
    velocities: np.ndarray  # (E, 9, N, 2)
    obs: np.ndarray  # (E, 9, 11) float64


def expert_choice(rewards: np.ndarray, reynolds_vel: np.ndarray) -> np.ndarray:
    """a* from the 9 one-step rewards: best reward, ties to the action nearest the Reynolds velocity, then lowest index."""
    best = rewards.max(-1, keepdims=True)
    tied = rewards >= best - TIE_TOL
    gap = ACTIONS[None] - reynolds_vel[:, None]
    dist = np.where(tied, np.sqrt((gap * gap).sum(-1)), np.inf)
    nearest = dist <= dist.min(-1, keepdims=True) + TIE_TOL
    return np.argmax(nearest, axis=-1)


def label(pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None) -> Labels:
    """Evaluate all 9 actions from each state and pick a*; ``radii`` (E, 2) each world's (inner, outer)."""
    e, n = pos.shape[:2]
    radii = world_radii(cfg, e, radii)
    terms = rule_terms(pos, vel, cfg, radii)
    rv = _boid_velocity(vel[:, 0], terms, 0, vel, cfg)
    ref_pos, ref_vel = step_worlds(pos, vel, rv, cfg, terms)
    obs_ref = observe(ref_pos, ref_vel, cfg, radii)

    def rep(x: np.ndarray) -> np.ndarray:
        return np.repeat(x, N_ACTIONS, axis=0)

    rep_terms = {k: rep(v) for k, v in terms.items()}
    cand_pos, cand_vel = step_worlds(rep(pos), rep(vel), np.tile(ACTIONS, (e, 1)), cfg, rep_terms)
    cand_obs = observe(cand_pos, cand_vel, cfg, rep(radii))
    rewards, eps_f, eps_g = reward_terms(cand_obs.reshape(e, N_ACTIONS, OBS_DIM), obs_ref[:, None], cfg)
    return Labels(
        expert_action=expert_choice(rewards, rv),
        reynolds_velocity=rv,
        rewards=rewards,
        eps_f=eps_f,
        eps_g=eps_g,
        positions=cand_pos.reshape(e, N_ACTIONS, n, 2),
        velocities=cand_vel.reshape(e, N_ACTIONS, n, 2),
        obs=cand_obs.reshape(e, N_ACTIONS, OBS_DIM),
    )


@dataclass
class ContinuousLabels:
    """The continuous Reynolds expert a*_c of a batch of states (docs/spec.md, section 7), with a* beside it."""

    velocity: np.ndarray  # (E, 2) float64, a*_c: a row of GRID_VELOCITIES
    index: np.ndarray  # (E,) int64, its grid index 33*ix + iy
    reward: np.ndarray  # (E,) its one-step reward
    expert_action: np.ndarray  # (E,) int64, the discrete a* (as label(...).expert_action)
    reynolds_velocity: np.ndarray  # (E, 2)


def grid_choice(rewards: np.ndarray, reynolds_vel: np.ndarray) -> np.ndarray:
    """a*_c's grid index (E,) from the one-step rewards (E, 1089) of every grid velocity.

    The rule of docs/spec.md, section 7, as :func:`expert_choice` for the nine actions: best reward; ties
    within ``TIE_TOL`` to the velocity nearest the Reynolds velocity, then the lowest index.
    """
    best = rewards.max(-1, keepdims=True)
    tied = rewards >= best - TIE_TOL
    gap = GRID_VELOCITIES[None] - reynolds_vel[:, None]
    dist = np.where(tied, np.sqrt((gap * gap).sum(-1)), np.inf)
    nearest = dist <= dist.min(-1, keepdims=True) + TIE_TOL
    return np.argmax(nearest, axis=-1)


def label_continuous(
    pos: np.ndarray, vel: np.ndarray, cfg: EnvConfig, radii: np.ndarray | None = None, chunk: int = 16
) -> ContinuousLabels:
    """a*_c by brute force: every world stepped once per grid velocity (1089 next worlds a state).

    The readable reference for :func:`flock.world.kernels.continuous_label_kernel`.
    ``chunk`` worlds are expanded at a time, to bound memory (about 1 MB a world).
    ``radii`` (E, 2): each world's (inner, outer), default the config's.
    """
    if chunk < 1:
        raise ValueError(f"chunk: must be >= 1, got {chunk}")
    pos = np.asarray(pos, dtype=np.float64)
    vel = np.asarray(vel, dtype=np.float64)
    e = pos.shape[0]
    radii = world_radii(cfg, e, radii)
    discrete = label(pos, vel, cfg, radii)
    rv = discrete.reynolds_velocity
    g = len(GRID_VELOCITIES)
    rewards = np.empty((e, g))
    for start in range(0, e, chunk):
        part = slice(start, start + chunk)
        p, v, r = pos[part], vel[part], radii[part]
        m = len(p)
        terms = rule_terms(p, v, cfg, r)
        ref_pos, ref_vel = step_worlds(p, v, rv[part], cfg, terms)
        obs_ref = observe(ref_pos, ref_vel, cfg, r)

        def rep(x: np.ndarray) -> np.ndarray:
            return np.repeat(x, g, axis=0)

        rep_terms = {k: rep(t) for k, t in terms.items()}
        cand_pos, cand_vel = step_worlds(rep(p), rep(v), np.tile(GRID_VELOCITIES, (m, 1)), cfg, rep_terms)
        cand_obs = observe(cand_pos, cand_vel, cfg, rep(r)).reshape(m, g, OBS_DIM)
        rewards[part] = reward_terms(cand_obs, obs_ref[:, None], cfg)[0]
    index = grid_choice(rewards, rv)
    return ContinuousLabels(
        velocity=GRID_VELOCITIES[index],
        index=index.astype(np.int64),
        reward=rewards[np.arange(e), index],
        expert_action=discrete.expert_action.astype(np.int64),
        reynolds_velocity=rv,
    )
