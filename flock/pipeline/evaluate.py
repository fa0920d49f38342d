"""``flock evaluate --each``: several policies scored in one command, side by side on the CPU's cores.

Each policy is scored exactly as ``flock evaluate --policy`` scores it, on the same evaluation
worlds, and written to ``<out>/<name>.json`` (and ``<out>/<name>.rrd``). The policies are
independent, so they are shared out over worker processes; the results do not depend on how many.
One command instead of one per policy saves the start-up of a process (importing torch, loading
the compiled kernels) for every policy but the first of each worker.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flock.config import Config
from flock.errors import FlockError

_NAME = re.compile(r"[A-Za-z0-9_.-]+")
_KINDS = ("discrete", "continuous")


@dataclass(frozen=True)
class Entry:
    """One policy to score: the file stem of its outputs, its spec, and the kind of a built-in policy."""

    name: str
    policy: str
    actions: str | None = None


def parse_entry(text: str) -> Entry:
    """``NAME=SPEC`` or ``NAME=random:continuous`` (also ``expert:continuous``) as an :class:`Entry`."""
    name, sep, spec = text.partition("=")
    if not sep or not name or not spec:
        raise FlockError(f"--each {text}: write NAME=POLICY, e.g. bc=data/bc/model.pt or random_c=random:continuous")
    if not _NAME.fullmatch(name):
        raise FlockError(f"--each {text}: the name {name!r} names files; use letters, digits, '_', '-' and '.'")
    policy, colon, kind = spec.rpartition(":")
    if colon and policy in ("random", "expert"):
        if kind not in _KINDS:
            raise FlockError(f"--each {text}: {policy}:{kind}: the kind is discrete or continuous")
        return Entry(name, policy, kind)
    return Entry(name, spec)


def portable(policy: str) -> str:
    """A policy as a recording names it: no machine path (relative to the current folder, else its name)."""
    path = Path(policy)
    if not path.is_absolute():
        return policy
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return path.name


def check_entries(entries: Sequence[Entry]) -> None:
    """Fail in one line on a repeated name or a checkpoint that is not there, before any work."""
    if not entries:
        raise FlockError("--each: name at least one policy")
    seen: set[str] = set()
    for e in entries:
        if e.name in seen:
            raise FlockError(f"--each {e.name}=...: the name {e.name!r} is given twice")
        seen.add(e.name)
        if e.policy not in ("random", "expert") and not Path(e.policy).is_file():
            raise FlockError(f"--each {e.name}={e.policy}: no such checkpoint")


def score_and_write(
    policy: str,
    cfg: Config,
    *,
    actions: str | None = None,
    json_out: Path | None = None,
    rrd: Path | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """Score one policy spec; write its result to ``json_out`` and its rollouts to ``rrd`` where given.

    Returns the result with the policy first, as ``json_out`` holds it.
    """
    from flock.pipeline.common import write_result
    from flock.pipeline.train import run_evaluate

    result, roll = run_evaluate(policy, cfg, episodes=episodes, seed=seed, device=device, actions=actions)
    if rrd is not None:
        from flock.viz.recorder import record_rollout

        rrd.parent.mkdir(parents=True, exist_ok=True)
        record_rollout(roll, rrd, cfg, name=f"evaluate-{Path(policy).stem}", label=f"evaluate {portable(policy)}")
    if json_out is None:
        return {"policy": policy, **result}
    json_out.parent.mkdir(parents=True, exist_ok=True)
    return write_result(json_out, policy, result)


def evaluate_entry(
    entry: Entry,
    cfg: Config,
    out: Path,
    *,
    episodes: int | None,
    seed: int | None,
    device: str,
    record: bool,
) -> dict[str, Any]:
    """Score one entry and write ``<out>/<name>.json`` (and ``.rrd``); returns the written result."""
    return score_and_write(
        entry.policy,
        cfg,
        actions=entry.actions,
        json_out=out / f"{entry.name}.json",
        rrd=out / f"{entry.name}.rrd" if record else None,
        episodes=episodes,
        seed=seed,
        device=device,
    )


def default_workers(n_entries: int) -> int:
    """As many workers as the process may use cores, and no more than there are policies."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, n_entries))


def evaluate_many(
    entries: Sequence[Entry],
    cfg: Config,
    out: Path,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    device: str = "cpu",
    record: bool = True,
    workers: int | None = None,
    on_done: Callable[[Entry, dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Score every entry into ``out``, over ``workers`` processes; results in the order of ``entries``.

    ``on_done(entry, result)`` is called as each policy finishes (in the order they finish).
    """
    check_entries(entries)
    out.mkdir(parents=True, exist_ok=True)
    workers = default_workers(len(entries)) if workers is None else workers
    if workers < 1:
        raise FlockError(f"--workers {workers}: give 1 or more")
    kwargs = dict(cfg=cfg, out=out, episodes=episodes, seed=seed, device=device, record=record)
    results: dict[str, dict[str, Any]] = {}
    if workers == 1 or len(entries) == 1:
        for e in entries:
            results[e.name] = evaluate_entry(e, **kwargs)
            if on_done is not None:
                on_done(e, results[e.name])
        return [results[e.name] for e in entries]

    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn, not fork: torch and numba hold threads and locks that a forked child must not inherit
    ctx = mp.get_context("spawn")
    # Each worker runs one torch thread, as every flock command does (flock.pipeline.train._setup_torch).
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(evaluate_entry, e, **kwargs): e for e in entries}
        try:
            for fut in as_completed(futures):
                e = futures[fut]
                results[e.name] = fut.result()
                if on_done is not None:
                    on_done(e, results[e.name])
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
    return [results[e.name] for e in entries]
