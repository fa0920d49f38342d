"""Every rollout in Rerun: the flock of the paper's Figure 1, frame by frame.

:class:`Recorder` writes rollouts (:class:`flock.rollout.Rollout`) into one
``.rrd`` file that ``flock view`` (or ``rerun FILE``) opens. Colours follow the
paper's Figure 1: boids black, the agent red, its inner radius red, its outer
radius green, the world border a red rectangle. The entities' columns come from
:mod:`flock.viz.entities` (arrays to Rerun columns: :mod:`flock.viz.columns`), the layout
stored with them from :mod:`flock.viz.blueprint`, their names and colours from
:mod:`flock.viz.style`; the names are importable from here too.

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
import rerun as rr
import rerun.blueprint as rrb

from flock.config import Config, EnvConfig
from flock.errors import FlockError
from flock.viz.blueprint import recording_blueprint
from flock.viz.columns import Frames, extra_times, selection, static_columns
from flock.viz.entities import (
    MARK_ENTITY,
    alignment_of,
    first_learner,
    has_boids,
    learner_chunks,
    learner_static,
    mark_static,
    rollout_chunks,
    static_entities,
)
from flock.viz.style import (  # noqa: F401 (the names callers import from here)
    ACTION_COLOR,
    AGENT_ARROWS,
    AGENT_RADIUS,
    APPLICATION_ID,
    BLACK,
    BOID_RADIUS,
    DEFAULT_ARROW_SCALE,
    DEFAULT_TRAIL,
    EPISODE,
    EPISODE_STEP,
    EXPERT_COLOR,
    GREEN,
    GREY,
    LEARNER_RADIUS,
    PURPLE,
    RED,
    SERIES,
    SERIES_COLORS,
    STEP,
    TRAIL_COLOR,
    TRAIN_STEP,
    learner_colors,
)

if TYPE_CHECKING:
    from flock.records import LearnersRollout, Rollout

_NAMESPACE = uuid.UUID("5b3f0c4e-6a55-4d0e-9f7c-0f10c6b1a001")
_STREAM_RE = re.compile(r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")


def recording_id_for(name: str) -> str:
    """The fixed recording id of a recording called ``name`` (a UUID5 of it)."""
    return str(uuid.uuid5(_NAMESPACE, name))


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
        marks: np.ndarray | None = None,
        mark_label: str = "marked",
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
        ``marks`` (T, E) bool, over the rollout's steps and worlds, draws a translucent disc
        around the agent on the marked states (``/world/agent/marked``, labelled ``mark_label``),
        e.g. where a learner's own action differs from a*.
        Returns the range of ``step`` values used.
        """
        self._check_open()
        root = self._root(stream)
        sel = selection(worlds, np.asarray(rollout.obs).shape[1])
        obs = np.asarray(rollout.obs)[:, sel]
        frames, n_ep = obs.shape[0], obs.shape[1]
        if n_ep == 0:
            return range(self.next_step, self.next_step)
        if frames < 2:
            raise ValueError("add_rollout: a rollout needs at least one step")
        want = np.shape(rollout.actions)[:2]
        if marks is not None and np.shape(marks) != want:
            raise ValueError(f"marks: expected (steps, worlds) {want}, got {np.shape(marks)}")
        ep_ids = self._episode_ids(episode_ids, n_ep)
        extra = extra_times(times)
        start = self.next_step if step_offset is None else int(step_offset)
        if start < 0:
            raise ValueError(f"step_offset: must be >= 0, got {start}")
        if root not in self._streams:
            self._streams.append(root)
            for entity, archetypes in static_entities(self.env, has_boids(rollout)):
                self._static(root + entity, *archetypes)
        if marks is not None:
            self._static(root + MARK_ENTITY, *mark_static(mark_label)[1])
        grid = Frames.of(start, ep_ids, frames, extra)
        chunks = rollout_chunks(
            rollout, sel, obs, grid, label, env=self.env, arrow_scale=self.arrow_scale, trail=self.trail,
            marks=marks,
        )  # fmt: skip
        for entity, index, columns in chunks:
            self._rec.send_columns(root + entity, index, columns)
        end = start + n_ep * frames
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
        n_ep, frames = rollout.num_worlds, rollout.num_steps + 1
        ep_ids = self.next_episode + np.arange(n_ep, dtype=np.int64)
        steps = self.add_rollout(first_learner(rollout), label=label, stream=stream, episode_ids=ep_ids)
        root = self._root(stream)
        if root not in self._learner_streams:
            self._learner_streams.append(root)
        for entity, archetypes in learner_static(learner_colors(rollout.learners)):
            self._static(root + entity, *archetypes)
        grid = Frames.of(steps.start, ep_ids, frames, {})
        for entity, index, columns in learner_chunks(rollout, grid, self.arrow_scale):
            self._rec.send_columns(root + entity, index, columns)
        return steps

    def _episode_ids(self, episode_ids: Sequence[int] | np.ndarray | None, n_ep: int) -> np.ndarray:
        """The episodes' numbers: ``episode_ids``, checked, or the recorder's count continued."""
        if episode_ids is None:
            return self.next_episode + np.arange(n_ep, dtype=np.int64)
        ep_ids = np.asarray(episode_ids, dtype=np.int64).reshape(-1)
        if len(ep_ids) != n_ep:
            raise ValueError(f"episode_ids: {len(ep_ids)} ids for {n_ep} episodes")
        return ep_ids

    def _static(self, entity: str, *archetypes: Any) -> None:
        """Log ``archetypes`` as static data: one static chunk, straight to the file.

        ``send_columns`` bypasses Rerun's batcher (unlike ``log``), so chunks reach the
        file in call order and two recordings of the same data are laid out alike.
        """
        self._rec.send_columns(entity, [], static_columns(*archetypes))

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
        return recording_blueprint(
            self.env.size, self._streams, self._learner_streams, self._curves, self._curve_timelines
        )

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
