"""The progress of a sweep's trials, as a Tune callback: a live table on a terminal, else a line per event.

This module imports Ray; :func:`flock.pipeline.sweep.run.progress_callback` imports it once Ray
is there. Tune keeps the callback with the experiment (its class by reference, its state left
out), so a restored sweep shows its progress the same way, with this flock's code.
"""

from __future__ import annotations

from typing import Any

from ray import tune

from flock.pipeline.sweep.trial import HOW, trial_name


class SweepProgress(tune.Callback):
    COLUMNS = ("trial", "status", "stage", "step", "eval reward", "score")

    def __init__(self, console: Any = None) -> None:
        self._console = console
        self._live: Any = None
        self.rows: dict[str, dict[str, str]] = {}

    def __getstate__(self) -> dict[str, Any]:
        return {}  # a console and a live display are this process's

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__()

    @property
    def console(self) -> Any:
        if self._console is None:
            from rich.console import Console

            self._console = Console(stderr=True)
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

    def _show(self, trials: list[Any], event: str | None = None, trial: Any = None) -> None:
        for t in trials:
            if trial_name(t) not in self.rows:
                done = t.status == "TERMINATED"
                self._row(t, "done" if done else "pending", t.last_result if done else None)
        if self.console.is_terminal:
            if self._live is None:
                from rich.live import Live

                self._live = Live(self._table(), console=self.console, refresh_per_second=2)
                self._live.start()
            self._live.update(self._table())
        elif event is not None:
            row = self.rows[trial_name(trial)]
            how = HOW.get((trial.last_result or {}).get("how"), "") if event == "finished" else ""
            score = f": normalized score {row['score']}" if event == "finished" and "score" in row else ""
            self.console.print(f"trial {trial_name(trial)} {event}{how}{score}", highlight=False)

    def on_trial_start(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._row(trial, "running")
        self._show(trials, "started", trial)

    def on_trial_result(self, iteration: int, trials: list, trial: Any, result: dict, **info: Any) -> None:
        self._row(trial, "running", result)
        self._show(trials)

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._row(trial, "done", trial.last_result)
        self._show(trials, "finished", trial)

    def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._row(trial, "FAILED")
        self._show(trials, "failed", trial)

    def on_experiment_end(self, trials: list, **info: Any) -> None:
        if self._live is not None:
            self._live.update(self._table())
            self._live.stop()
            self._live = None
