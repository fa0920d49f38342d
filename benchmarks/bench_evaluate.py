"""The main job's evaluate stage three ways, in one run: a process per policy, one process, one worker per core.

    python benchmarks/bench_evaluate.py [--models DATA] [--episodes 1000] [--repeats 2] [--json out.json]

The main job scores eleven policies (seven checkpoints, random and a* in both action kinds) on the
same evaluation worlds. This times, as whole commands, in turn within each repeat:

- ``per-process``: eleven ``flock evaluate --policy`` commands, one after another (each pays the
  start of a process: importing torch, loading the compiled kernels);
- ``one process``: one ``flock evaluate --each ... --workers 1``;
- ``workers``: one ``flock evaluate --each ...`` with its default workers (one per core).

The checkpoints come from ``--models`` (a folder holding ``bc/model.pt``, ..., ``td3/model.pt``, as
the main job or its quick look writes them); the time of an evaluation depends on the network's
shape, not on how well it learned. Recordings are written as the stage writes them. Every figure is
the median over ``--repeats``; the report names the CPU and its core count.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHECKPOINTS = ("bc", "offline", "online", "online_scratch", "cbc", "td3bc", "td3")
BUILT_IN = {
    "random": "random",
    "expert": "expert",
    "random_continuous": "random:continuous",
    "expert_continuous": "expert:continuous",
}


def entries(models: Path) -> dict[str, str]:
    out = dict(BUILT_IN)
    for name in CHECKPOINTS:
        path = models / name / "model.pt"
        if not path.is_file():
            raise SystemExit(f"{path}: missing (run the main job or its quick look first)")
        out[name] = str(path)
    return out


def per_process(each: dict[str, str], out: Path, episodes: int) -> list[list[str]]:
    cmds = []
    for name, spec in each.items():
        policy, _, kind = spec.partition(":")
        extra = ["--actions", kind] if kind else []
        cmds.append(
            ["flock", "evaluate", "--policy", policy, *extra, "--episodes", str(episodes),
             "--json", str(out / f"{name}.json"), "--rrd", str(out / f"{name}.rrd")]
        )  # fmt: skip
    return cmds


def one_command(each: dict[str, str], out: Path, episodes: int, workers: int | None) -> list[list[str]]:
    cmd = ["flock", "evaluate", "--out", str(out), "--episodes", str(episodes)]
    for name, spec in each.items():
        cmd += ["--each", f"{name}={spec}"]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    return [cmd]


def timed(cmds: list[list[str]]) -> float:
    start = time.perf_counter()
    for cmd in cmds:
        subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", type=Path, default=Path("data"), help="folder with bc/model.pt ... td3/model.pt")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args()
    each = entries(args.models)
    variants = {
        "per-process": lambda out: per_process(each, out, args.episodes),
        "one process": lambda out: one_command(each, out, args.episodes, 1),
        "workers": lambda out: one_command(each, out, args.episodes, None),
    }
    times: dict[str, list[float]] = {k: [] for k in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for name, make in variants.items():
                out = Path(tmp) / f"{r}-{name.replace(' ', '_')}"
                out.mkdir()
                times[name].append(timed(make(out)))
        first = Path(tmp) / "0-per-process"
        for name in ("one_process", "workers"):
            for f in sorted(first.glob("*.json")):
                assert json.loads(f.read_text()) == json.loads((Path(tmp) / f"0-{name}" / f.name).read_text()), f
    base = statistics.median(times["per-process"])
    cpu = platform.processor() or platform.machine()
    print(f"{len(each)} policies, {args.episodes} episodes each; {os.cpu_count()} cores ({cpu}); median of {args.repeats}")
    print("| variant | wall s (median) | against a process per policy |")
    print("|---|---:|---:|")
    result = {}
    for name, ts in times.items():
        m = statistics.median(ts)
        result[name] = {"seconds": ts, "median": m, "speedup": base / m}
        print(f"| {name} | {m:.1f} | {base / m:.2f}x |")
    print("every variant's results equal the per-process ones")
    if args.json:
        args.json.write_text(json.dumps({"cores": os.cpu_count(), "variants": result}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
