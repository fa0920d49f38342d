"""Writing shards: one MCAP file of episodes, written to a temporary name and renamed when complete."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from flock import records
from flock.data.codec import _episode_messages, _world_messages, learners_of
from flock.data.schema import (
    CHUNK_SIZE,
    LOG_TIME_DOC,
    METADATA_NAME,
    NS_PER_STEP,
    READ_VERSIONS,
    SCHEMA_NAME,
    SCHEMA_VERSION,
    TMP_SUFFIX,
    TOPIC,
    WORLD_SCHEMA_NAME,
    WORLD_TOPIC,
    schema_data,
)
from flock.records import LearnersRollout, Rollout

#: What a shard stores: ``(first_episode, rollout)`` pairs, each a rollout of one learner or of k.
Rollouts = Sequence[tuple[int, Rollout | LearnersRollout]]


def return_stats(returns: np.ndarray) -> dict[str, float]:
    """mean, std (population, ddof=0), min, max of episode returns."""
    r = np.asarray(returns, dtype=np.float64)
    return {
        "return_mean": float(r.mean()),
        "return_std": float(r.std()),
        "return_min": float(r.min()),
        "return_max": float(r.max()),
    }


def meta_str(value: Any) -> str:
    """How a metadata value is written: strings as they are, floats by repr, lists and dicts as JSON."""
    if isinstance(value, str):
        return value
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True)
    return str(value)


def write_shard(path: str | Path, rollouts: Rollouts, metadata: dict[str, Any]) -> Path:
    """Write the episodes of ``rollouts`` (``(first_episode, rollout)`` pairs, contiguous) as one shard.

    The rollouts are of one learner (:class:`~flock.records.Rollout`) or, all of the same k, of k
    (:class:`~flock.records.LearnersRollout`): each world then is k Episode messages (learner
    0..k-1) and one World message, and the metadata says ``num_learners`` k.

    The file is written to ``<path>.tmp``, flushed to disk and renamed to ``path``
    only when complete; on any error (Ctrl-C included) the temporary file is removed.
    ``metadata`` holds the dataset-level keys (and ``shard_index``); the shard's
    counts and return statistics are computed here. Same input, same bytes.
    A rollout of ``env.observe_radii`` (13 obs values) is stored with its 11: the radii
    have their own field (:func:`flock.records.without_observed_radii`).
    """
    path = Path(path)
    if not rollouts:
        raise ValueError("write_shard: no episodes")
    rollouts = [(first, records.without_observed_radii(r)) for first, r in rollouts]
    record = _shard_record(rollouts, metadata)
    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        with open(tmp, "wb") as f:
            _write_mcap(f, rollouts, record)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    # The folder is not fsynced: a rename lost to a power cut only means --resume writes that shard again.
    return path


def _check_rollouts(rollouts: Rollouts, metadata: dict[str, Any]) -> tuple[str, int, int]:
    """Refuse what a shard cannot store; returns the rollouts' action kind, learners and the episode after the last."""
    expected = rollouts[0][0]
    for first, r in rollouts:
        if first != expected:
            raise ValueError(f"write_shard: episodes not contiguous ({first} after {expected})")
        expected = first + r.num_worlds
        records.check_rollout(r)
        if not (np.isfinite(r.radii).all() and (r.radii > 0).all()):
            raise ValueError("write_shard: radii must be finite and positive")
        if not np.isfinite(r.expert_velocity).all():
            raise ValueError(
                "write_shard: expert_velocity (a*_c) is not labelled; roll out with label_continuous=True"
            )
    version = metadata.get("schema_version", SCHEMA_VERSION)
    if str(version) != str(SCHEMA_VERSION) and str(version) in map(str, READ_VERSIONS):
        raise ValueError(f"write_shard: this flock writes schema version {SCHEMA_VERSION}, not {version}")
    kinds = sorted({r.action_kind for _, r in rollouts})
    if len(kinds) > 1:
        raise ValueError(f"write_shard: rollouts mix {' and '.join(kinds)} actions")
    if metadata.get("action_kind", kinds[0]) != kinds[0]:
        raise ValueError(
            f"write_shard: metadata says {metadata['action_kind']} actions, the rollouts are {kinds[0]}"
        )
    learners = sorted({learners_of(r) for _, r in rollouts})
    if len(learners) > 1:
        raise ValueError(f"write_shard: rollouts mix {' and '.join(map(str, learners))} learners")
    if str(metadata.get("num_learners", learners[0])) != str(learners[0]):
        raise ValueError(
            f"write_shard: metadata says {metadata['num_learners']} learners, the rollouts have {learners[0]}"
        )
    return kinds[0], learners[0], expected


def _shard_record(rollouts: Rollouts, metadata: dict[str, Any]) -> dict[str, str]:
    """The shard's metadata record: the dataset-level keys, the action kind and learners, counts and
    return statistics (over every learner's episodes; ``num_steps`` counts every learner's steps)."""
    kind, learners, end = _check_rollouts(rollouts, metadata)
    meta = {
        "schema_version": SCHEMA_VERSION,
        "topics": [TOPIC, WORLD_TOPIC],
        "log_time": LOG_TIME_DOC,
        **metadata,
        "action_kind": kind,
        "num_learners": learners,
        "first_episode": rollouts[0][0],
        "num_episodes": end - rollouts[0][0],
        "num_steps": sum(r.num_steps * r.num_worlds * learners for _, r in rollouts),
        **return_stats(np.concatenate([r.returns.reshape(-1) for _, r in rollouts])),
    }
    return {k: meta_str(v) for k, v in sorted(meta.items())}


def _write_mcap(f: BinaryIO, rollouts: Rollouts, record: dict[str, str]) -> None:
    """The MCAP file: schemas, channels, the metadata record, all episode messages, then all world messages."""
    from mcap.writer import CompressionType, Writer

    writer = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
    writer.start(profile="", library="flock")
    schema = schema_data()
    channel_meta = {"schema_version": str(SCHEMA_VERSION), "log_time": LOG_TIME_DOC}
    ep_channel = writer.register_channel(
        TOPIC, "protobuf", writer.register_schema(SCHEMA_NAME, "protobuf", schema), channel_meta
    )
    world_channel = writer.register_channel(
        WORLD_TOPIC,
        "protobuf",
        writer.register_schema(WORLD_SCHEMA_NAME, "protobuf", schema),
        channel_meta,
    )
    writer.add_metadata(METADATA_NAME, record)
    for first, r in rollouts:
        _add_messages(writer, ep_channel, first, r, _episode_messages(first, r))
    if hasattr(writer, "flush"):  # close the chunk: episode and world messages never share one
        writer.flush()
    for first, r in rollouts:
        _add_messages(writer, world_channel, first, r, _world_messages(first, r))
    writer.finish()


def _add_messages(
    writer: Any, channel: int, first: int, r: Rollout | LearnersRollout, messages: list[bytes]
) -> None:
    """Add the messages of ``r``'s worlds, ``len(messages) // r.num_worlds`` of them (its learners, or 1) a world."""
    t = r.num_steps
    per_world = len(messages) // r.num_worlds
    for k, data in enumerate(messages):
        i = first + k // per_world
        log_time = i * t * NS_PER_STEP
        writer.add_message(
            channel, log_time=log_time, data=data, publish_time=log_time, sequence=i & 0xFFFFFFFF
        )


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*-v\d+$")


def check_dataset_id(dataset_id: str) -> str:
    """A dataset id looks like ``name-vN`` (letters, digits, ``._-``), as in Minari."""
    if not _ID_RE.match(dataset_id):
        raise ValueError(f"dataset id {dataset_id!r}: must look like name-vN, e.g. flock-expert-v0")
    return dataset_id
