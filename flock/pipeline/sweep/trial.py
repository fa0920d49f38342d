"""One trial of a sweep: a (group, seed) trained into its run folder.

It runs in a Ray worker but is plain Python, testable without Ray. What a trial has done lives
in its run folder, so a trial that runs again (a resumed sweep, or Tune retrying it after its
worker died) skips a finished run (its ``evaluation.json`` is there) and resumes an interrupted
one exactly from its ``checkpoint.pt`` (``run_train(..., resume=True)``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flock.config import Config
from flock.config.seeds import seed_folder
from flock.errors import FlockError
from flock.files import write_atomic
from flock.pipeline.common import EVALUATION_FILE
from flock.pipeline.sweep.plan import PIPELINE_STAGES, Sweep

#: How a trial's run got its result, as the progress shows it.
HOW = {"new": " (trained)", "resumed": " (resumed from its checkpoint)", "kept": " (kept: it had finished)"}

Report = Callable[..., None]


def read_json(path: Path) -> dict[str, Any]:
    """A run folder's JSON file (``evaluation.json``), or one line saying it is damaged."""
    try:
        data = json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise FlockError(f"{path}: not valid JSON; delete it to evaluate the run again") from None
    if not isinstance(data, dict) or "normalized_score" not in data:
        raise FlockError(f"{path}: no normalized_score; delete it to evaluate the run again")
    return data


def _mean_reward(roll: Any) -> float:
    return float(roll.rewards.sum(axis=0).mean())


def train_run(
    stage: str,
    cfg: Config,
    folder: Path,
    *,
    data: list[Path] | None = None,
    init: Path | None = None,
    algo: str | None = None,
    report: Report | None = None,
) -> tuple[dict[str, Any], str]:
    """Train one run folder to its evaluation: ``(evaluation, how)``, ``how`` being kept, resumed or new.

    A folder with ``evaluation.json`` is finished and kept; one with ``checkpoint.pt`` resumes
    from it exactly; otherwise the run starts.
    """
    from flock.pipeline.common import write_evaluation
    from flock.pipeline.train import run_train

    folder = Path(folder)
    if (folder / EVALUATION_FILE).is_file():
        return read_json(folder / EVALUATION_FILE), "kept"
    resume = (folder / "checkpoint.pt").is_file()
    folder.mkdir(parents=True, exist_ok=True)

    total = _total(stage, cfg, init)
    if report is not None:
        report(stage=stage, step=0, total=total)

    def on_eval(name: str, step: int, roll: Any) -> None:
        if report is not None:
            report(stage=stage, step=int(step), total=total, eval_reward=_mean_reward(roll))

    run_train(stage, cfg, folder, data=data, init=init, resume=resume, progress=False, algo=algo,
              on_eval=on_eval)  # fmt: skip
    return write_evaluation(folder, cfg), "resumed" if resume else "new"


def _pipeline_started(folder: Path) -> bool:
    return any((folder / s / "checkpoint.pt").is_file() for s in PIPELINE_STAGES) or (
        (folder / "dataset").is_dir() and any((folder / "dataset").iterdir())
    )


def run_trial(sweep: Sweep, group: str, seed: int, report: Report | None = None) -> dict[str, Any]:
    """Train one (group, seed) of the sweep into its run folder; its final metrics.

    For the pipeline: the dataset (``generate``, resumed shard by shard), then bc, offline from
    bc's model, online fine-tuning from offline's with the dataset in its replay, as ``dvc.yaml``.
    """
    cfg = sweep.trial_config(group, seed)
    folder = sweep.run_folder(group, seed)
    if sweep.stage != "pipeline":
        evaluation, how = train_run(
            sweep.stage, cfg, folder, data=[Path(p) for p in sweep.data] or None,
            init=Path(sweep.init) if sweep.init else None, algo=sweep.algo, report=report,
        )  # fmt: skip
    elif (folder / EVALUATION_FILE).is_file():
        evaluation, how = read_json(folder / EVALUATION_FILE), "kept"
    else:
        from flock.pipeline.generate import generate

        how = "resumed" if _pipeline_started(folder) else "new"
        dataset = folder / "dataset"
        if report is not None:
            report(stage="generate", step=0, total=cfg.generate.episodes)
        generate(cfg, dataset, resume=True, progress=False)
        data = [dataset]
        init: Path | None = None
        for stage in PIPELINE_STAGES:
            evaluation, _ = train_run(
                stage, cfg, folder / stage, data=data, init=init,
                algo=None if stage == "bc" else sweep.algo, report=report,
            )  # fmt: skip
            init = folder / stage / "model.pt"
        evaluation = {**evaluation, "stage": "online", "run": "online"}
        write_atomic(folder / EVALUATION_FILE, json.dumps(evaluation, indent=2) + "\n")
    return {
        "group": group,
        "seed": seed,
        "how": how,
        "normalized_score": float(evaluation["normalized_score"]),
        "mean_reward": float(evaluation["mean_reward"]),
    }


def trial_status(sweep: Sweep, group: str, seed: int) -> str:
    """What a trial will do when the sweep runs: kept (finished), resumes (interrupted) or new."""
    folder = sweep.run_folder(group, seed)
    if (folder / EVALUATION_FILE).is_file():
        return "kept"
    if sweep.stage == "pipeline":
        return "resumes" if _pipeline_started(folder) else "new"
    return "resumes" if (folder / "checkpoint.pt").is_file() else "new"


def _total(stage: str, cfg: Config, init: Path | None) -> int:
    """The steps (epochs for bc) a stage's run trains for, as its progress counts them."""
    if stage == "bc":
        return cfg.bc.epochs
    if stage == "offline":
        return cfg.offline.steps
    return cfg.online.finetune_steps if init is not None else cfg.online.steps


def trial_name(trial: Any) -> str:
    """Tune's name for a trial: its group and seed."""
    return seed_folder(trial.config["group"], trial.config["seed"]).as_posix()


def trial_dirname(trial: Any) -> str:
    """Tune's folder for a trial (in ``SWEEP/.ray/``), safe and short."""
    name = f"{trial.config['group']}-seed_{trial.config['seed']}"
    return name if len(name) <= 120 else name[:100] + "-" + trial.trial_id


def error_line(error: Any) -> str:
    """A failed trial's error as one short line: what flock raised, or that its Ray worker died."""
    cause = getattr(error, "cause", None)
    err = cause if isinstance(cause, BaseException) else error
    if err is None:
        return "no error recorded"
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    if any(c.__name__ == "RayActorError" for c in type(err).__mro__):  # Ray's, without importing Ray
        if lines and "died unexpectedly" not in lines[0]:  # it raised while starting the trial
            return f"its Ray worker failed: {lines[-1]}"
        pid = re.search(r"\bpid: (\d+)", str(err))
        return "its Ray worker died" + (f", pid {pid.group(1)}" if pid else "")
    return lines[-1] if lines else type(err).__name__
