"""flock datasets: the MCAP format, its writer, reader, checker and loader.

A dataset is a folder of MCAP shards ``shard-00000.mcap``, ``shard-00001.mcap``,
... Shard k holds episodes ``[k*K, (k+1)*K)`` of the dataset (K =
``generate.shard_episodes``; the last shard may hold fewer).

**Messages.** Two protobuf messages per episode, so that learning reads only
what it needs: :data:`SCHEMA_NAME` on :data:`TOPIC` (observations, actions, a*,
the Reynolds velocity, rewards, flags; about a fifth of the bytes) and
:data:`WORLD_SCHEMA_NAME` on :data:`WORLD_TOPIC` (positions and velocities of
every member, float64). In a shard all episode messages come first, then all
world messages, in separate zstd chunks. The schemas are built at run time
and stored in each file as a ``FileDescriptorSet`` whose comments give every
field's shape, dtype and units, so any MCAP reader with a protobuf decoder reads
the files without flock. Arrays are packed repeated fields, flattened
row-major. ``log_time`` = ``publish_time`` is simulation time: that of the
episode's first step, ``episode * episode_steps`` steps of a nominal 1 s
(:data:`NS_PER_STEP` ns); ``sequence`` is the episode index.

**Metadata.** Each shard has one MCAP metadata record :data:`METADATA_NAME`
(string values): the dataset-level keys :data:`DATASET_KEYS` (given by the
writer's caller) and :data:`DERIVED_KEYS` (taken from the episodes:
``action_kind``), identical in every shard of a dataset, and the shard-level
keys :data:`SHARD_KEYS`.

**Versions.** :data:`SCHEMA_VERSION` 3 (package ``flock.v3``) stores either kind
of action (:mod:`flock.records`): a discrete index in ``action`` or a
continuous velocity in ``action_velocity``, only one of them filled, as the
metadata key ``action_kind`` says; ``expert_action`` (the discrete a*),
``expert_velocity`` (the continuous a*_c, docs/spec.md, section 7) and ``reynolds_velocity`` are
stored for both. Version 2 (``flock.v2``) is the same without ``expert_velocity``;
version 1 (``flock.v1``, discrete only, no ``action_kind``) also lacks
``action_velocity``. Both still read (:data:`READ_VERSIONS`), their
``expert_velocity`` as NaN (a*_c can be recomputed from the stored worlds); other
versions are refused with one line naming them.

Writing goes to ``<name>.tmp`` and is renamed when complete, so a shard file
either is complete or does not exist. Reading validates everything it reads
(magic, summary, chunk CRCs, metadata, sizes, values, episode indices and counts)
and raises :class:`~flock.errors.FlockError` with one line naming the file
(for a damaged file, how many episodes are readable); nothing is dropped
silently. A reader that skips the world messages (the loader, ``summarize``,
``to_dataframe``, ``iter_shard(world=False)``) still checks their chunks' CRCs and
compression, so it refuses every file that :func:`check` calls damaged.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import math
import os
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flock import records
from flock.errors import FlockError
from flock.records import Episode, Rollout
from flock.world import sim
from flock.world.spaces import OBS_NAMES  # noqa: F401  (re-exported: it used to be defined here)

if TYPE_CHECKING:  # pragma: no cover
    import torch

SCHEMA_VERSION = 3
#: Schema versions this flock reads: 1 (discrete actions only), 2 (no a*_c) and 3.
READ_VERSIONS = (1, 2, 3)
SCHEMA_PACKAGE = f"flock.v{SCHEMA_VERSION}"
SCHEMA_NAME = f"{SCHEMA_PACKAGE}.Episode"
WORLD_SCHEMA_NAME = f"{SCHEMA_PACKAGE}.World"
TOPIC = "/flock/episodes"
WORLD_TOPIC = "/flock/world"
METADATA_NAME = "flock.dataset"
NS_PER_STEP = 1_000_000_000
SHARD_PREFIX = "shard-"
SHARD_SUFFIX = ".mcap"
TMP_SUFFIX = ".tmp"
CHUNK_SIZE = 1 << 20
LOG_TIME_DOC = (
    "log_time = publish_time = episode * episode_steps * 1e9 ns: simulation time of the "
    "episode's first step, one step = a nominal 1 s; sequence = episode"
)

#: Metadata keys that describe the whole dataset: equal in all of its shards.
DATASET_KEYS = (
    "schema_version",
    "dataset_id",
    "flock_version",
    "git_commit",
    "config",
    "behaviour_policy",
    "behaviour_policy_sha256",
    "epsilon",
    "seed",
    "episode_seeds",
    "episodes_total",
    "shard_episodes",
    "num_shards",
    "episode_steps",
    "num_members",
    "topics",
    "log_time",
)
#: Dataset-level metadata keys that :func:`write_shard` takes from the episodes (version 2 on).
DERIVED_KEYS = ("action_kind",)
#: Metadata keys of one shard.
SHARD_KEYS = (
    "shard_index",
    "first_episode",
    "num_episodes",
    "num_steps",
    "return_mean",
    "return_std",
    "return_min",
    "return_max",
)
_INT_KEYS = (
    "seed",
    "episodes_total",
    "shard_episodes",
    "num_shards",
    "episode_steps",
    "num_members",
    "shard_index",
    "first_episode",
    "num_episodes",
    "num_steps",
)

# -- the schema -----------------------------------------------------------------


@dataclass(frozen=True)
class _Field:
    number: int
    name: str
    kind: str  # uint64 | uint32 | double (scalars), r_double | r_float | r_uint32 | r_bool (packed arrays)
    doc: str
    record: str | None = None  # the flock.records field it stores (None: a message-level value)
    action_kind: str | None = None  # filled only for this kind of action (None: for both)
    since: int = 1  # the first schema version that stores it


def _stored(
    number: int, name: str, kind: str, record: str, action_kind: str | None = None, since: int = 1
) -> _Field:
    """A packed array field that stores the records field ``record``; its doc comes from the field table."""
    f = records.fields_for(action_kind or "discrete")
    spec = next(x for x in f if x.name == record)
    dims = ["T+1" if spec.states else "T", *(str(d) for d in spec.shape)]
    shape = f"({dims[0]},)" if len(dims) == 1 else f"({', '.join(dims)})"
    only = f"Only when action_kind is {action_kind} (empty otherwise). " if action_kind else ""
    last = " (row T: after the last step)" if spec.states else ""
    doc = f"{only}{spec.doc[0].upper()}{spec.doc[1:]}{last}; shape {shape} row-major, read as {spec.dtype}."
    return _Field(number, name, kind, doc, record, action_kind, since)


#: The Episode message of schema version 3. Version 2 is the same without ``expert_velocity``,
#: version 1 also without ``action_velocity`` (and ``action`` always filled): an older
#: message parses as a version-3 one.
_EPISODE_FIELDS = (
    _Field(1, "episode", "uint64", "Index of the episode in its dataset, 0-based over all shards."),
    _Field(
        2, "seed", "uint64", "Env seed: FlockEnv().reset(seed=seed) gives obs[0] and the world at step 0."
    ),
    _Field(3, "num_steps", "uint32", "T, the number of transitions (steps) in this episode."),
    _Field(4, "obs_dim", "uint32", "Values per observation (11)."),
    _stored(5, "obs", "r_float", "obs"),
    _stored(6, "action", "r_uint32", "actions", "discrete"),
    _stored(7, "expert_action", "r_uint32", "expert_actions"),
    _stored(8, "reynolds_velocity", "r_double", "reynolds_velocity"),
    _stored(9, "reward", "r_double", "rewards"),
    _stored(10, "eps_f", "r_double", "eps_f"),
    _stored(11, "eps_g", "r_double", "eps_g"),
    _stored(12, "terminated", "r_bool", "terminated"),
    _stored(13, "truncated", "r_bool", "truncated"),
    _stored(14, "step", "r_uint32", "step"),
    _Field(15, "episode_return", "double", "Sum of reward over the episode."),
    _stored(16, "action_velocity", "r_float", "actions", "continuous"),
    _stored(17, "expert_velocity", "r_double", "expert_velocity", since=3),
    _stored(18, "radii", "r_double", "radii", since=3),
)
_WORLD_FIELDS = (
    _Field(1, "episode", "uint64", f"Index of the episode in its dataset (as in {SCHEMA_PACKAGE}.Episode)."),
    _Field(2, "seed", "uint64", "Env seed of the episode."),
    _Field(3, "num_steps", "uint32", "T, the number of steps in this episode."),
    _Field(4, "num_members", "uint32", "N, members in the world; member 0 is the learning agent."),
    _stored(5, "positions", "r_double", "positions"),
    _stored(6, "velocities", "r_double", "velocities"),
)
_MESSAGES = {"Episode": _EPISODE_FIELDS, "World": _WORLD_FIELDS}
_MESSAGE_DOCS = {
    "Episode": (
        "One episode of a flock dataset: what learning reads. T = num_steps. Arrays are flattened "
        "row-major. Units: world units (the world is [0, size]^2) and steps. The dataset metadata "
        "key action_kind says which of action (discrete) and action_velocity (continuous) is filled. "
    ),
    "World": "The world of one episode (all members, every step), to replay and draw it. N = num_members. ",
}


@functools.lru_cache(maxsize=1)
def schema_data() -> bytes:
    """The protobuf ``FileDescriptorSet`` of both messages, with field docs as comments."""
    from google.protobuf import descriptor_pb2 as d

    types = {
        "uint64": d.FieldDescriptorProto.TYPE_UINT64,
        "uint32": d.FieldDescriptorProto.TYPE_UINT32,
        "double": d.FieldDescriptorProto.TYPE_DOUBLE,
        "float": d.FieldDescriptorProto.TYPE_FLOAT,
        "bool": d.FieldDescriptorProto.TYPE_BOOL,
    }
    fdp = d.FileDescriptorProto(name=f"flock/v{SCHEMA_VERSION}/episode.proto", package=SCHEMA_PACKAGE)
    fdp.syntax = "proto3"
    for m, (name, spec) in enumerate(_MESSAGES.items()):
        msg = fdp.message_type.add(name=name)
        doc = f" {_MESSAGE_DOCS[name]}(schema version {SCHEMA_VERSION}). {LOG_TIME_DOC}\n"
        fdp.source_code_info.location.add(path=[4, m], span=[0, 0, 0], leading_comments=doc)
        for i, f in enumerate(spec):
            repeated = f.kind.startswith("r_")
            fd = msg.field.add(
                name=f.name,
                number=f.number,
                type=types[f.kind.removeprefix("r_")],
                label=d.FieldDescriptorProto.LABEL_REPEATED
                if repeated
                else d.FieldDescriptorProto.LABEL_OPTIONAL,
            )
            if repeated:
                fd.options.packed = True
            fdp.source_code_info.location.add(
                path=[4, m, 2, i], span=[0, 0, 0], leading_comments=f" {f.doc}\n"
            )
    return d.FileDescriptorSet(file=[fdp]).SerializeToString(deterministic=True)


def field_docs() -> dict[str, dict[str, str]]:
    """Message name -> field name -> documentation (shape, dtype, units), as stored in the schema."""
    return {m: {f.name: f.doc for f in spec} for m, spec in _MESSAGES.items()}


@functools.lru_cache(maxsize=1)
def _shadow_classes() -> dict[str, Any]:
    """Message classes with the same field numbers but every packed array read as ``bytes``.

    The wire format of a packed repeated field and of a ``bytes`` field is the same,
    so the C parser hands us each array as one buffer for ``np.frombuffer``.
    """
    from google.protobuf import descriptor_pb2 as d
    from google.protobuf import descriptor_pool, message_factory

    fdp = d.FileDescriptorSet.FromString(schema_data()).file[0]
    fdp.name, fdp.package = "flock_shadow.proto", "flock_shadow"
    fdp.ClearField("source_code_info")
    for msg in fdp.message_type:
        for fd in msg.field:
            if fd.label == d.FieldDescriptorProto.LABEL_REPEATED:
                fd.label = d.FieldDescriptorProto.LABEL_OPTIONAL
                fd.type = d.FieldDescriptorProto.TYPE_BYTES
                fd.ClearField("options")
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    return {
        m: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"flock_shadow.{m}")) for m in _MESSAGES
    }


# -- protobuf wire format, vectorised over a batch of episodes ----------------------


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        b = value & 0x7F
        value >>= 7
        if value:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _encode_varints(values: np.ndarray) -> bytes:
    """Packed varint payload of non-negative integers (one byte each below 128)."""
    v = np.asarray(values, dtype=np.uint64)
    if v.size == 0 or int(v.max()) < 128:
        return v.astype(np.uint8).tobytes()
    return b"".join(_varint(int(x)) for x in v)


def _decode_varints(buf: bytes) -> np.ndarray:
    """Inverse of :func:`_encode_varints` (uint64); ValueError if the last varint is cut."""
    b = np.frombuffer(buf, dtype=np.uint8)
    if b.size == 0:
        return np.zeros(0, np.uint64)
    if b.max() < 128:
        return b.astype(np.uint64)
    if b[-1] >= 128:
        raise ValueError("unterminated varint")
    ends = np.flatnonzero(b < 128)
    starts = np.concatenate([[0], ends[:-1] + 1])
    group = np.repeat(np.arange(ends.size), ends - starts + 1)
    shift = ((np.arange(b.size) - starts[group]) * 7).astype(np.uint64)
    return np.add.reduceat((b & 0x7F).astype(np.uint64) << shift, starts)


def _wire(kind: str) -> int:
    return 2 if kind.startswith("r_") else (1 if kind == "double" else 0)


def _encode_batch(spec: tuple[_Field, ...], values: dict[str, Any], count: int) -> list[bytes]:
    """``count`` messages in protobuf wire format, built column by column with numpy.

    ``values[name]`` is None (the field is left out), an int (the same in every message), an int array (E,) for
    the varint scalars ``episode`` and ``seed``, or an array (E, ...) whose row k is
    message k's field (packed arrays; fixed width, little-endian). Constant
    arrays may be given as bytes (the payload).
    """
    heads: list[list[bytes]] = [[] for _ in range(count)]
    pieces: list[bytes | np.ndarray] = []  # the fixed-layout rest of every message
    for f in spec:
        tag = _varint((f.number << 3) | _wire(f.kind))
        v = values[f.name]
        if v is None:  # an empty field: not written, as protobuf leaves it out
            continue
        if f.kind in ("uint64", "uint32"):
            if isinstance(v, (int, np.integer)):
                pieces.append(tag + _varint(int(v)))
            else:
                if pieces:
                    raise ValueError("per-message varint fields must come first")
                for k, x in enumerate(v.tolist()):
                    heads[k] += (tag, _varint(x))
        elif f.kind == "double":
            pieces += [tag, np.ascontiguousarray(v, "<f8").reshape(count, 1).view(np.uint8)]
        elif isinstance(v, bytes):
            pieces.append(tag + _varint(len(v)) + v)
        else:
            dtype = {"r_double": "<f8", "r_float": "<f4", "r_bool": "u1", "r_uint32": "u1"}[f.kind]
            if f.kind == "r_uint32" and v.size and int(v.max()) >= 128:
                raise ValueError(f"{f.name}: per-message varints above 127 are not supported")
            arr = np.ascontiguousarray(v, dtype).reshape(count, -1).view(np.uint8)
            pieces += [tag + _varint(arr.shape[1]), arr]
    widths = [len(p) if isinstance(p, bytes) else p.shape[1] for p in pieces]
    body = np.empty((count, sum(widths)), np.uint8)
    at = 0
    for p, w in zip(pieces, widths):
        body[:, at : at + w] = np.frombuffer(p, np.uint8) if isinstance(p, bytes) else p
        at += w
    return [b"".join(h) + body[k].tobytes() for k, h in enumerate(heads)]


# -- episodes --------------------------------------------------------------------


#: Packed varint fields: name -> exclusive upper bound of the values.
_VARINTS = {"action": sim.N_ACTIONS, "expert_action": sim.N_ACTIONS, "step": 2**32}
_WIRE_DTYPES = {"r_double": "<f8", "r_float": "<f4", "r_bool": "u1"}


def _fixed_width(f: _Field) -> tuple[str, Any]:
    spec = next(x for x in records.fields_for(f.action_kind or "discrete") if x.name == f.record)
    return _WIRE_DTYPES[f.kind], lambda t, n: (spec.rows(t), *spec.step_shape(n))


#: Fixed-width array fields: name -> (little-endian dtype, shape given T and N), from the field table.
_ARRAYS: dict[str, tuple[str, Any]] = {
    f.name: _fixed_width(f) for f in (*_EPISODE_FIELDS, *_WORLD_FIELDS) if f.kind in _WIRE_DTYPES
}
#: Protobuf field name -> records field name, for every stored array.
_RECORD_OF = {f.name: f.record for f in (*_EPISODE_FIELDS, *_WORLD_FIELDS) if f.record is not None}


class _BadMessage(ValueError):
    """A message whose content is wrong; ``index`` is its position among the messages checked together."""

    def __init__(self, index: int, text: str) -> None:
        super().__init__(text)
        self.index = index


def _parse(kind: str, data: bytes) -> Any:
    from google.protobuf.message import DecodeError

    try:
        return _shadow_classes()[kind].FromString(data)
    except DecodeError as exc:
        raise ValueError(f"not a valid {kind} message ({exc})") from None


def _check_sizes(msg: Any, names: Iterable[str], t: int, n: int, empty: Iterable[str] = ()) -> None:
    """Byte sizes of the array fields of a parsed message; values are checked later, vectorised.

    The fields in ``empty`` (the other kind of action) must hold nothing.
    """
    for name in empty:
        if len(getattr(msg, name)):
            raise ValueError(f"field {name} is filled, but the dataset's actions are of the other kind")
    for name in names:
        buf = getattr(msg, name)
        if name in _VARINTS:
            if len(buf) != t:  # multi-byte varints: count them
                count = len(_decode_varints(buf))
                if count != t:
                    raise ValueError(f"field {name} has {count} values, expected {t}")
            continue
        dtype, shape = _ARRAYS[name]
        size = math.prod(shape(t, n)) * np.dtype(dtype).itemsize
        if len(buf) != size:
            raise ValueError(f"field {name} has {len(buf)} bytes, expected {size} for shape {shape(t, n)}")


def _episode_arrays(action_kind: str, version: int = SCHEMA_VERSION) -> tuple[str, ...]:
    """The Episode message's array fields that a dataset of ``action_kind`` and schema ``version`` fills."""
    return tuple(
        f.name
        for f in _EPISODE_FIELDS
        if f.record and f.action_kind in (None, action_kind) and f.since <= version
    )


def _missing_records(info: ShardInfo, rows: int) -> dict[str, np.ndarray]:
    """The record fields a shard of an older schema version lacks, as columns of ``rows`` rows.

    ``radii`` are the config's (worlds had no others before version 3), a*_c is NaN.
    """
    out = {}
    for f in _EPISODE_FIELDS:
        if f.record and f.since > info.schema_version and f.action_kind is None:
            spec = records.FIELDS_BY_NAME[f.record]
            out[f.record] = np.full((rows, *spec.step_shape(0)), np.nan, dtype=spec.dtype)
    if "radii" in out:
        env = json.loads(info.metadata.get("config") or "{}").get("env", {})
        out["radii"][:] = (env.get("inner_radius", np.nan), env.get("outer_radius", np.nan))
    return out


def _unfilled_arrays(action_kind: str) -> tuple[str, ...]:
    """The Episode message's array fields of the other kind of action: empty."""
    return tuple(f.name for f in _EPISODE_FIELDS if f.action_kind not in (None, action_kind))


_WORLD_ARRAYS = tuple(f.name for f in _WORLD_FIELDS if f.record)
_FLAGS = tuple(f.name for f in _EPISODE_FIELDS if f.kind == "r_bool")
#: Bounds of a stored continuous velocity (the env clips to them).
_VELOCITY_BOUND = 1.0


def _check_values(name: str, values: np.ndarray, ends: np.ndarray) -> None:
    """Range checks on a gathered column; ``ends`` (cumulative row counts) locates the bad message."""
    if name in _VARINTS:
        bad, what = values >= _VARINTS[name], f"a value out of range [0, {_VARINTS[name]})"
    elif name in _FLAGS:
        bad, what = values > 1, "a value that is not 0 or 1"
    else:  # floats
        bad, what = ~np.isfinite(values), "a value that is not finite"
        if name == "action_velocity" and not bad.any():
            bad, what = (
                np.abs(values) > _VELOCITY_BOUND,
                f"a value outside [-{_VELOCITY_BOUND}, {_VELOCITY_BOUND}]",
            )
        bad = bad.any(axis=tuple(range(1, bad.ndim))) if bad.ndim > 1 else bad
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise _BadMessage(int(np.searchsorted(ends, row, side="right")), f"field {name} has {what}")


def _gather(msgs: Sequence[Any], names: Iterable[str], lengths: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Concatenate fields of many size-checked messages along their first axis (one numpy call each)."""
    out: dict[str, np.ndarray] = {}
    ends = np.cumsum(lengths)
    for name in names:
        joined = bytearray().join([getattr(m, name) for m in msgs])  # writable, unlike bytes
        if name in _VARINTS:
            values = _decode_varints(joined)
            _check_values(name, values, ends)
            out[name] = values.astype(np.int64)
            continue
        dtype, shape = _ARRAYS[name]
        extra = shape(1, n)[0] - 1  # 1 for the (T+1)-row fields
        arr = np.frombuffer(joined, dtype=dtype).reshape(-1, *shape(1, n)[1:])
        _check_values(name, arr, ends + extra * np.arange(1, len(lengths) + 1))
        out[name] = arr.view(np.bool_) if dtype == "u1" else arr
    if "step" in out:
        step = out["step"]
        expected = np.arange(len(step)) - np.repeat(ends - lengths, lengths)
        bad = step != expected
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise _BadMessage(
                int(np.searchsorted(ends, row, side="right")), "field step does not count 0..T-1"
            )
    return out


def _episode(ep: Any, world: Any, path: Path | None, info: ShardInfo) -> Episode:
    t, n = ep.num_steps, world.num_members
    c = _gather([ep], _episode_arrays(info.action_kind, info.schema_version), np.array([t]), n)
    c.update(_gather([world], _WORLD_ARRAYS, np.array([t]), n))
    return Episode(
        episode=ep.episode,
        seed=ep.seed,
        **{_RECORD_OF[name]: values for name, values in c.items()},
        **_missing_records(info, t),
        episode_return=ep.episode_return,
        path=path,
    )


# -- writing ---------------------------------------------------------------------


def shard_name(index: int) -> str:
    """File name of shard ``index``: ``shard-00000.mcap``."""
    return f"{SHARD_PREFIX}{index:05d}{SHARD_SUFFIX}"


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


def write_shard(path: str | Path, rollouts: Sequence[tuple[int, Rollout]], metadata: dict[str, Any]) -> Path:
    """Write the episodes of ``rollouts`` (``(first_episode, rollout)`` pairs, contiguous) as one shard.

    The file is written to ``<path>.tmp``, flushed to disk and renamed to ``path``
    only when complete; on any error (Ctrl-C included) the temporary file is removed.
    ``metadata`` holds the dataset-level keys (and ``shard_index``); the shard's
    counts and return statistics are computed here. Same input, same bytes.
    A rollout of ``env.observe_radii`` (13 obs values) is stored with its 11: the radii
    have their own field (:func:`flock.records.without_observed_radii`).
    """
    from mcap.writer import CompressionType, Writer

    path = Path(path)
    if not rollouts:
        raise ValueError("write_shard: no episodes")
    rollouts = [(first, records.without_observed_radii(r)) for first, r in rollouts]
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
    meta = {
        "schema_version": SCHEMA_VERSION,
        "topics": [TOPIC, WORLD_TOPIC],
        "log_time": LOG_TIME_DOC,
        **metadata,
        "action_kind": kinds[0],
        "first_episode": rollouts[0][0],
        "num_episodes": expected - rollouts[0][0],
        "num_steps": sum(r.num_steps * r.num_worlds for _, r in rollouts),
        **return_stats(np.concatenate([r.returns for _, r in rollouts])),
    }
    record = {k: meta_str(v) for k, v in sorted(meta.items())}
    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        with open(tmp, "wb") as f:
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
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    # The folder is not fsynced: a rename lost to a power cut only means --resume writes that shard again.
    return path


def _per_world(x: np.ndarray) -> np.ndarray:
    return np.swapaxes(x, 0, 1)


def _episode_messages(first: int, r: Rollout) -> list[bytes]:
    t, e = r.num_steps, r.num_worlds
    terminated, truncated = records.truncation_flags(t)
    stored = {  # the same in every episode (episodes end by truncation only, docs/spec.md, section 2)
        "terminated": terminated.astype(np.uint8).tobytes(),
        "truncated": truncated.astype(np.uint8).tobytes(),
        "step": _encode_varints(np.arange(t)),
    }
    kind = r.action_kind
    values: dict[str, Any] = {
        "episode": np.arange(first, first + e),
        "seed": r.seeds,
        "num_steps": t,
        "obs_dim": r.obs.shape[-1],
        "episode_return": r.returns,
    }
    for f in _EPISODE_FIELDS:
        if f.record is None:
            continue
        if f.action_kind not in (None, kind):
            values[f.name] = None  # the other kind of action: not written
        else:
            values[f.name] = stored[f.name] if f.name in stored else _per_world(getattr(r, f.record))
    return _encode_batch(_EPISODE_FIELDS, values, e)


def _world_messages(first: int, r: Rollout) -> list[bytes]:
    e = r.num_worlds
    return _encode_batch(
        _WORLD_FIELDS,
        {
            "episode": np.arange(first, first + e),
            "seed": r.seeds,
            "num_steps": r.num_steps,
            "num_members": r.positions.shape[2],
            "positions": _per_world(r.positions),
            "velocities": _per_world(r.velocities),
        },
        e,
    )


def _add_messages(writer: Any, channel: int, first: int, r: Rollout, messages: list[bytes]) -> None:
    t = r.num_steps
    for k, data in enumerate(messages):
        i = first + k
        log_time = i * t * NS_PER_STEP
        writer.add_message(
            channel, log_time=log_time, data=data, publish_time=log_time, sequence=i & 0xFFFFFFFF
        )


# -- reading ---------------------------------------------------------------------


@dataclass
class ShardInfo:
    """A shard whose summary and metadata are valid."""

    path: Path
    metadata: dict[str, str]

    @property
    def first_episode(self) -> int:
        return int(self.metadata["first_episode"])

    @property
    def num_episodes(self) -> int:
        return int(self.metadata["num_episodes"])

    @property
    def shard_index(self) -> int:
        return int(self.metadata["shard_index"])

    @property
    def dataset_id(self) -> str:
        return self.metadata["dataset_id"]

    @property
    def schema_version(self) -> int:
        return int(self.metadata["schema_version"])

    @property
    def action_kind(self) -> str:
        """``"discrete"`` or ``"continuous"`` (version 1 datasets are discrete)."""
        return self.metadata.get("action_kind", "discrete")

    @property
    def dataset_key(self) -> str:
        """Identifies the dataset: all of its dataset-level metadata."""
        return json.dumps(
            {k: self.metadata.get(k, "") for k in (*DATASET_KEYS, *DERIVED_KEYS)}, sort_keys=True
        )


def recover_count(path: str | Path) -> tuple[int, int, int | None]:
    """Readable ``(episode messages, world messages, expected episodes or None)`` of a damaged file.

    Reads the file record by record with the stream reader (as far as it goes).
    """
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    counts = {TOPIC: 0, WORLD_TOPIC: 0}
    topics: dict[int, str] = {}
    expected: int | None = None
    try:
        with open(path, "rb") as f:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = topics.get(record.channel_id)
                    if topic in counts:
                        _parse("Episode" if topic == TOPIC else "World", record.data)
                        counts[topic] += 1
                elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                    with contextlib.suppress(KeyError, ValueError):
                        expected = int(record.metadata["num_episodes"])
    except Exception:  # noqa: BLE001 - everything past the damage is unreadable; count what came before
        pass
    return counts[TOPIC], counts[WORLD_TOPIC], expected


def _damaged(path: Path, what: str) -> FlockError:
    episodes, worlds, expected = recover_count(path)
    of = f" of {expected}" if expected is not None else ""
    return FlockError(
        f"{path}: damaged ({what}): {episodes}{of} episodes readable ({worlds} with world states)"
    )


def _open_shard(path: Path) -> tuple[Any, Any, ShardInfo]:
    """Open and check a shard's header, summary, schemas and metadata (no message data yet)."""
    from mcap.exceptions import InvalidMagic
    from mcap.reader import SeekingReader

    try:
        f = open(path, "rb")  # noqa: SIM115 - returned to the caller, which closes it
    except OSError as exc:
        raise FlockError(f"{path}: cannot open ({exc.strerror})") from None
    try:
        try:
            reader = SeekingReader(f, validate_crcs=True)
        except InvalidMagic:
            raise FlockError(f"{path}: not an MCAP file") from None
        except Exception:  # noqa: BLE001 - shorter than the magic
            raise FlockError(f"{path}: not an MCAP file (too short)") from None
        try:
            summary = reader.get_summary()
            metas = [m for m in reader.iter_metadata() if m.name == METADATA_NAME] if summary else []
        except Exception:  # noqa: BLE001 - a cut or corrupt end of file
            raise _damaged(path, "truncated or corrupt: no valid summary at the end") from None
        if summary is None:
            raise _damaged(path, "no summary section: the file was never finished")
        if not metas:
            raise FlockError(f"{path}: not a flock dataset (no '{METADATA_NAME}' metadata record)")
        meta = dict(metas[0].metadata)
        version = meta.get("schema_version")
        if version not in [str(v) for v in READ_VERSIONS]:
            raise FlockError(
                f"{path}: dataset schema version {version}; this flock reads versions "
                f"{', '.join(map(str, READ_VERSIONS))}"
                + (
                    " (a newer flock wrote it: upgrade flock)"
                    if version and version.isdigit() and int(version) > SCHEMA_VERSION
                    else ""
                )
            )
        required = (*DATASET_KEYS, *SHARD_KEYS, *(DERIVED_KEYS if version != "1" else ()))
        missing = [k for k in required if k not in meta]
        if missing:
            raise FlockError(f"{path}: metadata lacks {', '.join(missing)}")
        bad = [k for k in _INT_KEYS if not meta[k].isdigit()]
        if bad:
            raise FlockError(f"{path}: metadata {bad[0]} is {meta[bad[0]]!r}, not a count")
        if meta.get("action_kind", "discrete") not in records.ACTION_KINDS:
            raise FlockError(
                f"{path}: metadata action_kind is {meta['action_kind']!r}, not one of {', '.join(records.ACTION_KINDS)}"
            )
        info = ShardInfo(path, meta)
        stats = summary.statistics
        package = f"flock.v{version}"
        for topic, schema_name in ((TOPIC, f"{package}.Episode"), (WORLD_TOPIC, f"{package}.World")):
            channels = [c for c in summary.channels.values() if c.topic == topic]
            if len(channels) != 1:
                raise FlockError(f"{path}: expected one '{topic}' channel, found {len(channels)}")
            schema = summary.schemas.get(channels[0].schema_id)
            if schema is None or schema.name != schema_name or schema.encoding != "protobuf":
                name = schema.name if schema is not None else None
                raise FlockError(f"{path}: '{topic}' uses schema {name!r}; this flock reads {schema_name!r}")
            count = stats.channel_message_counts.get(channels[0].id, 0) if stats else None
            if count is not None and count != info.num_episodes:
                raise _damaged(
                    path, f"'{topic}' has {count} messages, metadata says {info.num_episodes} episodes"
                )
        return f, reader, info
    except BaseException:
        f.close()
        raise


def read_shard_info(path: str | Path) -> ShardInfo:
    """Check a shard's summary and metadata without reading its messages."""
    f, _, info = _open_shard(Path(path))
    f.close()
    return info


def _damaged_at(info: ShardInfo, count: int, what: str) -> FlockError:
    return FlockError(f"{info.path}: damaged ({what}): {count} of {info.num_episodes} episodes readable")


def _iter_parsed(info: ShardInfo, reader: Any, topic: str) -> Iterator[tuple[Any, int]]:
    """Parsed, size-checked messages of one topic in order: ``(message, T)``."""
    kind = "Episode" if topic == TOPIC else "World"
    names = _episode_arrays(info.action_kind, info.schema_version) if topic == TOPIC else _WORLD_ARRAYS
    empty = _unfilled_arrays(info.action_kind) if topic == TOPIC else ()
    expected = info.first_episode
    members = int(info.metadata["num_members"])
    count = 0
    it = reader.iter_messages(topics=[topic], log_time_order=False)
    while True:
        try:
            item = next(it, None)
        except Exception as exc:  # noqa: BLE001 - corrupt chunk: CRC, decompression or record error
            raise _damaged_at(info, count, f"corrupt {topic} chunk: {type(exc).__name__}") from None
        if item is None:
            break
        try:
            msg = _parse(kind, item[2].data)
            if kind == "World" and msg.num_members != members:
                raise ValueError(f"{msg.num_members} members, metadata says {members}")
            if kind == "Episode" and msg.obs_dim != sim.OBS_DIM:
                raise ValueError(f"obs_dim {msg.obs_dim}, expected {sim.OBS_DIM}")
            if msg.episode != expected:
                raise ValueError(f"episode {msg.episode} where {expected} was expected")
            _check_sizes(msg, names, msg.num_steps, members, empty)
        except ValueError as exc:
            raise _damaged_at(info, count, f"{topic} message {count}: {exc}") from None
        expected += 1
        count += 1
        yield msg, msg.num_steps
    if count != info.num_episodes:
        raise _damaged_at(info, count, f"{topic}: messages missing")


def _open_reader(info: ShardInfo) -> tuple[Any, Any]:
    f, reader, _ = _open_shard(info.path)
    return f, reader


def _verify_unread(info: ShardInfo, reader: Any, stream: Any, topic: str = WORLD_TOPIC) -> None:
    """Check the CRC and compression of every chunk of ``topic`` without parsing its messages.

    For readers that skip ``topic`` (the world states): a file whose skipped chunks are
    damaged is refused as :func:`check` refuses it, with the same message. Costs a
    read and a zstd decompression of those chunks (no protobuf parsing).
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    from mcap.stream_reader import get_chunk_data_stream

    summary = reader.get_summary()
    channels = {cid for cid, c in summary.channels.items() if c.topic == topic}
    try:
        for index in summary.chunk_indexes:
            # a chunk without message indexes may hold anything: verify it too
            if index.message_index_offsets and not channels & index.message_index_offsets.keys():
                continue
            stream.seek(index.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(stream))
            get_chunk_data_stream(chunk, validate_crc=True)
    except Exception as exc:  # noqa: BLE001 - corrupt chunk: CRC, decompression or record error
        what = f"corrupt {topic} chunk: {type(exc).__name__}"
    else:
        return
    # Damaged: read the file as check() does, for its exact verdict (and readable count).
    for _ in iter_shard(info.path, world=True):
        pass
    raise _damaged_at(info, 0, what)  # pragma: no cover - the full read found it too


def iter_shard(path: str | Path, world: bool = True) -> Iterator[Episode]:
    """Every episode of one shard, in order, validating CRCs, sizes, values and episode indices.

    Raises :class:`FlockError` (naming the file and how many episodes are readable)
    as soon as anything is wrong; episodes yielded before the error are valid.
    With ``world=False`` the world messages are not parsed (positions/velocities empty), but
    their chunks' CRCs and compression are verified first.
    """
    path = Path(path)
    f1, r1, info = _open_shard(path)
    with contextlib.ExitStack() as stack:
        stack.callback(f1.close)
        if not world:
            _verify_unread(info, r1, f1)
        episodes = _iter_parsed(info, r1, TOPIC)
        if world:
            f2, r2 = _open_reader(info)
            stack.callback(f2.close)
            worlds: Iterator[tuple[Any, int]] = _iter_parsed(info, r2, WORLD_TOPIC)
        count = 0
        for ep, t in episodes:
            if world:
                w, tw = next(worlds, (None, 0))
                if w is None or tw != t or w.seed != ep.seed:
                    raise _damaged_at(
                        info, count, f"episode {ep.episode}: world message missing or not its own"
                    )
            else:
                w = _EmptyWorld(int(info.metadata["num_members"]))
            try:
                yield _episode(ep, w, path, info)
            except _BadMessage as exc:
                raise _damaged_at(info, count, f"episode {ep.episode}: {exc}") from None
            count += 1
        if world:
            next(worlds, None)  # drains it: checks the count


class _EmptyWorld:
    """Stands in for a world message that was not read."""

    def __init__(self, n: int) -> None:
        self.num_members = n
        self.positions = self.velocities = b""


def _shard_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob(f"*{SHARD_SUFFIX}") if p.is_file())


def resolve_paths(paths: str | Path | Iterable[str | Path]) -> list[tuple[Path, Path | None]]:
    """``(file, folder it came from or None)`` for files and folders (a folder = its *.mcap, sorted)."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    given = [Path(p) for p in paths]
    if not given:
        raise FlockError("no dataset path given")
    out: list[tuple[Path, Path | None]] = []
    for p in given:
        if p.is_dir():
            files = _shard_files(p)
            if not files:
                raise FlockError(f"{p}: no *{SHARD_SUFFIX} shards in this folder")
            out += [(f, p) for f in files]
        elif p.is_file():
            out.append((p, None))
        elif p.exists():
            raise FlockError(f"{p}: not a file or folder")
        else:
            raise FlockError(f"{p}: no such file or folder")
    seen: dict[Path, Path] = {}
    for f, _ in out:
        key = f.resolve()
        if key in seen:
            raise FlockError(f"{f}: given twice (also as {seen[key]})")
        seen[key] = f
    return out


def _check_complete(infos: Sequence[tuple[ShardInfo, Path | None]]) -> None:
    """No episode may appear twice; a folder must hold every shard of its datasets."""
    groups: dict[str, list[ShardInfo]] = {}
    for info, _ in infos:
        groups.setdefault(info.dataset_key, []).append(info)
    for members in groups.values():
        spans = sorted(members, key=lambda i: i.first_episode)
        for a, b in zip(spans, spans[1:]):
            if b.first_episode < a.first_episode + a.num_episodes:
                raise FlockError(f"{b.path}: holds episodes that {a.path} holds too (the same dataset twice)")
    for folder in dict.fromkeys(f for _, f in infos if f is not None):
        in_folder = [i for i, f in infos if f == folder]
        for key in dict.fromkeys(i.dataset_key for i in in_folder):
            shards = [i for i in in_folder if i.dataset_key == key]
            meta = shards[0].metadata
            total, size = int(meta["episodes_total"]), int(meta["shard_episodes"])
            have = {i.shard_index for i in shards}
            # a shard that exists but is damaged is reported as such by check(), not as missing
            missing = [
                k
                for k in range(int(meta["num_shards"]))
                if k not in have and not (folder / shard_name(k)).exists()
            ]
            if missing:
                k = missing[0]
                lo, hi = k * size, min((k + 1) * size, total) - 1
                more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
                raise FlockError(
                    f"{folder}: incomplete dataset {meta['dataset_id']}: {shard_name(k)} (episodes {lo}-{hi})"
                    f"{more} missing of {meta['num_shards']} shards; run flock generate --resume"
                )


def scan(paths: str | Path | Iterable[str | Path]) -> list[ShardInfo]:
    """Check every shard's summary and metadata, and that folders hold complete datasets."""
    infos = [(read_shard_info(f), folder) for f, folder in resolve_paths(paths)]
    _check_complete(infos)
    return [i for i, _ in infos]


def iter_episodes(paths: str | Path | Iterable[str | Path], world: bool = True) -> Iterator[Episode]:
    """Every episode of the given files/folders, in order; raises FlockError on any damage.

    Each :class:`Episode` carries its seed and (unless ``world=False``) positions and
    velocities ``(T+1, N, 2)``.
    """
    for info in scan(paths):
        yield from iter_shard(info.path, world=world)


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
        **{_RECORD_OF[name]: values for name, values in cols.items()},
        **_missing_records(info, int(lens.sum())),
    )
    return tr, lens


def load(
    paths: str | Path | Iterable[str | Path], val_fraction: float = 0.0, seed: int = 0
) -> Transitions | tuple[Transitions, Transitions]:
    """All transitions of the given files/folders; with ``val_fraction > 0``, a ``(train, val)`` pair.

    The split is by episode: a seeded random ``val_fraction`` of the episodes (at
    least one) goes to validation; both parts keep the stored order. Raises
    :class:`FlockError` on any damaged or incomplete input; never drops data.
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
    n = len(lengths)
    n_val = max(1, round(val_fraction * n))
    if n_val >= n:
        raise FlockError(f"val_fraction {val_fraction} of {n} episodes leaves no training episode")
    is_val = np.zeros(n, bool)
    is_val[np.random.default_rng(seed).permutation(n)[:n_val]] = True
    rows = np.repeat(is_val, lengths)
    return tr.select(~rows), tr.select(rows)


def load_rollout(paths: str | Path | Iterable[str | Path], episodes: Sequence[int] | None = None) -> Rollout:
    """Stored episodes as a :class:`~flock.records.Rollout`, one world per episode, in the order asked.

    ``episodes`` are episode indices (all episodes when None); they must all be
    present, and be of the same length, population and action kind.
    """
    if episodes is None:
        chosen = list(iter_episodes(paths))
    else:
        wanted = [int(e) for e in episodes]
        if not wanted:
            raise ValueError("episodes: ask for at least one episode")
        want = set(wanted)
        found: dict[int, Episode] = {}
        for info in scan(paths):
            span = range(info.first_episode, info.first_episode + info.num_episodes)
            if not any(e in span for e in want):
                continue
            for ep in iter_shard(info.path):
                if ep.episode in want:
                    if ep.episode in found:
                        raise FlockError(
                            f"episode {ep.episode} is in more than one dataset ({found[ep.episode].path}, {ep.path})"
                        )
                    found[ep.episode] = ep
        absent = [e for e in wanted if e not in found]
        if absent:
            raise FlockError(f"episode {absent[0]} is not in the given dataset")
        chosen = [found[e] for e in wanted]
    try:
        return records.episodes_to_rollout(chosen)
    except ValueError as exc:
        raise FlockError(str(exc)) from None


# -- check, info, export -----------------------------------------------------------


@dataclass
class CheckResult:
    """The verdict on one file, or on a folder as a whole."""

    path: Path
    ok: bool
    message: str
    episodes: int = 0


def check(paths: str | Path | Iterable[str | Path]) -> list[CheckResult]:
    """Verify every file completely (summary, metadata, CRCs, every message) and each folder's completeness.

    Missing paths and empty folders raise :class:`FlockError`; damaged files are
    reported in the results, one per file, plus folder-level problems.
    """
    results: list[CheckResult] = []
    good: list[tuple[ShardInfo, Path | None]] = []
    resolved = resolve_paths(paths)
    for f, folder in resolved:
        try:
            info = read_shard_info(f)
            n = sum(1 for _ in iter_shard(f))
            steps = info.metadata["num_steps"]
            results.append(CheckResult(f, True, f"{n} episodes, {steps} steps, {info.dataset_id}", n))
            good.append((info, folder))
        except FlockError as exc:
            results.append(CheckResult(f, False, str(exc).removeprefix(f"{f}: ")))
    for folder in dict.fromkeys(folder for _, folder in resolved if folder is not None):
        for tmp in sorted(folder.glob(f"*{SHARD_SUFFIX}{TMP_SUFFIX}")):
            results.append(
                CheckResult(
                    tmp, False, "unfinished shard left by an interrupted run (flock generate --resume)"
                )
            )
    try:
        _check_complete(good)
    except FlockError as exc:
        where, _, what = str(exc).partition(": ")
        results.append(CheckResult(Path(where), False, what))
    return results


def summarize(paths: str | Path | Iterable[str | Path]) -> dict[str, Any]:
    """Summary of a dataset (with pandas): counts, return statistics, actions, agreement with a*, metadata.

    ``action_kind`` says which actions the dataset holds. Discrete: ``action_histogram``
    (steps per action index) and ``expert_agreement``, the fraction of steps whose
    action is a*. Continuous: ``action_histogram`` is empty, ``action_velocity_mean``
    and ``action_velocity_std`` (population) give the velocity taken, per coordinate, and
    ``expert_agreement`` is the fraction of steps whose velocity is nearest to a*'s
    (:func:`flock.records.nearest_discrete`). ``expert_action_histogram`` counts a* in both.
    """
    import pandas as pd

    infos = scan(paths)
    kind = _one_kind(infos)
    frames = []
    velocities = []
    for info in infos:
        tr, lengths = _shard_transitions(info)
        if kind == "continuous":
            velocities.append(tr.actions)
        frames.append(
            pd.DataFrame(
                {
                    "dataset_id": info.dataset_id,
                    "episode": tr.episode,
                    "reward": tr.rewards,
                    "eps_f": tr.eps_f,
                    "eps_g": tr.eps_g,
                    "action": tr.actions if kind == "discrete" else records.nearest_discrete(tr.actions),
                    "expert_action": tr.expert_actions,
                    "file": info.path.name,
                }
            )
        )
    df = pd.concat(frames, ignore_index=True)
    per_episode = df.groupby(["file", "episode"], sort=False)["reward"].sum()
    ehist = df["expert_action"].value_counts().reindex(range(sim.N_ACTIONS), fill_value=0)
    actions: dict[str, Any] = {"action_kind": kind}
    if kind == "discrete":
        hist = df["action"].value_counts().reindex(range(sim.N_ACTIONS), fill_value=0)
        actions["action_histogram"] = [int(x) for x in hist.to_numpy()]
    else:
        v = np.concatenate(velocities).astype(np.float64)
        actions["action_histogram"] = []
        actions["action_velocity_mean"] = [float(x) for x in v.mean(0)]
        actions["action_velocity_std"] = [float(x) for x in v.std(0)]
    datasets = []
    for key in dict.fromkeys(i.dataset_key for i in infos):
        info = next(i for i in infos if i.dataset_key == key)
        meta = info.metadata
        entry: dict[str, Any] = {k: meta[k] for k in DATASET_KEYS if k != "config"}
        entry["action_kind"] = info.action_kind
        entry["config"] = json.loads(meta["config"])
        entry["files"] = sum(1 for i in infos if i.dataset_key == key)
        datasets.append(entry)
    return {
        "files": len(infos),
        "episodes": int(len(per_episode)),
        "steps": int(len(df)),
        "return_mean": float(per_episode.mean()),
        "return_std": float(per_episode.std(ddof=0)),
        "return_min": float(per_episode.min()),
        "return_max": float(per_episode.max()),
        "reward_per_step": float(df["reward"].mean()),
        "eps_f_per_step": float(df["eps_f"].mean()),
        "eps_g_per_step": float(df["eps_g"].mean()),
        "expert_agreement": float((df["action"] == df["expert_action"]).mean()),
        **actions,
        "expert_action_histogram": [int(x) for x in ehist.to_numpy()],
        "datasets": datasets,
    }


EXPORT_FORMATS = ("parquet", "csv")


#: Columns of :func:`to_dataframe` before the field table's: where each row comes from.
INDEX_COLUMNS = ("dataset_id", "episode", "step", "seed")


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
    """One row per transition, the columns of :func:`dataframe_columns`: dataset_id, episode, step, seed,
    obs_*, action (or action_vx, action_vy), expert_action, ..., next_obs_*.

    With ``world=True`` also ``x_i``, ``y_i``, ``vx_i``, ``vy_i`` of every member i before the step.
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
