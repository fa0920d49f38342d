"""``flock data export``: a dataset's transitions as one Parquet or CSV table, one row per transition
(in a dataset of k learners, one row per learner and step)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flock import records
from flock.data.loader import _one_kind
from flock.data.reader import iter_shard, scan
from flock.data.schema import TMP_SUFFIX
from flock.errors import FlockError

EXPORT_FORMATS = ("parquet", "csv")


#: Columns of :func:`to_dataframe` before the field table's: where each row comes from (``learner``:
#: whose step, 0 in a dataset of one learner).
INDEX_COLUMNS = ("dataset_id", "episode", "learner", "step", "seed")


def dataframe_columns(action_kind: str = "discrete", members: int | None = None) -> list[str]:
    """The columns of :func:`to_dataframe` for ``action_kind``; with ``members``, the world's too.

    :data:`INDEX_COLUMNS`, then the columns of every field of the table
    (:data:`flock.records.FIELDS`) but the world state, then ``next_obs_*``, then
    ``x_i, y_i, vx_i, vy_i`` of each member i.
    """
    table = records.fields_for(action_kind)  # type: ignore[arg-type]
    cols = list(INDEX_COLUMNS)
    cols += [c for f in table if not f.world and f.name != "step" for c in f.columns]
    cols += [f"next_{c}" for c in records.FIELDS_BY_NAME["obs"].columns]
    if members is not None:
        world = [f for f in table if f.world]
        cols += [c.format(i=i) for i in range(members) for f in world for c in f.columns]
    return cols


def to_dataframe(paths: str | Path | Iterable[str | Path], world: bool = False) -> Any:
    """One row per transition, the columns of :func:`dataframe_columns`: dataset_id, episode, learner,
    step, seed, obs_*, action (or action_vx, action_vy), expert_action, ..., next_obs_*.

    A dataset of k learners has one row per learner and step, episode by episode, then learner by
    learner. With ``world=True`` also ``x_i``, ``y_i``, ``vx_i``, ``vy_i`` of every member i before
    the step (the world of the row's episode, in its own member order).
    """
    import pandas as pd

    infos = scan(paths)
    kind = _one_kind(infos)
    eps = [ep for info in infos for ep in iter_shard(info.path, world=world)]
    ids = {info.path: info.dataset_id for info in infos}
    lengths = np.array([e.num_steps for e in eps])
    tr = records.episodes_to_transitions(eps)
    cols: dict[str, Any] = {
        "dataset_id": pd.Categorical(np.repeat(np.array([ids[e.path] for e in eps]), lengths)),
        "episode": tr.episode,
        "learner": tr.learner,
        "step": tr.step,
        "seed": np.repeat(np.array([e.seed for e in eps], np.int64), lengths),
    }

    def add(names: Sequence[str], values: np.ndarray) -> None:
        flat = values.reshape(len(values), -1)
        for j, name in enumerate(names):
            cols[name] = flat[:, j] if values.ndim > 1 else values

    for f in records.fields_for(kind):  # type: ignore[arg-type]
        if not f.world and f.name != "step":
            add(f.columns, getattr(tr, f.name))
    add([f"next_{c}" for c in records.FIELDS_BY_NAME["obs"].columns], tr.next_obs)
    if world:
        state = {
            f.name: np.concatenate([getattr(e, f.name)[:-1] for e in eps]) for f in records.FIELDS if f.world
        }
        for i in range(state["positions"].shape[1]):
            for f in records.FIELDS:
                if f.world:
                    add([c.format(i=i) for c in f.columns], state[f.name][:, i])
    return pd.DataFrame(cols)


def export(
    paths: str | Path | Iterable[str | Path], out: str | Path, fmt: str = "parquet", world: bool = False
) -> Path:
    """Write the transitions as one Parquet or CSV table (to a temporary name, then renamed)."""
    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"format: must be one of {', '.join(EXPORT_FORMATS)}, got {fmt!r}")
    out = Path(out)
    if out.is_dir():
        raise FlockError(f"{out}: is a folder; give a file name")
    df = to_dataframe(paths, world=world)
    tmp = out.with_name(out.name + TMP_SUFFIX)
    try:
        if fmt == "parquet":
            df.to_parquet(tmp, index=False)
        else:
            df.to_csv(tmp, index=False)
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return out
