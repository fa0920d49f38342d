"""Every rollout in Rerun: the flock of the paper's Figure 1, frame by frame.

:class:`Recorder` writes rollouts (:class:`flock.rollout.Rollout`) into one
``.rrd`` file that ``flock view`` (or ``rerun FILE``) opens. Colours follow the
paper's Figure 1: boids black, the agent red, its inner radius red, its outer
radius green, the world border a red rectangle.

Entities, under an optional stream prefix (``/<stream>/world/...``):

=======================  ==============  ====================================================================
``world/border``         Boxes2D         static: the world ``[0, size]^2``, red
``world/boids``          Points2D        the N-1 boids, black, N-1 points a frame
``world/boids``          Arrows2D        their velocities (grey), N-1 a frame, from the boids' positions
                                         (the blueprint maps the arrows' origins to ``Points2D:positions``)
``world/agent``          Points2D        the agent, red, 1 point a frame
``world/agent``          Ellipses2D      its inner radius R_i (red) and outer radius R_o (green), 2 a frame
                                         (one centre a frame, which Rerun repeats for both); worlds with
                                         radii of their own (docs/spec.md, section 8) log both half sizes every frame
``world/agent``          Arrows2D        its velocity (red), the action taken (blue, ``action``: the
                                         discrete action's velocity, or the continuous velocity chosen)
                                         and a* (orange, ``a*``; a*_c for continuous actions): 3 a frame,
                                         the velocity alone on the
                                         final frame (one origin a frame, repeated for all three)
``world/agent``          LineStrips2D    its trail, its last ``trail`` positions: 1 strip a frame
``metrics``              Scalars         4 series a frame, :data:`SERIES`: reward, eps_f, eps_g of the step
                                         that led to the frame, and neighbours n of its observation
``metrics/alignment``    Scalars         cosine of the agent's velocity and its neighbours' mean velocity;
                                         no value (a gap) on frames without neighbours
``metrics/return``       Scalars         the episode's return, on its final frame
``episodes``             TextLog         a line where each episode begins (label, seed; continuous
                                         actions are named) and where it ends (return, mean reward, a*
                                         agreement: for continuous actions, of the nearest discrete one)
=======================  ==============  ====================================================================

Arrows are drawn ``arrow_scale`` (3) times their length so that a unit velocity
shows in a 50-unit world. Each entity is one Rerun chunk per rollout, with its
own row ids and time columns (about 2 MB per 1000 episodes), which is why the
agent's pieces share one entity and four per-frame series another, and why a
value that holds for several instances is written once.

An episode of T steps is T+1 frames: frame t shows the state before step t
(and the action taken from it), frame T the final state. The scalars describe
the observation a step leads to (eps_f, eps_g and the reward are computed from
it, as :mod:`flock.metrics` measures ``obs[1:]``), so step t's values sit on
frame t+1 and frame 0, the initial state, has none.

Timelines: ``step`` numbers every frame of the recording (episodes follow one
another), ``episode`` is the episode's number and ``episode_step`` the frame
within its episode. Training curves (:meth:`Recorder.add_scalars`) go on
``train_step``. There is no wall-clock timeline (``log_time``/``log_tick`` are
off) and the recording id derives from the name, so two recordings of the same
data compare equal with ``rerun rrd compare``.

Whole rollouts go out as columns: one ``send_columns`` call per entity for all
E episodes of a rollout. Rerun orders a chunk by its alphabetically first
timeline, so ``episode`` (sorted along the rows) comes before ``episode_step``
(a saw-tooth), which would otherwise make Rerun re-sort every chunk: measured
about 10x cheaper that way.
"""

from __future__ import annotations

import contextlib
import os
import re
import uuid
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.encodings import VisualizerComponentMapping
from rerun.components import LineStrip2DBatch, Position2DBatch, ScalarBatch, TextBatch

from flock.config import Config, EnvConfig
from flock.errors import FlockError
from flock.records import action_kind_of, action_velocities, nearest_discrete
from flock.world import sim

if TYPE_CHECKING:
    from flock.records import LearnersRollout, Rollout

APPLICATION_ID = "flock"
STEP, EPISODE, EPISODE_STEP, TRAIN_STEP = "step", "episode", "episode_step", "train_step"
#: The series of ``metrics``, in order: four values a frame.
SERIES = ("reward", "eps_f", "eps_g", "neighbours")
#: The agent's arrows, in order: all three on every frame but the last, which has the velocity only.
AGENT_ARROWS = ("velocity", "action", "a*")
#: Points in the agent's trail (None: its whole path since the episode began).
DEFAULT_TRAIL = 10
#: Arrows are drawn this many times their length, so that a unit velocity shows in a 50-unit world.
DEFAULT_ARROW_SCALE = 3.0
BOID_RADIUS = 0.5
AGENT_RADIUS = 0.6
LEARNER_RADIUS = 0.75  # over the agent's and the boids' points: every learner shows in its colour

BLACK = (0, 0, 0)
RED = (220, 20, 20)
GREEN = (0, 160, 0)
GREY = (110, 110, 110)
ACTION_COLOR = (30, 90, 230)  # blue: the action taken
EXPERT_COLOR = (255, 150, 0)  # orange: a*
PURPLE = (150, 60, 200)
TRAIL_COLOR = (220, 20, 20, 110)  # the agent's red, translucent
SERIES_COLORS = ((225, 225, 225), ACTION_COLOR, EXPERT_COLOR, GREEN)  # plots have a dark background

_NAMESPACE = uuid.UUID("5b3f0c4e-6a55-4d0e-9f7c-0f10c6b1a001")
_STREAM_RE = re.compile(r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")
_TRAIL_INDEX: dict[int, np.ndarray] = {}
_ACTIONS32 = sim.ACTIONS.astype(np.float32)
_VEC2 = Position2DBatch._ARROW_DATATYPE


def recording_id_for(name: str) -> str:
    """The fixed recording id of a recording called ``name`` (a UUID5 of it)."""
    return str(uuid.uuid5(_NAMESPACE, name))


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


def _env_config(cfg: Config | EnvConfig | None) -> EnvConfig:
    if cfg is None:
        return EnvConfig()
    if isinstance(cfg, Config):
        return cfg.env
    if isinstance(cfg, EnvConfig):
        return cfg
    raise TypeError(f"cfg: expected Config or EnvConfig, got {type(cfg).__name__}")


@contextlib.contextmanager
def _rerun_on(force: bool) -> Iterator[None]:
    """``RERUN=on`` for the moment Rerun makes a stream (a data or a blueprint stream), if ``force``.

    ``RERUN=off`` (or similar) disables every stream silently; flock was asked for a
    file, so it enables its own streams as they are made and restores the environment.
    """
    if not force:
        yield
        return
    saved = os.environ.get("RERUN")
    os.environ["RERUN"] = "on"
    try:
        yield
    finally:
        if saved is None:
            del os.environ["RERUN"]
        else:
            os.environ["RERUN"] = saved


def _open_stream(name: str, recording_id: str) -> tuple[rr.RecordingStream, bool]:
    """A recording stream that is enabled even under ``RERUN=off``; True if it had to be forced."""

    def make() -> rr.RecordingStream:
        return rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False)

    rec = make()
    if rec.is_enabled():
        return rec, False
    saved = os.environ.get("RERUN")
    with _rerun_on(True):
        rec = make()
    if not rec.is_enabled():
        raise FlockError(
            f"{name}: Rerun recording is disabled (RERUN={saved!r}) and flock could not enable its own stream"
        )
    return rec, True


def _selection(worlds: Sequence[int] | np.ndarray | slice | None, n_worlds: int) -> slice | np.ndarray:
    """``worlds`` as an index; every world in order becomes a slice (no gather copies)."""
    if worlds is None or isinstance(worlds, slice):
        return slice(None) if worlds is None else worlds
    index = np.asarray(worlds, dtype=np.int64).reshape(-1)
    if len(index) == n_worlds and (index == np.arange(n_worlds)).all():
        return slice(None)
    return index


def _trail_index(frames: int) -> np.ndarray:
    """Indices 0; 0, 1; 0, 1, 2; ... into an episode's path: every frame's whole trail, concatenated."""
    if frames not in _TRAIL_INDEX:
        _TRAIL_INDEX[frames] = np.concatenate([np.arange(t + 1) for t in range(frames)])
    return _TRAIL_INDEX[frames]


def _vec2(points: np.ndarray) -> pa.Array:
    """``(..., 2)`` numbers as Rerun's 2D vector arrow type (Position2D, Vector2D share it)."""
    flat = np.ascontiguousarray(points, dtype=np.float32).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=_VEC2)


def _column(descriptor: Any, values: pa.Array, offsets: np.ndarray) -> rr.ComponentColumn:
    """A component column of ``values`` cut into rows at ``offsets`` (int32, leading 0)."""
    return rr.ComponentColumn(descriptor, Position2DBatch(values), offsets=offsets)


def _scalars(values: np.ndarray, per_row: int) -> rr.ComponentColumn:
    """A Scalars column with ``per_row`` series a row, from values laid out row-major."""
    flat = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    rows = len(flat) // per_row
    offsets = np.arange(0, rows * per_row + 1, per_row, dtype=np.int32)
    return rr.ComponentColumn(rr.Scalars.descriptor_scalars(), ScalarBatch(pa.array(flat)), offsets=offsets)


def _strips(points: np.ndarray, lengths: np.ndarray) -> LineStrip2DBatch:
    """One line strip a row: ``points`` (..., 2) cut into strips of ``lengths`` points."""
    offsets = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    array = pa.ListArray.from_arrays(pa.array(offsets), _vec2(points), type=LineStrip2DBatch._ARROW_DATATYPE)
    return LineStrip2DBatch(array)


class Recorder:
    """Writes rollouts and training curves into one ``.rrd`` file, atomically on :meth:`close`.

    Data goes to ``<path>.tmp`` while recording; :meth:`close` stores the
    blueprint (the 2D view beside the time series), flushes, and renames the file
    into place. Used as a context manager, an exception inside the block discards
    the partial file and leaves any existing ``path`` untouched.

    ``name`` is the recording's name and, unless ``recording_id`` is given, the
    seed of its fixed id. Under ``RERUN=off`` the recorder enables its own stream
    (``forced_on`` is then True) or raises :class:`FlockError`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        cfg: Config | EnvConfig | None = None,
        *,
        name: str = "flock",
        recording_id: str | None = None,
        trail: int | None = DEFAULT_TRAIL,
        arrow_scale: float = DEFAULT_ARROW_SCALE,
    ) -> None:
        if trail is not None and (not isinstance(trail, int) or trail < 2):
            raise ValueError(f"trail: must be None (whole path) or at least 2 points, got {trail!r}")
        if not (isinstance(arrow_scale, (int, float)) and arrow_scale > 0):
            raise ValueError(f"arrow_scale: must be > 0, got {arrow_scale!r}")
        self.trail = trail
        self.arrow_scale = float(arrow_scale)
        self.path = Path(path)
        self.tmp_path = self.path.with_name(self.path.name + ".tmp")
        self.env = _env_config(cfg)
        self._config_radii = np.array([self.env.inner_radius, self.env.outer_radius], np.float32)
        self.name = name
        self.recording_id = recording_id or recording_id_for(name)
        if not self.path.parent.is_dir():
            raise FlockError(f"{self.path}: folder {self.path.parent} does not exist")
        self._rec, self.forced_on = _open_stream(name, self.recording_id)
        self._rec.set_log_time_enabled(False)
        self._rec.set_log_tick_enabled(False)
        try:
            self._rec.save(self.tmp_path)
        except RuntimeError as exc:  # Rerun cannot create the file: read-only, full, no permission
            with contextlib.suppress(Exception):
                self._rec.disconnect()
            reason = re.sub(
                r"^Failed to create file: |, path: .*$", "", str(exc).splitlines()[0] if str(exc) else ""
            )
            raise FlockError(
                f"{self.path}: cannot write the recording ({reason or type(exc).__name__})"
            ) from None
        self._rec.send_recording_name(name)
        self._rec.flush()  # the name first, before any data (its chunk goes through Rerun's batcher)
        self._streams: list[str] = []  # roots with a world, in order of first use
        self._curves: list[str] = []  # entity paths of training curves
        self._curve_timelines: list[str] = []
        self._learner_streams: list[str] = []  # roots with a rollout of several learners
        self.next_step = 0
        self.next_episode = 0
        self.episodes = 0
        self._closed = False

    # -- context manager -------------------------------------------------------------------

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()

    # -- rollouts ----------------------------------------------------------------------------

    def add_rollout(
        self,
        rollout: Rollout,
        *,
        label: str = "rollout",
        step_offset: int | None = None,
        episode_ids: Sequence[int] | np.ndarray | None = None,
        worlds: Sequence[int] | np.ndarray | slice | None = None,
        stream: str | None = None,
        times: Mapping[str, int] | None = None,
    ) -> range:
        """Record every world of ``rollout`` (or those in ``worlds``) as consecutive episodes.

        Episode k occupies ``T+1`` frames of the ``step`` timeline from
        ``step_offset`` on (default: after everything recorded so far).
        ``episode_ids`` number the episodes on the ``episode`` timeline and in the
        text log (default: continuing the recorder's count; keep them increasing,
        which keeps Rerun's chunks sorted). ``label`` names where they came from in
        the text log, e.g. ``"expert"`` or ``"eval @ 10000"``. ``stream`` puts the
        entities under ``/<stream>/`` (one view each in the blueprint). ``times``
        adds timelines that hold one value for the whole rollout, e.g.
        ``{"train_step": 10000}`` places an evaluation beside the training curves.
        Returns the range of ``step`` values used.
        """
        self._check_open()
        root = self._root(stream)
        sel = _selection(worlds, np.asarray(rollout.obs).shape[1])
        obs = np.asarray(rollout.obs)[:, sel]
        frames, n_ep = obs.shape[0], obs.shape[1]
        t_steps = frames - 1
        if n_ep == 0:
            return range(self.next_step, self.next_step)
        if t_steps < 1:
            raise ValueError("add_rollout: a rollout needs at least one step")
        if episode_ids is None:
            ep_ids = self.next_episode + np.arange(n_ep, dtype=np.int64)
        else:
            ep_ids = np.asarray(episode_ids, dtype=np.int64).reshape(-1)
            if len(ep_ids) != n_ep:
                raise ValueError(f"episode_ids: {len(ep_ids)} ids for {n_ep} episodes")
        extra = self._extra_times(times)
        start = self.next_step if step_offset is None else int(step_offset)
        if start < 0:
            raise ValueError(f"step_offset: must be >= 0, got {start}")
        if root not in self._streams:
            self._streams.append(root)
            self._log_static(root, rollout.positions is not None and rollout.positions.shape[2] > 1)

        # Episode-major float32 copies, one pass each: (E, T+1, ...) so that row = e * (T+1) + t.
        def episode_major(a: Any) -> np.ndarray:
            return np.ascontiguousarray(np.asarray(a)[:, sel].swapaxes(0, 1), dtype=np.float32)

        with_boids = rollout.positions is not None and rollout.positions.shape[2] > 1
        if rollout.positions is not None:
            positions, velocities = np.asarray(rollout.positions), np.asarray(rollout.velocities)
            agent, agent_vel = episode_major(positions[:, :, 0]), episode_major(velocities[:, :, 0])
        else:  # a dataset without the world's state: the agent alone, from its observation
            agent = np.ascontiguousarray(obs[..., 0:2].swapaxes(0, 1), dtype=np.float32)  # (selected)
            agent_vel = np.ascontiguousarray(obs[..., 2:4].swapaxes(0, 1), dtype=np.float32)
        rows = n_ep * frames

        t_in_ep = np.tile(np.arange(frames, dtype=np.int64), n_ep)
        ep_of_row = np.repeat(ep_ids, frames)
        steps = start + np.arange(rows, dtype=np.int64)
        frame_idx = self._times(steps, ep_of_row, t_in_ep, extra)
        last = slice(t_steps, None, frames)
        last_idx = self._times(steps[last], ep_of_row[last], t_in_ep[last], extra)

        send = self._rec.send_columns
        w = f"{root}/world"
        unit = np.arange(rows + 1, dtype=np.int32)  # offsets of one value a row
        # The boids and their velocity arrows, one chunk (the largest: sent first). The arrows start
        # at the boids: the blueprint maps their origins to the points' positions, which are not
        # written twice (a quarter of the chunk).
        if with_boids:
            boids = _vec2(episode_major(positions[:, :, 1:]))
            boid_vel = episode_major(velocities[:, :, 1:])
            boid_vel *= self.arrow_scale
            per = unit * (positions.shape[2] - 1)
            send(
                f"{w}/boids",
                frame_idx,
                [
                    _column(rr.Points2D.descriptor_positions(), boids, per),
                    _column(rr.Arrows2D.descriptor_vectors(), _vec2(boid_vel), per),
                ],
            )
        # The agent, one chunk: its point; its inner and outer radii; arrows of its velocity, the
        # action taken and a* (three a frame, the velocity alone on the final frame); its trail.
        # The circles' centre and the arrows' origin are its position, once a frame: Rerun repeats
        # a component's last value over the remaining instances (the two circles, three arrows).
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
        vectors *= self.arrow_scale
        arrow_offsets = np.zeros(rows + 1, np.int32)
        np.cumsum(np.tile(np.r_[np.full(t_steps, 3), 1].astype(np.int32), n_ep), out=arrow_offsets[1:])
        where = _vec2(agent)
        radii_columns = []
        radii = np.asarray(rollout.radii, np.float32)[:, sel].swapaxes(0, 1)  # (E, T, 2)
        if radii.size and not np.array_equal(radii, np.broadcast_to(self._config_radii, radii.shape)):
            # worlds of their own radii (docs/spec.md, section 8): each frame draws its world's circles
            per_frame = np.concatenate([radii, radii[:, -1:]], 1).reshape(-1, 2)  # frame T: the last step's
            half = np.repeat(per_frame, 2, axis=1).reshape(-1, 2)  # (inner, inner), (outer, outer)
            pairs = np.arange(0, 2 * rows + 1, 2, dtype=np.int32)
            radii_columns = [_column(rr.Ellipses2D.descriptor_half_sizes(), _vec2(half), pairs)]
        send(
            f"{w}/agent",
            frame_idx,
            [
                *radii_columns,
                _column(rr.Points2D.descriptor_positions(), where, unit),
                _column(rr.Ellipses2D.descriptor_centers(), where, unit),
                _column(rr.Arrows2D.descriptor_origins(), where, unit),
                _column(rr.Arrows2D.descriptor_vectors(), _vec2(vectors), arrow_offsets),
                rr.ComponentColumn(rr.LineStrips2D.descriptor_strips(), self._trail(agent)),
            ],
        )

        # Per-frame scalars on frames 1..T, all of the observation o' a step led to: reward,
        # eps_f, eps_g (computed from o') and neighbours n' in one chunk; alignment in another, with
        # a row of no value where it is undefined (no neighbour, or a standing agent): a gap in its
        # plot, and no NaN in the file (``rerun rrd compare`` takes NaN for a difference). (Rows of
        # four or five values in one chunk would do the same, but the viewer flags them.)
        after = t_in_ep > 0
        after_idx = self._times(steps[after], ep_of_row[after], t_in_ep[after], extra)
        obs_next = obs[1:].swapaxes(0, 1)  # (E, T, 11)
        values = np.empty((n_ep, t_steps, len(SERIES)))
        for k, term in enumerate((rollout.rewards, rollout.eps_f, rollout.eps_g)):
            values[:, :, k] = np.asarray(term)[:, sel].T
        values[:, :, 3] = obs_next[:, :, 10]
        send(f"{root}/metrics", after_idx, [_scalars(values, len(SERIES))])
        cosine = alignment_of(obs_next).reshape(-1)
        defined = ~np.isnan(cosine)
        align_offsets = np.zeros(len(cosine) + 1, np.int32)
        np.cumsum(defined, out=align_offsets[1:])
        column = rr.ComponentColumn(
            rr.Scalars.descriptor_scalars(), ScalarBatch(pa.array(cosine[defined])), offsets=align_offsets
        )
        send(f"{root}/metrics/alignment", after_idx, [column])
        returns = np.asarray(rollout.rewards, dtype=np.float64)[:, sel].sum(0)
        send(f"{root}/metrics/return", last_idx, [_scalars(returns, 1)])

        self._log_episodes(root, rollout, sel, label, ep_ids, steps, frames, returns, extra)
        end = start + rows
        self.next_step = max(self.next_step, end)
        self.next_episode = max(self.next_episode, int(ep_ids.max()) + 1)
        self.episodes += n_ep
        return range(start, end)

    def add_learners_rollout(
        self, rollout: LearnersRollout, *, label: str = "learners", stream: str | None = None
    ) -> range:
        """Record a rollout of k learners (docs/many_learners.md): the whole flock, each learner in its own colour.

        Learner 0 is drawn as :meth:`add_rollout` draws the agent (its radii, arrows, trail
        and series); every learner is a point of its own colour with its velocity arrow
        under ``world/learners``, its two radii under ``world/learners/radii`` (hidden
        until shown in the viewer), and its reward a series of that colour under
        ``metrics/learners/learner_<i>``. Returns the range of ``step`` values used.
        """
        from flock.records import Rollout

        k = rollout.learners
        first = Rollout(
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
        n_ep, frames = rollout.num_worlds, rollout.num_steps + 1
        ep_ids = self.next_episode + np.arange(n_ep, dtype=np.int64)
        steps = self.add_rollout(first, label=label, stream=stream, episode_ids=ep_ids)
        root = self._root(stream)
        colors = learner_colors(k)
        if root not in self._learner_streams:
            self._learner_streams.append(root)
        w, m = f"{root}/world/learners", f"{root}/metrics/learners"
        self._static(
            w,
            rr.Points2D.from_fields(
                colors=colors,
                radii=LEARNER_RADIUS,
                labels=[f"learner_{i}" for i in range(k)],
                show_labels=False,
            ),
            rr.Arrows2D.from_fields(colors=colors, radii=0.12),
        )
        self._static(
            f"{w}/radii", rr.Ellipses2D.from_fields(colors=np.repeat(colors, 2, axis=0), line_radii=0.06)
        )
        for i in range(k):
            self._static(f"{m}/learner_{i}", rr.SeriesLines(names=f"learner_{i}", colors=[colors[i]]))

        t_in_ep = np.tile(np.arange(frames, dtype=np.int64), n_ep)
        ep_of_row = np.repeat(ep_ids, frames)
        frame_idx = self._times(np.asarray(steps, np.int64), ep_of_row, t_in_ep, {})
        pos = np.ascontiguousarray(rollout.positions[:, :, :k].swapaxes(0, 1), np.float32).reshape(-1, 2)
        vel = np.ascontiguousarray(rollout.velocities[:, :, :k].swapaxes(0, 1), np.float32).reshape(-1, 2)
        per = np.arange(n_ep * frames + 1, dtype=np.int32) * k
        self._rec.send_columns(
            w,
            frame_idx,
            [
                _column(rr.Points2D.descriptor_positions(), _vec2(pos), per),
                _column(rr.Arrows2D.descriptor_origins(), _vec2(pos), per),
                _column(rr.Arrows2D.descriptor_vectors(), _vec2(vel * self.arrow_scale), per),
            ],
        )
        radii = np.asarray(rollout.radii, np.float32).swapaxes(
            0, 1
        )  # (E, T, 2); frame T keeps the last step's
        per_frame = np.concatenate([radii, radii[:, -1:]], 1).reshape(-1, 1, 2)
        half = np.repeat(np.repeat(per_frame, k, axis=1), 2, axis=2).reshape(-1, 2)  # (R_i, R_i), (R_o, R_o)
        self._rec.send_columns(
            f"{w}/radii",
            frame_idx,
            [
                _column(rr.Ellipses2D.descriptor_centers(), _vec2(np.repeat(pos, 2, axis=0)), per * 2),
                _column(rr.Ellipses2D.descriptor_half_sizes(), _vec2(half), per * 2),
            ],
        )
        after = t_in_ep > 0
        after_idx = self._times(np.asarray(steps, np.int64)[after], ep_of_row[after], t_in_ep[after], {})
        rewards = np.asarray(rollout.rewards, np.float64).swapaxes(0, 1)  # (E, T, k)
        for i in range(k):
            self._rec.send_columns(f"{m}/learner_{i}", after_idx, [_scalars(rewards[:, :, i], 1)])
        return steps

    def _trail(self, agent: np.ndarray) -> LineStrip2DBatch:
        """One strip a frame: the agent's last ``trail`` positions (all since the episode began if None)."""
        n_ep, frames = agent.shape[:2]
        if self.trail is None:
            index = _trail_index(frames)
            lengths = np.tile(np.arange(1, frames + 1), n_ep)
            return _strips(agent[:, index], lengths)
        # A sliding window over the path, padded at the start with the first position (the early
        # frames' strips begin with repeated points): constant length, no gather.
        k = self.trail
        padded = np.concatenate([np.repeat(agent[:, :1], k - 1, axis=1), agent], axis=1)
        windows = np.lib.stride_tricks.sliding_window_view(padded, k, axis=1)  # (E, T+1, 2, k)
        return _strips(windows.swapaxes(-1, -2), np.full(n_ep * frames, k))

    @staticmethod
    def _times(
        steps: np.ndarray, episodes: np.ndarray, t_in_ep: np.ndarray, extra: dict[str, int]
    ) -> list[rr.TimeColumn]:
        # ``episode`` first: the alphabetically first timeline decides a chunk's order (see module doc).
        return [
            rr.TimeColumn(EPISODE, sequence=episodes),
            rr.TimeColumn(EPISODE_STEP, sequence=t_in_ep),
            rr.TimeColumn(STEP, sequence=steps),
        ] + [
            rr.TimeColumn(name, sequence=np.full(len(steps), value, np.int64))
            for name, value in extra.items()
        ]

    @staticmethod
    def _extra_times(times: Mapping[str, int] | None) -> dict[str, int]:
        out: dict[str, int] = {}
        for name, value in (times or {}).items():
            if name in (STEP, EPISODE, EPISODE_STEP) or not re.fullmatch(r"[A-Za-z0-9_]+", name):
                raise ValueError(f"times: {name!r} is not a timeline flock leaves free (letters, digits, _)")
            if name < EPISODE:
                raise ValueError(
                    f"times: {name!r} sorts before {EPISODE!r}, which must stay the first timeline"
                )
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"times: {name} must be an integer, got {value!r}")
            out[name] = int(value)
        return out

    def _log_episodes(
        self,
        root: str,
        rollout: Rollout,
        sel: Any,
        label: str,
        ep_ids: np.ndarray,
        steps: np.ndarray,
        frames: int,
        returns: np.ndarray,
        extra: dict[str, int],
    ) -> None:
        seeds = np.asarray(rollout.seeds)[sel] if rollout.seeds is not None else np.full(len(ep_ids), -1)
        actions = np.asarray(rollout.actions)[:, sel]
        continuous = action_kind_of(actions, 2) == "continuous"
        if continuous:  # agreement of the nearest discrete action
            actions = nearest_discrete(actions)
        agree = (actions == np.asarray(rollout.expert_actions)[:, sel]).mean(0)
        firsts = steps[::frames]
        kind = ", continuous actions" if continuous else ""
        begin = [
            f"episode {i} begins: {label}, seed {seed}{kind}"
            for i, seed in zip(ep_ids.tolist(), seeds.tolist())
        ]
        end = [
            f"episode {i} ends: return {ret:.2f}, mean reward {ret / (frames - 1):.3f}, a* agreement {agr:.0%}"
            for i, ret, agr in zip(ep_ids.tolist(), returns.tolist(), agree.tolist())
        ]
        texts = [line for pair in zip(begin, end) for line in pair]
        idx = self._times(
            np.stack([firsts, firsts + frames - 1], 1).reshape(-1),
            np.repeat(ep_ids, 2),
            np.tile([0, frames - 1], len(ep_ids)),
            extra,
        )
        text = rr.ComponentColumn(rr.TextLog.descriptor_text(), TextBatch(pa.array(texts, pa.utf8())))
        self._rec.send_columns(f"{root}/episodes", idx, [text])

    def _static(self, entity: str, *archetypes: Any) -> None:
        """Log ``archetypes`` as static data: one static chunk, straight to the file.

        ``send_columns`` bypasses Rerun's batcher (unlike ``log``), so chunks reach the
        file in call order and two recordings of the same data are laid out alike.
        """
        columns = [
            rr.ComponentColumn(batch.component_descriptor(), batch, lengths=[len(batch.as_arrow_array())])
            for archetype in archetypes
            for batch in archetype.as_component_batches()
        ]
        self._rec.send_columns(entity, [], columns)

    def _log_static(self, root: str, with_boids: bool) -> None:
        """Border, colours, radii and labels: logged once per stream, they hold at every time."""
        cfg, log = self.env, self._static
        w = f"{root}/world"
        half = cfg.size / 2
        log(
            f"{w}/border",
            rr.Boxes2D(
                centers=[half, half], half_sizes=[half, half], colors=[RED], radii=0.15, labels="border"
            ),
        )
        if with_boids:
            log(
                f"{w}/boids",
                rr.Points2D.from_fields(colors=[BLACK], radii=BOID_RADIUS),
                rr.Arrows2D.from_fields(colors=[GREY], radii=0.1),
            )
        log(
            f"{w}/agent",
            rr.Points2D.from_fields(colors=[RED], radii=AGENT_RADIUS, labels=["agent"], show_labels=False),
            rr.Ellipses2D.from_fields(
                half_sizes=[[cfg.inner_radius] * 2, [cfg.outer_radius] * 2],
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
        m = f"{root}/metrics"
        log(m, rr.SeriesLines(names=list(SERIES), colors=list(SERIES_COLORS)))
        log(f"{m}/alignment", rr.SeriesLines(names="alignment", colors=[PURPLE]))
        log(f"{m}/return", rr.SeriesLines(names="return", colors=[RED]))
        log(f"{root}/episodes", rr.TextLog.from_fields(level="INFO"))

    # -- training curves ---------------------------------------------------------------------

    def add_scalars(
        self,
        path: str,
        steps: Sequence[int] | np.ndarray,
        values: Sequence[float] | np.ndarray,
        *,
        timeline: str = TRAIN_STEP,
    ) -> None:
        """Log a curve, e.g. ``add_scalars("train/loss", steps, losses)``, on ``timeline``.

        ``path`` is an entity path (``/`` optional); each distinct path gets its own
        time-series view in the blueprint. Calls may repeat to extend a curve.
        """
        self._check_open()
        entity = "/" + path.strip("/")
        if entity == "/" or not _STREAM_RE.match(entity[1:]):
            raise ValueError(f"add_scalars: {path!r} is not an entity path (letters, digits, _ - /)")
        s = np.asarray(steps).reshape(-1)
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if len(s) != len(v):
            raise ValueError(f"add_scalars: {len(s)} steps for {len(v)} values")
        if len(s) and not np.issubdtype(s.dtype, np.integer):
            if not np.all(np.isfinite(s)) or not np.all(s == np.round(s)):
                raise ValueError("add_scalars: steps must be integers")
        s = s.astype(np.int64)
        if entity not in self._curves:
            self._curves.append(entity)
            self._static(entity, rr.SeriesLines(names=entity.rsplit("/", 1)[-1]))
        if len(s):
            self._rec.send_columns(
                entity, [rr.TimeColumn(timeline, sequence=s)], rr.Scalars.columns(scalars=v)
            )
        if timeline not in self._curve_timelines:
            self._curve_timelines.append(timeline)

    # -- closing -----------------------------------------------------------------------------

    def blueprint(self) -> rrb.Blueprint:
        """The layout stored in the file: per stream, the 2D world beside its time series.

        With training curves, their tab comes first and the time panel opens on
        their timeline; the episodes' tabs follow (timeline ``step``).
        """
        views: list[Any] = []
        if self._curves:
            views.append(
                rrb.Vertical(
                    *[rrb.TimeSeriesView(origin=c, contents=[c], name=c.strip("/")) for c in self._curves],
                    name="training",
                )
            )
        views += [self._stream_layout(root) for root in self._streams]
        if not views:
            views.append(self._stream_layout(""))
        layout = views[0] if len(views) == 1 else rrb.Tabs(*views)
        timeline = self._curve_timelines[0] if self._curve_timelines else STEP
        return rrb.Blueprint(
            layout,
            rrb.TimePanel(timeline=timeline),
            rrb.SelectionPanel(state="collapsed"),
            rrb.BlueprintPanel(state="collapsed"),
        )

    def _stream_layout(self, root: str) -> rrb.Horizontal:
        size = self.env.size
        m = f"{root}/metrics"
        from_positions = VisualizerComponentMapping(
            target=rr.Arrows2D.descriptor_origins().component,
            source_kind="SourceComponent",
            source_component=rr.Points2D.descriptor_positions().component,
        )
        world = rrb.Spatial2DView(
            origin=f"{root}/world",
            name=f"{root.strip('/') or 'flock'}",
            background=[255, 255, 255],
            visual_bounds=rrb.VisualBounds2D(x_range=[0, size], y_range=[0, size]),
            overrides={
                f"{root}/world/boids": [
                    rr.Points2D.from_fields().visualizer(),
                    rr.Arrows2D.from_fields().visualizer(mappings=[from_positions]),
                ],
                **(
                    {f"{root}/world/learners/radii": rrb.EntityBehavior(visible=False)}
                    if root in self._learner_streams
                    else {}
                ),
            },
        )
        plots: list[Any] = []
        for title, shown in (
            ("reward, eps_f, eps_g", ("reward", "eps_f", "eps_g")),
            ("neighbours", ("neighbours",)),
        ):
            plots.append(
                rrb.TimeSeriesView(
                    origin=m,
                    contents=[m],
                    name=title,
                    overrides={
                        m: rr.SeriesLines(
                            names=list(SERIES),
                            colors=list(SERIES_COLORS),
                            visible_series=[name in shown for name in SERIES],
                        )
                    },
                    plot_legend=rrb.PlotLegend(visible=len(shown) > 1),
                )
            )
        plots.append(
            rrb.TimeSeriesView(
                origin=f"{m}/alignment",
                contents=[f"{m}/alignment"],
                name="alignment",
                plot_legend=rrb.PlotLegend(visible=False),
                axis_y=rrb.ScalarAxis(range=(-1.0, 1.0)),
            )
        )
        if root in self._learner_streams:
            plots.append(rrb.TimeSeriesView(origin=f"{m}/learners", name="reward of each learner"))
        series = rrb.Vertical(*plots, rrb.TextLogView(origin=f"{root}/episodes", name="episodes"))
        return rrb.Horizontal(world, series, column_shares=[3, 2], name=root.strip("/") or "episodes")

    def close(self) -> Path:
        """Store the blueprint, flush, and move the file into place; returns its path."""
        if self._closed:
            return self.path
        with _rerun_on(self.forced_on):  # the blueprint goes through a stream of its own
            self._rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)
        self._rec.flush()
        self._rec.disconnect()
        self._closed = True
        os.replace(self.tmp_path, self.path)
        return self.path

    def discard(self) -> None:
        """Stop recording and delete the partial file; ``path`` is left as it was."""
        if self._closed:
            return
        self._closed = True
        try:
            self._rec.flush()
            self._rec.disconnect()
        finally:
            self.tmp_path.unlink(missing_ok=True)

    # -- helpers -----------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise FlockError(f"{self.path}: recorder is closed")

    @staticmethod
    def _root(stream: str | None) -> str:
        if stream is None or stream == "":
            return ""
        if not _STREAM_RE.match(stream):
            raise ValueError(f"stream: {stream!r} must be letters, digits, _ and -, separated by /")
        return "/" + stream


def learner_colors(k: int) -> np.ndarray:
    """One colour a learner (k, 3) uint8, from matplotlib's qualitative maps, learner 0 red as the agent."""
    from matplotlib import colormaps

    table = colormaps["tab10" if k <= 10 else "tab20"].colors
    order = [(3 + i) % len(table) for i in range(k)]  # tab10's red first
    return (np.asarray([table[j] for j in order]) * 255).round().astype(np.uint8)


def record_learners_rollout(
    rollout: LearnersRollout,
    path: str | os.PathLike[str],
    cfg: Config | EnvConfig | None = None,
    *,
    name: str | None = None,
    label: str = "learners",
) -> Path:
    """Write one rollout of k learners to ``path`` (a one-shot :class:`Recorder`); returns the path."""
    with Recorder(path, cfg, name=name or Path(path).stem) as rec:
        rec.add_learners_rollout(rollout, label=label)
    return Path(path)


def record_rollout(
    rollout: Rollout,
    path: str | os.PathLike[str],
    cfg: Config | EnvConfig | None = None,
    *,
    name: str | None = None,
    label: str = "rollout",
) -> Path:
    """Write one rollout to ``path`` (a one-shot :class:`Recorder`); returns the path."""
    with Recorder(path, cfg, name=name or Path(path).stem) as rec:
        rec.add_rollout(rollout, label=label)
    return Path(path)


__all__ = [
    "APPLICATION_ID",
    "EPISODE",
    "EPISODE_STEP",
    "SERIES",
    "AGENT_ARROWS",
    "STEP",
    "TRAIN_STEP",
    "Recorder",
    "alignment_of",
    "learner_colors",
    "record_learners_rollout",
    "record_rollout",
    "recording_id_for",
]
