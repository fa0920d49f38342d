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


#: The radii study's policies (``studies/dvc.yaml``), in table order: grid file name -> label.
RADII_POLICIES = {
    "fixed_online": "feed-forward fine-tuned, trained on the paper's fixed radii",
    "bc": "feed-forward BC",
    "offline": "feed-forward offline",
    "online": "feed-forward fine-tuned",
    "drqn_bc": "recurrent BC",
    "drqn_offline": "DRQN offline",
    "drqn_online": "DRQN fine-tuned",
    "observe_bc": "feed-forward BC, observing the radii",
    "observe_offline": "feed-forward offline, observing the radii",
    "observe_online": "feed-forward fine-tuned, observing the radii",
}


def radii_summary(grids: dict[str, dict], per_episode: dict[str, dict]) -> dict[str, object]:
    """One row per policy (grid mean, worst cell, paper cell, isolated steps) and the memory answer."""
    rows = {}
    for name, g in grids.items():
        paper = next(c for c in g["cells"] if (c["inner"], c["outer"]) == (3.0, 10.0))
        rows[name] = {
            "grid_mean": g["grid_mean"], "grid_worst": g["grid_worst"], "worst_cell": g["worst_cell"],
            "paper_cell": paper["normalized_score"], "isolated_fraction_grid": g["isolated_fraction_grid"],
            "isolated_fraction_paper_cell": paper["isolated_fraction"],
            "per_episode": per_episode.get(name, {}).get("normalized_score"),
        }  # fmt: skip
    answer: dict[str, object] = {}
    if "online" in rows and "drqn_online" in rows:
        ff, rec = rows["online"], rows["drqn_online"]
        answer = {
            "grid_mean_gain": rec["grid_mean"] - ff["grid_mean"],  # type: ignore[operator]
            "paper_cell_gain": rec["paper_cell"] - ff["paper_cell"],  # type: ignore[operator]
            "target_grid_mean_gain": 0.02,
            "target_paper_cell_within": 0.01,
        }
        if "observe_online" in rows:
            answer["observe_grid_mean_gain"] = rows["observe_online"]["grid_mean"] - ff["grid_mean"]  # type: ignore[operator]
    return {"rows": rows, "memory": answer}


def radii_table(summary: dict) -> str:
    """Markdown of :func:`radii_summary`."""
    lines = [
        "| policy | grid mean | worst cell (R_i, R_o) | paper cell (3, 10) | per-episode radii | isolated steps, grid | isolated, paper cell |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, label in RADII_POLICIES.items():
        r = summary["rows"].get(name)
        if r is None:
            continue
        pe = "" if r["per_episode"] is None else f"{r['per_episode']:.3f}"
        ri, ro = r["worst_cell"]
        lines.append(
            f"| {label} | {r['grid_mean']:.3f} | {r['grid_worst']:.3f} ({ri:g}, {ro:g}) | {r['paper_cell']:.3f} | {pe}"
            f" | {r['isolated_fraction_grid']:.3f} | {r['isolated_fraction_paper_cell']:.3f} |"
        )
    return "\n".join(lines)


def run_radii_report(root: Path, out: Path) -> Path:
    """The radii study's report from ``root/grid/``: ``out/radii.md``, ``out/radii.json`` and one heatmap per policy."""
    import json

    from flock.files import write_atomic
    from flock.pipeline.plots import plot_radii_grid

    folder = root / "grid"
    grids, per_episode = {}, {}
    for name in RADII_POLICIES:
        for table, suffix in ((grids, ""), (per_episode, "_per_episode")):
            path = folder / f"{name}{suffix}.json"
            if path.is_file():
                try:
                    table[name] = json.loads(path.read_text())
                except (OSError, ValueError) as exc:
                    raise FlockError(f"{path}: not a readable result ({exc.__class__.__name__})") from None
    if not grids:
        raise FlockError(f"{folder}: no radii grids (flock evaluate --radii-grid --json {folder}/NAME.json)")
    for name, g in grids.items():
        if "cells" not in g:
            raise FlockError(f"{folder / name}.json: not a radii grid (flock evaluate --radii-grid)")
    out.mkdir(parents=True, exist_ok=True)
    summary = radii_summary(grids, per_episode)
    figures = []
    for name, g in grids.items():
        plot_radii_grid(g, out / f"grid_{name}.png", RADII_POLICIES[name])
        figures.append(f"![{RADII_POLICIES[name]}](grid_{name}.png)")
    mem = summary["memory"]
    text = [
        "# Variable radii and memory (SPEC 8, 9)",
        "",
        "Every policy below except the first trained on worlds whose radii are drawn per episode. Scores are",
        "normalised per cell (that cell's random 0, a* 1), each cell on the same evaluation worlds. One training",
        "seed per row: differences of a few thousandths are within the seed-to-seed spread.",
        "",
        radii_table(summary),
        "",
    ]
    if mem:
        text += [
            f"**Does memory help?** DRQN fine-tuned minus feed-forward fine-tuned: {mem['grid_mean_gain']:+.3f} in grid "
            f"mean (target +0.02), {mem['paper_cell_gain']:+.3f} on the paper's cell (target: no worse than -0.01)."
            + (
                f" Observing the radii gives {mem['observe_grid_mean_gain']:+.3f}: what memory could recover."
                if "observe_grid_mean_gain" in mem
                else ""
            ),
            "",
        ]
    text += figures
    write_atomic(out / "radii.json", json.dumps(summary, indent=2) + "\n")
    path = out / "radii.md"
    write_atomic(path, "\n".join(text) + "\n")
    return path
