"""A :class:`flock.viz.Recorder` in a child process, so recording runs beside the simulation.

Importing rerun and encoding its columns costs about a second per process, and on a
two-core machine that is as long as generating a thousand episodes. ``flock
generate`` therefore hands its rollouts to a recorder in a child process (the
parent never imports rerun) through a queue whose feeder thread never blocks the
simulation. The child writes ``<file>.tmp`` and renames it on :meth:`close`, as
:class:`~flock.viz.Recorder` does; :meth:`discard` leaves any existing file alone.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
from pathlib import Path
from types import TracebackType
from typing import Any

from flock.config import Config, EnvConfig
from flock.errors import FlockError

_CLOSE_TIMEOUT_S = 600.0


def _serve(path: str, cfg: EnvConfig, name: str, inbox: Any, outbox: Any) -> None:
    """Child side: record what arrives until ``close`` or ``discard``; report the outcome."""
    try:
        from flock.viz import Recorder

        rec = Recorder(path, cfg, name=name)
        parent = mp.parent_process()
        while True:
            try:
                msg = inbox.get(timeout=0.5)
            except queue.Empty:
                if parent is not None and not parent.is_alive():  # the parent was killed: leave no file
                    rec.discard()
                    return
                continue
            if msg[0] == "rollout":
                rec.add_rollout(msg[1], **msg[2])
            elif msg[0] == "close":
                outbox.put(("ok", str(rec.close())))
                return
            else:
                rec.discard()
                outbox.put(("discarded", path))
                return
    except Exception as exc:  # reported to the parent as one line
        outbox.put(("error", f"{exc.__class__.__name__}: {exc}"))


class RecorderProcess:
    """Same use as :class:`flock.viz.Recorder` (``add_rollout``, ``close``, a context manager)."""

    def __init__(
        self, path: str | os.PathLike[str], cfg: Config | EnvConfig | None = None, *, name: str
    ) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise FlockError(f"{self.path}: folder {self.path.parent} does not exist")
        env = cfg.env if isinstance(cfg, Config) else (cfg or EnvConfig())
        ctx = mp.get_context("spawn")  # no fork of a process with numba and torch threads
        self._inbox, self._outbox = ctx.Queue(), ctx.Queue()
        self._proc = ctx.Process(
            target=_serve, args=(str(self.path), env, name, self._inbox, self._outbox), daemon=True
        )
        self._proc.start()
        self._done = False

    def add_rollout(self, rollout: Any, **kwargs: Any) -> None:
        """Queue a rollout; see :meth:`flock.viz.Recorder.add_rollout` for the keywords."""
        if self._done:
            raise FlockError(f"{self.path}: recorder is closed")
        self._inbox.put(("rollout", rollout, kwargs))

    def _finish(self, what: str) -> tuple[str, str]:
        self._done = True
        self._inbox.put((what,))
        try:
            reply = self._outbox.get(timeout=_CLOSE_TIMEOUT_S)
        except Exception:
            reply = ("error", f"the recorder process did not answer (exit code {self._proc.exitcode})")
        self._proc.join(timeout=30)
        if self._proc.is_alive():
            self._proc.kill()
        return reply

    def close(self) -> Path:
        """Wait for the child to write everything and move the file into place."""
        if self._done:
            return self.path
        status, detail = self._finish("close")
        if status != "ok":
            raise FlockError(f"{self.path}: recording failed ({detail})")
        return self.path

    def discard(self) -> None:
        """Stop the child and delete its partial file."""
        if not self._done:
            self._finish("discard")

    def __enter__(self) -> RecorderProcess:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()
