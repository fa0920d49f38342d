"""The wire codec: episodes to protobuf messages and back, vectorised over a batch with numpy.

Writing builds the messages of many episodes column by column (:func:`_encode_batch`);
reading parses each message with every packed array as one buffer
(:func:`_shadow_classes`), checks its sizes, then gathers and range-checks whole
columns at once (:func:`_gather`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flock import records
from flock.data.schema import (
    _ARRAYS,
    _EPISODE_FIELDS,
    _FLAGS,
    _MESSAGES,
    _RECORD_OF,
    _VARINTS,
    _WORLD_ARRAYS,
    _WORLD_FIELDS,
    ShardInfo,
    _episode_arrays,
    _Field,
    _missing_records,
    schema_data,
)
from flock.records import Episode, LearnersRollout, Rollout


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
    the varint scalars ``episode``, ``seed`` and ``learner``, or an array (E, ...) whose row k is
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
        learner=ep.learner,
    )


def _per_world(x: np.ndarray) -> np.ndarray:
    return np.swapaxes(x, 0, 1)


def _per_message(r: Rollout | LearnersRollout, name: str) -> np.ndarray:
    """Field ``name`` of ``r`` with one row per Episode message: world e's learner i in row ``e * k + i``."""
    x = getattr(r, name)
    if not isinstance(r, LearnersRollout):
        return _per_world(x)
    if name in records.WORLD_WIDE:  # the same for each learner of a world
        return np.repeat(_per_world(x), r.learners, axis=0)
    return np.moveaxis(x, 0, 2).reshape(r.num_worlds * r.learners, *x.shape[:1], *x.shape[3:])


def learners_of(r: Rollout | LearnersRollout) -> int:
    """k, the learners of each world of ``r`` (1 for a :class:`Rollout`)."""
    return r.learners if isinstance(r, LearnersRollout) else 1


def _episode_messages(first: int, r: Rollout | LearnersRollout) -> list[bytes]:
    """The Episode messages of ``r``'s worlds ``first, first + 1, ...``: k per world, learner 0 first."""
    t, e, k = r.num_steps, r.num_worlds, learners_of(r)
    terminated, truncated = records.truncation_flags(t)
    stored = {  # the same in every episode (episodes end by truncation only, docs/spec.md, section 2)
        "terminated": terminated.astype(np.uint8).tobytes(),
        "truncated": truncated.astype(np.uint8).tobytes(),
        "step": _encode_varints(np.arange(t)),
    }
    kind = r.action_kind
    values: dict[str, Any] = {
        "episode": np.repeat(np.arange(first, first + e), k),
        "seed": np.repeat(r.seeds, k),
        "learner": np.tile(np.arange(k), e) if k > 1 else None,  # one learner: left out, as in version 3
        "num_steps": t,
        "obs_dim": r.obs.shape[-1],
        "episode_return": r.returns.reshape(-1),
    }
    for f in _EPISODE_FIELDS:
        if f.record is None:
            continue
        if f.action_kind not in (None, kind):
            values[f.name] = None  # the other kind of action: not written
        else:
            values[f.name] = stored[f.name] if f.name in stored else _per_message(r, f.record)
    return _encode_batch(_EPISODE_FIELDS, values, e * k)


def _world_messages(first: int, r: Rollout | LearnersRollout) -> list[bytes]:
    """The World messages of ``r``'s worlds: one per world, however many learners it has."""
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
