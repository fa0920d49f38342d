"""Running a sweep on Ray Tune: each (group, seed) one Tune trial, one CPU each; the scores at the end.

A trial that fails (its Ray worker died, or its training raised) runs again, up to
``max_failures`` times in one run of the sweep (Tune's ``FailureConfig``); it then resumes from
its run folder's checkpoint exactly, as a resumed sweep does. A trial that still fails is named
at the end, one line each, with the ``flock sweep --resume`` command that finishes it.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flock.config.seeds import seed_folder
from flock.errors import FlockError
from flock.pipeline.common import EVALUATION_FILE
from flock.pipeline.sweep.cluster import ray_output, ray_session
from flock.pipeline.sweep.plan import Sweep, write_sweep
from flock.pipeline.sweep.trial import (
    error_line,
    read_json,
    run_trial,
    trial_dirname,
    trial_name,
    trial_status,
)

#: Ray Tune's own state: ``SWEEP/.ray/<EXPERIMENT>``.
RAY_FOLDER = ".ray"
EXPERIMENT = "tune"
#: What Ray and Tune print while the sweep runs: ``SWEEP/ray.log`` (appended by each run).
RAY_LOG = "ray.log"
#: How many times a failed trial runs again, by default, in one run of the sweep.
MAX_FAILURES = 2


class TrialsFailed(FlockError):
    """Trials that still failed after their retries; ``lines``: one line each, naming it and its fix."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__("\n".join(lines))
        self.lines = lines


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


def resume_command(sweep: Sweep, address: str | None = None) -> str:
    """The command that continues ``sweep`` (on the cluster at ``address``, when one was named)."""
    command = f"flock sweep --resume --out {shlex.quote(str(sweep.root))}"
    return command + (f" --address {shlex.quote(address)}" if address else "")


def _tuner(sweep: Sweep, verbose: int, max_failures: int) -> Any:
    """Tune's run of the sweep: restored from ``SWEEP/.ray`` when it has one, else a new one."""
    from ray import tune

    trainable = tune.with_resources(
        tune.with_parameters(_ray_trainable, sweep={**sweep.to_json(), "root": str(sweep.root)}),
        {"cpu": 1},
    )
    storage = sweep.root / RAY_FOLDER
    experiment = storage / EXPERIMENT
    if tune.Tuner.can_restore(str(experiment)):
        # Its trials keep their failure count; the progress callback gives each max_failures more.
        return tune.Tuner.restore(str(experiment), trainable, resume_unfinished=True, resume_errored=True)
    return tune.Tuner(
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
            failure_config=tune.FailureConfig(max_failures=max_failures),
        ),
    )


def _failure_lines(failed: list[Any], watch: Any, command: str) -> list[str]:
    """One line per trial that still failed: its name, its tries in this run, its last error, the fix."""
    lines = []
    for result in failed:
        cfg = result.config or {}
        if "group" in cfg:
            name = seed_folder(cfg["group"], cfg["seed"]).as_posix()
        else:  # it never reported (its worker could not start it)
            name = watch.names.get(str(result.path), Path(str(result.path)).name)
        tries = watch.retries.get(name, 0) + 1
        after = f" after {tries} tries" if tries > 1 else ""
        lines.append(f"trial {name} failed{after} ({error_line(result.error)}); finish it with {command}")
    return lines


def run_sweep(
    sweep: Sweep,
    *,
    address: str | None = None,
    create: bool = False,
    log: Callable[[str], None] = lambda _msg: None,
    verbose: int = 0,
    max_failures: int = MAX_FAILURES,
) -> dict[str, Any]:
    """Run (or continue) the sweep's trials on Ray Tune; returns each group's seeds' final scores.

    ``sweep`` comes from :func:`plan_sweep` (with ``create``: its folder, checked by
    :func:`check_new`, is written once Ray is reached) or :func:`read_sweep`. A failed trial runs
    again up to ``max_failures`` times, from its checkpoint. Raises :class:`TrialsFailed`, one line
    per trial that still failed, once the others have finished; Ray's own output goes to
    ``SWEEP/ray.log``, ``log`` gets flock's lines.
    """
    if max_failures < 0:
        raise FlockError(f"--max-failures {max_failures}: a count of retries, 0 or more")
    statuses = {(g, s): trial_status(sweep, g, s) for g, s in sweep.trials}
    counts = {k: sum(v == k for v in statuses.values()) for k in ("kept", "resumes", "new")}
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")  # no TensorBoard/CSV files per trial
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # the legacy engine is silent at verbose=0
    start = time.perf_counter()
    with ray_output(None if create else sweep.root / RAY_LOG) as output:

        def say(msg: str) -> None:  # flock's lines to the terminal, past Ray's log
            with contextlib.redirect_stderr(output.terminal):
                log(msg)

        with ray_session(address, say):
            if create:
                write_sweep(sweep)
                output.keep_in(sweep.root / RAY_LOG)
            n_groups = len(sweep.groups)
            say(
                f"sweep {sweep.root}: {len(statuses)} trials ({n_groups} group{'s' * (n_groups != 1)} x "
                f"{len(sweep.seeds)} seed{'s' * (len(sweep.seeds) != 1)}) of --stage {sweep.stage}: "
                f"{counts['kept']} finished (kept), {counts['resumes']} resume from their checkpoints, "
                f"{counts['new']} to start"
            )
            times = f"{max_failures} time{'s' * (max_failures != 1)}"
            say(f"a failed trial runs again up to {times}; Ray's output: {sweep.root / RAY_LOG}")
            from flock.pipeline.sweep.progress import Watch, watching

            with watching(Watch(terminal=output.terminal, max_failures=max_failures)) as watch:
                grid = _tuner(sweep, verbose, max_failures).fit()
            failed = [r for r in grid if r.error is not None]
    command = resume_command(sweep, address)
    if failed:
        raise TrialsFailed(_failure_lines(failed, watch, command))
    unfinished = [t for t in sweep.trials if not (sweep.run_folder(*t) / EVALUATION_FILE).is_file()]
    if unfinished:  # Tune stopped early (Ctrl-C): its state is saved
        raise FlockError(
            f"sweep stopped with {len(unfinished)} of {len(statuses)} trials unfinished; {command} continues it"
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
