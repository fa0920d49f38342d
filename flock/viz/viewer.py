"""``flock view``: open a recording in Rerun's viewer, serve it on the web, screenshot it, repair it.

Everything runs the ``rerun`` binary that ships with the ``rerun-sdk`` wheel, as a
child process; nothing here imports rerun itself. The web viewer and every
server the child starts are bound to 127.0.0.1 only (Rerun's own default is every
interface).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import FrameType
from urllib.parse import quote

from flock.errors import FlockError

LOOPBACK = "127.0.0.1"
WEB_PORT = 9090
GRPC_PORT = 9876
WINDOW_SIZE = (1280, 800)
#: How long a web viewer may take to start listening, and a screenshot to render.
START_TIMEOUT_S = 30.0
SCREENSHOT_TIMEOUT_S = 180.0
#: A native viewer that fails sooner than this is taken for one that could not open a window.
NATIVE_FALLBACK_S = 15.0
#: The first bytes of an .rrd file.
RRD_MAGIC = b"RRF"
#: Debian packages a headless screenshot needs (xvfb-run, a software Vulkan driver).
SCREENSHOT_PACKAGES = ("xvfb", "xauth", "mesa-vulkan-drivers", "libvulkan1")


def rerun_binary() -> str:
    """Path of the ``rerun`` executable shipped with the rerun-sdk wheel (or ``$RERUN_CLI_PATH``)."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return override
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        candidate = Path(spec.origin).parent / "rerun"
        if candidate.is_file():
            return str(candidate)
    # The venv's ``rerun`` script is a Python wrapper around the binary: killing it would leave
    # the binary running, so it is only the last resort.
    found = shutil.which("rerun")
    if found:
        return found
    raise FlockError("rerun: the rerun binary was not found (install rerun-sdk 0.41)")


def has_display(env: Mapping[str, str] | None = None) -> bool:
    """True when an X11 or Wayland display is set."""
    env = os.environ if env is None else env
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def repaired_path(path: Path) -> Path:
    """Where ``--repair`` writes: ``run.rrd`` -> ``run.repaired.rrd``."""
    return path.with_name(f"{path.stem}.repaired{path.suffix or '.rrd'}")


def repair_hint(path: Path) -> str:
    """The line that tells how to salvage a damaged recording."""
    return (
        f"repair it with `flock view --repair {path}` "
        f"(runs `rerun rrd merge --continue-on-error {path} -o {repaired_path(path)}`)"
    )


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("RUST_LOG", "warn")  # the viewer's INFO lines would drown flock's one line
    env.pop("RERUN", None)  # RERUN=off is for SDKs; the viewer has nothing to gain from it
    return env


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else "no output"


def _verify_reason(stderr: str, path: Path) -> str:
    """The first error line of ``rerun rrd verify``, without the file name it starts with."""
    for line in stderr.splitlines():
        line = line.strip()
        if not line or line.startswith("Error: Verification failed") or "verified without error" in line:
            continue
        for prefix in (f'"{path}":', f"{path}:"):
            if line.startswith(prefix):
                line = line[len(prefix) :].strip()
        return line
    return "unreadable"


def check_recording(path: str | os.PathLike[str]) -> Path:
    """The path of a readable recording, or :class:`FlockError` with one clear line.

    Missing, empty or not an ``.rrd`` file: says so. Damaged (``rerun rrd verify``
    fails, e.g. a file cut short): says so and how to repair it.
    """
    p = Path(path)
    if not p.exists():
        raise FlockError(f"{p}: no such recording")
    if not p.is_file():
        raise FlockError(f"{p}: not a file")
    with p.open("rb") as f:
        head = f.read(len(RRD_MAGIC))
    if len(head) < len(RRD_MAGIC):
        raise FlockError(f"{p}: empty file, not a Rerun recording")
    if head != RRD_MAGIC:
        raise FlockError(f"{p}: not a Rerun recording (.rrd)")
    proc = subprocess.run(
        [rerun_binary(), "rrd", "verify", str(p)], capture_output=True, text=True, env=_child_env()
    )
    if proc.returncode != 0 or "1 file verified without error" not in proc.stdout + proc.stderr:
        reason = _verify_reason(proc.stderr, p)
        raise FlockError(f"{p}: damaged recording ({reason}); {repair_hint(p)}")
    return p


def repair(path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None) -> Path:
    """Salvage what can be read of a damaged recording into ``output`` (default ``<name>.repaired.rrd``).

    Runs ``rerun rrd merge --continue-on-error`` and checks the result with ``rerun rrd verify``.
    """
    src = Path(path)
    if not src.is_file():
        raise FlockError(f"{src}: no such recording")
    dst = Path(output) if output is not None else repaired_path(src)
    if dst.resolve() == src.resolve():
        raise FlockError(f"{dst}: the repaired copy must not overwrite the recording")
    tmp = dst.with_name(dst.name + ".tmp")
    proc = subprocess.run(
        [rerun_binary(), "rrd", "merge", "--continue-on-error", str(src), "-o", str(tmp)],
        capture_output=True,
        text=True,
        env=_child_env(),
    )
    if proc.returncode != 0 or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        raise FlockError(f"{src}: could not be repaired ({_last_line(proc.stderr)})")
    os.replace(tmp, dst)
    try:
        check_recording(dst)
    except FlockError as exc:
        raise FlockError(f"{src}: repair wrote {dst}, which is still unreadable") from exc
    return dst


def free_port(host: str = LOOPBACK) -> int:
    """A TCP port that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _port_open(port: int, host: str = LOOPBACK) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        return s.connect_ex((host, port)) == 0


def web_url(port: int, grpc_port: int) -> str:
    """The address that opens the recording in the web viewer."""
    proxy = f"rerun+http://{LOOPBACK}:{grpc_port}/proxy"
    return f"http://{LOOPBACK}:{port}/?url={quote(proxy, safe='')}"


def web_command(path: Path, port: int, grpc_port: int) -> list[str]:
    """``rerun --web-viewer`` on ``path``, every server bound to 127.0.0.1."""
    return [
        rerun_binary(),
        "--web-viewer",
        "--bind",
        LOOPBACK,
        "--web-viewer-port",
        str(port),
        "--port",
        str(grpc_port),
        str(path),
    ]


def _stop(proc: subprocess.Popen[bytes], timeout: float = 5.0) -> None:
    """End a child started in its own session, and whatever it started: SIGTERM, then SIGKILL."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            continue
    proc.wait()


class _Terminated(Exception):
    """SIGTERM arrived while a child ran: stop it like Ctrl-C does."""


def _run_child(
    cmd: list[str], *, ready: Callable[[subprocess.Popen[bytes]], None] | None = None, log: Path
) -> int:
    """Run ``cmd`` until it exits or Ctrl-C/SIGTERM; the child always ends with us.

    The child gets its own session, so the terminal's Ctrl-C reaches flock only and flock
    stops the child itself. Returns the child's exit code, or -SIGINT when interrupted.
    """

    def on_term(signum: int, frame: FrameType | None) -> None:
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, on_term) if _main_thread() else None
    if _main_thread():
        # Ctrl-C must stop the viewer even when flock was started with SIGINT ignored or
        # blocked (both are inherited from the parent process, a test runner's say).
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    with log.open("wb") as out:
        proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=out, env=_child_env(), start_new_session=True
        )
        try:
            if ready is not None:
                ready(proc)
            return proc.wait()
        except (KeyboardInterrupt, _Terminated):
            return -signal.SIGINT
        finally:
            _stop(proc)
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def serve_web(
    path: str | os.PathLike[str],
    *,
    port: int = WEB_PORT,
    grpc_port: int = GRPC_PORT,
    on_ready: Callable[[str], None] | None = None,
    start_timeout: float = START_TIMEOUT_S,
) -> int:
    """Serve ``path`` in Rerun's web viewer on 127.0.0.1 until Ctrl-C (or SIGTERM).

    Calls ``on_ready(url)`` once the viewer listens. Returns 0 when stopped by
    Ctrl-C/SIGTERM; raises :class:`FlockError` if the viewer fails to start or dies.
    """
    p = check_recording(path)
    if port == grpc_port:
        raise FlockError(f"--port and --grpc-port must differ (both {port})")
    for what, number in (("web viewer port", port), ("gRPC port", grpc_port)):
        if _port_open(number):
            raise FlockError(
                f"{what} {number} on {LOOPBACK} is in use; choose another with --port/--grpc-port"
            )
    with tempfile.TemporaryDirectory(prefix="flock-view-") as tmp:
        log = Path(tmp) / "rerun.log"

        def ready(proc: subprocess.Popen[bytes]) -> None:
            deadline = time.monotonic() + start_timeout
            while not _port_open(port):
                if proc.poll() is not None:
                    raise FlockError(
                        f"{p}: the web viewer exited at start (code {proc.returncode}): "
                        f"{_last_line(log.read_text(errors='replace'))}"
                    )
                if time.monotonic() > deadline:
                    raise FlockError(
                        f"{p}: the web viewer did not listen on port {port} within {start_timeout:.0f} s"
                    )
                time.sleep(0.1)
            if on_ready is not None:
                on_ready(web_url(port, grpc_port))

        code = _run_child(web_command(p, port, grpc_port), ready=ready, log=log)
        if code == -signal.SIGINT:
            return 0
        raise FlockError(
            f"{p}: the web viewer stopped (code {code}): {_last_line(log.read_text(errors='replace'))}"
        )


def open_native(path: str | os.PathLike[str], *, grpc_port: int | None = None) -> int:
    """Open ``path`` in Rerun's native viewer and wait until it closes (or Ctrl-C); its exit code.

    The viewer's own server listens on 127.0.0.1 (``grpc_port``, default: a free one).
    """
    p = check_recording(path)
    cmd = [rerun_binary(), "--bind", LOOPBACK, "--port", str(grpc_port) if grpc_port else "auto", str(p)]
    with tempfile.TemporaryDirectory(prefix="flock-view-") as tmp:
        code = _run_child(cmd, log=Path(tmp) / "rerun.log")
    return 0 if code == -signal.SIGINT else code


def screenshot_command(path: Path, png: Path, size: tuple[int, int], *, display: bool) -> list[str]:
    """The command that renders ``path``'s viewer into ``png``: under ``xvfb-run`` without a display."""
    w, h = size
    viewer = [
        rerun_binary(),
        "--bind",
        LOOPBACK,
        "--port",
        "auto",
        str(path),
        "--screenshot-to",
        str(png),
        "--window-size",
        f"{w}x{h}",
    ]
    if display:
        return viewer
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        raise FlockError(
            "--screenshot needs a display or xvfb-run; on Debian: "
            f"apt-get install {' '.join(SCREENSHOT_PACKAGES)}"
        )
    return [xvfb, "-a", "-s", f"-screen 0 {w}x{h}x24", *viewer]


def screenshot(
    path: str | os.PathLike[str],
    png: str | os.PathLike[str],
    *,
    size: tuple[int, int] = WINDOW_SIZE,
    timeout: float = SCREENSHOT_TIMEOUT_S,
) -> Path:
    """Render the viewer, with the recording's blueprint, into a PNG (under Xvfb where no display is set)."""
    p = check_recording(path)
    out = Path(png)
    if not out.parent.is_dir():
        raise FlockError(f"{out}: folder {out.parent} does not exist")
    if min(size) < 100 or max(size) > 8192:
        raise FlockError(f"--window-size: {size[0]}x{size[1]} is out of range (100 to 8192 pixels)")
    tmp = out.with_name(out.name + ".tmp.png")
    tmp.unlink(missing_ok=True)
    cmd = screenshot_command(p, tmp, size, display=has_display())
    with tempfile.TemporaryDirectory(prefix="flock-view-") as d:
        log = Path(d) / "rerun.log"
        with log.open("wb") as f:
            proc = subprocess.Popen(
                cmd, stdin=subprocess.DEVNULL, stdout=f, stderr=f, env=_child_env(), start_new_session=True
            )
            try:
                code = proc.wait(timeout)
            except subprocess.TimeoutExpired:
                _stop(proc)
                raise FlockError(f"{p}: the screenshot took longer than {timeout:.0f} s") from None
            except BaseException:
                _stop(proc)
                raise
        if code != 0 or not tmp.is_file() or tmp.stat().st_size == 0:
            tmp.unlink(missing_ok=True)
            raise FlockError(
                f"{p}: the viewer could not render a screenshot (code {code}): "
                f"{_last_line(log.read_text(errors='replace'))}"
            )
    os.replace(tmp, out)
    return out


def parse_window_size(text: str) -> tuple[int, int]:
    """``"1280x800"`` -> ``(1280, 800)``."""
    try:
        w, h = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise FlockError(f"--window-size: expected WIDTHxHEIGHT such as 1280x800, got {text!r}") from None
    return w, h


__all__ = [
    "GRPC_PORT",
    "LOOPBACK",
    "SCREENSHOT_PACKAGES",
    "WEB_PORT",
    "check_recording",
    "free_port",
    "has_display",
    "open_native",
    "parse_window_size",
    "repair",
    "repair_hint",
    "repaired_path",
    "rerun_binary",
    "screenshot",
    "serve_web",
    "web_url",
]


def show(
    path: Path,
    *,
    web: bool = False,
    port: int = WEB_PORT,
    grpc_port: int = GRPC_PORT,
    shot: Path | None = None,
    window_size: str = f"{WINDOW_SIZE[0]}x{WINDOW_SIZE[1]}",
    fix: bool = False,
) -> None:
    """What ``flock view`` does: repair, screenshot, native viewer or web viewer on 127.0.0.1."""
    if fix:
        fixed = repair(path)
        print(f"repaired {path} into {fixed}", flush=True)
        path = fixed
    if shot is not None:
        print(f"wrote {screenshot(path, shot, size=parse_window_size(window_size))}", flush=True)
        return
    if not web and has_display():
        started = time.monotonic()
        code = open_native(path)
        if code == 0:
            return
        if time.monotonic() - started > NATIVE_FALLBACK_S:
            raise FlockError(f"{path}: the native viewer exited with code {code}")
        # It failed at start (a display that cannot be used, say): a browser can still show it.
        print(
            f"flock: the native viewer failed (code {code}); serving the web viewer instead",
            file=sys.stderr,
            flush=True,
        )

    def ready(url: str) -> None:
        print(f"serving {path} at {url} (Ctrl-C to stop)", flush=True)

    serve_web(path, port=port, grpc_port=grpc_port, on_ready=ready)
    print("flock: stopped the viewer", file=sys.stderr, flush=True)
