"""The typer commands of flock.pipeline.generate: parse, validate, call the library."""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from flock.cli.common import ParamsOpt, SetOpt, guarded
from flock.config import Config
from flock.errors import FlockError
from flock.pipeline.common import resolve_config
from flock.pipeline.generate import (
    _override,
    _print_info,
    _record,
    default_dataset_id,
    generate,
    parse_episodes,
)
from flock.pipeline.train import OutputFolders

if TYPE_CHECKING:
    from flock.viz.process import RecorderProcess
    from flock.viz.recorder import Recorder

# -- the options of flock generate, in the order its help lists them ----------------------------

EpisodesOpt = Annotated[int | None, typer.Option("--episodes", min=1, help="episodes to generate")]
SeedOpt = Annotated[int | None, typer.Option("--seed", min=0, help="episode i starts from seed + i")]
OutOpt = Annotated[Path | None, typer.Option("--out", help="dataset folder (default: data/<dataset id>)")]
PolicyOpt = Annotated[
    str | None, typer.Option("--policy", help="behaviour policy: expert, random or a checkpoint path")
]
EpsilonOpt = Annotated[
    float | None,
    typer.Option("--epsilon", min=0.0, max=1.0, help="probability of a uniform random action instead"),
]
ActionsOpt = Annotated[
    str | None,
    typer.Option(
        "--actions",
        help="discrete (a*, the nine actions) or continuous (a*_c, velocities in [-1, 1]^2; "
        "--epsilon draws uniform velocities); both kinds label a* and a*_c",
    ),
]
LearnersOpt = Annotated[
    int | None,
    typer.Option(
        "--learners",
        min=1,
        help="members 0..k-1 are learners, the rest boids (default env.learners); the policy acts for "
        "each, and each learner's view is stored as an episode of its own (docs/datasets.md)",
    ),
]
ShardEpisodesOpt = Annotated[
    int | None, typer.Option("--shard-episodes", min=1, help="episodes per MCAP shard")
]
DatasetIdOpt = Annotated[
    str | None, typer.Option("--dataset-id", help="name-vN (default: flock-<policy>-v0)")
]
ResumeOpt = Annotated[
    bool, typer.Option("--resume", help="keep complete shards in OUT, write the missing ones")
]
ForceOpt = Annotated[bool, typer.Option("--force", help="delete the shards already in OUT first")]
ProgressOpt = Annotated[bool, typer.Option("--progress/--no-progress", help="progress bar on stderr")]
RrdOpt = Annotated[
    Path | None, typer.Option("--rrd", help="Rerun recording of the episodes (default: OUT.rrd)")
]
RecordEveryOpt = Annotated[int, typer.Option("--record-every", min=1, help="record every K-th episode")]
RecordOpt = Annotated[bool, typer.Option("--record/--no-record", help="write the Rerun recording")]

PathsArg = Annotated[list[Path], typer.Argument(help="dataset files or folders")]


def _start_recorder(rrd: Path | None, folder: Path, cfg: Config, ds_id: str) -> RecorderProcess | Recorder:
    """The recording of ``flock generate``, in its own process, at ``rrd`` (default: beside ``folder``).

    Several learners are recorded in this process (:meth:`~flock.viz.recorder.Recorder.add_learners_rollout`).
    """
    rrd_path = rrd if rrd is not None else folder.with_name(folder.name + ".rrd")
    # an unwritable --rrd is one line now, not after the episodes are written
    OutputFolders((f"--rrd {rrd_path}", rrd_path.parent)).make()
    if cfg.env.learners > 1:
        from flock.viz.recorder import Recorder

        return Recorder(rrd_path, cfg, name=f"generate-{ds_id}")
    # First, before numba or a policy is loaded: the recorder process is forked (see
    # flock.viz.process.start_method) and imports rerun while this one starts up.
    from flock.viz.process import RecorderProcess

    return RecorderProcess(rrd_path, cfg, name=f"generate-{ds_id}")


def _echo_written(folder: Path, paths: list[Path], cfg: Config, seconds: float) -> None:
    """The closing line of ``flock generate``: shards, episodes, transitions, size and time."""
    size = sum(p.stat().st_size for p in paths)
    k = cfg.env.learners
    steps = cfg.generate.episodes * cfg.env.episode_steps * k  # one transition per learner and step
    of = f" of {k} learners" if k > 1 else ""
    typer.echo(
        f"{folder}: {len(paths)} shards, {cfg.generate.episodes} episodes{of}, {steps} transitions, "
        f"{size / 1e6:.1f} MB ({size / steps:.0f} B/transition) in {seconds:.1f} s",
        err=True,
    )


def _with_learners(cfg: Config, learners: int | None) -> Config:
    """``cfg`` with ``env.learners`` set by ``--learners`` (one line if the world cannot have them)."""
    import dataclasses

    from flock.config import ConfigError

    if learners is None:
        return cfg
    try:
        return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, learners=learners))
    except ConfigError as err:
        raise FlockError(f"--learners {learners}: {err}") from None


@guarded
def generate_cmd(
    episodes: EpisodesOpt = None,
    seed: SeedOpt = None,
    out: OutOpt = None,
    policy: PolicyOpt = None,
    epsilon: EpsilonOpt = None,
    actions: ActionsOpt = None,
    learners: LearnersOpt = None,
    shard_episodes: ShardEpisodesOpt = None,
    dataset_id: DatasetIdOpt = None,
    resume: ResumeOpt = False,
    force: ForceOpt = False,
    progress: ProgressOpt = True,
    rrd: RrdOpt = None,
    record_every: RecordEveryOpt = 1,
    record: RecordOpt = True,
    params: ParamsOpt = None,
    set_: SetOpt = None,
) -> None:
    """Roll out a behaviour policy (discrete or continuous actions) and write its episodes as MCAP shards, every state labelled with a* and a*_c."""
    cfg = _override(
        _with_learners(resolve_config(params, set_), learners),
        episodes=episodes,
        seed=seed,
        policy=policy,
        epsilon=epsilon,
        actions=actions,
        shard_episodes=shard_episodes,
    )
    g = cfg.generate
    ds_id = dataset_id or default_dataset_id(g.policy, g.epsilon, g.actions, cfg.env.learners)
    folder = out if out is not None else Path("data") / ds_id
    start = time.perf_counter()
    recorder = _start_recorder(rrd, folder, cfg, ds_id) if record else None
    with recorder if recorder is not None else contextlib.nullcontext():
        paths = generate(
            cfg,
            folder,
            resume=resume,
            force=force,
            progress=progress,
            dataset_id=ds_id,
            log=lambda msg: typer.echo(f"flock: {msg}", err=True),
            on_rollout=(lambda first, r: _record(recorder, first, r, record_every, ds_id))
            if recorder
            else None,
        )
    _echo_written(folder, paths, cfg, time.perf_counter() - start)


# -- flock data ----------------------------------------------------------------------------------

data_app = typer.Typer(
    help="Datasets written by flock generate: summary, check, export, view.", no_args_is_help=True
)


@data_app.command("info")
@guarded
def info_cmd(
    paths: PathsArg,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON instead of tables")] = False,
) -> None:
    """Episodes, learners, steps, returns, action histograms, agreement with a*, metadata.

    With several learners every learner's step counts as a step, and the returns are those of
    each learner's episodes.
    """
    from flock.data import dataset as fd

    summary = fd.summarize(paths)
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
    else:
        _print_info(summary)


def _export_target(path: Path, to: str, out: str | None, force: bool) -> Path:
    """Where ``flock data export --to parquet|csv`` writes; the options checked first."""
    from flock.data import dataset as fd

    if to not in fd.EXPORT_FORMATS:
        raise FlockError(f"--to {to}: choose one of {', '.join((*fd.EXPORT_FORMATS, 'minari'))}")
    if force:
        raise FlockError("--force: only with --to minari")
    if out is not None:
        return Path(out)
    return path.with_name(f"{path.name.removesuffix(fd.SHARD_SUFFIX)}.{to}")


@data_app.command("export")
@guarded
def export_cmd(
    path: Annotated[Path, typer.Argument(help="dataset file or folder")],
    to: Annotated[str, typer.Option("--to", help="parquet, csv or minari")] = "parquet",
    out: Annotated[
        str | None,
        typer.Option(
            "--out",
            help="output file (default: PATH.<format>); with --to minari the Minari dataset id "
            "(namespace/name-vN, default: flock/<dataset id without flock->) under $MINARI_DATASETS_PATH",
        ),
    ] = None,
    world: Annotated[bool, typer.Option("--world", help="add every member's position and velocity")] = False,
    force: Annotated[
        bool, typer.Option("--force", help="with --to minari: replace a Minari dataset of that id")
    ] = False,
) -> None:
    """Write the transitions as one table for analysis elsewhere, or as a Minari dataset."""
    from flock.data import dataset as fd

    if to == "minari":
        if world:
            raise FlockError("--world: not with --to minari (its episodes hold the agent's observations)")
        from flock.pipeline.minari_export import export_minari

        typer.echo(f"{export_minari(path, out, force=force)}", err=True)
        return
    written = fd.export(path, _export_target(path, to, out, force), to, world=world)
    typer.echo(f"{written}", err=True)


@data_app.command("check")
@guarded
def check_cmd(paths: PathsArg) -> None:
    """Verify every file (and that folders hold complete datasets); exit 1 if anything is damaged."""
    from flock.data import dataset as fd

    results = fd.check(paths)
    for r in results:
        typer.echo(f"{'ok' if r.ok else 'DAMAGED':8} {r.path}: {r.message}")
    bad = [r for r in results if not r.ok]
    files = len(fd.resolve_paths(paths))
    if bad:
        typer.echo(
            f"flock: error: {len(bad)} problem{'s' * (len(bad) != 1)} found checking {files} "
            f"file{'s' * (files != 1)}",
            err=True,
        )
        raise typer.Exit(1)
    typer.echo(f"{files} file{'s' * (files != 1)} ok, {sum(r.episodes for r in results)} episodes", err=True)


@data_app.command("view")
@guarded
def data_view_cmd(
    paths: PathsArg,
    episodes: Annotated[
        str, typer.Option("--episodes", help="episode indices to draw, e.g. 0,3,10-12")
    ] = "0-4",
    rrd: Annotated[
        Path | None,
        typer.Option("--rrd", help="where to write the recording (default: DATASET.episodes.rrd)"),
    ] = None,
    web: Annotated[bool, typer.Option("--web", help="serve the web viewer on 127.0.0.1")] = False,
    shot: Annotated[
        Path | None, typer.Option("--screenshot", help="render the viewer into this PNG and exit")
    ] = None,
    open_viewer: Annotated[
        bool, typer.Option("--open/--no-open", help="open the viewer after writing the recording")
    ] = True,
) -> None:
    """Draw stored episodes the way every rollout is recorded (each learner in its own colour), then open them in Rerun."""
    from flock.data import dataset as fd
    from flock.viz.recorder import record_learners_rollout, record_rollout
    from flock.viz.viewer import show

    wanted = parse_episodes(episodes)
    several = fd.dataset_learners(paths) > 1
    roll = (fd.load_learners_rollout if several else fd.load_rollout)(paths, episodes=wanted)
    first = fd.read_shard_info(fd.resolve_paths(paths)[0][0])
    out = rrd if rrd is not None else paths[0].with_name(paths[0].name + ".episodes.rrd")
    cfg = Config.from_dict({"env": json.loads(first.metadata["config"])["env"]})
    # named by the dataset's id, not its path: the same data records the same bytes on any machine
    name, label = f"data-{first.dataset_id}", first.dataset_id
    if several:
        record_learners_rollout(roll, out, cfg, name=name, label=label)
    else:
        record_rollout(roll, out, cfg, name=name, label=label)
    typer.echo(f"wrote {len(wanted)} episodes to {out}")
    if open_viewer or shot is not None:
        show(out, web=web, shot=shot)


def register(app: typer.Typer) -> None:
    """Add ``generate`` and the ``data`` group (``info``, ``export``, ``check``, ``view``) to the CLI."""
    app.command("generate")(generate_cmd)
    app.add_typer(data_app, name="data")
