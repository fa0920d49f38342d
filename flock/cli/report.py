"""The typer commands of flock.pipeline.report: parse, validate, call the library."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from flock.cli.common import ParamsOpt, SetOpt, guarded
from flock.errors import FlockError
from flock.pipeline.common import resolve_config
from flock.pipeline.report import run_radii_report, run_report


@guarded
def report_cmd(
    root: Annotated[
        Path, typer.Option("--data", help="the pipeline's output folder (evaluate/, bc/, offline/, ...)")
    ] = Path("data"),
    out: Annotated[Path, typer.Option("--out", help="folder for report.md and its figures")] = Path(
        "data/report"
    ),
    strip_policy: Annotated[
        str | None,
        typer.Option(
            "--strip-policy", help="policy of the frame strip (default: the online model, else expert)"
        ),
    ] = None,
    radii: Annotated[
        bool,
        typer.Option(
            "--radii",
            help="the radii study's report instead (studies/dvc.yaml): --data holds grid/NAME.json",
        ),
    ] = False,
    flock: Annotated[
        bool,
        typer.Option(
            "--flock",
            help="the flock study's report instead (studies/dvc.yaml): --data holds <algo>_k<k>/deployed/seed_<s>.json "
            "and reference/ (docs/many_learners.md)",
        ),
    ] = False,
    params: ParamsOpt = None,
    set_: SetOpt = None,
) -> None:
    """Write the pipeline's report: results tables (report.md, report.json), learning curves in normalized score (paper Figure 3) and a frame strip (Figure 4); --radii or --flock for a study's."""
    if radii and flock:
        raise FlockError("--radii and --flock are two studies' reports: give one")
    if radii:
        typer.echo(f"report: {run_radii_report(root, out)}")
        return
    if flock:
        from flock.pipeline.flock_study import run_flock_report

        typer.echo(f"report: {run_flock_report(root, out)}")
        return
    cfg = resolve_config(params, set_)
    path = run_report(root, out, cfg, strip_policy)
    typer.echo(f"report: {path}")


def register(app: typer.Typer) -> None:
    """Add ``report`` to the CLI."""
    app.command("report")(report_cmd)
