"""The versioned dataset schema: names, metadata keys, the field table of both messages, shard files.

Everything here describes the format (see :mod:`flock.data.dataset`); nothing reads
or writes a file. The Episode and World messages are declared field by field in
:data:`_EPISODE_FIELDS` and :data:`_WORLD_FIELDS`, each field's documentation taken
from :data:`flock.records.FIELDS`; :func:`schema_data` builds the protobuf
``FileDescriptorSet`` that every shard stores. :class:`ShardInfo` reads a shard's
metadata record.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flock import records
from flock.world import sim

SCHEMA_VERSION = 4
#: Schema versions this flock reads: 1 (discrete actions only), 2 (no a*_c), 3 (one learner) and 4.
READ_VERSIONS = (1, 2, 3, 4)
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
#: Dataset-level metadata keys that :func:`write_shard` takes from the episodes.
DERIVED_KEYS = ("action_kind", "num_learners")
#: The first schema version that stores each of :data:`DERIVED_KEYS` (older ones: discrete, one learner).
_DERIVED_SINCE = {"action_kind": 2, "num_learners": 4}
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
    "num_learners",
)


def required_keys(version: int) -> tuple[str, ...]:
    """The metadata keys a shard of schema ``version`` must hold."""
    derived = tuple(k for k in DERIVED_KEYS if _DERIVED_SINCE[k] <= version)
    return (*DATASET_KEYS, *SHARD_KEYS, *derived)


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


#: The Episode message of schema version 4. Version 3 is the same without ``learner`` (one learner),
#: version 2 also without ``expert_velocity`` and ``radii``, version 1 also without ``action_velocity``
#: (and ``action`` always filled): an older message parses as a version-4 one. ``learner`` comes right
#: after ``seed``: the encoder writes the fields that differ from message to message first.
_EPISODE_FIELDS = (
    _Field(1, "episode", "uint64", "Index of the episode in its dataset, 0-based over all shards."),
    _Field(
        2, "seed", "uint64", "Env seed: FlockEnv().reset(seed=seed) gives obs[0] and the world at step 0."
    ),
    _Field(
        19,
        "learner",
        "uint32",
        "The learner (member index, 0..num_learners-1) whose view this message holds; left out (0) "
        "in a dataset of one learner.",
        since=4,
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
    _Field(
        4,
        "num_members",
        "uint32",
        "N, members in the world; members 0..num_learners-1 are the learners (member 0 with one learner).",
    ),
    _stored(5, "positions", "r_double", "positions"),
    _stored(6, "velocities", "r_double", "velocities"),
)
_MESSAGES = {"Episode": _EPISODE_FIELDS, "World": _WORLD_FIELDS}
_MESSAGE_DOCS = {
    "Episode": (
        "One episode of a flock dataset: what learning reads. T = num_steps. Arrays are flattened "
        "row-major. Units: world units (the world is [0, size]^2) and steps. The dataset metadata "
        "key action_kind says which of action (discrete) and action_velocity (continuous) is filled. "
        "A dataset of k learners (metadata key num_learners) holds k messages per episode, one after "
        "the other, learner 0..k-1, with the same episode and seed. "
    ),
    "World": (
        "The world of one episode (all members, every step), to replay and draw it; one per episode "
        "whatever the number of learners. N = num_members. "
    ),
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


def _episode_arrays(action_kind: str, version: int = SCHEMA_VERSION) -> tuple[str, ...]:
    """The Episode message's array fields that a dataset of ``action_kind`` and schema ``version`` fills."""
    return tuple(
        f.name
        for f in _EPISODE_FIELDS
        if f.record and f.action_kind in (None, action_kind) and f.since <= version
    )


def _unfilled_arrays(action_kind: str) -> tuple[str, ...]:
    """The Episode message's array fields of the other kind of action: empty."""
    return tuple(f.name for f in _EPISODE_FIELDS if f.action_kind not in (None, action_kind))


_WORLD_ARRAYS = tuple(f.name for f in _WORLD_FIELDS if f.record)
_FLAGS = tuple(f.name for f in _EPISODE_FIELDS if f.kind == "r_bool")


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


def shard_name(index: int) -> str:
    """File name of shard ``index``: ``shard-00000.mcap``."""
    return f"{SHARD_PREFIX}{index:05d}{SHARD_SUFFIX}"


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
    def learners(self) -> int:
        """k, the learners of each episode: members 0..k-1 (datasets before version 4 have one)."""
        return int(self.metadata.get("num_learners", 1))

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
