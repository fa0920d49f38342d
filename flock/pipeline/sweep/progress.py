"""The progress of a sweep's trials, as a Tune callback: a live table on a terminal, else a line per event.

This module imports Ray; :func:`flock.pipeline.sweep.run.progress_callback` imports it once Ray
is there. Tune keeps the callback with the experiment (its class by reference, its state left
out), so a restored sweep shows its progress the same way, with this flock's code. What one run
of ``flock sweep`` needs from it (where to show the progress, each trial's retries) is a
:class:`Watch`, set with :func:`watching` around ``Tuner.fit``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from ray import tune

from flock.pipeline.sweep.trial import HOW, error_line, trial_name


@dataclass
class Watch:
    """One run of a sweep, as the callback sees it.

    ``terminal``: where the progress goes (None: this process's stderr); ``max_failures``: the
    retries each trial gets in this run; ``retries``: each trial's retries so far in this run;
    ``names``: each trial's name by its Tune folder (a trial that never started reports no config).
    """

    terminal: Any = None
    max_failures: int = 0
    retries: dict[str, int] = field(default_factory=dict)
    names: dict[str, str] = field(default_factory=dict)
    live: list[Any] = field(default_factory=list)  # live displays to stop when the run ends


_WATCH: Watch | None = None


@contextlib.contextmanager
def watching(watch: Watch) -> Iterator[Watch]:
    """``watch`` is the run every :class:`SweepProgress` of this process reports to, until the block ends."""
    global _WATCH
    _WATCH = watch
    try:
        yield watch
    finally:
        _WATCH = None
        for live in watch.live:  # Tune ended without on_experiment_end: the terminal is restored next
            live.stop()


def _last_error(trial: Any) -> str:
    """The trial's latest error as one line, from the copy Tune has just written beside it (or "see ray.log")."""
    from ray import cloudpickle

    try:
        with open(trial.pickled_error_file, "rb") as f:
            return error_line(cloudpickle.load(f))
    except Exception:  # Tune's copy is only for this line; the traceback is in ray.log
        return "see ray.log"


class SweepProgress(tune.Callback):
    """Each trial's progress; gives each trial ``max_failures`` retries in this run (a restored one too)."""

    COLUMNS = ("trial", "status", "stage", "step", "eval reward", "score")

    def __init__(self, console: Any = None) -> None:
        self._console = console
        self._live: Any = None
        self._own_watch = Watch()
        self._budgeted: set[str] = set()
        self.rows: dict[str, dict[str, str]] = {}

    def __getstate__(self) -> dict[str, Any]:
        return {}  # a console and a live display are this process's

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__()

    @property
    def watch(self) -> Watch:
        return _WATCH if _WATCH is not None else self._own_watch

    @property
    def console(self) -> Any:
        if self._console is None:
            from rich.console import Console

            terminal = self.watch.terminal
            self._console = Console(stderr=True) if terminal is None else Console(file=terminal)
        return self._console

    def _table(self) -> Any:
        from rich.table import Table

        done = sum(r["status"].startswith("done") for r in self.rows.values())
        table = Table(title=f"flock sweep: {done}/{len(self.rows)} trials done", title_justify="left")
        for c in self.COLUMNS:
            table.add_column(c, justify="right" if c in ("step", "eval reward", "score") else "left")
        for name, r in self.rows.items():
            table.add_row(name, *(r.get(c, "") for c in self.COLUMNS[1:]))
        return table

    def _row(self, trial: Any, status: str | None = None, result: dict | None = None) -> dict[str, str]:
        self.watch.names[str(trial.path)] = trial_name(trial)
        row = self.rows.setdefault(trial_name(trial), {"status": "pending"})
        if status is not None:
            row["status"] = status
        result = result or {}
        if result.get("stage"):
            row["stage"] = str(result["stage"])
        if isinstance(result.get("step"), int) and result["step"] >= 0:
            row["step"] = f"{result['step']}/{result.get('total', '?')}"
        reward = result.get("eval_reward")
        if isinstance(reward, float) and reward == reward:
            row["eval reward"] = f"{reward:.1f}"
        score = result.get("normalized_score")
        if isinstance(score, float) and score == score:
            row["score"] = f"{score:.3f}"
        if result.get("how") in HOW and row["status"] == "done":
            row["status"] = f"done ({result['how']})"
        return row

    def _show(self, trials: list[Any], line: str | None = None) -> None:
        """The table on a terminal; elsewhere ``line``, if any."""
        for t in trials:
            if trial_name(t) not in self.rows:
                done = t.status == "TERMINATED"
                self._row(t, "done" if done else "pending", t.last_result if done else None)
        if self.console.is_terminal:
            if self._live is None:
                from rich.live import Live

                # stdout and stderr stay where they are (Ray's log), not above the table
                self._live = Live(self._table(), console=self.console, refresh_per_second=2,
                                  redirect_stdout=False, redirect_stderr=False)  # fmt: skip
                self._live.start()
                self.watch.live.append(self._live)
            self._live.update(self._table())
        elif line is not None:
            self.console.print(line, highlight=False, soft_wrap=True)

    def on_trial_start(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        name = trial_name(trial)
        if trial.trial_id not in self._budgeted:  # a restored trial has failed before: a new budget
            self._budgeted.add(trial.trial_id)
            trial.max_failures = trial.num_failures + self.watch.max_failures
        retries = self.watch.retries.get(name, 0)
        again = f" again (retry {retries} of {self.watch.max_failures})" if retries else ""
        self._row(trial, "running")
        self._show(trials, f"trial {name} started{again}")

    def on_trial_result(self, iteration: int, trials: list, trial: Any, result: dict, **info: Any) -> None:
        self._row(trial, "running", result)
        self._show(trials)

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        row = self._row(trial, "done", trial.last_result)
        how = HOW.get((trial.last_result or {}).get("how"), "")
        score = f": normalized score {row['score']}" if "score" in row else ""
        self._show(trials, f"trial {trial_name(trial)} finished{how}{score}")

    def on_trial_recover(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        name = trial_name(trial)
        retries = self.watch.retries[name] = self.watch.retries.get(name, 0) + 1
        why = _last_error(trial)
        self._row(trial, f"retry {retries}")
        self._show(trials, f"trial {name} failed ({why}); retry {retries} of {self.watch.max_failures}")

    def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._row(trial, "FAILED")  # the sweep's end names it, with the command that finishes it
        self._show(trials)

    def on_experiment_end(self, trials: list, **info: Any) -> None:
        if self._live is not None:
            self._live.update(self._table())
            self._live.stop()
            self._live = None
