"""A :class:`flock.viz.recorder.Recorder` in a child process, so recording runs beside the simulation.

Importing rerun costs about a quarter of a second of CPU, and encoding a thousand
episodes another tenth, while ``flock generate`` of a thousand episodes takes about a
second, most of it starting up. ``flock generate`` therefore hands its rollouts to a
recorder in a child process (the parent never imports rerun) through a queue whose
feeder thread never blocks the simulation. The child writes ``<file>.tmp`` and renames
it on :meth:`close`, as :class:`~flock.viz.recorder.Recorder` does; :meth:`discard` leaves any
existing file alone. Where a core is free the child's work runs beside the parent's
and costs little wall time; where none is, its CPU time counts in full.

What keeps the child cheap (two cores, 1000 episodes: the recording's CPU time fell
from about 1.0 s to about 0.4-0.5 s, child and parent together):

* it is forked where that is safe (see :func:`start_method`): no second interpreter,
  no second import of the command line and its modules; else it is spawned;
* it never imports pandas: pyarrow imports pandas, when installed, the first time it
  converts a numpy array (to check whether the array is a pandas object), a quarter
  of a second spent on nothing the recording uses;
* it receives only what the recorder reads (the recorded worlds, the world state in
  float32), about half of each rollout's bytes;
* it leaves with ``os._exit`` once the file is in place: Rerun's exit handlers and the
  interpreter's teardown would only delay the parent's wait.

Ctrl-C reaches the whole process group; the child ignores it and the parent, which
gets it too, discards: it kills the child and deletes the ``.tmp`` file. If the parent
is killed, the child notices at once (a thread waits for it) and deletes its ``.tmp`` file.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import sys
import threading
from pathlib import Path
from types import TracebackType
from typing import Any

from flock.config import Config, EnvConfig
from flock.errors import FlockError

_CLOSE_TIMEOUT_S = 600.0
START_METHODS = ("fork", "spawn")
# Libraries whose threads or global state a forked child must not inherit half-made.
_NO_FORK_AFTER = ("rerun_bindings", "torch")


def start_method() -> str:
    """``fork`` where that is safe, else ``spawn``.

    Fork is taken on Linux while the parent runs one Python thread and has not loaded
    rerun (whose Rust threads and runtime a fork would copy in an unknown state) or
    torch. ``flock generate`` starts its recorder before anything of that, so it forks.
    (OpenBLAS's idle worker thread, which numpy starts, is fork-safe.)
    """
    if not sys.platform.startswith("linux") or "fork" not in mp.get_all_start_methods():
        return "spawn"
    if threading.active_count() > 1 or any(m in sys.modules for m in _NO_FORK_AFTER):
        return "spawn"
    return "fork"


class _NoPandas:
    """A meta path finder that makes ``import pandas`` fail, as if pandas were not installed.

    (``sys.modules["pandas"] = None`` would not do: pyarrow's Cython import takes the None
    for the module.)
    """

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> None:
        if name == "pandas" or name.startswith("pandas."):
            raise ModuleNotFoundError(f"No module named {name!r} (not loaded by the recorder)", name=name)
        return None


def _watch_parent(tmp: Path) -> None:
    """Child side, in a thread: when the parent dies, delete the partial file and leave at once.

    However the parent died (SIGKILL, say, perhaps halfway through sending a rollout, which
    would leave the main thread waiting for the rest of it), no ``.tmp`` file stays behind.
    """
    parent = mp.parent_process()
    if parent is None:
        return

    def watch() -> None:
        mp.connection.wait([parent.sentinel])
        tmp.unlink(missing_ok=True)
        os._exit(1)

    threading.Thread(target=watch, name="flock-recorder-watch", daemon=True).start()


def _serve(path: str, cfg: EnvConfig, name: str, inbox: Any, reply: Any) -> None:
    """Child side: record what arrives until ``close``; answer once, then leave."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what a Ctrl-C means
    _watch_parent(Path(path + ".tmp"))
    if "pandas" not in sys.modules:
        sys.meta_path.insert(0, _NoPandas())  # pyarrow then skips its pandas checks
    rec = None
    answer: tuple[str, str] | None = None
    try:
        from flock.viz.recorder import Recorder

        rec = Recorder(path, cfg, name=name)
        while answer is None:
            msg = inbox.get()
            if msg[0] == "rollout":
                rec.add_rollout(msg[1], **msg[2])
            else:  # "close"
                answer = ("ok", str(rec.close()))
    except Exception as exc:  # reported to the parent as one line
        answer = ("error", f"{exc.__class__.__name__}: {exc}")
        if rec is not None:
            try:
                rec.discard()
            except Exception:
                Path(path + ".tmp").unlink(missing_ok=True)
    finally:
        try:
            if answer is not None:
                reply.send(answer)
        finally:
            os._exit(0)


def _slim(rollout: Any, kwargs: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """What the recorder reads of a rollout, in about half the bytes: the recorded worlds only,
    the world state and a*_c in float32 (which the recorder converts them to first), no Reynolds
    velocities."""
    import numpy as np

    worlds = kwargs.get("worlds")
    sel = slice(None) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)

    def pick(a: Any, dtype: Any = None) -> Any:
        return None if a is None else np.asarray(np.asarray(a)[:, sel], dtype=dtype)

    slim = dataclasses.replace(
        rollout,
        seeds=None if rollout.seeds is None else np.asarray(rollout.seeds)[sel],
        obs=pick(rollout.obs),
        actions=pick(rollout.actions),
        expert_actions=pick(rollout.expert_actions),
        reynolds_velocity=np.empty((0, 0, 2)),
        expert_velocity=pick(rollout.expert_velocity, np.float32),
        radii=pick(rollout.radii, np.float32),
        rewards=pick(rollout.rewards),
        eps_f=pick(rollout.eps_f),
        eps_g=pick(rollout.eps_g),
        positions=pick(rollout.positions, np.float32),
        velocities=pick(rollout.velocities, np.float32),
    )
    return slim, {**kwargs, "worlds": None}


class RecorderProcess:
    """Same use as :class:`flock.viz.recorder.Recorder` (``add_rollout``, ``close``, a context manager).

    ``start`` is the multiprocessing start method, ``fork`` or ``spawn`` (default:
    :func:`start_method`). Both write the same file.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        cfg: Config | EnvConfig | None = None,
        *,
        name: str,
        start: str | None = None,
    ) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise FlockError(f"{self.path}: folder {self.path.parent} does not exist")
        self.start_method = start_method() if start is None else start
        if self.start_method not in START_METHODS:
            raise ValueError(f"start: expected one of {', '.join(START_METHODS)}, got {start!r}")
        env = cfg.env if isinstance(cfg, Config) else (cfg or EnvConfig())
        ctx = mp.get_context(self.start_method)
        self._inbox = ctx.Queue()
        self._reply, child_end = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(
            target=_serve, args=(str(self.path), env, name, self._inbox, child_end), daemon=True
        )
        self._proc.start()
        child_end.close()
        self._done = False

    def add_rollout(self, rollout: Any, **kwargs: Any) -> None:
        """Queue a rollout; see :meth:`flock.viz.recorder.Recorder.add_rollout` for the keywords."""
        if self._done:
            raise FlockError(f"{self.path}: recorder is closed")
        if self._reply.poll():  # the child has already failed: it reads nothing more (close says why)
            return
        from flock.records import Rollout  # (loaded already where a rollout was made)

        if isinstance(rollout, Rollout):  # anything else goes as it is, for the child to refuse
            rollout, kwargs = _slim(rollout, kwargs)
        self._inbox.put(("rollout", rollout, kwargs))

    def close(self) -> Path:
        """Wait for the child to write everything and move the file into place."""
        if self._done:
            return self.path
        try:
            self._inbox.put(("close",))
            mp.connection.wait([self._reply, self._proc.sentinel], timeout=_CLOSE_TIMEOUT_S)
        except BaseException:  # e.g. Ctrl-C while waiting: no file, as if it had come earlier
            self.discard()
            raise
        self._done = True
        if self._reply.poll():
            status, detail = self._reply.recv()
        else:
            self._proc.join(timeout=1)
            status, detail = "error", f"the recorder process did not answer (exit code {self._proc.exitcode})"
        self._stop()
        if status != "ok":
            raise FlockError(f"{self.path}: recording failed ({detail})")
        return self.path

    def discard(self) -> None:
        """Stop the child at once and delete its partial file; ``path`` is left as it was."""
        if self._done:
            return
        self._done = True
        self._proc.kill()  # what it has not encoded yet is not worth waiting for
        self._stop()
        self.path.with_name(self.path.name + ".tmp").unlink(missing_ok=True)

    def _stop(self) -> None:
        self._inbox.cancel_join_thread()  # whatever the child did not read is not worth waiting for
        self._inbox.close()
        self._proc.join(timeout=30)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=5)
        self._reply.close()

    def __enter__(self) -> RecorderProcess:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()
