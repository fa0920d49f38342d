"""A rollout's entities as Rerun columns: arrays in, one ``(entity, times, columns)`` a chunk out.

:mod:`flock.viz.recorder` describes what each entity holds and sends these chunks in the
order they come (the largest, the boids, first). Entity paths here are below the stream's
root (``/world/agent``, ``/metrics``, ...).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun.components import ScalarBatch, TextBatch

from flock.config import EnvConfig
from flock.records import action_kind_of, action_velocities, nearest_discrete
from flock.viz.columns import Frames, column, scalars, trail_strips, vec2
from flock.viz.style import (
    ACTION_COLOR,
    AGENT_ARROWS,
    AGENT_RADIUS,
    BLACK,
    BOID_RADIUS,
    EXPERT_COLOR,
    GREEN,
    GREY,
    LEARNER_RADIUS,
    MARK_COLOR,
    MARK_RADIUS,
    PURPLE,
    RED,
    SERIES,
    SERIES_COLORS,
    TRAIL_COLOR,
)
from flock.world import sim

if TYPE_CHECKING:
    from flock.records import LearnersRollout, Rollout

#: One chunk: an entity path below the stream's root, its time columns, its component columns.
Chunk = tuple[str, list[rr.TimeColumn], list[rr.ComponentColumn]]
#: One static entity: its path below the stream's root and the archetypes that hold at every time.
Static = tuple[str, tuple[Any, ...]]
#: Where :func:`mark_columns` draws: beside the agent, in the world view.
MARK_ENTITY = "/world/agent/marked"

_ACTIONS32 = sim.ACTIONS.astype(np.float32)


def alignment_of(obs: np.ndarray) -> np.ndarray:
    """Cosine between the agent's velocity and its neighbours' mean velocity, per observation.

    NaN where the agent has no neighbour within R_o or either vector is zero,
    as in :func:`flock.metrics.alignment`, which leaves those steps out.
    """
    obs = np.asarray(obs)
    vx, vy, ax, ay = (obs[..., k].astype(np.float64) for k in (2, 3, 4, 5))
    denom = np.sqrt((vx * vx + vy * vy) * (ax * ax + ay * ay))
    ok = (obs[..., 10] > 0) & (denom > 0)
    out = np.full(ok.shape, np.nan)
    np.divide(vx * ax + vy * ay, denom, out=out, where=ok)
    return out


def has_boids(rollout: Rollout) -> bool:
    """Whether ``rollout`` holds the world's state with boids in it (a dataset may hold neither)."""
    return rollout.positions is not None and rollout.positions.shape[2] > 1


def episode_major(a: Any, sel: Any) -> np.ndarray:
    """``a[:, sel]`` (T, E, ...) as an episode-major float32 copy (E, T, ...): row = e * (T+1) + t."""
    return np.ascontiguousarray(np.asarray(a)[:, sel].swapaxes(0, 1), dtype=np.float32)


def agent_path(rollout: Rollout, sel: Any, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The agent's positions and velocities (E, T+1, 2): from the world's state, else from ``obs``."""
    if rollout.positions is not None:
        positions, velocities = np.asarray(rollout.positions), np.asarray(rollout.velocities)
        return episode_major(positions[:, :, 0], sel), episode_major(velocities[:, :, 0], sel)
    # a dataset without the world's state: the agent alone, from its (selected) observation
    agent = np.ascontiguousarray(obs[..., 0:2].swapaxes(0, 1), dtype=np.float32)
    return agent, np.ascontiguousarray(obs[..., 2:4].swapaxes(0, 1), dtype=np.float32)


def boid_columns(rollout: Rollout, sel: Any, arrow_scale: float) -> list[rr.ComponentColumn]:
    """The boids' points and velocity arrows, N-1 a frame.

    The arrows start at the boids: the blueprint maps their origins to the points'
    positions, which are not written twice (a quarter of the chunk).
    """
    positions, velocities = np.asarray(rollout.positions), np.asarray(rollout.velocities)
    boids = vec2(episode_major(positions[:, :, 1:], sel))
    boid_vel = episode_major(velocities[:, :, 1:], sel)
    boid_vel *= arrow_scale
    rows = boid_vel.shape[0] * boid_vel.shape[1]
    per = np.arange(rows + 1, dtype=np.int32) * (positions.shape[2] - 1)
    return [
        column(rr.Points2D.descriptor_positions(), boids, per),
        column(rr.Arrows2D.descriptor_vectors(), vec2(boid_vel), per),
    ]


def _agent_arrows(
    rollout: Rollout, sel: Any, agent_vel: np.ndarray, arrow_scale: float
) -> tuple[pa.Array, np.ndarray]:
    """The agent's arrows and their row offsets: velocity, action taken and a* (the velocity alone on frame T)."""
    n_ep, frames = agent_vel.shape[:2]
    t_steps = frames - 1
    t3 = 3 * t_steps
    vectors = np.empty((n_ep, t3 + 1, 2), np.float32)
    vectors[:, 0:t3:3] = agent_vel[:, :t_steps]
    # the action taken, as a velocity: a discrete index's table velocity, or the continuous velocity
    vectors[:, 1:t3:3] = action_velocities(np.asarray(rollout.actions)[:, sel], 2).swapaxes(0, 1)
    expert = _ACTIONS32[np.asarray(rollout.expert_actions)[:, sel].T]
    if action_kind_of(rollout.actions, 2) == "continuous":  # its expert is a*_c (NaN: not stored)
        a_c = np.asarray(rollout.expert_velocity, np.float32)[:, sel].swapaxes(0, 1)
        expert = np.where(np.isfinite(a_c), a_c, expert)
    vectors[:, 2:t3:3] = expert
    vectors[:, t3] = agent_vel[:, t_steps]
    vectors *= arrow_scale
    offsets = np.zeros(n_ep * frames + 1, np.int32)
    np.cumsum(np.tile(np.r_[np.full(t_steps, 3), 1].astype(np.int32), n_ep), out=offsets[1:])
    return vec2(vectors), offsets


def _radii_columns(rollout: Rollout, sel: Any, env: EnvConfig, rows: int) -> list[rr.ComponentColumn]:
    """The circles' half sizes on every frame, for worlds of their own radii (docs/spec.md, section 8); else none."""
    config_radii = np.array([env.inner_radius, env.outer_radius], np.float32)
    radii = np.asarray(rollout.radii, np.float32)[:, sel].swapaxes(0, 1)  # (E, T, 2)
    if not radii.size or np.array_equal(radii, np.broadcast_to(config_radii, radii.shape)):
        return []
    per_frame = np.concatenate([radii, radii[:, -1:]], 1).reshape(-1, 2)  # frame T: the last step's
    half = np.repeat(per_frame, 2, axis=1).reshape(-1, 2)  # (inner, inner), (outer, outer)
    pairs = np.arange(0, 2 * rows + 1, 2, dtype=np.int32)
    return [column(rr.Ellipses2D.descriptor_half_sizes(), vec2(half), pairs)]


def agent_columns(
    rollout: Rollout,
    sel: Any,
    path: tuple[np.ndarray, np.ndarray],
    env: EnvConfig,
    arrow_scale: float,
    trail: int | None,
) -> list[rr.ComponentColumn]:
    """The agent, one chunk: its point, its radii, its arrows and its trail (``path``: :func:`agent_path`).

    The circles' centre and the arrows' origin are its position, once a frame: Rerun repeats
    a component's last value over the remaining instances (the two circles, three arrows).
    """
    agent, agent_vel = path
    rows = agent.shape[0] * agent.shape[1]
    vectors, arrow_offsets = _agent_arrows(rollout, sel, agent_vel, arrow_scale)
    where = vec2(agent)
    unit = np.arange(rows + 1, dtype=np.int32)  # offsets of one value a row
    return [
        *_radii_columns(rollout, sel, env, rows),
        column(rr.Points2D.descriptor_positions(), where, unit),
        column(rr.Ellipses2D.descriptor_centers(), where, unit),
        column(rr.Arrows2D.descriptor_origins(), where, unit),
        column(rr.Arrows2D.descriptor_vectors(), vectors, arrow_offsets),
        rr.ComponentColumn(rr.LineStrips2D.descriptor_strips(), trail_strips(agent, trail)),
    ]


def series_column(rollout: Rollout, sel: Any, obs_next: np.ndarray) -> rr.ComponentColumn:
    """The four :data:`SERIES` of frames 1..T: reward, eps_f, eps_g of the step and neighbours n' of ``obs_next``."""
    n_ep, t_steps = obs_next.shape[:2]
    values = np.empty((n_ep, t_steps, len(SERIES)))
    for k, term in enumerate((rollout.rewards, rollout.eps_f, rollout.eps_g)):
        values[:, :, k] = np.asarray(term)[:, sel].T
    values[:, :, 3] = obs_next[:, :, 10]
    return scalars(values, len(SERIES))


def alignment_column(obs_next: np.ndarray) -> rr.ComponentColumn:
    """Alignment of frames 1..T, a row of no value where it is undefined.

    A gap in its plot, and no NaN in the file (``rerun rrd compare`` takes NaN for a difference).
    """
    cosine = alignment_of(obs_next).reshape(-1)
    defined = ~np.isnan(cosine)
    offsets = np.zeros(len(cosine) + 1, np.int32)
    np.cumsum(defined, out=offsets[1:])
    return rr.ComponentColumn(
        rr.Scalars.descriptor_scalars(), ScalarBatch(pa.array(cosine[defined])), offsets=offsets
    )


def episode_lines(
    rollout: Rollout, sel: Any, label: str, episode_ids: np.ndarray, frames: int, returns: np.ndarray
) -> list[str]:
    """Two lines an episode, where it begins (label, seed) and where it ends (return, a* agreement)."""
    seeds = np.asarray(rollout.seeds)[sel] if rollout.seeds is not None else np.full(len(episode_ids), -1)
    actions = np.asarray(rollout.actions)[:, sel]
    continuous = action_kind_of(actions, 2) == "continuous"
    if continuous:  # agreement of the nearest discrete action
        actions = nearest_discrete(actions)
    agree = (actions == np.asarray(rollout.expert_actions)[:, sel]).mean(0)
    kind = ", continuous actions" if continuous else ""
    begin = [
        f"episode {i} begins: {label}, seed {seed}{kind}"
        for i, seed in zip(episode_ids.tolist(), seeds.tolist())
    ]
    end = [
        f"episode {i} ends: return {ret:.2f}, mean reward {ret / (frames - 1):.3f}, a* agreement {agr:.0%}"
        for i, ret, agr in zip(episode_ids.tolist(), returns.tolist(), agree.tolist())
    ]
    return [line for pair in zip(begin, end) for line in pair]


def mark_columns(positions: np.ndarray, marks: np.ndarray) -> list[rr.ComponentColumn]:
    """A disc around the agent on each frame whose state is marked, none on the others (``marks`` (T, E) bool).

    ``positions`` (E, T+1, 2) are the agent's; frame T has no action, so it is never marked.
    """
    e, frames = positions.shape[:2]
    on = np.zeros((e, frames), dtype=bool)
    on[:, :-1] = np.asarray(marks, dtype=bool).T
    offsets = np.zeros(e * frames + 1, dtype=np.int32)
    np.cumsum(on.reshape(-1), out=offsets[1:])
    return [column(rr.Points2D.descriptor_positions(), vec2(positions.reshape(-1, 2)[on.reshape(-1)]), offsets)]


def mark_static(label: str) -> Static:
    """The marks' entity with its colour, size and label (the legend of what is marked)."""
    points = rr.Points2D.from_fields(colors=[MARK_COLOR], radii=MARK_RADIUS, labels=[label], show_labels=False)
    return MARK_ENTITY, (points,)


def rollout_chunks(
    rollout: Rollout,
    sel: Any,
    obs: np.ndarray,
    grid: Frames,
    label: str,
    *,
    env: EnvConfig,
    arrow_scale: float,
    trail: int | None,
    marks: np.ndarray | None = None,
) -> Iterator[Chunk]:
    """Every chunk of the worlds ``sel`` of ``rollout`` (``obs``: their observations), in sending order.

    The per-frame scalars sit on frames 1..T: all of them describe the observation o' a
    step led to (:mod:`flock.viz.recorder`). ``marks`` (T, E) bool puts a disc on the marked states.
    """
    every = grid.every()
    path = agent_path(rollout, sel, obs)
    if has_boids(rollout):  # the largest chunk: sent first
        yield "/world/boids", every, boid_columns(rollout, sel, arrow_scale)
    yield "/world/agent", every, agent_columns(rollout, sel, path, env, arrow_scale, trail)
    if marks is not None:
        yield MARK_ENTITY, every, mark_columns(path[0], np.asarray(marks)[:, sel])
    after = grid.after_first()
    obs_next = obs[1:].swapaxes(0, 1)  # (E, T, 11)
    yield "/metrics", after, [series_column(rollout, sel, obs_next)]
    yield "/metrics/alignment", after, [alignment_column(obs_next)]
    returns = np.asarray(rollout.rewards, dtype=np.float64)[:, sel].sum(0)
    yield "/metrics/return", grid.last(), [scalars(returns, 1)]
    lines = episode_lines(rollout, sel, label, grid.episodes[:: grid.frames], grid.frames, returns)
    text = rr.ComponentColumn(rr.TextLog.descriptor_text(), TextBatch(pa.array(lines, pa.utf8())))
    yield "/episodes", grid.bounds(), [text]


def static_entities(env: EnvConfig, with_boids: bool) -> Iterator[Static]:
    """Border, colours, radii and labels of a stream: logged once, they hold at every time."""
    half = env.size / 2
    border = rr.Boxes2D(
        centers=[half, half], half_sizes=[half, half], colors=[RED], radii=0.15, labels="border"
    )
    yield "/world/border", (border,)
    if with_boids:
        boids = (
            rr.Points2D.from_fields(colors=[BLACK], radii=BOID_RADIUS),
            rr.Arrows2D.from_fields(colors=[GREY], radii=0.1),
        )
        yield "/world/boids", boids
    agent = (
        rr.Points2D.from_fields(colors=[RED], radii=AGENT_RADIUS, labels=["agent"], show_labels=False),
        rr.Ellipses2D.from_fields(
            half_sizes=[[env.inner_radius] * 2, [env.outer_radius] * 2],
            colors=[RED, GREEN],
            line_radii=0.1,
            labels=["R_i", "R_o"],
            show_labels=False,
        ),
        rr.Arrows2D.from_fields(
            colors=[RED, ACTION_COLOR, EXPERT_COLOR],
            radii=[0.1, 0.25, 0.1],  # a* thin, over the action taken: both show when they agree
            labels=list(AGENT_ARROWS),
            show_labels=False,
        ),
        rr.LineStrips2D.from_fields(colors=[TRAIL_COLOR], radii=0.12),
    )
    yield "/world/agent", agent
    yield "/metrics", (rr.SeriesLines(names=list(SERIES), colors=list(SERIES_COLORS)),)
    yield "/metrics/alignment", (rr.SeriesLines(names="alignment", colors=[PURPLE]),)
    yield "/metrics/return", (rr.SeriesLines(names="return", colors=[RED]),)
    yield "/episodes", (rr.TextLog.from_fields(level="INFO"),)


# -- k learners (docs/many_learners.md) ---------------------------------------------------------


def first_learner(rollout: LearnersRollout) -> Rollout:
    """Learner 0 of every world as a one-learner rollout, drawn as the agent (the whole flock its world)."""
    from flock.records import Rollout

    return Rollout(
        seeds=rollout.seeds,
        obs=rollout.obs[:, :, 0],
        actions=rollout.actions[:, :, 0],
        expert_actions=rollout.expert_actions[:, :, 0],
        reynolds_velocity=rollout.reynolds_velocity[:, :, 0],
        expert_velocity=rollout.expert_velocity[:, :, 0],
        radii=rollout.radii,
        rewards=rollout.rewards[:, :, 0],
        eps_f=rollout.eps_f[:, :, 0],
        eps_g=rollout.eps_g[:, :, 0],
        positions=rollout.positions,
        velocities=rollout.velocities,
    )


def learner_static(colors: np.ndarray) -> Iterator[Static]:
    """The learners' colours and labels, one a learner (``colors``: :func:`~flock.viz.style.learner_colors`)."""
    k = len(colors)
    labels = [f"learner_{i}" for i in range(k)]
    points = rr.Points2D.from_fields(colors=colors, radii=LEARNER_RADIUS, labels=labels, show_labels=False)
    yield "/world/learners", (points, rr.Arrows2D.from_fields(colors=colors, radii=0.12))
    radii = rr.Ellipses2D.from_fields(colors=np.repeat(colors, 2, axis=0), line_radii=0.06)
    yield "/world/learners/radii", (radii,)
    for i in range(k):
        yield f"/metrics/learners/learner_{i}", (rr.SeriesLines(names=f"learner_{i}", colors=[colors[i]]),)


def learner_chunks(rollout: LearnersRollout, grid: Frames, arrow_scale: float) -> Iterator[Chunk]:
    """Every learner's point, velocity arrow, radii and reward series, in sending order."""
    k = rollout.learners
    every = grid.every()
    pos = np.ascontiguousarray(rollout.positions[:, :, :k].swapaxes(0, 1), np.float32).reshape(-1, 2)
    vel = np.ascontiguousarray(rollout.velocities[:, :, :k].swapaxes(0, 1), np.float32).reshape(-1, 2)
    per = np.arange(len(grid.steps) + 1, dtype=np.int32) * k
    points = [
        column(rr.Points2D.descriptor_positions(), vec2(pos), per),
        column(rr.Arrows2D.descriptor_origins(), vec2(pos), per),
        column(rr.Arrows2D.descriptor_vectors(), vec2(vel * arrow_scale), per),
    ]
    yield "/world/learners", every, points
    radii = np.asarray(rollout.radii, np.float32).swapaxes(0, 1)  # (E, T, 2); frame T keeps the last step's
    per_frame = np.concatenate([radii, radii[:, -1:]], 1).reshape(-1, 1, 2)
    half = np.repeat(np.repeat(per_frame, k, axis=1), 2, axis=2).reshape(-1, 2)  # (R_i, R_i), (R_o, R_o)
    circles = [
        column(rr.Ellipses2D.descriptor_centers(), vec2(np.repeat(pos, 2, axis=0)), per * 2),
        column(rr.Ellipses2D.descriptor_half_sizes(), vec2(half), per * 2),
    ]
    yield "/world/learners/radii", every, circles
    after = grid.after_first()
    rewards = np.asarray(rollout.rewards, np.float64).swapaxes(0, 1)  # (E, T, k)
    for i in range(k):
        yield f"/metrics/learners/learner_{i}", after, [scalars(rewards[:, :, i], 1)]
