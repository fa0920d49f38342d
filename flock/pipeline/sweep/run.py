"""Running a sweep on Ray Tune: each (group, seed) one Tune trial, one CPU each; the scores at the end."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flock.errors import FlockError
from flock.pipeline.common import EVALUATION_FILE
from flock.pipeline.sweep.cluster import ray_session
from flock.pipeline.sweep.plan import Sweep, write_sweep
from flock.pipeline.sweep.trial import read_json, run_trial, trial_dirname, trial_name, trial_status

#: Ray Tune's own state: ``SWEEP/.ray/<EXPERIMENT>``.
RAY_FOLDER = ".ray"
EXPERIMENT = "tune"


def _ray_trainable(config: dict[str, Any], sweep: dict[str, Any]) -> None:
    """The Tune trainable: one (group, seed), reporting each evaluation and the final score."""
    from ray import tune

    s = Sweep.from_json(Path(sweep["root"]), sweep)
    group, seed = config["group"], int(config["seed"])

    def report(**metrics: Any) -> None:
        tune.report({"normalized_score": float("nan"), "eval_reward": float("nan"), **metrics})

    result = run_trial(s, group, seed, report)
    tune.report({"stage": "evaluated", "step": -1, "eval_reward": result["mean_reward"], **result})


def progress_callback(console: Any = None) -> Any:
    """A Tune callback that shows each trial's progress: a live table on a terminal, else a line per event."""
    from flock.pipeline.sweep.progress import SweepProgress  # Ray: only once it is there

    return SweepProgress(console)


def _error_line(error: Any) -> str:
    cause = getattr(error, "cause", None)
    text = str(cause if isinstance(cause, BaseException) else error)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def run_sweep(
    sweep: Sweep,
    *,
    address: str | None = None,
    create: bool = False,
    log: Callable[[str], None] = lambda _msg: None,
    verbose: int = 0,
) -> dict[str, Any]:
    """Run (or continue) the sweep's trials on Ray Tune; returns each group's seeds' final scores.

    ``sweep`` comes from :func:`plan_sweep` (with ``create``: its folder, checked by
    :func:`check_new`, is written once Ray is reached) or :func:`read_sweep`. Raises :class:`FlockError` naming the first failed
    trial if any failed (the others finish first; ``--resume`` retries the failed ones).
    """
    statuses = {(g, s): trial_status(sweep, g, s) for g, s in sweep.trials}
    counts = {k: sum(v == k for v in statuses.values()) for k in ("kept", "resumes", "new")}
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")  # no TensorBoard/CSV files per trial
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # the legacy engine is silent at verbose=0
    start = time.perf_counter()
    with ray_session(address, log):
        from ray import tune

        if create:
            write_sweep(sweep)
        n_groups = len(sweep.groups)
        log(
            f"sweep {sweep.root}: {len(statuses)} trials ({n_groups} group{'s' * (n_groups != 1)} x "
            f"{len(sweep.seeds)} seed{'s' * (len(sweep.seeds) != 1)}) of --stage {sweep.stage}: "
            f"{counts['kept']} finished (kept), {counts['resumes']} resume from their checkpoints, "
            f"{counts['new']} to start"
        )

        trainable = tune.with_resources(
            tune.with_parameters(_ray_trainable, sweep={**sweep.to_json(), "root": str(sweep.root)}),
            {"cpu": 1},
        )
        storage = sweep.root / RAY_FOLDER
        experiment = storage / EXPERIMENT
        if tune.Tuner.can_restore(str(experiment)):
            tuner = tune.Tuner.restore(
                str(experiment), trainable, resume_unfinished=True, resume_errored=True
            )
        else:
            tuner = tune.Tuner(
                trainable,
                param_space={
                    "group": tune.grid_search(list(sweep.groups)),
                    "seed": tune.grid_search(list(sweep.seeds)),
                },
                tune_config=tune.TuneConfig(
                    num_samples=1, trial_name_creator=trial_name, trial_dirname_creator=trial_dirname
                ),
                run_config=tune.RunConfig(
                    name=EXPERIMENT,
                    storage_path=str(storage),
                    verbose=verbose,
                    callbacks=[progress_callback()],
                    failure_config=tune.FailureConfig(max_failures=0),
                ),
            )
        grid = tuner.fit()
        failed = []
        for result in grid:
            if result.error is not None:
                cfg = result.config or {}
                failed.append((cfg.get("group"), cfg.get("seed"), _error_line(result.error)))
    unfinished = [t for t in sweep.trials if not (sweep.run_folder(*t) / EVALUATION_FILE).is_file()]
    if unfinished and not failed:  # Tune stopped early (Ctrl-C): its state is saved
        raise FlockError(
            f"sweep stopped with {len(unfinished)} of {len(statuses)} trials unfinished; "
            f"flock sweep --resume --out {sweep.root} continues it"
        )
    if failed:
        group, seed, line = failed[0]
        more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
        raise FlockError(
            f"{len(failed)} of {len(statuses)} trials failed; {group}/seed_{seed}{more}: {line} "
            f"(the others are kept: --resume retries the failed ones)"
        )
    return summarize_sweep(sweep, counts, time.perf_counter() - start)


def summarize_sweep(
    sweep: Sweep, counts: dict[str, int] | None = None, seconds: float = 0.0
) -> dict[str, Any]:
    """Each group's seeds' final normalized scores and their mean, read from the run folders."""
    groups: dict[str, dict[str, Any]] = {}
    for group in sweep.groups:
        scores = {}
        for seed in sweep.seeds:
            path = sweep.run_folder(group, seed) / EVALUATION_FILE
            if path.is_file():
                scores[seed] = float(read_json(path)["normalized_score"])
        values = list(scores.values())
        groups[group] = {
            "seeds": list(scores),
            "scores": values,
            "mean": sum(values) / len(values) if values else float("nan"),
        }
    return {"root": str(sweep.root), "stage": sweep.stage, "groups": groups, "counts": counts or {},
            "seconds": seconds}  # fmt: skip
