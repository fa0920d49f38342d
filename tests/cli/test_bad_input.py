"""Bad input from the command line: one line on stderr, a non-zero exit, and nothing left behind."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from support.cli import invoke, one_line

TINY = ["--no-progress", "--set", "bc.eval_episodes=2", "--set", "offline.eval_episodes=2", "--set", "online.eval_episodes=2", "--set", "evaluate.episodes=2"]


def snapshot(folder: Path) -> dict[str, bytes] | None:
    """Every file under ``folder`` with its bytes (and every folder), or None when it does not exist."""
    if not folder.exists():
        return None
    out: dict[str, bytes] = {}
    for p in sorted(folder.rglob("*")):
        out[str(p.relative_to(folder))] = p.read_bytes() if p.is_file() else b"<dir>"
    return out


@pytest.fixture(autouse=True)
def rerun_on(monkeypatch):
    monkeypatch.setenv("RERUN", "on")


# -- 1. a damaged world chunk is refused by every reader ------------------------------------------


@pytest.fixture(scope="module")
def damaged(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dmg") / "D"
    r = invoke(
        "generate", "--episodes", 20, "--shard-episodes", 20, "--no-record", "--no-progress", "--out", folder
    )
    assert r.exit_code == 0, r.output
    (shard,) = sorted(folder.glob("*.mcap"))
    data = bytearray(shard.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 16] = bytes(b ^ 0xFF for b in data[mid : mid + 16])
    shard.write_bytes(bytes(data))
    return folder


def test_check_sees_the_damaged_world_chunk(damaged):
    r = invoke("data", "check", damaged)
    assert r.exit_code == 1
    assert re.search(r"damaged \(corrupt /flock/world chunk: \w+\): 0 of 20 episodes readable", r.stdout), (
        r.stdout
    )


def test_info_and_export_refuse_a_damaged_world_chunk(damaged, tmp_path):
    for args in (["data", "info", damaged], ["data", "info", "--json", damaged]):
        line = one_line(invoke(*args))
        assert "corrupt /flock/world chunk" in line and "0 of 20 episodes readable" in line, line
    for fmt in ("parquet", "csv"):
        target = tmp_path / f"out.{fmt}"
        line = one_line(invoke("data", "export", damaged, "--to", fmt, "--out", target))
        assert "corrupt /flock/world chunk" in line, line
        assert list(tmp_path.iterdir()) == []


def test_every_loader_refuses_a_damaged_world_chunk(damaged):
    from flock.data import dataset as fd
    from flock.errors import FlockError

    (shard,) = sorted(damaged.glob("*.mcap"))
    for read in (
        lambda: fd.load(damaged),
        lambda: fd.summarize(damaged),
        lambda: fd.to_dataframe(damaged),
        lambda: list(fd.iter_shard(shard, world=False)),
        lambda: list(fd.iter_episodes(damaged, world=False)),
    ):
        with pytest.raises(FlockError, match="corrupt /flock/world chunk"):
            read()


def test_a_good_dataset_still_reads_without_its_worlds(tmp_path):
    from flock.data import dataset as fd

    r = invoke(
        "generate",
        "--episodes",
        6,
        "--shard-episodes",
        4,
        "--no-record",
        "--no-progress",
        "--out",
        tmp_path / "D",
    )
    assert r.exit_code == 0, r.output
    assert len(fd.load(tmp_path / "D")) == 6 * 50
    assert len(list(fd.iter_episodes(tmp_path / "D", world=False))) == 6


# -- 2. a failed flock train leaves its folder as it found it ---------------------------------------


@pytest.fixture(scope="module")
def small_checkpoint(tmp_path_factory):
    from flock.config import load_config
    from flock.learn import checkpoint, nets

    path = tmp_path_factory.mktemp("ck") / "small.pt"
    small = load_config(None, ["ddqn.hidden=[8]"])
    checkpoint.save_checkpoint(path, net=nets.build_network(small.ddqn), config=small, stage="bc", step=1)
    return path


class _Evil:
    marker = ""

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_failed_train_creates_no_folder(tmp_path, small_checkpoint):
    import torch

    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a checkpoint" * 10)
    evil = tmp_path / "evil.pt"
    marker = tmp_path / "pwned"
    _Evil.marker = str(marker)
    torch.save({"version": 3, "x": _Evil()}, evil)
    for init, needle in ((small_checkpoint, "another architecture"), (garbage, "not a readable checkpoint"),
                         (evil, "not a readable checkpoint")):  # fmt: skip
        out = tmp_path / "runs" / "o"
        line = one_line(
            invoke("train", "--stage", "online", "--init", init, "--steps", 10, "--out", out, *TINY)
        )
        assert needle in line, line
        assert not (tmp_path / "runs").exists(), snapshot(tmp_path / "runs")
        assert not marker.exists()


def test_failed_train_leaves_an_existing_folder_untouched(tmp_path, small_checkpoint):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("keep me\n")
    before = snapshot(out)
    one_line(
        invoke("train", "--stage", "online", "--init", small_checkpoint, "--steps", 10, "--out", out, *TINY)
    )
    assert snapshot(out) == before


def test_failed_resume_over_a_truncated_checkpoint_leaves_the_run_untouched(tmp_path):
    out = tmp_path / "o"
    args = ["train", "--stage", "online", "--steps", 20, "--out", out, "--set", "online.eval_every=10",
            "--set", "online.num_envs=2", "--set", "online.learning_starts=4",
            "--set", "online.checkpoint_every=10", *TINY]  # fmt: skip
    r = invoke(*args)
    assert r.exit_code == 0, r.output
    assert (out / "run.rrd").is_file()
    ck = out / "checkpoint.pt"
    ck.write_bytes(ck.read_bytes()[: ck.stat().st_size // 2])
    before = snapshot(out)
    line = one_line(invoke(*args, "--resume"))
    assert "checkpoint.pt" in line, line
    assert snapshot(out) == before


# -- 3. an output folder that cannot be written -------------------------------------------------------


def test_train_out_under_a_file_is_one_line(tmp_path):
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "afile" / "o"
    line = one_line(invoke("train", "--stage", "online", "--steps", 10, "--out", out, *TINY))
    assert str(out) in line, line
    line = one_line(invoke("train", "--stage", "online", "--steps", 10, "--out", tmp_path / "o",
                           "--rrd", out / "run.rrd", *TINY))  # fmt: skip
    assert "afile" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_generate_refuses_an_unwritable_rrd_before_any_work(tmp_path):
    (tmp_path / "afile").write_text("x")
    rrd = tmp_path / "afile" / "g.rrd"
    line = one_line(
        invoke("generate", "--episodes", 2, "--no-progress", "--out", tmp_path / "D", "--rrd", rrd)
    )
    assert f"--rrd {rrd}" in line and "is a file, not a folder" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_train_out_in_an_unwritable_folder_is_one_line(tmp_path):
    # /sys is a folder that even root cannot create files in
    if os.access("/sys", os.W_OK) and Path("/sys").is_dir():
        probe = Path("/sys/flock-probe")
        try:
            probe.write_text("")
        except OSError:
            pass
        else:  # pragma: no cover - a writable /sys
            probe.unlink()
            pytest.skip("/sys is writable here")
    line = one_line(invoke("train", "--stage", "online", "--steps", 10, "--out", "/sys", *TINY))
    assert "/sys" in line and "cannot write" in line, line


def test_train_out_on_a_read_only_file_system_is_one_line(tmp_path):
    """The recorder's 'Read-only file system' error, on a real read-only mount (needs unshare, as root)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    if shutil.which("unshare") is None or subprocess.run(["unshare", "-m", "true"]).returncode != 0:
        pytest.skip("no mount namespaces here")
    cmd = (
        f"mount -t tmpfs -o ro tmpfs {ro} && {sys.executable} -m flock.cli train --stage online --steps 10 "
        f"--no-progress --out {ro} --set online.eval_episodes=2"
    )
    r = subprocess.run(["unshare", "-m", "sh", "-c", cmd], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flock: error: "), r.stderr
    assert "Read-only file system" in lines[0] and str(ro) in lines[0], lines[0]


def test_recorder_failure_is_a_flock_error(tmp_path, monkeypatch):
    import rerun as rr

    from flock.config import Config
    from flock.errors import FlockError
    from flock.viz.recorder import Recorder

    def fail(self, path, **kw):
        raise RuntimeError(f"Failed to create file: Read-only file system (os error 30), path: {path}")

    monkeypatch.setattr(rr.RecordingStream, "save", fail)
    with pytest.raises(FlockError, match="cannot write the recording.*Read-only file system"):
        Recorder(tmp_path / "x.rrd", Config())
    assert list(tmp_path.iterdir()) == []


# -- 4. bad option values: one line, exit code 2 ------------------------------------------------------

BAD_OPTIONS = [
    (["generate", "--episodes", "0"], "--episodes: 0 is not in the range x>=1"),
    (["generate", "--episodes", "abc"], "--episodes: 'abc' is not an integer (allowed: x>=1)"),
    (["train", "--stage", "online", "--steps", "-5", "--out", "o"], "--steps: -5 is not in the range x>=1"),
    (["train", "--stage", "nope", "--out", "o"], "--stage: 'nope' is not one of 'bc', 'offline', 'online'"),
    (["train", "--out", "o"], "Missing option '--stage'. Choose from: bc, offline, online"),
    (["generate", "--no-such-flag"], "--no-such-flag"),
    (["data", "info"], "Missing argument 'paths'"),
    (["view", "x.rrd", "--port", "0"], "--port: 0 is not in the range 1<=x<=65535"),
    (["nosuchcommand"], "No such command 'nosuchcommand'"),
    (["data", "info", "--bogus", "x"], "No such option: --bogus"),
]


@pytest.mark.parametrize(("args", "needle"), BAD_OPTIONS)
def test_bad_option_values_are_one_line(args, needle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = one_line(invoke(*args), code=2)
    assert needle in line, line
    assert list(tmp_path.iterdir()) == []


def test_bad_option_values_are_one_line_from_a_real_process(tmp_path):
    for args, needle in BAD_OPTIONS[:4]:
        r = subprocess.run(
            [sys.executable, "-m", "flock.cli", *args], capture_output=True, text=True, cwd=tmp_path
        )
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("flock: error: ") and needle in lines[0], r.stderr
        assert r.stdout == ""


def test_no_arguments_still_show_the_help():
    for args in ([], ["data"]):
        r = invoke(*args)
        assert "Usage" in r.output and "Commands" in r.output, r.output
    r = subprocess.run([sys.executable, "-m", "flock.cli"], capture_output=True, text=True)
    assert "Usage" in r.stdout + r.stderr and "generate" in r.stdout + r.stderr
    assert invoke("train", "--help").exit_code == 0


# -- 5. a params file that cannot be read names itself -----------------------------------------------


def test_params_file_errors_name_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("params.yaml").write_bytes(b"env:\n  size: \xc6\xc6\n")
    line = one_line(invoke("env", "info"))
    assert line == "flock: error: params.yaml: not UTF-8 text (byte 0xc6 at position 13)", line
    Path("params.yaml").write_text("env:\n  size: [1, 2\n")
    line = one_line(invoke("env", "info"))
    assert line.startswith("flock: error: params.yaml: not valid YAML (line 3"), line
    Path("params.yaml").unlink()
    Path("p").mkdir()
    line = one_line(invoke("env", "info", "--params", "p"))
    assert line == "flock: error: p: a folder, not a parameters file", line
    Path("list.yaml").write_text("- 1\n- 2\n")
    line = one_line(invoke("env", "info", "--params", "list.yaml"))
    assert "list.yaml" in line, line


# -- 6. recordings hold no machine paths -----------------------------------------------------------


def _text_log(rrd: Path) -> list[str]:
    from rerun.chunk import RrdReader

    out: list[str] = []
    for chunk in RrdReader(str(rrd)).stream():
        batch = chunk.to_record_batch()
        if "TextLog:text" in batch.schema.names:
            for row in batch.column("TextLog:text").to_pylist():
                out += row or []
    return out


def test_dataset_recordings_hold_no_absolute_path(tmp_path):
    a = tmp_path / "machine-a" / "data"
    r = invoke("generate", "--episodes", 3, "--no-progress", "--out", a, "--rrd", tmp_path / "gen.rrd")
    assert r.exit_code == 0, r.output
    b = tmp_path / "machine-b" / "elsewhere" / "data"
    shutil.copytree(a, b)
    logs = []
    for src in (a, b):
        rrd = src.parent / "view.rrd"
        r = invoke("data", "view", src, "--episodes", "0-2", "--rrd", rrd, "--no-open")
        assert r.exit_code == 0, r.output
        logs.append(_text_log(rrd))
    logs.append(_text_log(tmp_path / "gen.rrd"))
    assert logs[0] == logs[1] and logs[0], logs
    for text in (line for log in logs for line in log):
        assert str(tmp_path) not in text and "machine-" not in text, text
    assert logs[0][0].startswith("episode 0 begins: flock-expert-"), logs[0][0]


def test_evaluation_recordings_hold_no_absolute_path(tmp_path, monkeypatch, small_checkpoint):
    monkeypatch.chdir(tmp_path)
    inside = tmp_path / "models" / "m.pt"
    inside.parent.mkdir()
    shutil.copy(small_checkpoint, inside)
    for policy, label in ((inside, "evaluate models/m.pt"), (small_checkpoint, "evaluate small.pt")):
        r = invoke("evaluate", "--policy", policy, "--episodes", 2, "--rrd", tmp_path / "e.rrd")
        assert r.exit_code == 0, r.output
        text = _text_log(tmp_path / "e.rrd")
        assert text[0].startswith(f"episode 0 begins: {label}, seed"), text[0]
        assert not any("/tmp" in line or str(tmp_path) in line for line in text), text
