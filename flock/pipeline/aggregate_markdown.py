"""``results.md`` of ``flock aggregate``: the table over seeds, the flock metrics, the probability of improvement, the figures.

It only formats what :func:`flock.pipeline.aggregate.aggregate` and
:func:`flock.pipeline.aggregate.compare` computed; nothing here reads a run folder.
"""

from __future__ import annotations

import math
from typing import Any

from flock.stats import CONFIDENCE, N_RESAMPLES, SEED


def _num(v: float, digits: int = 3) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _interval(low: float, high: float, digits: int = 3) -> str:
    if low is None or not (math.isfinite(low) and math.isfinite(high)):
        return "n/a"
    return f"[{low:.{digits}f}, {high:.{digits}f}]"


def _scores_table(agg: dict[str, dict[str, Any]], ci: str, n_resamples: int, seed: int) -> list[str]:
    """The heading, what the numbers are, and one row per group: seeds, mean, IQM and its interval."""
    episodes = sorted({e for g in agg.values() for e in g["episodes"] if e is not None})
    on = f"{episodes[0]} evaluation episodes" if len(episodes) == 1 else "the evaluation worlds"
    parts = [
        "# Results over seeds",
        "",
        f"Final normalized score of each training seed on {on}, over seeds. IQM: interquartile mean "
        f"(the mean of the middle 50% of the seeds). {ci}: percentile bootstrap of the IQM over seeds "
        f"({n_resamples:,} resamples, generator seed {seed}).",
        "",
        f"| policy | seeds | mean | IQM | {ci} |",
        "|---|---:|---:|---:|---|",
    ]
    few = False
    for entry in agg.values():
        s = entry["summary"]
        few |= s["n"] < 2
        parts.append(
            f"| {entry['label']} | {s['n']} | {_num(s['mean'])} | {_num(s['iqm'])} "
            f"| {_interval(s['ci_low'], s['ci_high'])} |"
        )
    if few:
        parts += ["", "n/a: with fewer than 2 seeds the interval is undefined."]
    return parts


#: How ``results.md`` names the flock metrics of an evaluation, in table order; the keys are the metrics
#: :func:`flock.pipeline.aggregate.aggregate` summarizes.
METRIC_NAMES = {
    "neighbour_fraction": "neighbour fraction",
    "alignment": "alignment",
    "polarization": "polarization",
    "separation_violations": "separation violations",
    "expert_agreement": "agreement with a*",
}


def _metrics_section(agg: dict[str, dict[str, Any]], ci: str) -> list[str]:
    """One row per group: the IQM and interval over seeds of each flock metric every group has."""
    names = [m for m in METRIC_NAMES if agg and all(m in g.get("metrics", {}) for g in agg.values())]
    if not names:
        return []
    parts = [
        "", "## Flock metrics", "",
        "The same evaluations' flock metrics (docs/spec.md, section 6): the IQM over seeds and its "
        f"{ci} in brackets. Separation violations: the fraction of steps with a neighbour closer than R_i / 3.",
        "",
        "| policy | " + " | ".join(METRIC_NAMES[m] for m in names) + " |",
        "|---|" + "---:|" * len(names),
    ]  # fmt: skip
    for entry in agg.values():
        cells = [
            f"{_num(entry['metrics'][m]['iqm'])} {_interval(entry['metrics'][m]['ci_low'], entry['metrics'][m]['ci_high'])}"
            for m in names
        ]
        parts.append(f"| {entry['label']} | " + " | ".join(cells) + " |")
    return parts


def _improvement_section(
    agg: dict[str, dict[str, Any]], comparisons: list[dict[str, Any]], ci: str, confidence: float
) -> list[str]:
    """The probability-of-improvement table, one row per compared pair."""
    parts = ["", "## Probability of improvement", ""]
    if not comparisons:
        return [*parts, "No comparison: none of the compared pairs of groups are both present."]
    parts += [
        "P(X > Y): the probability that a run of X scores higher than a run of Y, ties counting 1/2 "
        f"(Agarwal et al. 2021); {ci}: percentile bootstrap, the seeds of X and of Y resampled "
        f"separately. The difference is real at {confidence:.0%} when the interval excludes 0.5.",
        "",
        f"| X | Y | seeds (X, Y) | P(X > Y) | {ci} | verdict |",
        "|---|---|---:|---:|---|---|",
    ]
    for c in comparisons:
        verdict = c["verdict"]
        if c["better"] is not None:
            verdict += f": {agg[c['better']]['label']} scores higher"
        parts.append(
            f"| {agg[c['x']]['label']} | {agg[c['y']]['label']} | {c['n_x']}, {c['n_y']} "
            f"| {_num(c['poi'], 2)} | {_interval(c['ci_low'], c['ci_high'], 2)} | {verdict} |"
        )
    return parts


def _figures_section(agg: dict[str, dict[str, Any]], ci: str) -> list[str]:
    """The learning curves (and the seeds they leave out) and the final scores' figure."""
    parts = ["", "## Learning curves", ""]
    left = [
        f"{entry['label']} {seed_name} ({why})"
        for entry in agg.values()
        if entry["curve"] is not None
        for seed_name, why in entry["curve"]["left_out"].items()
    ]
    parts += [
        f"IQM over seeds of the normalized score at each evaluation during training, with its {ci} band "
        "(those evaluations use fewer episodes than the final score); a seed that stopped early (BC's "
        "early stopping) counts up to its last evaluation.",
        "",
    ]
    if left:
        parts += ["Left out of the curves: " + "; ".join(left) + ".", ""]
    return [
        *parts,
        "![learning curves](learning_curves.png)",
        "",
        "## Final scores",
        "",
        f"IQM with its {ci} (bar), the mean (|) and each seed (dots).",
        "",
        "![scores](scores.png)",
        "",
    ]


def results_markdown(
    agg: dict[str, dict[str, Any]],
    comparisons: list[dict[str, Any]],
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
    warnings: list[str] | None = None,
) -> str:
    """``results.md``: the table of groups, their flock metrics, the probability-of-improvement table and the figures."""
    ci = f"{confidence:.0%} CI"
    parts = _scores_table(agg, ci, n_resamples, seed)
    for w in warnings or []:
        parts += ["", f"Warning: {w}."]
    parts += _metrics_section(agg, ci)
    parts += _improvement_section(agg, comparisons, ci, confidence)
    parts += _figures_section(agg, ci)
    return "\n".join(parts)
