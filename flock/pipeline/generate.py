"""``flock generate`` and ``flock data``: behaviour-policy rollouts into MCAP datasets, and their tools.

Episode i of a dataset (over all shards) starts from seed ``generate.seed + i``;
shard k holds episodes ``[k*K, (k+1)*K)``. Each shard is rolled out in batches
of up to ``generate.batch_worlds`` worlds; the random choices of batch b of
shard k (epsilon exploration, the random policy) come from a generator seeded
with ``(seed, k, b)``. So a shard's bytes depend only on the config and the
code, and ``--resume`` regenerates exactly the shards that are missing.
With ``env.learners`` k > 1 the worlds are rolled out by
:func:`flock.rollout.rollout_learners` and each episode is stored once per learner.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import re
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flock.config import Config
from flock.errors import FlockError

BUILTIN_POLICIES = ("expert", "random")


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """The commit of the flock source tree, or "" when unknown (not a git checkout, no git)."""
    here = Path(__file__).resolve().parent
    try:
        res = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    commit = res.stdout.strip()
    return commit if res.returncode == 0 and re.fullmatch(r"[0-9a-f]{40}", commit) else ""


def default_dataset_id(policy: str, epsilon: float, actions: str = "discrete", learners: int = 1) -> str:
    """``flock-expert-v0``, ``flock-random-v0``, ``flock-<checkpoint stem>-v0``; ``-eps0.1`` when exploring.

    Continuous built-in policies add ``-continuous`` (``flock-expert-continuous-eps0.3-v0``),
    several learners ``-learners<k>`` (``flock-expert-learners3-v0``).
    """
    name = (
        policy if policy in BUILTIN_POLICIES else re.sub(r"[^A-Za-z0-9.]+", "-", Path(policy).stem).strip("-")
    )
    name = name or "policy"
    if actions == "continuous" and policy in BUILTIN_POLICIES:
        name += "-continuous"
    if learners > 1:
        name += f"-learners{learners}"
    if epsilon > 0:
        name += f"-eps{epsilon:g}"
    return f"flock-{name}-v0"


def plan(cfg: Config, first_episode: int = 0) -> list[tuple[int, int, int]]:
    """The shards of a dataset: ``(index, first episode, episodes)``, its episodes numbered from ``first_episode``."""
    g = cfg.generate
    k = g.shard_episodes
    return [(s, first_episode + s * k, min(k, g.episodes - s * k)) for s in range(math.ceil(g.episodes / k))]


def dataset_metadata(cfg: Config, dataset_id: str, behaviour: Behaviour | None = None) -> dict[str, Any]:
    """The dataset-level metadata keys of :data:`flock.data.dataset.DATASET_KEYS`, as written into each shard.

    ``behaviour`` describes a behaviour policy that ``generate.policy`` cannot name (a DAgger round's mixture).
    """
    from flock import __version__
    from flock.data import dataset as fd

    g = cfg.generate
    full = cfg.to_dict()
    depends = {"env": full["env"], "generate": full["generate"]}
    if behaviour is not None:
        name, sha = behaviour.name, behaviour.sha256
        depends.update(behaviour.config)
    else:
        name, sha = g.policy, "" if g.policy in BUILTIN_POLICIES else fd.file_sha256(g.policy)
    meta = {
        "schema_version": fd.SCHEMA_VERSION,
        "dataset_id": fd.check_dataset_id(dataset_id),
        "flock_version": __version__,
        "git_commit": git_commit(),
        # What the data depends on: the world and the generation settings (not the learning sections).
        "config": depends,
        "behaviour_policy": name,
        "behaviour_policy_sha256": sha,
        "epsilon": float(g.epsilon),
        "seed": g.seed,
        "episode_seeds": "episode i starts as FlockEnv().reset(seed=seed + i)",
        "episodes_total": g.episodes,
        "shard_episodes": g.shard_episodes,
        "num_shards": len(plan(cfg)),
        "episode_steps": cfg.env.episode_steps,
        "num_members": cfg.env.population,
        "topics": [fd.TOPIC, fd.WORLD_TOPIC],
        "log_time": fd.LOG_TIME_DOC,
    }
    return {k: meta[k] for k in fd.DATASET_KEYS}


@dataclasses.dataclass(frozen=True)
class Behaviour:
    """A behaviour policy given as an object rather than by ``generate.policy``, and how its dataset names it."""

    policy: Any  # a flock.rollout.Policy
    name: str  # the metadata's behaviour_policy
    sha256: str = ""  # of the checkpoint behind it, if any
    config: dict[str, Any] = dataclasses.field(default_factory=dict)  # more of what the data depends on, beside env and generate


def _rollout_shard(
    cfg: Config,
    shard: int,
    first: int,
    count: int,
    policy: Any,
    advance: Callable[[int], None],
    on_rollout: Callable[[int, Any], None] | None = None,
) -> list:
    import numpy as np

    from flock.rollout import rollout, rollout_learners

    g = cfg.generate
    k = cfg.env.learners
    seeds = np.arange(g.seed + first, g.seed + first + count)
    batches = []
    for b, lo in enumerate(range(0, count, g.batch_worlds)):
        policy_seed, eps_seed = (int(x) for x in np.random.SeedSequence([g.seed, shard, b]).generate_state(2))
        if hasattr(policy, "reseed"):  # a policy with draws of its own (random, a mixture): seeded per batch
            policy.reseed(policy_seed)
        part = seeds[lo : lo + g.batch_worlds]
        if k > 1:  # every learner's view, and its own exploration draws
            roll = rollout_learners(
                policy, part, cfg.env, learners=k, epsilon=g.epsilon, seed=eps_seed, label_continuous=True
            )
        else:
            roll = rollout(policy, part, cfg.env, epsilon=g.epsilon, seed=eps_seed, label_continuous=True)
        batches.append((first + lo, roll))
        if on_rollout is not None:
            on_rollout(*batches[-1])
        advance(len(part))
    return batches


def _verify_existing(path: Path, expected: dict[str, Any], shard: tuple[int, int, int]) -> str | None:
    """None if ``path`` is a complete, valid shard of this dataset; else why it must be regenerated.

    Raises :class:`FlockError` if it is a valid shard of another dataset (never overwritten silently).
    """
    from flock.data import dataset as fd

    try:
        info = fd.read_shard_info(path)
    except FlockError as exc:
        return str(exc).removeprefix(f"{path}: ")
    meta = info.metadata
    for key, value in expected.items():
        if meta.get(key) != fd.meta_str(value):
            raise FlockError(
                f"{path}: belongs to another dataset ({key} differs: {meta.get(key)!r} here, "
                f"{fd.meta_str(value)!r} now); use --force to overwrite or another --out"
            )
    index, first, count = shard
    if (info.shard_index, info.first_episode, info.num_episodes) != (index, first, count):
        return f"holds episodes {info.first_episode}.. ({info.num_episodes}), expected {first}.. ({count})"
    try:
        for _ in fd.iter_shard(path):
            pass
    except FlockError as exc:
        return str(exc).removeprefix(f"{path}: ")
    return None


def _is_ours(p: Path) -> bool:
    from flock.data import dataset as fd

    name = p.name
    return name.startswith(fd.SHARD_PREFIX) and (
        name.endswith(fd.SHARD_SUFFIX) or name.endswith(fd.SHARD_SUFFIX + fd.TMP_SUFFIX)
    )


def generate(
    cfg: Config,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    dataset_id: str | None = None,
    log: Callable[[str], None] | None = None,
    on_rollout: Callable[[int, Any], None] | None = None,
    behaviour: Behaviour | None = None,
    first_episode: int = 0,
) -> list[Path]:
    """Roll out ``cfg.generate.policy`` and write the dataset's shards into folder ``out``; returns their paths.

    ``on_rollout(first_episode, rollout)`` sees every generated batch (the recorder uses it).
    ``behaviour``, when given, acts instead of ``generate.policy``. ``first_episode`` numbers the
    episodes from there (episode i still starts from world seed ``generate.seed + i``), so that
    datasets trained on together do not share episode numbers.

    Without ``resume`` the folder must be empty or absent (``force`` deletes the
    shards already there first). With ``resume``, complete valid shards of the same
    dataset are kept, leftover ``.tmp`` files removed and missing or damaged
    shards regenerated: the result is byte-identical to an uninterrupted run.
    """
    from flock.data import dataset as fd
    from flock.pipeline.common import make_policy

    note = log or (lambda _msg: None)
    out = Path(out)
    g = cfg.generate
    dataset_id = dataset_id or default_dataset_id(g.policy, g.epsilon, g.actions, cfg.env.learners)
    fd.check_dataset_id(dataset_id)
    if resume and force:
        raise FlockError("--resume and --force exclude each other")
    if out.exists() and not out.is_dir():
        raise FlockError(f"{out}: exists and is not a folder")
    policy = behaviour.policy if behaviour is not None else make_policy(g.policy, actions=g.actions)
    expected = dataset_metadata(cfg, dataset_id, behaviour)
    shards = plan(cfg, first_episode)
    out.mkdir(parents=True, exist_ok=True)
    present = sorted(out.iterdir())
    if not resume and present:
        if not force:
            raise FlockError(
                f"{out}: not empty ({len(present)} entries); use --resume to continue this dataset "
                "or --force to overwrite it"
            )
        for p in present:
            if p.is_file() and _is_ours(p):
                p.unlink()
    if resume:
        _check_learners(out, cfg.env.learners)
    todo = _shards_to_redo(out, shards, expected, note) if resume else shards
    with _progress(progress, g.episodes, dataset_id) as advance:
        advance(sum(c for _, _, c in shards) - sum(c for _, _, c in todo))
        for index, first, count in todo:
            batches = _rollout_shard(cfg, index, first, count, policy, advance, on_rollout)
            fd.write_shard(out / fd.shard_name(index), batches, {**expected, "shard_index": index})
    return [out / fd.shard_name(s[0]) for s in shards]


def _check_learners(out: Path, k: int) -> None:
    """Resuming: refuse, before any work, a folder whose shards hold another number of learners."""
    from flock.data import dataset as fd

    for path in sorted(out.glob(f"{fd.SHARD_PREFIX}*{fd.SHARD_SUFFIX}")):
        try:
            held = fd.read_shard_info(path).learners
        except FlockError:  # damaged: regenerated, or refused, by what follows
            continue
        if held != k:
            raise FlockError(
                f"{out}: holds a dataset of {_count(held, 'learner')}; this run writes {k} "
                "(use --force to overwrite or another --out)"
            )


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'s' * (n != 1)}"


def _shards_to_redo(
    out: Path, shards: list[tuple[int, int, int]], expected: dict[str, Any], note: Callable[[str], None]
) -> list[tuple[int, int, int]]:
    """Resuming: the shards to write again (missing or damaged), after removing an interrupted run's leftovers."""
    from flock.data import dataset as fd

    for tmp in out.glob(f"*{fd.SHARD_SUFFIX}{fd.TMP_SUFFIX}"):
        note(f"removed {tmp.name}, left by an interrupted run")
        tmp.unlink()
    names = {fd.shard_name(s[0]) for s in shards}
    strays = [p for p in out.glob(f"{fd.SHARD_PREFIX}*{fd.SHARD_SUFFIX}") if p.name not in names]
    if strays:
        raise FlockError(
            f"{strays[0]}: not a shard of this dataset ({len(shards)} shards); "
            "use --force to overwrite or another --out"
        )
    todo = []
    for s in shards:
        path = out / fd.shard_name(s[0])
        if not path.exists():
            todo.append(s)
            continue
        why = _verify_existing(path, expected, s)
        if why is not None:
            note(f"regenerating {path.name}: {why}")
            path.unlink()
            todo.append(s)
    kept = len(shards) - len(todo)
    if kept:
        note(f"kept {kept} complete shard{'s' * (kept != 1)}")
    return todo


@contextlib.contextmanager
def _progress(enabled: bool, total: int, title: str) -> Any:
    """A callable ``advance(episodes)``: a rich progress bar on stderr with episodes/s, or nothing."""
    if not enabled:
        yield lambda _n: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("episodes"),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task(title, total=total, rate="")
        start, done0 = time.perf_counter(), None

        def advance(n: int) -> None:
            nonlocal done0
            bar.advance(task, n)
            done = bar.tasks[0].completed
            if done0 is None:  # episodes kept by --resume do not count towards the rate
                done0 = done
                return
            dt = time.perf_counter() - start
            bar.update(task, rate=f"{(done - done0) / dt:,.0f} episodes/s" if dt > 0 else "")

        yield advance


# -- the command line ---------------------------------------------------------------


def _override(cfg: Config, **values: Any) -> Config:
    given = {k: v for k, v in values.items() if v is not None}
    return dataclasses.replace(cfg, generate=dataclasses.replace(cfg.generate, **given)) if given else cfg


def _print_info(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    table = Table(title="dataset summary")
    table.add_column("statistic")
    table.add_column("value", justify="right")
    several = summary.get("learners", 1) > 1
    table.add_row("files", f"{summary['files']:,}")
    table.add_row("episodes", f"{summary['episodes']:,}")
    table.add_row("learners", f"{summary.get('learners', 1):,}")
    table.add_row("steps (of every learner)" if several else "steps", f"{summary['steps']:,}")
    for key in ("return_mean", "return_std", "return_min", "return_max", "reward_per_step", "eps_f_per_step",
                "eps_g_per_step"):  # fmt: skip
        table.add_row(key, f"{summary[key]:.3f}")
    table.add_row("expert_agreement", f"{summary['expert_agreement']:.1%}")
    steps = max(summary["steps"], 1)
    for key in ("action_histogram", "expert_action_histogram"):
        table.add_row(key, " ".join(f"{a}:{c / steps:.1%}" for a, c in enumerate(summary[key])))
    console.print(table)
    for ds in summary["datasets"]:
        meta = Table(title=f"metadata of {ds['dataset_id']}")
        meta.add_column("key")
        meta.add_column("value", overflow="fold")
        for key, value in ds.items():
            meta.add_row(key, json.dumps(value, sort_keys=True) if isinstance(value, dict) else str(value))
        console.print(meta)


def _record(recorder: Any, first: int, r: Any, every: int, label: str) -> None:
    """Record the episodes of a generated batch whose index is a multiple of ``every``.

    A rollout of several learners goes to ``recorder.add_learners_rollout`` (an in-process
    :class:`~flock.viz.recorder.Recorder`), each episode numbered by its index in the dataset.
    """
    import numpy as np

    from flock.records import LearnersRollout

    ids = first + np.arange(r.num_worlds)
    keep = np.flatnonzero(ids % every == 0)
    if not len(keep):
        return
    if not isinstance(r, LearnersRollout):
        recorder.add_rollout(r, label=label, episode_ids=ids[keep], worlds=keep)
        return
    runs = [keep] if every == 1 else [keep[j : j + 1] for j in range(len(keep))]
    for worlds in runs:  # consecutive episodes, numbered from the first one's index
        recorder.next_episode = int(ids[worlds[0]])
        recorder.add_learners_rollout(_worlds_of(r, worlds), label=label)


def _worlds_of(r: Any, worlds: Any) -> Any:
    """The worlds ``worlds`` of a rollout (every array's second axis), as the same record."""
    return dataclasses.replace(
        r,
        seeds=r.seeds[worlds],
        **{f.name: getattr(r, f.name)[:, worlds] for f in dataclasses.fields(r) if f.name != "seeds"},
    )


def parse_episodes(text: str) -> list[int]:
    """``"0,3,10-12"`` -> ``[0, 3, 10, 11, 12]``; a clear error for anything else."""
    out: list[int] = []
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        if not lo.isdigit() or (dash and not hi.isdigit()):
            raise FlockError(f"--episodes {text!r}: use indices and ranges like 0,3,10-12")
        a, b = int(lo), int(hi) if dash else int(lo)
        if b < a:
            raise FlockError(f"--episodes {text!r}: range {part} runs backwards")
        out.extend(range(a, b + 1))
    return out
