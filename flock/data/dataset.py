"""flock datasets: the MCAP format, its writer, reader, checker and loader, in one namespace.

A dataset is a folder of MCAP shards ``shard-00000.mcap``, ``shard-00001.mcap``,
... Shard k holds episodes ``[k*K, (k+1)*K)`` of the dataset (K =
``generate.shard_episodes``; the last shard may hold fewer).

**Messages.** Two protobuf messages per episode, so that learning reads only
what it needs: :data:`SCHEMA_NAME` on :data:`TOPIC` (observations, actions, a*,
the Reynolds velocity, rewards, flags; about a fifth of the bytes) and
:data:`WORLD_SCHEMA_NAME` on :data:`WORLD_TOPIC` (positions and velocities of
every member, float64). A dataset of k learners (docs/many_learners.md) holds k
episode messages per episode, one after the other, learner 0..k-1 (the ``learner``
field; the same ``episode`` and ``seed``), and still one world message. In a shard
all episode messages come first, then all world messages, in separate zstd chunks.
The schemas are built at run time and stored in each file as a ``FileDescriptorSet``
whose comments give every field's shape, dtype and units, so any MCAP reader with a
protobuf decoder reads the files without flock. Arrays are packed repeated fields, flattened
row-major. ``log_time`` = ``publish_time`` is simulation time: that of the
episode's first step, ``episode * episode_steps`` steps of a nominal 1 s
(:data:`NS_PER_STEP` ns); ``sequence`` is the episode index.

**Metadata.** Each shard has one MCAP metadata record :data:`METADATA_NAME`
(string values): the dataset-level keys :data:`DATASET_KEYS` (given by the
writer's caller) and :data:`DERIVED_KEYS` (taken from the episodes:
``action_kind`` and ``num_learners``), identical in every shard of a dataset, and the
shard-level keys :data:`SHARD_KEYS` (``num_episodes`` counts episodes, ``num_steps``
every learner's steps, the return statistics every learner's episodes).

**Versions.** :data:`SCHEMA_VERSION` 4 (package ``flock.v4``) stores either kind
of action (:mod:`flock.records`): a discrete index in ``action`` or a
continuous velocity in ``action_velocity``, only one of them filled, as the
metadata key ``action_kind`` says; ``expert_action`` (the discrete a*),
``expert_velocity`` (the continuous a*_c, docs/spec.md, section 7) and ``reynolds_velocity`` are
stored for both; ``num_learners`` says how many learners each episode has. Version 3
(``flock.v3``) is the same with one learner always; version 2 (``flock.v2``) also lacks
``expert_velocity``; version 1 (``flock.v1``, discrete only, no ``action_kind``) also lacks
``action_velocity``. All still read (:data:`READ_VERSIONS`), the ``expert_velocity`` of
versions 1 and 2 as NaN (a*_c can be recomputed from the stored worlds); other
versions are refused with one line naming them.

Writing goes to ``<name>.tmp`` and is renamed when complete, so a shard file
either is complete or does not exist. Reading validates everything it reads
(magic, summary, chunk CRCs, metadata, sizes, values, episode indices and counts)
and raises :class:`~flock.errors.FlockError` with one line naming the file
(for a damaged file, how many episodes are readable); nothing is dropped
silently. A reader that skips the world messages (the loader, ``summarize``,
``to_dataframe``, ``iter_shard(world=False)``) still checks their chunks' CRCs and
compression, so it refuses every file that :func:`check` calls damaged.

**Modules.** The names here live in the modules of :mod:`flock.data`, each of which can
be imported on its own: :mod:`~flock.data.schema` (versions, names, metadata keys, the
field table, :func:`schema_data`, :class:`ShardInfo`), :mod:`~flock.data.codec` (the
protobuf wire format), :mod:`~flock.data.writer` (:func:`write_shard`),
:mod:`~flock.data.reader` (:func:`iter_shard`, :func:`iter_episodes`, :func:`scan`),
:mod:`~flock.data.loader` (:func:`load`, :class:`Transitions`, :func:`load_rollout`,
:func:`load_learners_rollout`, :func:`dataset_learners`),
:mod:`~flock.data.check` (:func:`check`), :mod:`~flock.data.summary` (:func:`summarize`)
and :mod:`~flock.data.export` (:func:`to_dataframe`, :func:`export`).
"""

from __future__ import annotations

from flock.data.check import CheckResult, check
from flock.data.codec import _decode_varints as _decode_varints
from flock.data.codec import _encode_varints as _encode_varints
from flock.data.codec import _episode_messages as _episode_messages
from flock.data.codec import _world_messages as _world_messages
from flock.data.export import EXPORT_FORMATS, INDEX_COLUMNS, dataframe_columns, export, to_dataframe
from flock.data.loader import Transitions, dataset_learners, load, load_learners_rollout, load_rollout
from flock.data.reader import (
    iter_episodes,
    iter_shard,
    read_shard_info,
    recover_count,
    resolve_paths,
    scan,
)
from flock.data.schema import _EPISODE_FIELDS as _EPISODE_FIELDS
from flock.data.schema import _WORLD_FIELDS as _WORLD_FIELDS
from flock.data.schema import (
    CHUNK_SIZE,
    DATASET_KEYS,
    DERIVED_KEYS,
    LOG_TIME_DOC,
    METADATA_NAME,
    NS_PER_STEP,
    READ_VERSIONS,
    SCHEMA_NAME,
    SCHEMA_PACKAGE,
    SCHEMA_VERSION,
    SHARD_KEYS,
    SHARD_PREFIX,
    SHARD_SUFFIX,
    TMP_SUFFIX,
    TOPIC,
    WORLD_SCHEMA_NAME,
    WORLD_TOPIC,
    ShardInfo,
    field_docs,
    schema_data,
    shard_name,
)
from flock.data.summary import summarize
from flock.data.writer import _add_messages as _add_messages
from flock.data.writer import (
    check_dataset_id,
    file_sha256,
    meta_str,
    return_stats,
    write_shard,
)
from flock.world.spaces import OBS_NAMES

__all__ = [
    "CHUNK_SIZE",
    "DATASET_KEYS",
    "DERIVED_KEYS",
    "EXPORT_FORMATS",
    "INDEX_COLUMNS",
    "LOG_TIME_DOC",
    "METADATA_NAME",
    "NS_PER_STEP",
    "OBS_NAMES",
    "READ_VERSIONS",
    "SCHEMA_NAME",
    "SCHEMA_PACKAGE",
    "SCHEMA_VERSION",
    "SHARD_KEYS",
    "SHARD_PREFIX",
    "SHARD_SUFFIX",
    "TMP_SUFFIX",
    "TOPIC",
    "WORLD_SCHEMA_NAME",
    "WORLD_TOPIC",
    "CheckResult",
    "ShardInfo",
    "Transitions",
    "check",
    "check_dataset_id",
    "dataframe_columns",
    "dataset_learners",
    "export",
    "field_docs",
    "file_sha256",
    "iter_episodes",
    "iter_shard",
    "load",
    "load_learners_rollout",
    "load_rollout",
    "meta_str",
    "read_shard_info",
    "recover_count",
    "resolve_paths",
    "return_stats",
    "scan",
    "schema_data",
    "shard_name",
    "summarize",
    "to_dataframe",
    "write_shard",
]
# (The ``x as x`` imports above are internals that tests reach through this module.)
