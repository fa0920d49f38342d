"""The pipeline's report: results table, learning curves (paper Figure 3) and a frame strip (Figure 4).

:func:`build_report` reads the evaluation JSONs and the stages' ``curve.csv``
files and writes ``report.md`` with its PNGs beside it. Everything is written
atomically; nothing here trains or evaluates.
"""

from __future__ import annotations

import csv
import json
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from flock.config import Config
from flock.errors import FlockError
from flock.files import save_figure, write_atomic
from flock.rollout import Policy, rollout

#: Order and labels of the policies in the table and plots.
POLICY_LABELS = {
    "dataset": "generated dataset",
    "random": "random",
    "expert": "Reynolds expert a*",
    "bc": "behaviour cloning",
    "offline": "offline Double DQN, all nine actions backed up",
    "online": "online fine-tuning (from offline)",
    "online_scratch": "online Double DQN from scratch (paper)",
    "online_scratch_dqn": "online vanilla DQN from scratch (--algo dqn)",
    "random_continuous": "random velocities (continuous)",
    "expert_continuous": "continuous Reynolds expert a*_c (33 x 33 grid)",
    "cbc": "continuous behaviour cloning of a*_c",
    "td3bc": "TD3+BC offline (continuous)",
    "td3": "TD3 fine-tuning (from TD3+BC)",
    "ddpg_scratch": "DDPG from scratch (continuous)",
}
#: Colours of a panel's curves, in order (the reference lines are grey).
CURVE_COLOURS = ("tab:blue", "tab:orange", "tab:purple", "tab:brown")
#: The stages of continuous actions, whose curves get a figure of their own.
CONTINUOUS_STAGES = ("cbc", "td3bc", "td3", "ddpg_scratch")


def _mpl() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def read_curve(path: Path) -> dict[str, np.ndarray]:
    """A stage's curve.csv as float columns (empty cells are NaN)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def curve_scores(curve: dict[str, np.ndarray], levels: tuple[float, float]) -> np.ndarray | None:
    """A curve's normalized score per evaluation: its ``eval_score`` column, else from ``eval_reward``."""
    if "eval_score" in curve:
        return curve["eval_score"]
    if "eval_reward" in curve:
        return (curve["eval_reward"] - levels[0]) / (levels[1] - levels[0])
    return None


def score_axis(values: np.ndarray, floor: float = -0.1, top: float = 1.02) -> tuple[float, float]:
    """Limits of a normalized-score axis that show the differences between good policies.

    The axis starts a little below the lower quartile of the values (never above 0.9), so that
    0.96 against 0.99 is visible and the first evaluations of a run from scratch, far below, do
    not squeeze every curve into the top of the plot; it always shows the expert's 1.0.
    """
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return floor, top
    low = min(0.9, np.floor((np.quantile(finite, 0.25) - 0.05) * 20) / 20)
    low = max(low, floor, np.floor((finite.min() - 0.01) * 100) / 100)
    return float(low), float(max(top, finite.max() + 0.01))


def plot_learning_curves(
    curves: dict[str, Path], levels: tuple[float, float], path: Path, continuous: bool = False
) -> None:
    """Figure 3 (online from scratch) with fine-tuning, then the BC and offline curves, side by side.

    Every panel plots the normalized score of the evaluations during training (random 0, the
    expert a* 1, dashed), on an axis chosen by :func:`score_axis`; evaluations below the axis are
    drawn as marks on its lower edge and counted in the panel's note. ``levels`` are the random
    and expert rewards on those evaluations' worlds, for curves without an ``eval_score`` column.
    ``continuous``: the continuous stages instead, DDPG from scratch beside the paper's Double DQN
    run at the same budget (the paper's hypothesis).
    """
    plt = _mpl()
    panels = (
        (
            ["online_scratch", "online_scratch_dqn", "online"],
            "environment steps",
            "online Double DQN (paper Figure 3) and fine-tuning",
        ),
        (["bc"], "epoch", "behaviour cloning"),
        (["offline"], "gradient update", "offline Double DQN (all actions)"),
    )
    if continuous:
        panels = (
            (
                ["online_scratch", "ddpg_scratch", "td3", "online"],
                "environment steps",
                (
                    "from scratch: DDPG vs Double DQN"
                    if "ddpg_scratch" in curves
                    else "from scratch: Double DQN"
                )
                + "; fine-tuning: TD3 vs DDQN",
            ),
            (["cbc"], "epoch", "continuous behaviour cloning"),
            (["td3bc"], "gradient update", "TD3+BC offline"),
        )
    fig, axes = plt.subplots(
        1, len(panels), figsize=(16, 4.6), dpi=110, gridspec_kw={"width_ratios": [2, 1, 1]}
    )
    for ax, (names, xlabel, title) in zip(axes, panels):
        drawn = []
        for i, name in enumerate(names):
            if name in curves:
                c = read_curve(curves[name])
                y = curve_scores(c, levels) if c else None
                if y is not None:
                    drawn.append((CURVE_COLOURS[i], POLICY_LABELS[name], c["step"], y))
        values = np.concatenate([y for *_, y in drawn]) if drawn else np.array([])
        low, high = score_axis(values)
        below = 0
        for colour, label, x, y in drawn:
            ax.plot(x, y, color=colour, marker="o", ms=3, lw=1.4, label=label)
            under = np.isfinite(y) & (y < low)
            below += int(under.sum())
            if under.any():
                ax.plot(x[under], np.full(under.sum(), low), "v", color=colour, ms=5, clip_on=False)
        ax.axhline(1.0, color="0.15", ls="--", lw=1.2, label="Reynolds expert a* (1.0)")
        if low <= 0.0:
            ax.axhline(0.0, color="0.55", ls=":", lw=1.2, label="random (0)")
        ax.set_ylim(low, high)
        ax.set_xlabel(xlabel)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8, framealpha=0.85)
        if below:
            ax.set_title(
                f"{title}\n({below} evaluation{'s' * (below > 1)} below {low:.2f}, marked on the lower edge)",
                fontsize=9,
            )
    axes[0].set_ylabel("normalized score (evaluations during training)")
    fig.suptitle(
        "One training seed per curve; normalized score: random actions 0, the Reynolds expert a* 1",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path)


def plot_frame_strip(
    policy: Policy, cfg: Config, path: Path, steps: int = 200, frames: int = 6, seed: int | None = None
) -> None:
    """Figure 4: the agent (red) among the boids (black) over ``steps`` steps, ``frames`` snapshots."""
    from dataclasses import replace

    from matplotlib.patches import Circle, Rectangle

    plt = _mpl()
    env_cfg = replace(cfg.env, episode_steps=steps)
    r = rollout(policy, [cfg.evaluate.seed if seed is None else seed], env_cfg)
    times = np.linspace(0, steps, frames).round().astype(int)
    fig, axes = plt.subplots(1, frames, figsize=(3 * frames, 3.2), dpi=100)
    size = env_cfg.size
    for ax, t in zip(axes, times):
        pos, vel = r.positions[t, 0], r.velocities[t, 0]
        ax.add_patch(Rectangle((0, 0), size, size, fill=False, ec="red", lw=1.5))
        trail = r.positions[: t + 1, 0, 0]
        ax.plot(trail[:, 0], trail[:, 1], color="red", alpha=0.35, lw=1)
        ax.scatter(pos[1:, 0], pos[1:, 1], c="black", s=14)
        ax.quiver(pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1], color=["red"] + ["black"] * (len(pos) - 1),
                  angles="xy", scale_units="xy", scale=0.4, width=0.006)  # fmt: skip
        ax.scatter(pos[:1, 0], pos[:1, 1], c="red", s=30, zorder=3)
        ax.add_patch(Circle(pos[0], env_cfg.inner_radius, fill=False, ec="red", lw=1))
        ax.add_patch(Circle(pos[0], env_cfg.outer_radius, fill=False, ec="green", lw=1))
        ax.set_xlim(-1, size + 1)
        ax.set_ylim(-1, size + 1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"step {t}", fontsize=9)
    fig.suptitle(f"{policy.name}: agent (red) among the boids over {steps} steps", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def plot_radii_grid(grid: dict[str, Any], path: Path, title: str) -> None:
    """A heatmap of the normalised score on the radii grid (docs/spec.md, section 8), each cell annotated, the paper's outlined."""
    from matplotlib.patches import Rectangle

    plt = _mpl()
    inner, outer = grid["inner"], grid["outer"]
    scores = np.array([c["normalized_score"] for c in grid["cells"]]).reshape(len(inner), len(outer))
    fig, ax = plt.subplots(figsize=(4.6, 3.8), dpi=110)
    im = ax.imshow(
        scores, cmap="viridis", origin="lower", vmin=min(0.8, scores.min()), vmax=max(1.02, scores.max())
    )
    for i in range(len(inner)):
        for j in range(len(outer)):
            shade = "black" if im.norm(scores[i, j]) > 0.6 else "white"
            ax.text(j, i, f"{scores[i, j]:.3f}", ha="center", va="center", color=shade, fontsize=9)
            if (inner[i], outer[j]) == (3.0, 10.0):
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="red", lw=2))
    ax.set_xticks(range(len(outer)), [f"{o:g}" for o in outer])
    ax.set_yticks(range(len(inner)), [f"{r:g}" for r in inner])
    ax.set_xlabel("outer radius R_o")
    ax.set_ylabel("inner radius R_i")
    ax.set_title(f"{title}\nmean {grid['grid_mean']:.3f}, worst {grid['grid_worst']:.3f}", fontsize=9)
    fig.colorbar(im, ax=ax, label="normalized score (own cell's random 0, a* 1)")
    fig.tight_layout()
    save_figure(fig, path)


def results_table(results: dict[str, dict[str, float]]) -> str:
    """Markdown table of reward and normalized score for every evaluated policy."""
    lines = [
        "| policy | mean episodic reward | std | normalized score | expert agreement | neighbour fraction | alignment |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name in POLICY_LABELS:
        if name in results:
            m = results[name]
            lines.append(
                f"| {POLICY_LABELS[name]} | {m['mean_reward']:.1f} | {m['std_reward']:.1f} | {m['normalized_score']:.3f}"
                f" | {m['expert_agreement']:.3f} | {m['neighbour_fraction']:.3f} | {m['alignment']:.3f} |"
            )
    return "\n".join(lines)


def machine_description() -> str:
    """The CPU the report was made on, its core count and widest vector unit: figures differ across CPUs."""
    model, flags = platform.processor() or platform.machine(), ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and model in ("", platform.machine(), platform.processor()):
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = value
    except OSError:
        pass
    simd = next(
        (name for flag, name in (("avx512f", "AVX-512"), ("avx2", "AVX2")) if flag in flags.split()), ""
    )
    return f"{model}, {os.cpu_count()} cores" + (f" ({simd})" if simd else "")


def stability_table(stability: dict[str, dict[str, float]]) -> str:
    """Markdown of each stage's best training evaluation (with its step) and the mean of its last five."""
    lines = ["| stage | best score (step) | mean of last five evaluations |", "|---|---:|---:|"]
    for name, m in stability.items():
        lines.append(
            f"| {POLICY_LABELS.get(name, name)} | {m['best_score']:.3f} ({int(m['best_step'])}) | {m['last5_score']:.3f} |"
        )
    return "\n".join(lines)


def report_tables(data: dict[str, Any]) -> str:
    """The report's tables from ``report.json``'s content: what ``report.md`` and the results pages show."""
    parts = [results_table(data["results"]), ""]
    if data.get("stability"):
        parts += [
            "Stability of the training runs (evaluations during training):",
            "",
            stability_table(data["stability"]),
            "",
        ]
    return "\n".join(parts)


def _stability(stage_metrics: dict[str, Path] | None) -> dict[str, dict[str, float]]:
    out = {}
    for name, path in (stage_metrics or {}).items():
        if Path(path).is_file():
            m = json.loads(Path(path).read_text())
            if "best" in m and "last5" in m:
                out[name] = {
                    "best_score": m["best"]["normalized_score"],
                    "best_step": int(m["best"]["step"]),
                    "last5_score": m["last5"]["normalized_score"],
                }
    return out


def build_report(
    cfg: Config,
    evaluations: dict[str, Path],
    curves: dict[str, Path],
    out: Path,
    *,
    strip_policy: Policy | None = None,
    recordings: dict[str, Path] | None = None,
    stage_metrics: dict[str, Path] | None = None,
) -> Path:
    """Write ``out/report.md`` and ``out/report.json`` with the figures; returns the report's path.

    ``report.json`` holds every number of the report's tables (the evaluations and the training
    runs' stability), so pages written from it show the same values (:func:`report_tables`).
    """
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, float]] = {}
    for name, path in evaluations.items():
        if not Path(path).is_file():
            raise FlockError(f"{path}: evaluation result of {name} is missing")
        results[name] = json.loads(Path(path).read_text())
    if not results:
        raise FlockError("report: no evaluation results given")
    any_result = next(iter(results.values()))
    from flock.evaluate import training_levels

    levels = training_levels(cfg)  # the worlds of the curves' evaluations
    present = {k: Path(v) for k, v in curves.items() if Path(v).is_file()}
    plot_learning_curves(present, levels, out / "learning_curves.png")
    has_continuous = any(k in present for k in CONTINUOUS_STAGES)
    if has_continuous:
        plot_learning_curves(present, levels, out / "continuous_curves.png", continuous=True)
    episodes = int(any_result["episodes"])
    data = {
        "evaluation": {
            "episodes": episodes,
            "episode_steps": cfg.env.episode_steps,
            "first_seed": cfg.evaluate.seed,
            "last_seed": cfg.evaluate.seed + episodes - 1,
        },
        "machine": machine_description(),
        "results": {name: results[name] for name in POLICY_LABELS if name in results},
        "stability": _stability(stage_metrics),
    }
    parts = [
        "# flock report",
        "",
        f"Evaluation: {episodes} episodes of {cfg.env.episode_steps} steps on fixed worlds "
        f"(seeds {data['evaluation']['first_seed']}..{data['evaluation']['last_seed']}), greedy policies. "
        "Normalized score = (R - R_random) / (R_expert - R_random) on the same worlds.",
        "",
        report_tables(data),
    ]
    parts += ["## Learning curves", "", "![learning curves](learning_curves.png)", ""]
    if has_continuous:
        parts += [
            "## Continuous actions (docs/spec.md, section 7)",
            "",
            "Scores on the same discrete scale (random discrete actions 0, a* 1).",
            "",
            "![continuous learning curves](continuous_curves.png)",
            "",
        ]
    if strip_policy is not None:
        plot_frame_strip(strip_policy, cfg, out / "frame_strip.png")
        parts += ["## The agent among the boids (paper Figure 4)", "", "![frame strip](frame_strip.png)", ""]
    if recordings:
        parts += ["## Recordings", "", "Open any of these with `flock view FILE.rrd`:", ""]
        for name, path in recordings.items():
            rel = os.path.relpath(Path(path), out)
            parts.append(f"- {POLICY_LABELS.get(name, name)}: [{Path(path).name}]({rel})")
        parts.append("")
    write_atomic(out / "report.json", json.dumps(data, indent=2) + "\n")
    report = out / "report.md"
    write_atomic(report, "\n".join(parts))
    return report
