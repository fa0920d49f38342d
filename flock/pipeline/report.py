"""``flock report``: the pipeline's Markdown report from the evaluation and training outputs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from flock.errors import FlockError
from flock.pipeline.common import ParamsOpt, SetOpt, guarded, resolve_config

STAGES = ("bc", "offline", "online", "online_scratch")


def run_report(root: Path, out: Path, cfg, strip_policy: str | None = None) -> Path:
    """Collect ``root/evaluate/*.json`` and ``root/<stage>/`` outputs into ``out/report.md``."""
    from flock.policy import make_policy
    from flock.report import POLICY_LABELS, build_report

    evaluations = {
        n: root / "evaluate" / f"{n}.json"
        for n in POLICY_LABELS
        if (root / "evaluate" / f"{n}.json").is_file()
    }
    curves = {s: root / s / "curve.csv" for s in STAGES}
    metrics = {s: root / s / "metrics.json" for s in STAGES}
    recordings = {"dataset": root / "dataset.rrd"} if (root / "dataset.rrd").is_file() else {}
    recordings.update({s: root / s / "run.rrd" for s in STAGES if (root / s / "run.rrd").is_file()})
    recordings.update(
        {
            f"evaluate {n}": root / "evaluate" / f"{n}.rrd"
            for n in POLICY_LABELS
            if (root / "evaluate" / f"{n}.rrd").is_file()
        }
    )
    if not evaluations:
        raise FlockError(
            f"{root / 'evaluate'}: no evaluation results (flock evaluate --json {root}/evaluate/NAME.json)"
        )
    if strip_policy is None:
        strip_policy = (
            str(root / "online" / "model.pt") if (root / "online" / "model.pt").is_file() else "expert"
        )
    policy = make_policy(strip_policy, seed=cfg.evaluate.seed)
    return build_report(
        cfg, evaluations, curves, out, strip_policy=policy, recordings=recordings, stage_metrics=metrics
    )


def register(app: typer.Typer) -> None:
    """Add ``report`` to the CLI."""

    @app.command("report")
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
        params: ParamsOpt = None,
        set_: SetOpt = None,
    ) -> None:
        """Write the results table, the learning curves (paper Figure 3) and a frame strip (Figure 4)."""
        cfg = resolve_config(params, set_)
        path = run_report(root, out, cfg, strip_policy)
        typer.echo(f"report: {path}")
