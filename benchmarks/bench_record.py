"""What recording every episode to Rerun adds to generation, in one run.

    python benchmarks/bench_record.py [--episodes 1000] [--repeats 7] [--trail 10] [--json out.json]

Two measurements, each against its baseline measured in the same run, alternating
baseline and recorded runs so that both see the same machine load:

* ``generate``: ``flock.pipeline.generate.generate`` (rollouts in shards of
  ``generate.shard_episodes`` episodes, MCAP shards written), with and without
  every episode going through :class:`flock.viz.Recorder` into one .rrd, exactly as
  ``flock generate --rrd`` records (its ``on_rollout`` hook and ``_record`` with
  ``--record-every 1``): Rerun encodes in its own thread while the next shard is
  simulated. The recording's open and close are inside the timing.
* ``rollout``: the proxy of the issue, ``rollout(ExpertPolicy(), seeds=range(E))``
  alone against the same plus recording all E episodes (one batch: nothing runs
  beside Rerun's encoder, so its whole cost shows).

* ``cli``: ``flock generate --no-record`` against ``flock generate --rrd`` end to end,
  each in a fresh process (``--cli-repeats``): this adds the one-off imports of
  rerun and (through pyarrow) pandas to the recording's side.

Reported: median wall seconds of each (and CPU seconds of all threads: Rerun
encodes on a second core, so wall time hides part of the work), the overhead ``(recorded - baseline) / baseline``
(target: at most 25% for ``generate``), bytes per episode, and the recorder's own
time split into preparing and sending the columns (main thread) and closing (the
wait for Rerun's encoder to finish the file).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

TARGET_OVERHEAD = 0.25


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per run (default 1000)")
    parser.add_argument("--repeats", type=int, default=7, help="runs of each kind, alternating (default 7)")
    parser.add_argument(
        "--trail", type=int, default=None, help="agent trail length (default: the recorder's)"
    )
    parser.add_argument(
        "--cli-repeats", type=int, default=3, help="end-to-end `flock generate` runs of each kind (default 3)"
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()

    import dataclasses

    from flock import viz
    from flock.config import Config
    from flock.pipeline import generate as gen
    from flock.policy import ExpertPolicy, rollout

    trail = viz.DEFAULT_TRAIL if args.trail is None else args.trail
    base_cfg = Config()
    cfg = dataclasses.replace(
        base_cfg, generate=dataclasses.replace(base_cfg.generate, episodes=args.episodes)
    )
    work = Path(tempfile.mkdtemp(prefix="bench-record-"))
    split = {"prepare_send": 0.0, "close": 0.0}

    def recorded_generate(out: Path, rrd: Path) -> None:
        # As ``flock generate --rrd`` does: the recorder sees every batch as it is rolled out.
        with viz.Recorder(rrd, cfg, name="bench", trail=trail) as rec:

            def on_rollout(first: int, r) -> None:
                t = time.perf_counter()
                gen._record(rec, first, r, 1, "expert")
                split["prepare_send"] += time.perf_counter() - t

            gen.generate(cfg, out, progress=False, on_rollout=on_rollout)
            t = time.perf_counter()
        split["close"] += time.perf_counter() - t

    cpu: dict[str, list[float]] = {}

    def timed(fn, key: str) -> float:
        c, t = time.process_time(), time.perf_counter()
        fn()
        wall = time.perf_counter() - t
        cpu.setdefault(key, []).append(time.process_time() - c)
        return wall

    def fresh(name: str) -> Path:
        path = work / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
        return path

    seeds = range(args.episodes)

    def record_rollout() -> None:
        r = rollout(ExpertPolicy(), seeds)
        with viz.Recorder(fresh("rollout.rrd"), cfg, name="bench", trail=trail) as rec:
            rec.add_rollout(r, label="expert")

    # Warm-up: numba caches, rerun's first calls, the file system.
    rollout(ExpertPolicy(), seeds=range(10))
    gen.generate(
        dataclasses.replace(cfg, generate=dataclasses.replace(cfg.generate, episodes=20)),
        fresh("warm"),
        progress=False,
    )
    recorded_generate(fresh("warm-data"), fresh("warm.rrd"))
    record_rollout()

    times: dict[str, list[float]] = {k: [] for k in ("generate", "generate+rrd", "rollout", "rollout+rrd")}
    split.update(prepare_send=0.0, close=0.0)
    for _ in range(args.repeats):
        times["generate"].append(timed(lambda: gen.generate(cfg, fresh("data"), progress=False), "generate"))
        times["generate+rrd"].append(
            timed(lambda: recorded_generate(fresh("data"), fresh("run.rrd")), "generate+rrd")
        )
        times["rollout"].append(timed(lambda: rollout(ExpertPolicy(), seeds), "rollout"))
        times["rollout+rrd"].append(timed(record_rollout, "rollout+rrd"))

    # End to end: `flock generate` in a fresh process, without and with the recording (which also
    # pays for importing rerun and, through pyarrow, pandas: about half a second, once).
    def cli(record: bool) -> float:
        out = fresh("cli-data")
        cmd = [sys.executable, "-m", "flock.cli", "generate", "--episodes", str(args.episodes)]
        cmd += ["--out", str(out), "--no-progress"]
        cmd += ["--rrd", str(fresh("cli.rrd"))] if record else ["--no-record"]
        t = time.perf_counter()
        subprocess.run(cmd, cwd=work, check=True, capture_output=True)  # cwd: no params.yaml, the defaults
        return time.perf_counter() - t

    for _ in range(args.cli_repeats):
        times.setdefault("cli", []).append(cli(False))
        times.setdefault("cli+rrd", []).append(cli(True))
    rrd_bytes = (work / "run.rrd").stat().st_size
    mcap_bytes = sum(p.stat().st_size for p in (work / "data").iterdir())

    med = {k: statistics.median(v) for k, v in times.items()}
    cpu_med = {k: statistics.median(v) for k, v in cpu.items()}
    best = {k: min(v) for k, v in times.items()}
    overhead = {
        "generate": med["generate+rrd"] / med["generate"] - 1,
        "rollout": med["rollout+rrd"] / med["rollout"] - 1,
    }
    if "cli" in med:
        overhead["cli"] = med["cli+rrd"] / med["cli"] - 1
    result = {
        "episodes": args.episodes,
        "repeats": args.repeats,
        "trail": trail,
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "median_s": med,
        "median_cpu_s": cpu_med,
        "best_s": best,
        "overhead_median": overhead,
        "overhead_best": {
            "generate": best["generate+rrd"] / best["generate"] - 1,
            "rollout": best["rollout+rrd"] / best["rollout"] - 1,
        },
        "recorder_s_per_run": {k: v / args.repeats for k, v in split.items()},
        "rrd_bytes_per_episode": rrd_bytes / args.episodes,
        "mcap_bytes_per_episode": mcap_bytes / args.episodes,
        "target_overhead": TARGET_OVERHEAD,
        "meets_target": overhead["generate"] <= TARGET_OVERHEAD,
    }
    print(
        f"{args.episodes} episodes, {args.repeats} alternating runs each, trail {trail}, {os.cpu_count()} CPUs"
    )
    print(f"{'run':<16}{'median s':>10}{'best s':>10}{'CPU s':>10}  (CPU: all threads, median)")
    for k in times:
        cpu_col = f"{cpu_med[k]:>10.3f}" if k in cpu_med else f"{'(child)':>10}"
        print(f"{k:<16}{med[k]:>10.3f}{best[k]:>10.3f}{cpu_col}")
    cli_note = f", flock generate end to end {overhead['cli']:+.1%}" if "cli" in overhead else ""
    print(
        f"overhead (median): generate {overhead['generate']:+.1%} (target <= {TARGET_OVERHEAD:.0%}), "
        f"rollout proxy {overhead['rollout']:+.1%}{cli_note}"
    )
    print(
        f"recorder per generate run: {result['recorder_s_per_run']['prepare_send'] * 1000:.0f} ms preparing and "
        f"sending columns, {result['recorder_s_per_run']['close'] * 1000:.0f} ms closing; "
        f".rrd {result['rrd_bytes_per_episode'] / 1000:.1f} kB/episode (MCAP {result['mcap_bytes_per_episode'] / 1000:.1f} kB)"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))
    with contextlib.suppress(OSError):
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
