"""The recorder in a child process writes what the in-process recorder writes, and no file when stopped."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from flock.config import EnvConfig
from flock.errors import FlockError
from flock.rollout import ExpertPolicy, rollout
from flock.viz.process import RecorderProcess, start_method
from flock.viz.viewer import rerun_binary

from support.paths import TESTS
from support.recorder_feed import add_rollouts

# A fresh process: one thread, no rerun loaded, so the recorder is forked (as in `flock generate`).
FRESH = textwrap.dedent(
    """
    import os, signal, sys
    from flock.config import EnvConfig
    from flock.viz.process import RecorderProcess
    sys.path.insert(0, sys.argv[3])
    from support.recorder_feed import add_rollouts
    rec = RecorderProcess(sys.argv[1], EnvConfig(), name="same", start=sys.argv[4] or None)
    add_rollouts(rec)
    print(rec.start_method, rec._proc.pid, flush=True)
    if sys.argv[2] == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    rec.close()
    """
)


def fresh(path, then: str, start: str = "") -> subprocess.CompletedProcess:
    code = [sys.executable, "-c", FRESH, str(path), then, str(TESTS), start]
    return subprocess.run(code, capture_output=True, text=True, timeout=120)


def same_recording(a, b) -> bool:
    return subprocess.run([rerun_binary(), "rrd", "compare", str(a), str(b)]).returncode == 0


def test_child_recording_equals_in_process_recording(tmp_path):
    from flock.viz.recorder import (
        Recorder,  # (not at the top: importing this module must not load rerun)
    )

    with Recorder(tmp_path / "here.rrd", EnvConfig(), name="same") as rec:
        add_rollouts(rec)
    assert start_method() == "spawn"  # rerun is loaded here: never fork
    with RecorderProcess(tmp_path / "spawned.rrd", EnvConfig(), name="same") as rec:
        add_rollouts(rec)
    assert rec.start_method == "spawn" and not (tmp_path / "spawned.rrd.tmp").exists()
    assert same_recording(tmp_path / "here.rrd", tmp_path / "spawned.rrd")
    res = fresh(tmp_path / "forked.rrd", "close")
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[0] == "fork" and not (tmp_path / "forked.rrd.tmp").exists()
    assert same_recording(tmp_path / "here.rrd", tmp_path / "forked.rrd")


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_killed_parent_leaves_no_file(tmp_path, start):
    """Killed while (perhaps) still sending: the child deletes its .tmp file and leaves."""
    out = tmp_path / "killed.rrd"
    res = fresh(out, "kill", start)
    assert res.returncode == -signal.SIGKILL, res.stderr
    method, child = res.stdout.split()[0], int(res.stdout.split()[1])
    assert method == start
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and (out.with_name("killed.rrd.tmp").exists() or alive(child)):
        time.sleep(0.1)
    assert not alive(child)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


def test_ctrl_c_leaves_no_recording(tmp_path):
    """SIGINT reaches the command and its recorder (a process group): exit 130, soon, and no .rrd."""
    out, rrd = tmp_path / "ds", tmp_path / "ds.rrd"
    # As from a terminal, whatever this process inherited: SIGINT unblocked, raising KeyboardInterrupt.
    code = (
        "import runpy, signal, sys; signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT}); "
        "signal.signal(signal.SIGINT, signal.default_int_handler); sys.argv[0] = 'flock'; "
        "runpy.run_module('flock.cli', run_name='__main__')"
    )
    args = ["generate", "--episodes", "20000", "--no-progress", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=tmp_path,
        start_new_session=True,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / "shard-00001.mcap").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and "flock: interrupted" in err and "Traceback" not in err, err
    assert not rrd.exists() and not rrd.with_name("ds.rrd.tmp").exists()


def test_child_recording_discards_on_error_and_reports_failures(tmp_path):
    old = tmp_path / "keep.rrd"
    old.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with RecorderProcess(old, EnvConfig(), name="x") as rec:
            rec.add_rollout(rollout(ExpertPolicy(), 1))
            raise RuntimeError("generation failed")
    assert old.read_bytes() == b"old" and not (tmp_path / "keep.rrd.tmp").exists()
    with pytest.raises(FlockError, match="recording failed"):
        with RecorderProcess(tmp_path / "bad.rrd", EnvConfig(), name="x") as rec:
            rec.add_rollout("not a rollout")
            rec.add_rollout("ignored: the child has stopped reading")
    assert not (tmp_path / "bad.rrd").exists() and not (tmp_path / "bad.rrd.tmp").exists()
    with pytest.raises(FlockError, match="does not exist"):
        RecorderProcess(tmp_path / "no" / "such.rrd", EnvConfig(), name="x")
    with pytest.raises(ValueError, match="start"):
        RecorderProcess(tmp_path / "x.rrd", EnvConfig(), name="x", start="forkserver")
