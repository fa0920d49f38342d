"""Where a sweep's trials run: a local Ray instance or the cluster at ``--address`` (else ``RAY_ADDRESS``).

The address is checked with a plain TCP connection first (``ray.init`` on a closed port retries
for minutes), and ``ray.init`` runs quietly. While a sweep runs, what Ray and Tune print (from
Python and from Ray's C++ core, to this process's stdout and stderr) goes to ``SWEEP/ray.log``
(:func:`ray_output`); flock's own lines go to the terminal.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any, TextIO
from urllib.parse import urlsplit

from flock.errors import FlockError

#: How long the reachability check of an ``--address`` waits for a TCP connection.
CONNECT_TIMEOUT_S = 5.0


def resolve_address(address: str | None) -> tuple[str, str]:
    """``(address for ray.init, how to name it in messages)``: ``--address``, else ``RAY_ADDRESS``, else local."""
    if address:
        return address, f"--address {address}"
    env = os.environ.get("RAY_ADDRESS")
    if env:
        return env, f"RAY_ADDRESS={env}"
    return "local", "a local Ray instance"


def _dialled(address: str) -> str | None:
    """The host:port ``ray.init`` dials for ``address`` (it turns 127.0.0.1 into the node's IP), if known."""
    try:
        from ray._private.services import canonicalize_bootstrap_address

        return canonicalize_bootstrap_address(address)
    except Exception:  # a private helper of Ray's: without it, check the address as given
        return None


def check_reachable(address: str, label: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """One line, within ``timeout`` seconds, when nothing answers at ``address`` (host:port or ray://host:port).

    ``ray.init`` on a closed port retries for minutes; this TCP check fails at once.
    """
    if address in ("auto", "local"):
        return
    parts = urlsplit(address if "://" in address else f"//{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise FlockError(f"{label}: expected host:port (e.g. 127.0.0.1:6379) or ray://host:port")
    where = f"{host}:{port}"
    dialled = None if "://" in address else _dialled(where)
    if dialled and dialled != where:
        where = f"{dialled} (where Ray dials for {host}:{port})"
        host, _, dial_port = dialled.rpartition(":")
        host, port = host.strip("[]"), int(dial_port)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise FlockError(f"{label}: no Ray cluster answers at {where} ({reason})") from None


@contextlib.contextmanager
def _stderr_dropped() -> Iterator[None]:
    """File descriptor 2 into a throw-away file: Ray's C++ core logs each connection retry there."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield
            finally:
                sys.stderr.flush()
                os.dup2(saved, 2)
    finally:
        os.close(saved)


@contextlib.contextmanager
def ray_session(address: str | None, log: Callable[[str], None]) -> Iterator[str]:
    """``ray.init`` on a local instance or the cluster at ``address``, quiet; ``ray.shutdown`` after."""
    import logging

    where, label = resolve_address(address)
    if where != "local":
        # A port that answers but is no Ray cluster: Ray's own retries (3 x 41 s) would take
        # minutes. One try with a 15 s GCS timeout (a user's own settings win); Ray's C++ warnings
        # of each retry stay off the terminal. Ray reads these when it is imported.
        os.environ.setdefault("RAY_gcs_server_port_wait_time_s", "1")
        os.environ.setdefault("RAY_py_gcs_connect_timeout_s", "15")
        os.environ.setdefault("RAY_BACKEND_LOG_LEVEL", "error")
    try:
        import ray
    except ImportError:
        raise FlockError("flock sweep needs Ray Tune: pip install 'flock[sweep]'") from None
    check_reachable(where, label)
    try:
        with _stderr_dropped() if where != "local" else contextlib.nullcontext():
            ray.init(
                address=where,
                log_to_driver=False,  # the trials' own output stays in Ray's logs
                logging_level=logging.ERROR,
                include_dashboard=False if where == "local" else None,
            )
    except (ConnectionError, RuntimeError, TimeoutError, ValueError) as exc:
        first = next((line for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        hint = (
            "; a cluster with token authentication also needs RAY_AUTH_MODE=token here"
            if where != "local" and "RAY_AUTH_MODE" not in os.environ
            else ""
        )
        raise FlockError(f"{label}: cannot join the Ray cluster ({first.strip()}{hint})") from None
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        log(f"Ray: {label if where != 'local' else 'local instance'}, {cpus} CPUs")
        yield label
    finally:
        ray.shutdown()


class RayOutput:
    """Where Ray's output goes while a sweep runs (a file), and where flock's own goes (``terminal``)."""

    def __init__(self, terminal: TextIO, sink: IO[bytes]) -> None:
        self.terminal = terminal
        self._sink = sink

    def _point(self, sink: IO[bytes]) -> None:
        _flush()
        for fd in (1, 2):
            os.dup2(sink.fileno(), fd)

    def keep_in(self, path: Path) -> None:
        """From now on into ``path`` (appended), with what was written so far (before the sweep folder existed)."""
        _flush()
        file = open(path, "ab")  # noqa: SIM115 - closed by close()
        self._sink.seek(0)
        shutil.copyfileobj(self._sink, file)
        file.flush()
        self._point(file)
        self._sink.close()
        self._sink = file

    def close(self) -> None:
        self._sink.close()


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()


def _on_fd(stream: Any, fd: int) -> bool:
    try:
        return stream.fileno() == fd
    except (AttributeError, OSError, ValueError):
        return False


@contextlib.contextmanager
def ray_output(path: Path | None) -> Iterator[RayOutput]:
    """File descriptors 1 and 2 of this process into ``path`` (appended), or a temporary file until
    :meth:`RayOutput.keep_in` names one; restored after.

    Ray logs from Python and from its C++ core, and Tune writes each failed trial's traceback: all
    of it goes to the file. ``terminal`` writes to what stderr was before, for flock's own lines.
    """
    _flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    if _on_fd(sys.stderr, 2):
        encoding = getattr(sys.stderr, "encoding", None) or "utf-8"
        terminal: TextIO = open(  # noqa: SIM115 - closed below
            os.dup(saved[2]), "w", buffering=1, encoding=encoding, errors="backslashreplace"
        )
    else:  # stderr is no file descriptor (captured in a test): flock's lines go there as before
        terminal = sys.stderr
    sink: IO[bytes] = open(path, "ab") if path is not None else tempfile.TemporaryFile()  # noqa: SIM115
    output = RayOutput(terminal, sink)
    try:
        output._point(sink)
        yield output
    finally:
        _flush()
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        if terminal is not sys.stderr:
            terminal.close()
        output.close()
