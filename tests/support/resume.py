"""Comparing two training runs' outputs, and a run killed with SIGKILL and resumed against one that never stopped."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import torch


def same_outputs(a: Path, b: Path) -> None:
    wa = torch.load(a / "model.pt", weights_only=True)["model"]
    wb = torch.load(b / "model.pt", weights_only=True)["model"]
    assert wa.keys() == wb.keys()
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=0, msg=k)
    for name in ("metrics.json", "curve.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def run_straight_and_killed(args: list[str], folder: Path, wait_s: float) -> tuple[Path, Path]:
    """``args --out straight`` uninterrupted; ``args --out killed`` SIGKILLed after its first checkpoint, then resumed.

    Both run one thread, in ``folder``; waits up to ``wait_s`` for the checkpoint. Returns both folders.
    """
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    straight, killed = folder / "straight", folder / "killed"
    subprocess.run([*args, "--out", str(straight)], check=True, capture_output=True, env=env, cwd=folder)
    proc = subprocess.Popen([*args, "--out", str(killed)], env=env, cwd=folder, stderr=subprocess.PIPE)
    deadline = time.monotonic() + wait_s
    while not (killed / "checkpoint.pt").exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    time.sleep(0.3)  # somewhere between checkpoints
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (killed / "model.pt").exists(), "the run finished before it could be killed"
    subprocess.run([*args, "--out", str(killed), "--resume"], check=True, capture_output=True, env=env, cwd=folder)
    return straight, killed
