"""The loader: a dataset's transitions (what the learners train on) and stored episodes as a rollout."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flock import records
from flock.data.codec import _BadMessage, _gather
from flock.data.reader import (
    _damaged_at,
    _iter_parsed,
    _open_reader,
    _verify_unread,
    iter_episodes,
    iter_shard,
    scan,
)
from flock.data.schema import _RECORD_OF, TOPIC, ShardInfo, _episode_arrays, _missing_records
from flock.errors import FlockError
from flock.records import Episode, LearnersRollout, Rollout

if TYPE_CHECKING:  # pragma: no cover
    import torch


class Transitions(records.Transitions):
    """:class:`flock.records.Transitions` as the loader returns them, with :meth:`to_torch`."""

    def to_torch(
        self, device: str = "cpu", float_dtype: torch.dtype | None = None
    ) -> dict[str, torch.Tensor]:
        """Tensors by field name: floats as ``float_dtype`` (default float32), ints int64, flags bool."""
        import torch

        fdt = float_dtype or torch.float32
        out = {}
        for f in fields(self):
            t = torch.from_numpy(np.ascontiguousarray(getattr(self, f.name)))
            if t.is_floating_point() and t.dtype != fdt:
                t = t.to(fdt)
            out[f.name] = t.to(device)
        return out


def _one_kind(infos: Sequence[ShardInfo]) -> str:
    """The action kind of all ``infos``; FlockError if they mix kinds (their transitions do not stack)."""
    kinds = {i.action_kind: i for i in infos}
    if len(kinds) > 1:
        d, c = kinds["discrete"], kinds["continuous"]
        raise FlockError(f"{c.path}: continuous actions, but {d.path} holds discrete ones: read them apart")
    return next(iter(kinds))


def _shard_transitions(info: ShardInfo) -> tuple[Transitions, np.ndarray]:
    """All transitions of one shard and the episode lengths (world chunks verified, not parsed)."""
    f, reader = _open_reader(info)
    with f:
        _verify_unread(info, reader, f)
        parsed = list(_iter_parsed(info, reader, TOPIC))
    msgs = [m for m, _ in parsed]
    lens = np.array([t for _, t in parsed], dtype=np.int64)
    try:
        cols = _gather(
            msgs,
            _episode_arrays(info.action_kind, info.schema_version),
            lens,
            int(info.metadata["num_members"]),
        )
    except _BadMessage as exc:
        raise _damaged_at(info, exc.index, f"{TOPIC} message {exc.index}: {exc}") from None
    ends = np.cumsum(lens + 1)
    last = np.zeros(int(ends[-1]) if len(ends) else 0, bool)
    first = last.copy()
    last[ends - 1] = True
    first[ends - lens - 1] = True
    obs = cols.pop("obs")
    tr = Transitions(
        obs=obs[~last],
        next_obs=obs[~first],
        episode=np.repeat(np.array([m.episode for m in msgs], np.int64), lens),
        learner=np.repeat(np.array([m.learner for m in msgs], np.int64), lens),
        **{_RECORD_OF[name]: values for name, values in cols.items()},
        **_missing_records(info, int(lens.sum())),
    )
    return tr, lens


def dataset_learners(paths: str | Path | Iterable[str | Path]) -> int:
    """k, the learners of each episode of the given datasets; FlockError if they hold different numbers."""
    return _one_learners(scan(paths))


def _one_learners(infos: Sequence[ShardInfo]) -> int:
    by_k = {i.learners: i for i in infos}
    if len(by_k) > 1:
        (a, x), (b, y) = sorted(by_k.items())[:2]
        raise FlockError(
            f"{y.path}: a dataset of {b} learners, but {x.path} holds {_learners(a)}: read them apart"
        )
    return next(iter(by_k))


def _learners(k: int) -> str:
    return f"{k} learner{'s' * (k != 1)}"


def load(
    paths: str | Path | Iterable[str | Path], val_fraction: float = 0.0, seed: int = 0
) -> Transitions | tuple[Transitions, Transitions]:
    """All transitions of the given files/folders; with ``val_fraction > 0``, a ``(train, val)`` pair.

    Rows come episode by episode, then (a dataset of k learners) learner by learner, then step
    by step; ``Transitions.learner`` says whose step a row is. The split is by episode: a seeded
    random ``val_fraction`` of the episodes (at least one) goes to validation, each with all of
    its learners; both parts keep the stored order. Raises :class:`FlockError` on any damaged or
    incomplete input; never drops data.
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction: must lie in [0, 1), got {val_fraction}")
    infos = scan(paths)
    _one_kind(infos)
    parts = [_shard_transitions(info) for info in infos]
    tr = parts[0][0] if len(parts) == 1 else Transitions.concatenate([p[0] for p in parts])
    if val_fraction == 0.0:
        return tr
    lengths = np.concatenate([p[1] for p in parts])
    # the episode (world) of every stored learner episode, numbered over all shards
    starts = np.cumsum([0, *(i.num_episodes for i in infos)])
    world = np.concatenate(
        [start + np.arange(len(p[1])) // i.learners for start, p, i in zip(starts, parts, infos)]
    )
    n = int(starts[-1])
    n_val = max(1, round(val_fraction * n))
    if n_val >= n:
        raise FlockError(f"val_fraction {val_fraction} of {n} episodes leaves no training episode")
    is_val = np.zeros(n, bool)
    is_val[np.random.default_rng(seed).permutation(n)[:n_val]] = True
    rows = np.repeat(is_val[world], lengths)
    return tr.select(~rows), tr.select(rows)


def _stored_episodes(
    paths: str | Path | Iterable[str | Path], episodes: Sequence[int] | None
) -> list[Episode]:
    """The stored episodes of the given indices (all when None), in the order asked, every learner of each."""
    if episodes is None:
        return list(iter_episodes(paths))
    wanted = [int(e) for e in episodes]
    if not wanted:
        raise ValueError("episodes: ask for at least one episode")
    want = set(wanted)
    found: dict[int, list[Episode]] = {}
    for info in scan(paths):
        span = range(info.first_episode, info.first_episode + info.num_episodes)
        if not any(e in span for e in want):
            continue
        for ep in iter_shard(info.path):
            if ep.episode in want:
                have = found.setdefault(ep.episode, [])
                if any(e.learner == ep.learner for e in have):
                    raise FlockError(
                        f"episode {ep.episode} is in more than one dataset ({have[0].path}, {ep.path})"
                    )
                have.append(ep)
    absent = [e for e in wanted if e not in found]
    if absent:
        raise FlockError(f"episode {absent[0]} is not in the given dataset")
    return [ep for e in wanted for ep in found[e]]


def load_rollout(paths: str | Path | Iterable[str | Path], episodes: Sequence[int] | None = None) -> Rollout:
    """Stored episodes as a :class:`~flock.records.Rollout`, one world per episode, in the order asked.

    ``episodes`` are episode indices (all episodes when None); they must all be
    present, and be of the same length, population and action kind. A dataset of several
    learners is refused in one line: read it with :func:`load_learners_rollout`.
    """
    infos = scan(paths)
    k = _one_learners(infos)
    if k > 1:
        raise FlockError(f"{infos[0].path}: a dataset of {k} learners; read it with load_learners_rollout")
    try:
        return records.episodes_to_rollout(_stored_episodes(paths, episodes))
    except ValueError as exc:
        raise FlockError(str(exc)) from None


def load_learners_rollout(
    paths: str | Path | Iterable[str | Path], episodes: Sequence[int] | None = None
) -> LearnersRollout:
    """Stored episodes of a dataset of k learners (or of one) as a :class:`~flock.records.LearnersRollout`,
    one world per episode, in the order asked; the world state is in its own member order.

    ``episodes`` are episode indices (all episodes when None); they must all be present, and be
    of the same length, population, action kind and number of learners.
    """
    dataset_learners(paths)
    try:
        return records.episodes_to_learners_rollout(_stored_episodes(paths, episodes))
    except ValueError as exc:
        raise FlockError(str(exc)) from None
