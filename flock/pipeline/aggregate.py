"""Results over seeds (docs/spec.md, section 10): one summary per group of seeded runs, and their comparisons.

A results folder holds groups of runs, one run folder per training seed::

    ROOT/<group>/seed_<k>/     metrics.json, curve.csv, config.yaml (a usual run folder)
                               evaluation.json (its final score on the evaluation worlds:
                               flock.pipeline.common.write_evaluation, or flock evaluate --json)

``ROOT`` may also be one group (``ROOT/seed_<k>/``), or a sweep folder (``sweep.json`` at its top,
the same layout below it). :func:`aggregate` reads the final normalized scores and the training
curves; :func:`compare` gives the probability of improvement of named pairs of groups;
:func:`run_aggregate` writes ``aggregate.json``, ``results.md``, ``learning_curves.png`` and
``scores.png`` (:mod:`flock.pipeline.aggregate_markdown` writes ``results.md``'s text). Every
bootstrap is seeded, so the same folder gives the same files.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flock.config.seeds import folder_seed
from flock.errors import FlockError
from flock.files import save_figure, write_atomic
from flock.pipeline.aggregate_markdown import METRIC_NAMES, results_markdown
from flock.pipeline.common import EVALUATION_FILE
from flock.pipeline.plots import POLICY_LABELS, _mpl, read_curve, score_axis
from flock.stats import CONFIDENCE, N_RESAMPLES, SEED, compare_runs, curve_band, summarize

#: The headline comparisons (X, Y) of docs/spec.md, section 10, as the pipeline names its stages; each is made
#: when both groups exist. Later ones (continuous vs discrete, recurrent vs feed-forward) are passed
#: to :func:`compare` by name.
HEADLINE_PAIRS: tuple[tuple[str, str], ...] = (
    ("online", "offline"),
    ("offline", "bc"),
    ("online", "online_scratch"),
)

#: The x axis of each stage's training curve.
STAGE_AXES = {"bc": "epoch", "offline": "gradient update", "online": "environment steps"}

SWEEP_FILE = "sweep.json"

#: The flock metrics of an evaluation (docs/spec.md, section 6) summarized beside the score, where every seed has them.
FLOCK_METRICS = tuple(METRIC_NAMES)


def _seed_folders(folder: Path) -> dict[int, Path]:
    found = {}
    for p in sorted(folder.iterdir()):
        seed = folder_seed(p)
        if seed is not None and p.is_dir():
            found[seed] = p
    return dict(sorted(found.items()))


def _group_order(name: str) -> tuple[int, str]:
    names = list(POLICY_LABELS)
    return (names.index(name), "") if name in names else (len(names), name)


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from ``path``, or one line saying what is wrong with the file."""
    try:
        data = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise FlockError(
            f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
        ) from None
    except UnicodeDecodeError:
        raise FlockError(f"{path}: not valid JSON (not UTF-8 text)") from None
    if not isinstance(data, dict):
        raise FlockError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def find_groups(root: Path) -> dict[str, dict[int, Path]]:
    """The seed run folders under ``root``, by group (pipeline order first) and seed number."""
    root = Path(root)
    if not root.is_dir():
        raise FlockError(f"{root}: not a folder")
    if (root / SWEEP_FILE).is_file():
        read_json(root / SWEEP_FILE)  # a damaged sweep is said so, not silently read around
    direct = _seed_folders(root)
    if direct:
        return {root.resolve().name: direct}
    groups = {}
    for p in sorted(root.iterdir()):
        if p.is_dir() and (seeds := _seed_folders(p)):
            groups[p.name] = seeds
    if not groups:
        raise FlockError(
            f"{root}: no seed runs (expected {root}/<group>/seed_<k>/ or {root}/seed_<k>/ run folders)"
        )
    return {name: groups[name] for name in sorted(groups, key=_group_order)}


def _check_evaluated(groups: dict[str, dict[int, Path]]) -> None:
    """One line naming a seed run without its final score (and how many more), and how to make it."""
    missing = [
        run for runs in groups.values() for run in runs.values() if not (run / EVALUATION_FILE).is_file()
    ]
    if missing:
        run = missing[0]
        more = f" (and {len(missing) - 1} more seed runs)" if len(missing) > 1 else ""
        raise FlockError(
            f"{run}: no {EVALUATION_FILE}{more}, the final score on the evaluation worlds; make it with "
            f"flock evaluate --policy {run}/model.pt --json {run / EVALUATION_FILE}"
        )


def _final_score(run: Path) -> tuple[float, dict[str, Any]]:
    path = run / EVALUATION_FILE
    data = read_json(path)
    score = data.get("normalized_score")
    if not _finite(score):
        raise FlockError(f"{path}: normalized_score is {score!r}, not a finite number")
    return float(score), data


def _stage(run: Path, group: str) -> str:
    """The run's stage (bc, offline, online) from its metrics.json, else from the group's name."""
    path = run / "metrics.json"
    if path.is_file():
        stage = read_json(path).get("stage")
        if isinstance(stage, str):
            return stage
    for stage in STAGE_AXES:
        if group == stage or group.startswith(stage + "_"):
            return stage
    return "step"


def _curve(run: Path) -> tuple[np.ndarray, np.ndarray] | str:
    """(steps, eval_score) of the run's evaluations during training, or why there is none."""
    path = run / "curve.csv"
    if not path.is_file():
        return "no curve.csv"
    try:
        c = read_curve(path)
    except (ValueError, TypeError) as exc:
        raise FlockError(f"{path}: not a curve ({exc})") from None
    if "step" not in c or "eval_score" not in c:
        return "curve.csv has no step and eval_score columns"
    keep = np.isfinite(c["eval_score"]) & np.isfinite(c["step"])
    if not keep.any():
        return "curve.csv has no evaluations"
    return c["step"][keep], c["eval_score"][keep]


def _band(curves: dict[int, tuple[np.ndarray, np.ndarray] | str], **kw: Any) -> dict[str, Any] | None:
    """IQM and interval per step over the seeds that reached that step (``n`` per step).

    Seeds that stopped early (BC's early stopping) count up to their last evaluation; a seed
    whose steps are not a prefix of the longest seed's is named in ``left_out``.
    """
    left_out = {f"seed_{k}": c for k, c in curves.items() if isinstance(c, str)}
    ok = {k: c for k, c in curves.items() if not isinstance(c, str)}
    if not ok:
        return None
    grid = max((tuple(steps.tolist()) for steps, _ in ok.values()), key=len)
    used = [k for k, (steps, _) in ok.items() if tuple(steps.tolist()) == grid[: len(steps)]]
    for k in ok:
        if k not in used:
            left_out[f"seed_{k}"] = "its evaluation steps differ from the other seeds'"
    centre, low, high, count = [], [], [], []
    for i in range(len(grid)):
        at = [ok[k][1][i] for k in used if len(ok[k][1]) > i]
        c, lo, hi = curve_band(np.asarray(at)[:, None], **kw)
        centre.append(float(c[0]))
        low.append(float(lo[0]))
        high.append(float(hi[0]))
        count.append(len(at))
    return {
        "step": list(grid),
        "iqm": centre,
        "ci_low": low,
        "ci_high": high,
        "n": count,
        "seeds": used,
        "left_out": dict(sorted(left_out.items())),
    }


def aggregate(
    root: Path,
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
    only: Sequence[tuple[str, str | None]] = (),
) -> dict[str, dict[str, Any]]:
    """One entry per group under ``root``: its seeds' final normalized scores, their summary and curve band.

    ``only``: (group, label) pairs, the groups to take, in this order, with these labels (None: the
    group's usual one); empty: every group.

    Each entry: ``label``, ``stage``, ``n_seeds``, ``seeds`` (the seed numbers), ``scores`` (the
    final normalized score of each, same order), ``runs`` (the folders), ``episodes`` (evaluation
    episodes of each run), ``summary`` (:func:`flock.stats.summarize` of the scores: mean, IQM and
    the IQM's percentile-bootstrap interval), ``metrics`` (the same summary of each flock metric of
    :data:`FLOCK_METRICS` that every seed's evaluation holds) and ``curve`` (:func:`flock.stats.curve_band` of the
    training curves' ``eval_score`` per step, or None when no run has a curve).
    """
    kw = {"confidence": confidence, "n_resamples": n_resamples, "seed": seed}
    out: dict[str, dict[str, Any]] = {}
    groups = find_groups(root)
    labels = dict(only)
    if only:
        for name in labels:
            if name not in groups:
                raise FlockError(f"--group {name}: no group {name} in {root} (groups: {', '.join(groups)})")
        groups = {name: groups[name] for name in labels}
    _check_evaluated(groups)
    for group, runs in groups.items():
        read = {k: _final_score(run) for k, run in runs.items()}
        stages = sorted({_stage(run, group) for run in runs.values()})
        scores = [score for score, _ in read.values()]
        out[group] = {
            "label": labels.get(group) or POLICY_LABELS.get(group, group),
            "stage": stages[0] if len(stages) == 1 else "step",
            "n_seeds": len(runs),
            "seeds": list(runs),
            "scores": scores,
            "runs": [str(run.relative_to(root)) for run in runs.values()],
            "episodes": [data.get("episodes") for _, data in read.values()],
            "evaluation_levels": [
                [data.get("random_reward"), data.get("expert_reward")] for _, data in read.values()
            ],
            "summary": summarize(scores, **kw),
            "metrics": _metrics([data for _, data in read.values()], **kw),
            "curve": _band({k: _curve(run) for k, run in runs.items()}, **kw),
        }
    return out


def _finite(v: Any) -> bool:
    """A finite number read from JSON (not a bool, not null)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _metrics(evaluations: list[dict[str, Any]], **kw: Any) -> dict[str, dict[str, Any]]:
    """:func:`flock.stats.summarize` of each of :data:`FLOCK_METRICS` that every seed's evaluation has, finite."""
    return {
        name: summarize([e[name] for e in evaluations], **kw)
        for name in FLOCK_METRICS
        if evaluations and all(_finite(e.get(name)) for e in evaluations)
    }


def _verdict(significant: bool | None, confidence: float) -> str:
    if significant is None:
        return "n/a (fewer than 2 seeds)"
    return f"real at {confidence:.0%}" if significant else "within noise"


def compare(
    agg: dict[str, dict[str, Any]],
    pairs: Iterable[tuple[str, str]] = HEADLINE_PAIRS,
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
) -> list[dict[str, Any]]:
    """Probability of improvement P(X > Y) of each pair (X, Y) of groups that both exist in ``agg``.

    Each entry: ``x``, ``y``, their seed counts, ``poi``, its interval ``ci_low``/``ci_high``,
    ``significant`` (the interval excludes 0.5; None when undefined), ``better`` (the group that
    scores higher when significant) and ``verdict`` ("real at 95%", "within noise" or "n/a").
    """
    out = []
    for x, y in pairs:
        if x not in agg or y not in agg:
            continue
        c = compare_runs(
            agg[x]["scores"], agg[y]["scores"], confidence=confidence, n_resamples=n_resamples, seed=seed
        )
        better = (x if c["poi"] > 0.5 else y) if c["significant"] else None
        out.append(
            {
                "x": x,
                "y": y,
                "n_x": agg[x]["n_seeds"],
                "n_y": agg[y]["n_seeds"],
                **c,
                "better": better,
                "verdict": _verdict(c["significant"], confidence),
            }
        )
    return out


def check_evaluations(agg: dict[str, dict[str, Any]]) -> list[str]:
    """Warnings when the runs were not all scored on the same evaluation worlds (docs/spec.md, section 10).

    The same worlds give the same episode count and the same random and expert rewards.
    """
    episodes = {e for g in agg.values() for e in g["episodes"]}
    levels = {tuple(lv) for g in agg.values() for lv in g["evaluation_levels"]}
    warnings = []
    if len(episodes) > 1:
        warnings.append(
            f"the runs were evaluated on different numbers of episodes ({sorted(episodes, key=str)}): "
            "their scores are not on the same evaluation worlds"
        )
    elif len(levels) > 1:
        warnings.append(
            "the runs' random and expert rewards differ: they were not all evaluated on the same worlds"
        )
    return warnings


def _colours(agg: dict[str, Any]) -> dict[str, str]:
    return {g: f"C{i % 10}" for i, g in enumerate(agg)}


def plot_curve_bands(agg: dict[str, dict[str, Any]], path: Path, confidence: float = CONFIDENCE) -> None:
    """Training curves: the IQM over seeds of ``eval_score`` per step with its band, one line per group.

    Groups of one stage share a plot; stages (whose x axes differ: epochs, updates, environment
    steps) get a panel each.
    """
    plt = _mpl()
    colours = _colours(agg)
    stages: dict[str, list[str]] = {}
    for g, entry in agg.items():
        if entry["curve"] is not None:
            stages.setdefault(entry["stage"], []).append(g)
    panels = list(stages.items()) or [("step", [])]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.6), dpi=110, squeeze=False)
    for ax, (stage, groups) in zip(axes[0], panels):
        shown = [np.asarray(agg[g]["curve"]["iqm"], dtype=float) for g in groups]
        for g in groups:
            c = agg[g]["curve"]
            step = np.asarray(c["step"], dtype=float)
            low = np.asarray(c["ci_low"], dtype=float)
            high = np.asarray(c["ci_high"], dtype=float)
            n, last = len(c["seeds"]), c["n"][-1] if c["n"] else 0
            what = f"IQM of {n} seeds" + (f", {last} at the end" if last < n else "")
            label = f"{agg[g]['label']} " + (f"({what})" if n > 1 else "(one seed, no band)")
            ax.plot(step, c["iqm"], color=colours[g], marker="o", ms=2.5, lw=1.5, label=label)
            if np.isfinite(low).any():
                ax.fill_between(step, low, high, color=colours[g], alpha=0.22, lw=0)
        ax.axhline(1.0, color="tab:green", ls="--", lw=1, label="Reynolds expert a* (1.0)")
        # the axis the tables' differences need; a run from scratch starts far below it
        ax.set_ylim(*score_axis(np.concatenate(shown) if shown else np.array([])))
        ax.set_xlabel(STAGE_AXES.get(stage, "step"))
        ax.set_title(f"{stage}: IQM over seeds, {confidence:.0%} bootstrap band", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[0][0].set_ylabel("normalized score (evaluations during training)")
    if not stages:
        axes[0][0].text(
            0.5, 0.5, "no training curves", ha="center", va="center", transform=axes[0][0].transAxes
        )
    fig.tight_layout()
    save_figure(fig, path)


def plot_scores(agg: dict[str, dict[str, Any]], path: Path, confidence: float = CONFIDENCE) -> None:
    """Final normalized score per group: the IQM with its interval as a bar, each seed as a dot beside it."""
    plt = _mpl()
    colours = _colours(agg)
    groups = list(agg)
    labelled: set[str] = set()

    def once(label: str) -> str | None:  # each kind of mark in the legend once
        if label in labelled:
            return None
        labelled.add(label)
        return label

    fig, ax = plt.subplots(figsize=(8.5, 1.1 + 0.65 * len(groups)), dpi=110)
    for i, g in enumerate(groups):
        y = len(groups) - 1 - i  # the first group on top
        s = agg[g]["summary"]
        low, high = s["ci_low"], s["ci_high"]
        if math.isfinite(low) and math.isfinite(high):
            ax.errorbar(
                s["iqm"], y, xerr=[[s["iqm"] - low], [high - s["iqm"]]], fmt="o", color=colours[g],
                ms=7, capsize=4, lw=2, label=once(f"IQM with {confidence:.0%} CI"),
            )  # fmt: skip
        else:
            ax.plot(
                s["iqm"], y, "o", color=colours[g], ms=7, mfc="white", label=once("IQM, no CI (one seed)")
            )
        ax.plot(s["mean"], y, "|", color="black", ms=12, mew=1.5, label=once("mean"))
        scores = np.asarray(agg[g]["scores"], dtype=float)
        jitter = np.linspace(-0.08, 0.08, len(scores)) if len(scores) > 1 else np.zeros(1)
        ax.scatter(scores, y - 0.3 + jitter, s=14, color=colours[g], alpha=0.7, edgecolor="none",
                   label=once("each seed"))  # fmt: skip
    ax.axvline(1.0, color="tab:green", ls="--", lw=1, label="Reynolds expert a* (1.0)")
    ax.set_yticks(range(len(groups)))
    ax.set_yticklabels(
        [
            f"{agg[g]['label']} ({agg[g]['n_seeds']} seed{'s' if agg[g]['n_seeds'] != 1 else ''})"
            for g in reversed(groups)
        ],
        fontsize=8,
    )
    ax.set_ylim(-0.7, len(groups) - 0.4)
    ax.set_xlabel("final normalized score on the evaluation worlds")
    ax.set_title("final score over seeds", fontsize=10)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def _jsonable(value: Any) -> Any:
    """NaN and infinities as null (JSON has no NaN), tuples as lists, all the way down."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def parse_pair(text: str) -> tuple[str, str]:
    """``X:Y`` as the pair (X, Y)."""
    x, sep, y = text.partition(":")
    if not sep or not x or not y or ":" in y:
        raise FlockError(f"--compare {text}: expected two group names as X:Y, e.g. online:offline")
    return x, y


def parse_group(text: str) -> tuple[str, str | None]:
    """``NAME`` or ``NAME=LABEL`` as (NAME, LABEL or None)."""
    name, sep, label = text.partition("=")
    if not name or (sep and not label.strip()):
        raise FlockError(f"--group {text}: expected a group name, or NAME=LABEL")
    return name, label.strip() if sep else None


def run_aggregate(
    root: Path,
    out: Path | None = None,
    *,
    pairs: Iterable[tuple[str, str]] = (),
    only: Sequence[tuple[str, str | None]] = (),
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
) -> dict[str, Any]:
    """Aggregate ``root`` and write ``aggregate.json``, ``results.md`` and the figures into ``out`` (default ``root``).

    ``pairs`` are compared beside the headline pairs; each must name groups that exist. ``only``: the
    groups to take, in order, with their labels (:func:`aggregate`).
    Returns what ``aggregate.json`` holds (with NaN where the file has null).
    """
    root = Path(root)
    out = root if out is None else Path(out)
    kw = {"confidence": confidence, "n_resamples": n_resamples, "seed": seed}
    agg = aggregate(root, only=only, **kw)
    pairs = list(pairs)
    for x, y in pairs:
        for g in (x, y):
            if g not in agg:
                raise FlockError(f"--compare {x}:{y}: no group {g} in {root} (groups: {', '.join(agg)})")
    wanted = list(dict.fromkeys([*HEADLINE_PAIRS, *pairs]))
    comparisons = compare(agg, wanted, **kw)
    warnings = check_evaluations(agg)
    result = {
        "root": str(root),
        "sweep": (root / SWEEP_FILE).is_file(),
        "statistics": {
            "confidence": confidence,
            "n_resamples": n_resamples,
            "seed": seed,
            "method": "percentile bootstrap (scipy.stats.bootstrap); IQM = scipy.stats.trim_mean(x, 0.25)",
        },
        "groups": agg,
        "comparisons": comparisons,
        "warnings": warnings,
    }
    out.mkdir(parents=True, exist_ok=True)
    plot_curve_bands(agg, out / "learning_curves.png", confidence)
    plot_scores(agg, out / "scores.png", confidence)
    write_atomic(out / "results.md", results_markdown(agg, comparisons, warnings=warnings, **kw))
    write_atomic(out / "aggregate.json", json.dumps(_jsonable(result), indent=2, allow_nan=False) + "\n")
    return result
