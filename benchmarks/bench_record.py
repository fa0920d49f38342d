"""What recording every episode to Rerun adds to generation, in one run.

    python benchmarks/bench_record.py [--episodes 1000] [--repeats 7] [--cli-repeats 9] [--cli-only]
                                      [--trail 10] [--json out.json]

Three measurements, each against its baseline measured in the same run, alternating
baseline and recorded runs so that both see the same machine load:

* ``cli``, the headline figure: ``flock generate --no-record`` against ``flock
  generate --rrd`` end to end, each in a fresh process (``--cli-repeats`` of each,
  after one untimed pair that warms numba's cache and the file system). The recorded
  run pays for everything recording costs: starting the recorder process (see
  :mod:`flock.viz.process`), importing rerun there, sending it the rollouts, and
  waiting at the end for it to finish the file. Target: at most 25%.
* ``generate``: ``flock.pipeline.generate.generate`` (rollouts in shards of
  ``generate.shard_episodes`` episodes, MCAP shards written), with and without
  every episode going through an in-process :class:`flock.viz.recorder.Recorder` into one
  .rrd (its ``on_rollout`` hook and ``_record`` with ``--record-every 1``): Rerun
  encodes in its own thread while the next shard is simulated; rerun is already
  imported. The recording's open and close are inside the timing.
* ``rollout``: a proxy, ``rollout(ExpertPolicy(), seeds=range(E))``
  alone against the same plus recording all E episodes (one batch: nothing runs
  beside Rerun's encoder, so its whole cost shows).

Reported: median, best and worst wall seconds of each, and CPU seconds (all threads;
for ``cli`` the command and its recorder process together: on a machine with a free
core the recorder's work runs beside the simulation, on a busy one it competes with
it), the overhead ``(recorded - baseline) / baseline`` of the medians, the load
average before and after (another job on the machine shows there), bytes per
episode, and the in-process recorder's own time split into preparing and sending
the columns (main thread) and closing (the wait for Rerun's encoder to finish).
``--cli-only`` measures ``cli`` alone (about half a minute).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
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
    parser.add_argument(
        "--repeats", type=int, default=7, help="in-process runs of each kind, alternating (default 7)"
    )
    parser.add_argument(
        "--trail", type=int, default=None, help="agent trail length (default: the recorder's)"
    )
    parser.add_argument(
        "--cli-repeats", type=int, default=9, help="end-to-end `flock generate` runs of each kind (default 9)"
    )
    parser.add_argument("--cli-only", action="store_true", help="measure `flock generate` end to end only")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix="bench-record-"))
    times: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    load_before = _load()

    def fresh(name: str) -> Path:
        path = work / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
        return path

    split = {"prepare_send": 0.0, "close": 0.0}
    trail = None
    if not args.cli_only:
        trail = _in_process(args, work, fresh, times, cpu, split)

    # End to end: `flock generate` in a fresh process, without and with the recording.
    def cli(record: bool) -> tuple[float, float]:
        out = fresh("cli-data")
        cmd = [sys.executable, "-m", "flock.cli", "generate", "--episodes", str(args.episodes)]
        cmd += ["--out", str(out), "--no-progress"]
        cmd += ["--rrd", str(fresh("cli.rrd"))] if record else ["--no-record"]
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run(cmd, cwd=work, check=True, capture_output=True)  # cwd: no params.yaml, the defaults
        wall = time.perf_counter() - t
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the command and its recorder process
        return wall, (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)

    cli(False), cli(True)  # warm-up: numba's cache, the file system
    for _ in range(args.cli_repeats):
        for key, record in (("cli", False), ("cli+rrd", True)):
            wall, used = cli(record)
            times.setdefault(key, []).append(wall)
            cpu.setdefault(key, []).append(used)
    cli_rrd_bytes = (work / "cli.rrd").stat().st_size
    load_after = _load()

    med = {k: statistics.median(v) for k, v in times.items()}
    cpu_med = {k: statistics.median(v) for k, v in cpu.items()}
    best = {k: min(v) for k, v in times.items()}
    worst = {k: max(v) for k, v in times.items()}
    pairs = [("cli", "cli+rrd")] + (
        [] if args.cli_only else [("generate", "generate+rrd"), ("rollout", "rollout+rrd")]
    )
    overhead = {a: med[b] / med[a] - 1 for a, b in pairs}
    per_pair = [r / b - 1 for b, r in zip(times["cli"], times["cli+rrd"])]
    result = {
        "episodes": args.episodes,
        "repeats": args.repeats if not args.cli_only else 0,
        "cli_repeats": args.cli_repeats,
        "trail": trail,
        "cpus": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": load_after,
        "times_s": times,
        "median_s": med,
        "median_cpu_s": cpu_med,
        "best_s": best,
        "worst_s": worst,
        "overhead_median": overhead,
        "overhead_best": {a: best[b] / best[a] - 1 for a, b in pairs},
        "cli_overhead_per_pair": per_pair,
        "cli_cpu_overhead": cpu_med["cli+rrd"] / cpu_med["cli"] - 1,
        "cli_rrd_bytes_per_episode": cli_rrd_bytes / args.episodes,
        "target_overhead": TARGET_OVERHEAD,
        "meets_target": overhead["cli"] <= TARGET_OVERHEAD,
    }
    if not args.cli_only:
        result["recorder_s_per_run"] = {k: v / args.repeats for k, v in split.items()}
        result["rrd_bytes_per_episode"] = (work / "run.rrd").stat().st_size / args.episodes
        result["mcap_bytes_per_episode"] = (
            sum(p.stat().st_size for p in (work / "data").iterdir()) / args.episodes
        )

    print(
        f"{args.episodes} episodes, {os.cpu_count()} CPUs, load average {load_before:.2f} before, "
        f"{load_after:.2f} after; alternating runs: {args.cli_repeats} of each end to end"
        + ("" if args.cli_only else f", {args.repeats} of each in process")
    )
    print(
        f"{'run':<16}{'median s':>10}{'best s':>10}{'worst s':>10}{'CPU s':>10}  (CPU: all threads and processes, median)"
    )
    for k in times:
        print(f"{k:<16}{med[k]:>10.3f}{best[k]:>10.3f}{worst[k]:>10.3f}{cpu_med[k]:>10.3f}")
    print(
        f"flock generate end to end, recording every episode: {overhead['cli']:+.1%} (median of "
        f"{args.cli_repeats}; pairs ranged {min(per_pair):+.1%} to {max(per_pair):+.1%}); target <= "
        f"{TARGET_OVERHEAD:.0%}: {'met' if result['meets_target'] else 'NOT met'}"
    )
    print(
        f"CPU it adds: {cpu_med['cli+rrd'] - cpu_med['cli']:.2f} s, {result['cli_cpu_overhead']:+.1%} of the "
        "baseline's CPU (what the wall figure tends to on a machine with no free core)"
    )
    if not args.cli_only:
        print(
            f"in process (rerun already imported): generate {overhead['generate']:+.1%}, "
            f"rollout proxy {overhead['rollout']:+.1%}"
        )
        print(
            f"in-process recorder per generate run: {result['recorder_s_per_run']['prepare_send'] * 1000:.0f} ms "
            f"preparing and sending columns, {result['recorder_s_per_run']['close'] * 1000:.0f} ms closing; "
            f".rrd {result['rrd_bytes_per_episode'] / 1000:.1f} kB/episode "
            f"(MCAP {result['mcap_bytes_per_episode'] / 1000:.1f} kB)"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))
    with contextlib.suppress(OSError):
        shutil.rmtree(work)


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def _in_process(args, work: Path, fresh, times: dict, cpu: dict, split: dict) -> int | None:
    """The ``generate`` and ``rollout`` measurements, in this process; returns the trail length."""
    import dataclasses

    from flock.config import Config
    from flock.pipeline import generate as gen
    from flock.rollout import ExpertPolicy, rollout
    from flock.viz import recorder as viz

    trail = viz.DEFAULT_TRAIL if args.trail is None else args.trail
    base_cfg = Config()
    cfg = dataclasses.replace(
        base_cfg, generate=dataclasses.replace(base_cfg.generate, episodes=args.episodes)
    )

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

    def timed(fn, key: str) -> None:
        c, t = time.process_time(), time.perf_counter()
        fn()
        times.setdefault(key, []).append(time.perf_counter() - t)
        cpu.setdefault(key, []).append(time.process_time() - c)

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
    split.update(prepare_send=0.0, close=0.0)
    for _ in range(args.repeats):
        timed(lambda: gen.generate(cfg, fresh("data"), progress=False), "generate")
        timed(lambda: recorded_generate(fresh("data"), fresh("run.rrd")), "generate+rrd")
        timed(lambda: rollout(ExpertPolicy(), seeds), "rollout")
        timed(record_rollout, "rollout+rrd")
    return trail


if __name__ == "__main__":
    main()
