"""Reading shards: open and validate files, iterate their episodes, resolve and scan dataset folders.

Every read validates what it reads and raises :class:`~flock.errors.FlockError`
with one line naming the file (for a damaged file, how many episodes are readable).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from flock import records
from flock.data.codec import _BadMessage, _check_sizes, _episode, _parse
from flock.data.schema import (
    _INT_KEYS,
    _WORLD_ARRAYS,
    METADATA_NAME,
    READ_VERSIONS,
    SCHEMA_VERSION,
    SHARD_SUFFIX,
    TOPIC,
    WORLD_TOPIC,
    ShardInfo,
    _episode_arrays,
    _unfilled_arrays,
    required_keys,
    shard_name,
)
from flock.errors import FlockError
from flock.records import Episode
from flock.world import sim


def _recover(path: str | Path) -> tuple[int, int, int | None, int]:
    """Readable episode and world messages of a damaged file, the episodes its metadata expects, its learners."""
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    counts = {TOPIC: 0, WORLD_TOPIC: 0}
    topics: dict[int, str] = {}
    expected: int | None = None
    learners = 1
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
                    with contextlib.suppress(KeyError, ValueError):
                        learners = max(1, int(record.metadata["num_learners"]))
    except Exception:  # noqa: BLE001 - everything past the damage is unreadable; count what came before
        pass
    return counts[TOPIC], counts[WORLD_TOPIC], expected, learners


def recover_count(path: str | Path) -> tuple[int, int, int | None]:
    """Readable ``(episode messages, world messages, expected episode messages or None)`` of a damaged file.

    Reads the file record by record with the stream reader (as far as it goes). A dataset of
    k learners expects k episode messages per episode (one per learner) and one world message.
    """
    episodes, worlds, expected, learners = _recover(path)
    return episodes, worlds, None if expected is None else expected * learners


def _episodes_word(learners: int) -> str:
    """What the counts of readable episodes count: episodes, or each learner's with several."""
    return "episodes" if learners == 1 else "learner episodes"


def _damaged(path: Path, what: str) -> FlockError:
    episodes, worlds, expected, learners = _recover(path)
    of = f" of {expected * learners}" if expected is not None else ""
    return FlockError(
        f"{path}: damaged ({what}): {episodes}{of} {_episodes_word(learners)} readable "
        f"({worlds} with world states)"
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
        missing = [k for k in required_keys(int(version)) if k not in meta]
        if missing:
            raise FlockError(f"{path}: metadata lacks {', '.join(missing)}")
        bad = [k for k in _INT_KEYS if k in meta and not meta[k].isdigit()]
        if bad:
            raise FlockError(f"{path}: metadata {bad[0]} is {meta[bad[0]]!r}, not a count")
        if not 1 <= int(meta.get("num_learners", 1)) <= int(meta["num_members"]):
            raise FlockError(
                f"{path}: metadata num_learners is {meta['num_learners']}, not 1 to num_members "
                f"({meta['num_members']})"
            )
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
            want = info.num_episodes * (info.learners if topic == TOPIC else 1)
            if count is not None and count != want:
                of = f" of {info.learners} learners" if info.learners > 1 else ""
                raise _damaged(
                    path, f"'{topic}' has {count} messages, metadata says {info.num_episodes} episodes{of}"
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
    """A damaged shard of which ``count`` episodes (of each learner: learner episodes) are readable."""
    total = info.num_episodes * info.learners
    return FlockError(
        f"{info.path}: damaged ({what}): {count} of {total} {_episodes_word(info.learners)} readable"
    )


def _iter_parsed(info: ShardInfo, reader: Any, topic: str) -> Iterator[tuple[Any, int]]:
    """Parsed, size-checked messages of one topic in order: ``(message, T)``."""
    kind = "Episode" if topic == TOPIC else "World"
    names = _episode_arrays(info.action_kind, info.schema_version) if topic == TOPIC else _WORLD_ARRAYS
    empty = _unfilled_arrays(info.action_kind) if topic == TOPIC else ()
    k = info.learners if topic == TOPIC else 1  # messages per episode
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
            _check_index(msg, info.first_episode + count // k, count % k, k, kind)
            _check_sizes(msg, names, msg.num_steps, members, empty)
        except ValueError as exc:
            raise _damaged_at(info, count * info.learners // k, f"{topic} message {count}: {exc}") from None
        count += 1
        yield msg, msg.num_steps
    if count != info.num_episodes * k:
        raise _damaged_at(info, count * info.learners // k, f"{topic}: messages missing")


def _check_index(msg: Any, episode: int, learner: int, learners: int, kind: str) -> None:
    """ValueError unless ``msg`` is the message of ``episode`` (and, an Episode message, of ``learner``)."""
    got = msg.learner if kind == "Episode" else 0
    if learners == 1:
        if msg.episode != episode:
            raise ValueError(f"episode {msg.episode} where {episode} was expected")
        if got != 0:
            raise ValueError(f"learner {got} in a dataset of one learner")
    elif (msg.episode, got) != (episode, learner):
        raise ValueError(
            f"episode {msg.episode} learner {got} where episode {episode} learner {learner} was expected"
        )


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

    A dataset of k learners gives k of them per episode, learner 0..k-1 (``Episode.learner``),
    each with its world's state.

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
        w, tw = None, 0
        for ep, t in episodes:
            if world:
                if ep.learner == 0:  # a new episode: its world (one for all of its learners)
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
