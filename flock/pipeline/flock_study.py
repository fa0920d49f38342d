"""The flock study's report: policies trained with k learners, every one deployed as a flock (docs/many_learners.md).

The study (``studies/dvc.yaml``, stages ``flock_*``) trains each algorithm with k learners in its
worlds, k in {1, 3, 10}, and scores every seed's policy as the same number of learners (10) on the
evaluation worlds into ``ROOT/<algo>_k<k>/seed_<s>.json`` (``flock evaluate --set env.learners=10
--each``). ``ROOT/reference/`` holds the deterministic rows: the all-Reynolds flock (``boids.json``)
and the experts acting as the same flock (``expert.json``, ``expert_continuous.json``). The
training curves are read beside each evaluated checkpoint (its ``curve.csv``).

:func:`run_flock_report` writes ``report.json``, ``report.md`` and two figures: the deployed
scores per algorithm and k, and the training curves of the stages that evaluate while they train.
"""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from flock.errors import FlockError
from flock.files import save_figure, write_atomic
from flock.pipeline.plots import _mpl, read_curve, score_axis
from flock.stats import compare_runs, curve_band, summarize

#: The flock measures compared with the all-Reynolds flock (docs/many_learners.md, rule 7), and their labels.
FLOCK_COLUMNS = {
    "flock_polarization": "polarization",
    "largest_cluster_fraction": "largest cluster",
    "flock_isolated_fraction": "isolated",
    "flock_separation_violations": "separation",
    "nearest_neighbour_distance": "nearest neighbour",
}
#: Algorithm names as the report writes them, in table order.
ALGO_LABELS = {
    "bc": "BC",
    "offline": "Double DQN, offline",
    "online": "Double DQN, fine-tuned",
    "onlinews": "Double DQN, fine-tuned, one update per world-step",
    "cbc": "continuous BC",
    "td3bc": "TD3+BC",
    "td3": "TD3, fine-tuned",
}
#: Variants compared with their algorithm at the same k: one update per world-step against one per learner-step.
VARIANTS = {"onlinews": "online"}
#: Group suffixes: the same algorithm and k on other data (``x10``: ten times the learner-steps), compared
#: with the plain group, with one learner, and with one learner on the same data.
SUFFIXES = {"x10": "ten times the steps"}
_GROUP = re.compile(r"^(?P<algo>[a-z0-9]+)_k(?P<k>\d+)(?:_(?P<suffix>[a-z0-9]+))?$")
_SEED = re.compile(r"^seed_(\d+)\.json$")
REFERENCES = {"boids": "every member a boid", "expert": "a*", "expert_continuous": "a*_c"}


def read_groups(root: Path) -> dict[str, dict[str, Any]]:
    """Every ``<algo>_k<k>`` group of deployed evaluations: its algorithm, k and per-seed results."""
    if not root.is_dir():
        raise FlockError(f"{root}: no such folder (the flock study's deployed evaluations)")
    groups = {}
    for folder in sorted(root.iterdir()):
        m = _GROUP.match(folder.name)
        if not m or not folder.is_dir() or (m.group("suffix") and m.group("suffix") not in SUFFIXES):
            continue
        seeds = {}
        for path in sorted(folder.iterdir()):
            s = _SEED.match(path.name)
            if s:
                seeds[int(s.group(1))] = _read_json(path)
        if seeds:
            groups[folder.name] = {
                "algo": m.group("algo"),
                "k": int(m.group("k")),
                "suffix": m.group("suffix") or "",
                "seeds": dict(sorted(seeds.items())),
            }
    if not groups:
        raise FlockError(f"{root}: no <algo>_k<k>/seed_<s>.json evaluations; run the flock study first")
    learners = {r["learners"] for g in groups.values() for r in g["seeds"].values()}
    if len(learners) != 1:
        raise FlockError(f"{root}: the deployed evaluations mix flocks of {sorted(learners)} learners")
    return groups


def _read_json(path: Path) -> dict[str, Any]:
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise FlockError(f"{path}: not a readable evaluation ({exc})") from None
    if not isinstance(value, dict) or "normalized_score" not in value and "flock_polarization" not in value:
        raise FlockError(f"{path}: not an evaluation written by flock evaluate --json")
    return value


def summarize_groups(groups: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per group: the deployed score and every flock measure over seeds (IQM, 95% interval)."""
    out = {}
    for name, g in groups.items():
        runs = list(g["seeds"].values())
        out[name] = {
            "algo": g["algo"],
            "k": g["k"],
            "suffix": g["suffix"],
            "seeds": list(g["seeds"]),
            "score": summarize([r["normalized_score"] for r in runs]),
            **{key: summarize([r[key] for r in runs]) for key in FLOCK_COLUMNS},
        }
    return out


def comparisons(groups: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """P(X > Y) of the deployed score: every algorithm at k above one against one learner, each
    variant against its algorithm at the same k, and a group on other data against both."""
    out = []
    for name, g in groups.items():
        bases = [f"{g['algo']}_k1"] if g["k"] > 1 else []
        if g["algo"] in VARIANTS:
            bases = [f"{VARIANTS[g['algo']]}_k{g['k']}"]
        if g["suffix"]:
            same = [f"{g['algo']}_k1_{g['suffix']}"] if g["k"] > 1 else []
            bases = list(dict.fromkeys([f"{g['algo']}_k{g['k']}", f"{g['algo']}_k1", *same]))
        for base in bases:
            if base not in groups:
                continue
            x = [r["normalized_score"] for r in g["seeds"].values()]
            y = [r["normalized_score"] for r in groups[base]["seeds"].values()]
            out.append({"x": name, "y": base, **compare_runs(x, y)})
    return out


def against_boids(
    summary: dict[str, dict[str, Any]], boids: dict[str, Any] | None
) -> dict[str, dict[str, str]]:
    """Per group and flock measure: ``as boids`` when the boids' value lies in the group's interval, else above or below."""
    if boids is None:
        return {}
    out: dict[str, dict[str, str]] = {}
    for name, s in summary.items():
        out[name] = {}
        for key in FLOCK_COLUMNS:
            lo, hi, ref = s[key]["ci_low"], s[key]["ci_high"], boids[key]
            out[name][key] = "as boids" if lo <= ref <= hi else ("above" if lo > ref else "below")
    return out


def _fmt(s: dict[str, Any], digits: int = 3) -> str:
    if np.isnan(s["ci_low"]):
        return f"{s['iqm']:.{digits}f}"
    return f"{s['iqm']:.{digits}f} [{s['ci_low']:.{digits}f}, {s['ci_high']:.{digits}f}]"


def _order(summary: dict[str, dict[str, Any]]) -> list[str]:
    rank = {a: i for i, a in enumerate(ALGO_LABELS)}
    return sorted(
        summary,
        key=lambda n: (rank.get(summary[n]["algo"], len(rank)), summary[n]["k"], summary[n]["suffix"]),
    )


def _trained_with(s: dict[str, Any]) -> str:
    return f"k = {s['k']}" + (f", {SUFFIXES[s['suffix']]}" if s["suffix"] else "")


def report_markdown(
    summary: dict[str, dict[str, Any]], refs: dict[str, dict[str, Any]], pairs: list[dict[str, Any]],
    boids_cmp: dict[str, dict[str, str]], learners: int,
) -> str:  # fmt: skip
    """The report's text: the deployed table, the references, the comparisons."""
    cols = " | ".join(FLOCK_COLUMNS.values())
    lines = [
        f"# The flock study: trained with k learners, deployed as {learners}",
        "",
        f"Every policy acts for all {learners} learners of the evaluation worlds. Rows of trained policies: "
        "the IQM over seeds with its 95% percentile-bootstrap interval; the reference rows are deterministic.",
        "",
        f"| policy | trained with | seeds | score | {cols} |",
        "|---|---:|---:|---:|" + "---:|" * len(FLOCK_COLUMNS),
    ]
    for key, label in REFERENCES.items():
        if key in refs:
            r = refs[key]
            score = "" if key == "boids" else f"{r['normalized_score']:.3f}"
            who = "" if key == "boids" else f"{r['learners']} learners"
            vals = " | ".join(f"{r[c]:.3f}" for c in FLOCK_COLUMNS)
            lines.append(f"| {label} | {who} | | {score} | {vals} |")
    for name in _order(summary):
        s = summary[name]
        label = ALGO_LABELS.get(s["algo"], s["algo"])
        vals = " | ".join(_fmt(s[c]) for c in FLOCK_COLUMNS)
        lines.append(f"| {label} | {_trained_with(s)} | {len(s['seeds'])} | {_fmt(s['score'])} | {vals} |")
    if pairs:
        lines += ["", "## Training as a flock against training alone", "",
                  "| X | Y | P(X > Y) | 95% interval | |", "|---|---|---:|---:|---|"]  # fmt: skip
        for p in pairs:
            verdict = "noise" if not p["significant"] else ("X higher" if p["ci_low"] > 0.5 else "Y higher")
            lines.append(
                f"| {p['x']} | {p['y']} | {p['poi']:.2f} | [{p['ci_low']:.2f}, {p['ci_high']:.2f}] | {verdict} |"
            )
    if boids_cmp:
        lines += ["", "## Against the all-Reynolds flock", "",
                  "Where the boids' value lies inside a policy's interval: as boids; else above or below it.", "",
                  f"| policy | trained with | {cols} |", "|---|---:|" + "---|" * len(FLOCK_COLUMNS)]  # fmt: skip
        for name in _order(summary):
            s = summary[name]
            cells = " | ".join(boids_cmp[name][c] for c in FLOCK_COLUMNS)
            lines.append(f"| {ALGO_LABELS.get(s['algo'], s['algo'])} | {_trained_with(s)} | {cells} |")
    return "\n".join(lines) + "\n"


def plot_scores(
    summary: dict[str, dict[str, Any]], refs: dict[str, dict[str, Any]], path: Path, learners: int
) -> None:
    """Deployed score per algorithm, one bar per k with its interval."""
    plt = _mpl()
    algos = [a for a in ALGO_LABELS if any(s["algo"] == a for s in summary.values())]
    series = sorted({(s["k"], s["suffix"]) for s in summary.values()})
    fig, ax = plt.subplots(figsize=(11, 4))
    width = 0.8 / max(len(series), 1)
    values = []
    for j, (k, suffix) in enumerate(series):
        xs, ys, lo, hi = [], [], [], []
        for i, a in enumerate(algos):
            s = summary.get(f"{a}_k{k}" + (f"_{suffix}" if suffix else ""))
            if s is None:
                continue
            xs.append(i + (j - (len(series) - 1) / 2) * width)
            ys.append(s["score"]["iqm"])
            lo.append(s["score"]["iqm"] - s["score"]["ci_low"])
            hi.append(s["score"]["ci_high"] - s["score"]["iqm"])
        values += ys
        label = "trained with " + _trained_with({"k": k, "suffix": suffix})
        ax.bar(xs, ys, width, yerr=np.nan_to_num([lo, hi]), capsize=3, label=label)
    for key, style in (("expert", ":"), ("expert_continuous", "--")):
        if key in refs:
            ax.axhline(refs[key]["normalized_score"], color="k", ls=style, lw=0.8, label=REFERENCES[key])
            values.append(refs[key]["normalized_score"])
    ax.set_xticks(range(len(algos)), [textwrap.fill(ALGO_LABELS[a], 16) for a in algos], fontsize=8)
    finite = np.array(values)[np.isfinite(values)]
    ax.set_ylim(min(0.95, np.floor((finite.min() - 0.01) * 100) / 100), max(1.02, finite.max() + 0.01))
    ax.set_ylabel(f"normalized score as {learners} learners")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    ax.set_title(f"Deployed as {learners} learners (IQM over seeds, 95% interval)", fontsize=9)
    fig.subplots_adjust(left=0.07, right=0.78, bottom=0.2)
    save_figure(fig, path)


def plot_curves(groups: dict[str, dict[str, Any]], summary: dict[str, dict[str, Any]], path: Path) -> bool:
    """The fine-tuning stages' training curves (each evaluated as it trains: k learners), IQM over seeds.

    A curve is the ``curve.csv`` beside each evaluated checkpoint (paths relative to the current folder).
    """
    plt = _mpl()
    tuned = [n for n in _order(summary) if summary[n]["algo"] in ("online", "onlinews", "td3")]
    if not tuned:
        return False
    fig, ax = plt.subplots(figsize=(11, 4))
    values = []
    for name in tuned:
        found = [Path(r["policy"]).parent / "curve.csv" for r in groups[name]["seeds"].values()]
        curves = [read_curve(p) for p in found if p.is_file()]
        curves = [c for c in curves if "eval_score" in c]
        if not curves:
            continue
        n = min(len(c["step"]) for c in curves)
        mid, lo, hi = curve_band(np.stack([c["eval_score"][:n] for c in curves]))
        steps = curves[0]["step"][:n]
        s = summary[name]
        line = ax.plot(steps, mid, label=f"{ALGO_LABELS.get(s['algo'], s['algo'])}, {_trained_with(s)}")[0]
        ax.fill_between(
            steps, np.nan_to_num(lo, nan=mid), np.nan_to_num(hi, nan=mid), color=line.get_color(), alpha=0.2
        )
        values.append(mid)
    if not values:
        plt.close(fig)
        return False
    ax.set_ylim(*score_axis(np.concatenate(values), floor=0.5))
    ax.set_xlabel("learner-steps")
    ax.set_ylabel("normalized score (k learners)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    ax.set_title(
        "Fine-tuning with k learners, each evaluated as it trains (IQM over seeds, 95% band)", fontsize=9
    )
    fig.subplots_adjust(left=0.07, right=0.66, bottom=0.13)
    save_figure(fig, path)
    return True


def run_flock_report(root: str | Path, out: str | Path) -> Path:
    """Read the study's runs under ``root`` and write its report into ``out``; returns ``out/report.md``."""
    root, out = Path(root), Path(out)
    groups = read_groups(root)
    learners = next(iter(groups.values()))["seeds"]
    learners = next(iter(learners.values()))["learners"]
    refs = {k: _read_json(p) for k in REFERENCES if (p := root / "reference" / f"{k}.json").is_file()}
    summary = summarize_groups(groups)
    pairs = comparisons(groups)
    boids_cmp = against_boids(summary, refs.get("boids"))
    out.mkdir(parents=True, exist_ok=True)
    result = {
        "learners": learners,
        "groups": summary,
        "references": refs,
        "comparisons": pairs,
        "against_boids": boids_cmp,
    }
    write_atomic(out / "report.json", json.dumps(result, indent=2, default=float) + "\n")
    plot_scores(summary, refs, out / "scores.png", learners)
    plot_curves(groups, summary, out / "curves.png")
    md = out / "report.md"
    write_atomic(md, report_markdown(summary, refs, pairs, boids_cmp, learners))
    return md
