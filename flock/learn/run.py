"""A training run's folder and what every driver shares: curve rows, metrics, plots, progress, hooks.

Every stage writes into its output folder:

- ``model.pt``: the policy (weights, the whole config, the algorithm, the step),
  loadable with ``torch.load(..., weights_only=True)``;
- ``checkpoint.pt``: the latest resumable state, written atomically at a round
  boundary; ``resume=True`` continues from it and writes the same bytes as an
  uninterrupted run;
- ``config.yaml``: the config the run used;
- ``metrics.json`` (deterministic: no timings), ``timing.json`` (wall time),
  ``curve.csv`` and ``curve.png`` (with the random and expert levels drawn in).

Nothing is written before the first checkpoint, so a run that fails at setup
leaves the folder as it found it.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Callable
from contextlib import nullcontext
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from flock.config import Config
from flock.errors import FlockError
from flock.files import save_figure, write_atomic
from flock.records import Rollout


class Logger(Protocol):
    """Receives every row a training loop logs (a curve point)."""

    def log(self, stage: str, step: int, values: dict[str, float]) -> None: ...


OnEval = Callable[[str, int, Rollout], None]


class RunDir:
    """A stage's output folder: curve rows, metrics, config and plots, all written atomically."""

    def __init__(
        self, out: str | Path, stage: str, cfg: Config, logger: Logger | None = None, seed: int = 0
    ) -> None:
        self.path = Path(out)
        self.stage = stage
        self.cfg = cfg
        self.seed = seed
        self.logger = logger
        self.rows: list[dict[str, float]] = []
        self.started = time.perf_counter()
        #: More wall-clock figures for ``timing.json`` (the compile's seconds, whether it compiled).
        self.timing: dict[str, Any] = {}

    @property
    def checkpoint(self) -> Path:
        return self.path / "checkpoint.pt"

    @property
    def model(self) -> Path:
        return self.path / "model.pt"

    def log(self, step: int, values: dict[str, float]) -> None:
        row = {"step": step, **{k: float(v) for k, v in values.items()}}
        self.rows.append(row)
        if self.logger is not None:
            self.logger.log(self.stage, step, values)

    def write_config(self) -> None:
        import yaml

        write_atomic(self.path / "config.yaml", yaml.safe_dump(self.cfg.to_dict(), sort_keys=False).encode())

    def write_curve(self, levels: tuple[float, float] | None) -> None:
        keys: list[str] = []
        for row in self.rows:
            keys += [k for k in row if k not in keys]
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=keys, restval="")
        writer.writeheader()
        writer.writerows(self.rows)
        write_atomic(self.path / "curve.csv", buf.getvalue().encode())
        plot_curve(self.rows, self.path / "curve.png", f"flock {self.stage}", levels)

    def write_metrics(self, metrics: dict[str, Any]) -> None:
        metrics = {**metrics, "stage": self.stage}
        write_atomic(
            self.path / "metrics.json", (json.dumps(metrics, indent=2, allow_nan=True) + "\n").encode()
        )
        timing = {"stage": self.stage, "wall_seconds": time.perf_counter() - self.started, **self.timing}
        write_atomic(self.path / "timing.json", (json.dumps(timing, indent=2) + "\n").encode())


class SeedRuns:
    """The run folders of the seeds trained together (one each), and their one resumable checkpoint.

    A single seed keeps its checkpoint in its own folder; several seeds keep theirs
    beside their folders, since it holds them all.
    """

    def __init__(self, runs: list[RunDir], checkpoint: Path | None = None) -> None:
        self.runs = runs
        self.checkpoint = Path(checkpoint) if checkpoint is not None else runs[0].checkpoint

    @property
    def stage(self) -> str:
        return self.runs[0].stage

    @property
    def cfg(self) -> Config:
        return self.runs[0].cfg

    def __len__(self) -> int:
        return len(self.runs)


def plot_curve(
    rows: list[dict[str, float]], path: Path, title: str, levels: tuple[float, float] | None
) -> None:
    """Evaluation reward over steps as a PNG, with the random and expert levels as dashed lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [(r["step"], r["eval_reward"]) for r in rows if "eval_reward" in r]
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    if pts:
        x, y = zip(*pts)
        ax.plot(x, y, marker="o", ms=3, label="greedy policy")
    if levels is not None:
        ax.axhline(levels[1], color="tab:green", ls="--", label=f"expert a* ({levels[1]:.0f})")
        ax.axhline(levels[0], color="tab:red", ls="--", label=f"random ({levels[0]:.0f})")
    ax.set_xlabel("step")
    ax.set_ylabel("mean episodic reward")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)


def check_finite(losses: dict[str, np.ndarray], step: int, runs: list[RunDir], checkpoint: Path) -> None:
    """Stop with one line when a member's loss is NaN or infinite, naming the checkpoint that is kept."""
    for name, values in losses.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            k = int(bad[0])
            kept = f"; last good checkpoint kept at {checkpoint}" if checkpoint.exists() else ""
            what = "loss" if name == "loss" else name
            who = f" (seed {runs[k].seed})" if len(runs) > 1 else ""
            raise FlockError(
                f"{runs[k].stage}: {what} became {float(values[k])} at step {step}{who}, stopping{kept}"
            )


def summary(rows: list[dict[str, float]], final: dict[str, float]) -> dict[str, Any]:
    """Final evaluation, best and mean of the last five evaluations (stability counts)."""
    evals = [r for r in rows if "eval_reward" in r]
    out: dict[str, Any] = {"final": final}
    if evals:
        best = max(evals, key=lambda r: r["eval_reward"])
        last = evals[-5:]
        out["best"] = {
            "step": best["step"],
            "mean_reward": best["eval_reward"],
            "normalized_score": best["eval_score"],
        }
        out["last5"] = {
            "mean_reward": float(np.mean([r["eval_reward"] for r in last])),
            "normalized_score": float(np.mean([r["eval_score"] for r in last])),
        }
    return out


class LossMeter:
    """Named losses since the last logged row, one value per member each update; their means go into the curves."""

    def __init__(self, values: dict[str, list[list[float]]] | None = None) -> None:
        self.values: dict[str, list[list[float]]] = {
            k: [list(r) for r in v] for k, v in (values or {}).items()
        }

    def add(self, losses: dict[str, np.ndarray]) -> None:
        for k, v in losses.items():
            self.values.setdefault(k, []).append(np.asarray(v, dtype=np.float64).tolist())

    def means(self, names: tuple[str, ...], members: int) -> list[dict[str, float]]:
        """Per member, the mean of each loss (NaN for one with no value since the last row); then empty."""
        out: list[dict[str, float]] = [{} for _ in range(members)]
        for name in names:
            rows = self.values.get(name)
            mean = np.mean(rows, axis=0) if rows else np.full(members, math.nan)
            for k in range(members):
                out[k][name] = float(mean[k])
        self.values = {}
        return out


def progress(enabled: bool, total: int, description: str) -> Any:
    """A rich progress bar on stderr, or a null context."""
    if not enabled:
        return nullcontext(None)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(
        TextColumn(description),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )


def advance(bar: Any, task: Any, n: int = 1, info: str = "") -> None:
    if bar is not None:
        bar.update(task, advance=n, info=info)
