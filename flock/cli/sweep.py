"""The typer command of flock.pipeline.sweep: a grid of overrides x seeds on Ray Tune."""

from __future__ import annotations

import math
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer

from flock.cli.common import ParamsOpt, SetOpt, guarded
from flock.errors import FlockError
from flock.pipeline import sweep as sw

STAGE_HELP = "bc, offline, online, or pipeline (dataset, bc, offline, online fine-tuning, as dvc.yaml)"


class SweepStage(str, Enum):
    bc = "bc"
    offline = "offline"
    online = "online"
    pipeline = "pipeline"


OutOpt = Annotated[
    Path,
    typer.Option(
        "--out", help="sweep folder: sweep.json, OUT/<group>/seed_<k>/ run folders, Ray's state in OUT/.ray"
    ),
]
StageOpt = Annotated[SweepStage | None, typer.Option("--stage", help=STAGE_HELP)]
GridOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--grid", help="values to sweep, e.g. --grid ddqn.offline_lr=1e-3,1e-4 (repeatable: every combination)"
    ),
]
SeedsOpt = Annotated[
    int | None, typer.Option("--seeds", help="training seeds per combination: 0 .. N-1 (default 5)")
]
DataOpt = Annotated[
    list[Path] | None, typer.Option("--data", help="dataset files or folders (bc, offline, online)")
]
InitOpt = Annotated[
    Path | None, typer.Option("--init", help="start every trial from this checkpoint (offline, online)")
]
AlgoOpt = Annotated[
    str | None, typer.Option("--algo", help="algorithm (default per stage); for pipeline: offline and online")
]
AddressOpt = Annotated[
    str | None,
    typer.Option(
        "--address",
        help="join the Ray cluster at host:port (default: RAY_ADDRESS, else a local Ray instance)",
    ),
]
ResumeOpt = Annotated[
    bool,
    typer.Option(
        "--resume", help="continue the sweep in OUT: finished trials kept, interrupted ones resumed"
    ),
]
MaxFailuresOpt = Annotated[
    int,
    typer.Option(
        "--max-failures",
        min=0,
        help="run a failed trial again (its Ray worker died, or it raised) up to N times, resuming from its "
        "checkpoint; a trial that still fails is named with the --resume command that finishes it "
        "(Ray's output: OUT/ray.log)",
    ),
]


def _show_summary(summary: dict[str, Any], stage: str) -> None:
    """Each group's seeds' final scores as a table, then the sweep's counts and time."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{stage} sweep: final normalized score on the evaluation worlds")
    table.add_column("group")
    table.add_column("seeds", justify="right")
    table.add_column("per seed", justify="right")
    table.add_column("mean", justify="right")
    for name, g in summary["groups"].items():
        per_seed = " ".join(f"{s:.3f}" for s in g["scores"])
        mean = "n/a" if math.isnan(g["mean"]) else f"{g['mean']:.3f}"
        table.add_row(name, str(len(g["seeds"])), per_seed, mean)
    Console().print(table)
    counts = summary["counts"]
    typer.echo(
        f"{summary['root']}: {sum(counts.values())} trials in {summary['seconds']:.0f} s "
        f"({counts['kept']} kept, {counts['resumes']} resumed, {counts['new']} new); "
        f"IQM and 95% CIs: flock aggregate {summary['root']}"
    )


def sweep_cmd(
    out: OutOpt,
    stage: StageOpt = None,
    grid: GridOpt = None,
    seeds: SeedsOpt = None,
    data: DataOpt = None,
    init: InitOpt = None,
    algo: AlgoOpt = None,
    address: AddressOpt = None,
    resume: ResumeOpt = False,
    max_failures: MaxFailuresOpt = sw.MAX_FAILURES,
    params: ParamsOpt = None,
    set_: SetOpt = None,
) -> None:
    """Train a grid of --set overrides x seeds for one stage or the whole pipeline, on Ray Tune."""

    def log(msg: str) -> None:
        typer.echo(f"flock: {msg}", err=True)

    given = {"stage": stage.value if stage is not None else None, "grid": grid, "seeds": seeds,
             "params": params, "overrides": set_, "data": data, "init": init, "algo": algo}  # fmt: skip
    if resume:
        sweep = sw.reopen_sweep(out, **given)
    else:
        if stage is None:
            raise FlockError(f"--stage: say which stage to sweep ({STAGE_HELP})")
        sweep = sw.plan_sweep(out, **{**given, "seeds": 5 if seeds is None else seeds})
        sw.check_new(sweep.root)
    try:
        summary = sw.run_sweep(sweep, address=address, create=not resume, log=log, max_failures=max_failures)
    except sw.TrialsFailed as exc:  # one line per trial that still failed
        for line in exc.lines:
            typer.echo(f"flock: error: {line}", err=True)
        raise typer.Exit(1) from None
    _show_summary(summary, sweep.stage)


def register(app: typer.Typer) -> None:
    """Add ``sweep`` to the CLI."""
    app.command("sweep")(guarded(sweep_cmd))
