"""``flock report``: the pipeline's Markdown report from the evaluation and training outputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flock.errors import FlockError

STAGES = (
    "bc",
    "offline",
    "online",
    "online_scratch",
    "online_scratch_dqn",
    "cbc",
    "td3bc",
    "td3",
    "ddpg_scratch",
)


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
    "drqn_online_wsrl": "DRQN fine-tuned, WSRL (drqn.finetune_method wsrl)",
    "drqn_online_wsrl_slow": "DRQN fine-tuned, WSRL, lr 3e-5",
    "drqn_online_wsrl_greedy": "DRQN fine-tuned, WSRL, epsilon 0.01 and no CQL term",
    "drqn_online_calql": "DRQN fine-tuned, Cal-QL (drqn.finetune_method calql)",
    "drqn_online_slow": "DRQN fine-tuned, lr 3e-5",
    "drqn_online_cql1": "DRQN fine-tuned, CQL weight 1",
    "gru_bc": "recurrent BC, GRU",
    "gru_offline": "DRQN offline, GRU",
    "gru_online": "DRQN fine-tuned, GRU",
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


def radii_seed_summary(grids: dict[str, list[dict]]) -> dict[str, object]:
    """Over each policy's training seeds: IQM and 95% interval of grid mean, worst cell and paper cell (docs/spec.md, section 10).

    ``grids`` maps a policy to one grid per seed. The memory answer compares DRQN
    fine-tuned with feed-forward fine-tuned: the IQM gains and the probability
    that a DRQN seed beats a feed-forward one, with its interval.
    """
    from flock.stats import compare_runs, summarize

    rows: dict[str, dict] = {}
    for name, seeds in grids.items():
        paper = [next(c for c in g["cells"] if (c["inner"], c["outer"]) == (3.0, 10.0)) for g in seeds]
        rows[name] = {
            "seeds": len(seeds),
            "grid_mean": summarize([g["grid_mean"] for g in seeds]),
            "grid_worst": summarize([g["grid_worst"] for g in seeds]),
            "paper_cell": summarize([c["normalized_score"] for c in paper]),
            "isolated_fraction_grid": float(np.mean([g["isolated_fraction_grid"] for g in seeds])),
            "isolated_fraction_paper_cell": float(np.mean([c["isolated_fraction"] for c in paper])),
        }
    answer: dict[str, object] = {}
    if "online" in rows and "drqn_online" in rows:
        ff, rec = rows["online"], rows["drqn_online"]

        def values(row: dict, key: str) -> list[float]:
            return row[key]["values"]

        answer = {
            "grid_mean_gain": rec["grid_mean"]["iqm"] - ff["grid_mean"]["iqm"],
            "paper_cell_gain": rec["paper_cell"]["iqm"] - ff["paper_cell"]["iqm"],
            "grid_mean_poi": compare_runs(values(rec, "grid_mean"), values(ff, "grid_mean")),
            "paper_cell_poi": compare_runs(values(rec, "paper_cell"), values(ff, "paper_cell")),
            "target_grid_mean_gain": 0.02,
            "target_paper_cell_within": 0.01,
        }
        if "observe_online" in rows:
            answer["observe_grid_mean_gain"] = (
                rows["observe_online"]["grid_mean"]["iqm"] - ff["grid_mean"]["iqm"]
            )
    return {"rows": rows, "memory": answer, "finetuning": finetuning_answer(rows)}


def finetuning_answer(rows: dict[str, dict]) -> dict[str, dict]:
    """Each fine-tuned policy (``<chain>online...``) against the offline policy it started from
    (``<chain>offline``): the IQM gain in grid mean and P(a fine-tuned seed beats an offline one)."""
    from flock.stats import compare_runs

    out = {}
    for name, row in rows.items():
        start = name.split("online")[0] + "offline" if "online" in name else None
        if start in rows:
            base = rows[start]["grid_mean"]
            out[name] = {
                "start": start,
                "grid_mean_gain": row["grid_mean"]["iqm"] - base["iqm"],
                "grid_mean_poi": compare_runs(row["grid_mean"]["values"], base["values"]),
            }
    return out


def radii_seed_table(summary: dict) -> str:
    """Markdown of :func:`radii_seed_summary`: IQM [95% CI] over seeds."""

    def cell(s: dict) -> str:
        return f"{s['iqm']:.3f} [{s['ci_low']:.3f}, {s['ci_high']:.3f}]"

    lines = [
        "| policy | seeds | grid mean | worst cell | paper cell (3, 10) | isolated steps, grid | isolated, paper cell |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, label in RADII_POLICIES.items():
        r = summary["rows"].get(name)
        if r is not None:
            lines.append(
                f"| {label} | {r['seeds']} | {cell(r['grid_mean'])} | {cell(r['grid_worst'])} | {cell(r['paper_cell'])}"
                f" | {r['isolated_fraction_grid']:.3f} | {r['isolated_fraction_paper_cell']:.3f} |"
            )
    return "\n".join(lines)


def _mean_grid(seeds: list[dict]) -> dict:
    """The cell-by-cell mean of a policy's seed grids, shaped like one grid (for its heatmap)."""
    cells = [
        {**c, "normalized_score": float(np.mean([g["cells"][i]["normalized_score"] for g in seeds]))}
        for i, c in enumerate(seeds[0]["cells"])
    ]
    scores = [c["normalized_score"] for c in cells]
    return {**seeds[0], "cells": cells, "grid_mean": float(np.mean(scores)), "grid_worst": float(min(scores))}


def _read_grid(path: Path) -> dict:
    grid = _read_result(path)
    if not isinstance(grid, dict) or "cells" not in grid:
        raise FlockError(f"{path}: not a radii grid (flock evaluate --radii-grid)")
    return grid


def run_radii_report(root: Path, out: Path) -> Path:
    """The radii study's report from ``root/grid/``: ``out/radii.md``, ``out/radii.json`` and one heatmap per policy.

    ``grid/NAME.json`` is one training seed's grid (and ``grid/NAME_per_episode.json``
    its score on per-episode radii); ``grid/NAME/seed_<k>.json`` are a policy's seeds,
    summarised by IQM and 95% intervals (:func:`radii_seed_summary`).
    """
    import json

    from flock.files import write_atomic
    from flock.pipeline.plots import plot_radii_grid

    grids, per_episode, seeded = _radii_inputs(root / "grid")
    out.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, g in (grids or {k: _mean_grid(v) for k, v in seeded.items()}).items():
        title = RADII_POLICIES[name] + (f", mean of {len(seeded[name])} seeds" if seeded else "")
        plot_radii_grid(g, out / f"grid_{name}.png", title)
        figures.append(f"![{RADII_POLICIES[name]}](grid_{name}.png)")
    if seeded:
        summary = radii_seed_summary(seeded)
        table = radii_seed_table(summary)
        seeds_line = (
            "Each row is a set of training seeds: the IQM of its final scores with the 95% percentile-bootstrap",
            "interval (docs/spec.md, section 10); with three to five seeds the interval spans most of the seeds' range.",
        )
    else:
        summary = radii_summary(grids, per_episode)
        table = radii_table(summary)
        seeds_line = (
            "One training seed per row (a single-seed result): differences of a few thousandths are within the",
            "seed-to-seed spread.",
        )
    text = _radii_text(summary, table, seeds_line)
    text += figures
    write_atomic(out / "radii.json", json.dumps(summary, indent=2) + "\n")
    path = out / "radii.md"
    write_atomic(path, "\n".join(text) + "\n")
    return path


def _radii_inputs(folder: Path) -> tuple[dict, dict, dict]:
    """The one-seed grids, their per-episode results and the seeded grids under ``folder``; one layout only."""
    grids: dict = {}
    per_episode: dict = {}
    seeded: dict = {}
    for name in RADII_POLICIES:
        for table, suffix in ((grids, ""), (per_episode, "_per_episode")):
            path = folder / f"{name}{suffix}.json"
            if path.is_file():
                table[name] = _read_grid(path) if not suffix else _read_result(path)
        files = sorted((folder / name).glob("seed_*.json"), key=lambda p: int(p.stem.split("_")[1]))
        if files:
            seeded[name] = [_read_grid(p) for p in files]
    if not grids and not seeded:
        raise FlockError(
            f"{folder}: no radii grids (flock evaluate --radii-grid --json {folder}/NAME.json, or NAME/seed_K.json)"
        )
    if grids and seeded:
        raise FlockError(
            f"{folder}: holds both one-seed grids (NAME.json) and seed folders (NAME/); keep one layout"
        )
    return grids, per_episode, seeded


def _radii_text(summary: dict, table: str, seeds_line: tuple[str, ...]) -> list[str]:
    """radii.md's lines before its figures: the heading, the table and the answer on memory."""
    mem = summary["memory"]
    text = [
        "# Variable radii and memory (docs/spec.md, sections 8 and 9)",
        "",
        "Every policy below except the fixed-radius one trained on worlds whose radii are drawn per episode. Scores",
        "are normalised per cell (that cell's random 0, a* 1), each cell on the same evaluation worlds.",
        *seeds_line,
        "",
        table,
        "",
    ]
    if mem:
        poi = mem.get("grid_mean_poi")
        text += [
            f"**Does memory help?** DRQN fine-tuned minus feed-forward fine-tuned: {mem['grid_mean_gain']:+.3f} in grid "
            f"mean (target +0.02), {mem['paper_cell_gain']:+.3f} on the paper's cell (target: no worse than -0.01)."
            + (
                f" P(a DRQN seed beats a feed-forward seed in grid mean) = {poi['poi']:.2f} "
                f"[{poi['ci_low']:.2f}, {poi['ci_high']:.2f}]."
                if poi
                else ""
            )
            + (
                f" Observing the radii gives {mem['observe_grid_mean_gain']:+.3f}: what memory could recover."
                if "observe_grid_mean_gain" in mem
                else ""
            ),
            "",
        ]
    for name, ft in summary.get("finetuning", {}).items():
        poi = ft["grid_mean_poi"]
        text.append(
            f"- {RADII_POLICIES[name]} against {RADII_POLICIES[ft['start']]}: {ft['grid_mean_gain']:+.3f} in grid mean,"
            f" P(fine-tuned > offline) = {poi['poi']:.2f} [{poi['ci_low']:.2f}, {poi['ci_high']:.2f}]"
        )
    if summary.get("finetuning"):
        text.append("")
    return text


def _read_result(path: Path) -> dict:
    import json

    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise FlockError(f"{path}: not a readable result ({exc.__class__.__name__})") from None
