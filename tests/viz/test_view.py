"""``flock view``: clear errors, repair, a web viewer on 127.0.0.1 only, and real screenshots."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.errors import FlockError
from flock.rollout import ExpertPolicy, rollout
from flock.viz import recorder as viz
from flock.viz import viewer as view

runner = CliRunner()


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "flock.rrd"
    viz.record_rollout(rollout(ExpertPolicy(), seeds=[1, 2]), path, label="expert")
    return path


@pytest.fixture
def damaged(recording, tmp_path) -> Path:
    """A recording cut short, as by a crash mid-write."""
    path = tmp_path / "cut.rrd"
    data = recording.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def test_checks_name_missing_foreign_and_damaged_files(recording, damaged, tmp_path):
    assert view.check_recording(recording) == recording
    with pytest.raises(FlockError, match="no such recording"):
        view.check_recording(tmp_path / "nope.rrd")
    (tmp_path / "empty.rrd").write_bytes(b"")
    with pytest.raises(FlockError, match="empty file"):
        view.check_recording(tmp_path / "empty.rrd")
    (tmp_path / "text.rrd").write_text("not a recording\n")
    with pytest.raises(FlockError, match="not a Rerun recording"):
        view.check_recording(tmp_path / "text.rrd")
    with pytest.raises(FlockError, match="damaged recording") as info:
        view.check_recording(damaged)
    assert "flock view --repair" in str(info.value)
    assert "rerun rrd merge --continue-on-error" in str(info.value)


def test_cli_errors_are_one_line(recording, damaged, tmp_path):
    r = runner.invoke(app, ["view", str(tmp_path / "nope.rrd")])
    assert r.exit_code == 1
    assert r.stderr.strip().count("\n") == 0 and "no such recording" in r.stderr
    r = runner.invoke(app, ["view", str(damaged)])
    assert r.exit_code == 1
    assert r.stderr.strip().count("\n") == 0 and "--repair" in r.stderr
    r = runner.invoke(
        app, ["view", "--window-size", "big", "--screenshot", str(tmp_path / "x.png"), str(recording)]
    )
    assert r.exit_code == 1 and "WIDTHxHEIGHT" in r.stderr


def test_repair_salvages_a_cut_file(damaged):
    fixed = view.repair(damaged)
    assert fixed == damaged.with_name("cut.repaired.rrd")
    assert view.check_recording(fixed) == fixed
    from rerun.chunk import RrdReader

    assert any(chunk.entity_path == "/world/border" for chunk in RrdReader(fixed).stream())


def test_cli_repair_then_views_the_repaired_copy(damaged, monkeypatch):
    served = []
    monkeypatch.setattr(view, "has_display", lambda env=None: False)
    monkeypatch.setattr(view, "serve_web", lambda path, **kw: served.append(Path(path)) or 0)
    r = runner.invoke(app, ["view", "--repair", str(damaged)])
    assert r.exit_code == 0, r.output
    assert served == [damaged.with_name("cut.repaired.rrd")]


def test_display_decides_native_or_web(recording, monkeypatch):
    calls = []
    monkeypatch.setattr(view, "serve_web", lambda path, **kw: calls.append(("web", kw["port"])) or 0)
    monkeypatch.setattr(view, "open_native", lambda path, **kw: calls.append(("native", None)) or 0)
    monkeypatch.setattr(view, "has_display", lambda env=None: True)
    assert runner.invoke(app, ["view", str(recording)]).exit_code == 0
    assert runner.invoke(app, ["view", "--web", "--port", "9123", str(recording)]).exit_code == 0
    monkeypatch.setattr(view, "has_display", lambda env=None: False)
    assert runner.invoke(app, ["view", str(recording)]).exit_code == 0
    assert calls == [("native", None), ("web", 9123), ("web", view.WEB_PORT)]
    # A display that cannot be used: the native viewer fails, the web viewer takes over.
    calls.clear()
    monkeypatch.setattr(view, "has_display", lambda env=None: True)
    monkeypatch.setattr(view, "open_native", lambda path, **kw: calls.append(("native", None)) or 1)
    r = runner.invoke(app, ["view", str(recording)])
    assert r.exit_code == 0 and calls == [("native", None), ("web", view.WEB_PORT)]
    assert "serving the web viewer instead" in r.stderr


def test_has_display_and_urls():
    assert not view.has_display({})
    assert view.has_display({"DISPLAY": ":0"}) and view.has_display({"WAYLAND_DISPLAY": "wayland-0"})
    assert not view.has_display({"DISPLAY": ""})
    assert (
        view.web_url(9090, 9876) == "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy"
    )
    assert view.repaired_path(Path("a/run.rrd")) == Path("a/run.repaired.rrd")
    assert view.parse_window_size("640x480") == (640, 480)
    cmd = view.web_command(Path("f.rrd"), 1, 2)
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"


def _listening(port: int) -> list[str]:
    """Local addresses of the TCP sockets listening on ``port`` (from /proc/net/tcp and tcp6)."""
    found = []
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        if not os.path.exists(table):
            continue
        with open(table) as f:
            next(f)
            for line in f:
                fields = line.split()
                address, state = fields[1], fields[3]
                host, hexport = address.split(":")
                if state == "0A" and int(hexport, 16) == port:  # 0A: LISTEN
                    if width == 8:
                        found.append(socket.inet_ntoa(bytes.fromhex(host)[::-1]))
                    else:
                        raw = bytes.fromhex(host)
                        words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                        found.append(socket.inet_ntop(socket.AF_INET6, words))
    return found


def _non_loopback_address() -> str | None:
    """An address of this machine other than 127.0.0.1, if it has one."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("10.255.255.255", 1))  # no packet is sent: this only picks a route
            address = s.getsockname()[0]
    except OSError:
        return None
    return None if address.startswith("127.") else address


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/net/tcp")
def test_web_viewer_serves_on_loopback_only_and_stops_on_ctrl_c(recording):
    port, grpc_port = view.free_port(), view.free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "flock.cli",
            "view",
            "--port",
            str(port),
            "--grpc-port",
            str(grpc_port),
            str(recording),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60
        while not any("serving" in line for line in lines):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "the web viewer did not start within 60 s"
            time.sleep(0.1)
        line = next(line for line in lines if "serving" in line)
        assert view.web_url(port, grpc_port) in line
        for p in (port, grpc_port):
            addresses = _listening(p)
            assert addresses, f"nothing listens on port {p}"
            assert set(addresses) == {"127.0.0.1"}, f"port {p} listens on {addresses}"
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
        other = _non_loopback_address()
        if other is not None:
            with socket.socket() as s:
                s.settimeout(2)
                assert s.connect_ex((other, port)) != 0, f"the viewer answers on {other}"
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            import psutil

            for child in psutil.Process(proc.pid).children(recursive=True):  # the rerun viewer
                child.kill()
            proc.kill()
            proc.wait()
    assert code == 0
    assert "stopped" in proc.stderr.read()
    assert not _listening(port) and not _listening(grpc_port), "the viewer outlived flock view"


def _screenshot_skip_reason() -> str | None:
    if view.has_display():
        return None
    if shutil.which("xvfb-run") is None:
        return "no display and no xvfb-run (apt-get install " + " ".join(view.SCREENSHOT_PACKAGES) + ")"
    icds = [p for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d") for p in Path(d).glob("*.json")]
    if not icds:
        return "no Vulkan driver for Xvfb (apt-get install mesa-vulkan-drivers libvulkan1)"
    return None


@pytest.mark.skipif(_screenshot_skip_reason() is not None, reason=str(_screenshot_skip_reason()))
def test_screenshot_is_a_real_image_of_the_flock(recording, tmp_path):
    from PIL import Image

    png = tmp_path / "shot.png"
    r = runner.invoke(app, ["view", "--screenshot", str(png), "--window-size", "1280x800", str(recording)])
    assert r.exit_code == 0, r.output
    assert f"wrote {png}" in r.stdout
    image = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = image.shape
    assert w >= 1280 and h >= 800 and abs(w / h - 1280 / 800) < 0.01
    assert image.std() > 20, "the screenshot is blank"
    red, green, blue = image[..., 0], image[..., 1], image[..., 2]
    # The 2D view of the world: a white background with the red border, the agent and its red
    # inner radius, its green outer radius, and black boids.
    white = (red > 240) & (green > 240) & (blue > 240)
    flock_red = (red > 170) & (green < 80) & (blue < 80)
    flock_green = (green > 120) & (red < 60) & (blue < 60)
    assert white.mean() > 0.1, "no white world view"
    assert flock_red.sum() > 2000, "no red border/agent"
    assert flock_green.sum() > 500, "no green outer radius"
    rows, cols = np.nonzero(white.mean(1) > 0.3)[0], np.nonzero(white.mean(0) > 0.3)[0]
    assert len(rows) > 200 and len(cols) > 200, "no white world view"
    view_2d = image[rows[0] : rows[-1], cols[0] : cols[-1]]
    assert (view_2d.max(-1) < 50).sum() > 200, "no black boids in the world view"
    assert ((view_2d[..., 0] > 170) & (view_2d[..., 1] < 80) & (view_2d[..., 2] < 80)).sum() > 2000
