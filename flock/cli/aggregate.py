"""The typer command of flock.pipeline.aggregate: results over seeds."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from flock.cli.common import guarded


def register(app: typer.Typer) -> None:
    """Add ``aggregate`` to the CLI."""

    @app.command("aggregate")
    @guarded
    def aggregate_cmd(
        root: Annotated[
            Path,
            typer.Argument(
                metavar="ROOT",
                help="results folder: ROOT/<group>/seed_<k>/ run folders (or one group, ROOT/seed_<k>/, or a sweep)",
            ),
        ],
        out: Annotated[
            Path | None,
            typer.Option(
                "--out", help="folder for aggregate.json, results.md and the figures (default: ROOT)"
            ),
        ] = None,
        pairs: Annotated[
            list[str] | None,
            typer.Option(
                "--compare",
                help="also give P(X > Y) for the groups X:Y, e.g. --compare continuous:discrete (repeatable)",
            ),
        ] = None,
        only: Annotated[
            list[str] | None,
            typer.Option(
                "--group",
                help="take only this group, NAME or NAME=LABEL (the label of its curve, bar and rows); "
                "repeatable, in the figures' order (default: every group)",
            ),
        ] = None,
        resamples: Annotated[
            int, typer.Option("--resamples", min=100, help="bootstrap resamples of every interval")
        ] = 10_000,
    ) -> None:
        """Final scores over seeds (mean, IQM, 95% bootstrap CI), probability of improvement, IQM learning curves."""
        # matplotlib, scipy: imported only when the command runs
        from flock.pipeline.aggregate import parse_group, parse_pair, run_aggregate

        result = run_aggregate(
            root, out, pairs=[parse_pair(p) for p in pairs or []], only=[parse_group(g) for g in only or []],
            n_resamples=resamples,
        )  # fmt: skip

        def interval(low: float, high: float, digits: int = 3) -> str:
            if not (math.isfinite(low) and math.isfinite(high)):
                return "CI n/a (fewer than 2 seeds)"
            return f"CI [{low:.{digits}f}, {high:.{digits}f}]"

        for name, g in result["groups"].items():
            s = g["summary"]
            typer.echo(
                f"{name}: {s['n']} seed{'s' if s['n'] != 1 else ''}, mean {s['mean']:.3f}, IQM {s['iqm']:.3f}, "
                f"{interval(s['ci_low'], s['ci_high'])}"
            )
        for c in result["comparisons"]:
            typer.echo(
                f"P({c['x']} > {c['y']}) = {c['poi']:.2f}, {interval(c['ci_low'], c['ci_high'], 2)}: {c['verdict']}"
            )
        for w in result["warnings"]:
            typer.echo(f"warning: {w}", err=True)
        typer.echo(f"aggregate: {(out or root) / 'results.md'}")
