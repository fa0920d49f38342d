"""Numpy arrays as Rerun columns: component columns cut into rows, time columns, line strips.

Everything a recording holds goes out through ``send_columns``, a whole rollout per entity
at once (see :mod:`flock.viz.recorder`); these build its arguments without a Python loop
over rows.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun.components import LineStrip2DBatch, Position2DBatch, ScalarBatch

from flock.viz.style import EPISODE, EPISODE_STEP, STEP

_TRAIL_INDEX: dict[int, np.ndarray] = {}
_VEC2 = Position2DBatch._ARROW_DATATYPE


def selection(worlds: Sequence[int] | np.ndarray | slice | None, n_worlds: int) -> slice | np.ndarray:
    """``worlds`` as an index; every world in order becomes a slice (no gather copies)."""
    if worlds is None or isinstance(worlds, slice):
        return slice(None) if worlds is None else worlds
    index = np.asarray(worlds, dtype=np.int64).reshape(-1)
    if len(index) == n_worlds and (index == np.arange(n_worlds)).all():
        return slice(None)
    return index


def vec2(points: np.ndarray) -> pa.Array:
    """``(..., 2)`` numbers as Rerun's 2D vector arrow type (Position2D, Vector2D share it)."""
    flat = np.ascontiguousarray(points, dtype=np.float32).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=_VEC2)


def column(descriptor: Any, values: pa.Array, offsets: np.ndarray) -> rr.ComponentColumn:
    """A component column of ``values`` cut into rows at ``offsets`` (int32, leading 0)."""
    return rr.ComponentColumn(descriptor, Position2DBatch(values), offsets=offsets)


def scalars(values: np.ndarray, per_row: int) -> rr.ComponentColumn:
    """A Scalars column with ``per_row`` series a row, from values laid out row-major."""
    flat = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    rows = len(flat) // per_row
    offsets = np.arange(0, rows * per_row + 1, per_row, dtype=np.int32)
    return rr.ComponentColumn(rr.Scalars.descriptor_scalars(), ScalarBatch(pa.array(flat)), offsets=offsets)


def strips(points: np.ndarray, lengths: np.ndarray) -> LineStrip2DBatch:
    """One line strip a row: ``points`` (..., 2) cut into strips of ``lengths`` points."""
    offsets = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    array = pa.ListArray.from_arrays(pa.array(offsets), vec2(points), type=LineStrip2DBatch._ARROW_DATATYPE)
    return LineStrip2DBatch(array)


def _trail_index(frames: int) -> np.ndarray:
    """Indices 0; 0, 1; 0, 1, 2; ... into an episode's path: every frame's whole trail, concatenated."""
    if frames not in _TRAIL_INDEX:
        _TRAIL_INDEX[frames] = np.concatenate([np.arange(t + 1) for t in range(frames)])
    return _TRAIL_INDEX[frames]


def trail_strips(agent: np.ndarray, trail: int | None) -> LineStrip2DBatch:
    """One strip a frame of ``agent`` (E, T+1, 2): its last ``trail`` positions (all since the episode began if None)."""
    n_ep, frames = agent.shape[:2]
    if trail is None:
        index = _trail_index(frames)
        lengths = np.tile(np.arange(1, frames + 1), n_ep)
        return strips(agent[:, index], lengths)
    # A sliding window over the path, padded at the start with the first position (the early
    # frames' strips begin with repeated points): constant length, no gather.
    padded = np.concatenate([np.repeat(agent[:, :1], trail - 1, axis=1), agent], axis=1)
    windows = np.lib.stride_tricks.sliding_window_view(padded, trail, axis=1)  # (E, T+1, 2, k)
    return strips(windows.swapaxes(-1, -2), np.full(n_ep * frames, trail))


def static_columns(*archetypes: Any) -> list[rr.ComponentColumn]:
    """Every component of ``archetypes`` as one column of one row: a static chunk's contents."""
    return [
        rr.ComponentColumn(batch.component_descriptor(), batch, lengths=[len(batch.as_arrow_array())])
        for archetype in archetypes
        for batch in archetype.as_component_batches()
    ]


def time_columns(
    steps: np.ndarray, episodes: np.ndarray, t_in_ep: np.ndarray, extra: Mapping[str, int]
) -> list[rr.TimeColumn]:
    """The timelines of rows: ``episode`` first, which decides a chunk's order (see :mod:`flock.viz.recorder`)."""
    return [
        rr.TimeColumn(EPISODE, sequence=episodes),
        rr.TimeColumn(EPISODE_STEP, sequence=t_in_ep),
        rr.TimeColumn(STEP, sequence=steps),
    ] + [rr.TimeColumn(name, sequence=np.full(len(steps), value, np.int64)) for name, value in extra.items()]


def extra_times(times: Mapping[str, int] | None) -> dict[str, int]:
    """Check the timelines a caller adds to a rollout (one value each); raises ValueError."""
    out: dict[str, int] = {}
    for name, value in (times or {}).items():
        if name in (STEP, EPISODE, EPISODE_STEP) or not re.fullmatch(r"[A-Za-z0-9_]+", name):
            raise ValueError(f"times: {name!r} is not a timeline flock leaves free (letters, digits, _)")
        if name < EPISODE:
            raise ValueError(f"times: {name!r} sorts before {EPISODE!r}, which must stay the first timeline")
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"times: {name} must be an integer, got {value!r}")
        out[name] = int(value)
    return out


@dataclass(frozen=True)
class Frames:
    """Where a rollout's frames go: row ``e * (T+1) + t`` is episode e's frame t.

    ``steps``, ``episodes`` and ``t_in_ep`` give each row's ``step``, ``episode`` and
    ``episode_step``; ``extra`` the timelines that hold one value for the whole rollout.
    """

    frames: int
    steps: np.ndarray
    episodes: np.ndarray
    t_in_ep: np.ndarray
    extra: Mapping[str, int]

    @classmethod
    def of(cls, start: int, episode_ids: np.ndarray, frames: int, extra: Mapping[str, int]) -> Frames:
        """The frames of ``len(episode_ids)`` episodes of ``frames`` frames each, from step ``start`` on."""
        n_ep = len(episode_ids)
        return cls(
            frames=frames,
            steps=start + np.arange(n_ep * frames, dtype=np.int64),
            episodes=np.repeat(episode_ids, frames),
            t_in_ep=np.tile(np.arange(frames, dtype=np.int64), n_ep),
            extra=extra,
        )

    def rows(self, which: slice | np.ndarray | None = None) -> list[rr.TimeColumn]:
        """The time columns of the rows ``which`` (default: every frame)."""
        if which is None:
            return time_columns(self.steps, self.episodes, self.t_in_ep, self.extra)
        return time_columns(self.steps[which], self.episodes[which], self.t_in_ep[which], self.extra)

    def every(self) -> list[rr.TimeColumn]:
        """Every frame."""
        return self.rows()

    def after_first(self) -> list[rr.TimeColumn]:
        """Frames 1..T of each episode: those a step led to."""
        return self.rows(self.t_in_ep > 0)

    def last(self) -> list[rr.TimeColumn]:
        """Each episode's final frame."""
        return self.rows(slice(self.frames - 1, None, self.frames))

    def bounds(self) -> list[rr.TimeColumn]:
        """Each episode's first and final frame, in that order: two rows an episode."""
        firsts = self.steps[:: self.frames]
        ids = self.episodes[:: self.frames]
        return time_columns(
            np.stack([firsts, firsts + self.frames - 1], 1).reshape(-1),
            np.repeat(ids, 2),
            np.tile([0, self.frames - 1], len(ids)),
            self.extra,
        )
