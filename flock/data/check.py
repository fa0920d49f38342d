"""``flock data check``: every file read completely, and each folder checked for completeness."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from flock.data.reader import _check_complete, iter_shard, read_shard_info, resolve_paths
from flock.data.schema import SHARD_SUFFIX, TMP_SUFFIX, ShardInfo
from flock.errors import FlockError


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
            n = sum(1 for _ in iter_shard(f)) // info.learners
            steps = info.metadata["num_steps"]
            of = f" of {info.learners} learners" if info.learners > 1 else ""
            results.append(CheckResult(f, True, f"{n} episodes{of}, {steps} steps, {info.dataset_id}", n))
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
