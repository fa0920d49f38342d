"""The recorder in a child process writes what the in-process recorder writes."""

import subprocess

import pytest

from flock.config import EnvConfig
from flock.errors import FlockError
from flock.pipeline.view import rerun_binary
from flock.policy import ExpertPolicy, rollout
from flock.viz import Recorder
from flock.viz_process import RecorderProcess


def test_child_recording_equals_in_process_recording(tmp_path):
    cfg = EnvConfig()
    r = rollout(ExpertPolicy(), 6, cfg)
    with Recorder(tmp_path / "here.rrd", cfg, name="same") as rec:
        rec.add_rollout(r, label="x")
    with RecorderProcess(tmp_path / "there.rrd", cfg, name="same") as rec:
        rec.add_rollout(r, label="x")
    assert not (tmp_path / "there.rrd.tmp").exists()
    same = subprocess.run(
        [rerun_binary(), "rrd", "compare", str(tmp_path / "here.rrd"), str(tmp_path / "there.rrd")]
    )
    assert same.returncode == 0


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
    with pytest.raises(FlockError, match="does not exist"):
        RecorderProcess(tmp_path / "no" / "such.rrd", EnvConfig(), name="x")
