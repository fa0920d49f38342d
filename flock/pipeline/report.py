"""``flock report``: the pipeline's Markdown report from the evaluation and training outputs."""

from __future__ import annotations

from pathlib import Path

from flock.errors import FlockError

STAGES = ("bc", "offline", "online", "online_scratch", "online_scratch_dqn", "cbc", "td3bc", "td3", "ddpg_scratch")


def run_report(root: Path, out: Path, cfg, strip_policy: str | None = None) -> Path:
    """Collect ``root/evaluate/*.json`` and ``root/<stage>/`` outputs into ``out/report.md``."""
    from flock.pipeline.common import make_policy
    from flock.pipeline.plots import POLICY_LABELS, build_report

    evaluations = {
        n: root / "evaluate" / f"{n}.json"
        for n in POLICY_LABELS
        if (root / "evaluate" / f"{n}.json").is_file()
    }
    curves = {s: root / s / "curve.csv" for s in STAGES}
    metrics = {s: root / s / "metrics.json" for s in STAGES}
    recordings = {
        name: root / f"{folder}.rrd"
        for name, folder in (("dataset", "dataset"), ("dataset (continuous)", "dataset_continuous"))
        if (root / f"{folder}.rrd").is_file()
    }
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
