"""Dataset generation and loading against the paper's AgentPy stack, in one run on one core.

    python benchmarks/bench_generate.py [--episodes 10000] [--baseline-steps 200] [--json out.json]

Measures, in one single-threaded process (numba and torch on one thread; ``--pin CPU``
to pin it to one core):

* ``flock generate`` as a library call: expert-labelled transitions with world
  states rolled out and written as MCAP shards, in transitions/s, and the same
  rollout without writing (to show the writer's share);
* bytes per transition on disk;
* ``flock.data.dataset.load`` of the whole dataset plus ``Transitions.to_torch()``
  (torch imported beforehand), best and median of three;
* the baseline: the AgentPy-based env with a one-step look-ahead expert
  (``AgentPyFlockEnv.expert_step``: nine candidate worlds and the Reynolds world
  a step), run for ``--baseline-steps`` steps and extrapolated to the same number
  of transitions. The baseline writes nothing, which favours it.

Targets: 500,000 transitions in under 5 s, loading
them into torch in under 1 s.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
import sys as _sys

_sys.path.insert(
    0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests")
)  # support.agentpy_ref: the test oracle
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

TARGET_GENERATE_S = 5.0
TARGET_LOAD_S = 1.0


def pin(cpu: int | None) -> str:
    """Pin the process to ``cpu`` if given. The work is single-threaded either way (numba, torch and
    zstd on one thread); leaving the choice of core to the OS avoids sharing one with another job."""
    if cpu is None:
        return "one thread, not pinned"
    if not hasattr(os, "sched_setaffinity"):
        raise SystemExit("--pin: this platform cannot pin a process")
    os.sched_setaffinity(0, {cpu})
    return f"one thread, pinned to CPU {cpu}"


def baseline_rate(steps: int, episode_steps: int) -> float:
    """Expert-labelled steps/s of the AgentPy env with a one-step look-ahead expert."""
    from gymnasium.utils import seeding

    from flock.config import EnvConfig
    from flock.world import sim

    from support.agentpy_ref import AgentPyFlockEnv

    cfg = EnvConfig()
    envs = []
    for seed in range(max(1, -(-steps // episode_steps))):
        rng, _ = seeding.np_random(seed)
        envs.append(AgentPyFlockEnv(cfg, *sim.initial_state(rng, cfg)))
    envs[0].expert_step()  # warm-up
    done, t0 = 0, time.perf_counter()
    for env in envs:
        for _ in range(min(episode_steps, steps - done)):
            env.expert_step()
            done += 1
    return done / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=10_000, help="episodes to generate (50 transitions each)")
    ap.add_argument("--shard-episodes", type=int, default=None, help="episodes per shard (default: config's)")
    ap.add_argument(
        "--baseline-steps", type=int, default=200, help="AgentPy steps to time (then extrapolated)"
    )
    ap.add_argument("--out", type=Path, default=None, help="dataset folder (default: a temporary one)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument("--pin", type=int, default=None, metavar="CPU", help="pin the process to this CPU")
    args = ap.parse_args()

    pinned = pin(args.pin)
    import torch

    torch.set_num_threads(1)

    from flock.config import Config, GenerateConfig
    from flock.data.dataset import load
    from flock.pipeline.generate import generate
    from flock.rollout import ExpertPolicy, rollout

    g = GenerateConfig()
    cfg = Config(
        generate=GenerateConfig(
            episodes=args.episodes,
            shard_episodes=args.shard_episodes or g.shard_episodes,
            batch_worlds=g.batch_worlds,
        )
    )
    transitions = args.episodes * cfg.env.episode_steps
    with tempfile.TemporaryDirectory(prefix="flock-bench-") as tmp:
        out = args.out or Path(tmp) / "ds"
        generate(
            Config(generate=GenerateConfig(episodes=4, shard_episodes=2)), Path(tmp) / "warm", progress=False
        )

        t0 = time.perf_counter()
        paths = generate(cfg, out, progress=False, force=True)
        gen_s = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in paths)

        t0 = time.perf_counter()
        for lo in range(0, args.episodes, g.batch_worlds):
            rollout(ExpertPolicy(), list(range(lo, min(lo + g.batch_worlds, args.episodes))), cfg.env)
        rollout_s = time.perf_counter() - t0

        load_times = []
        for _ in range(3):
            t0 = time.perf_counter()
            tensors = load(out).to_torch()
            load_times.append(time.perf_counter() - t0)
        assert len(tensors["obs"]) == transitions

    base = baseline_rate(args.baseline_steps, cfg.env.episode_steps)
    base_s = transitions / base
    res = {
        "machine": f"{os.cpu_count()} CPUs, {pinned} (numba, torch, zstd single-threaded)",
        "episodes": args.episodes,
        "transitions": transitions,
        "shards": len(paths),
        "generate_s": gen_s,
        "generate_transitions_per_s": transitions / gen_s,
        "rollout_only_s": rollout_s,
        "writer_share": max(0.0, 1 - rollout_s / gen_s),
        "bytes_per_transition": size / transitions,
        "dataset_mb": size / 1e6,
        "load_to_torch_s_best": min(load_times),
        "load_to_torch_s_median": statistics.median(load_times),
        "baseline_steps_timed": args.baseline_steps,
        "baseline_transitions_per_s": base,
        "baseline_s_extrapolated": base_s,
        "speedup_vs_baseline": base_s / gen_s,
        "target_generate_s": TARGET_GENERATE_S * transitions / 500_000,
        "target_load_s": TARGET_LOAD_S * transitions / 500_000,
    }
    print(f"{res['machine']}")
    print(
        f"generate {transitions:,} expert-labelled transitions + world states into MCAP ({len(paths)} shards):"
    )
    print(
        f"  {gen_s:6.2f} s  = {transitions / gen_s:>10,.0f} transitions/s   (target < {res['target_generate_s']:.1f} s)"
    )
    print(f"  rollout alone {rollout_s:.2f} s; writing MCAP is {res['writer_share']:.0%} of the time")
    print(f"  {size / transitions:6.1f} bytes/transition, {size / 1e6:.1f} MB")
    print(
        f"load into torch tensors: best {min(load_times):.2f} s, median {statistics.median(load_times):.2f} s"
        f"   (target < {res['target_load_s']:.1f} s)"
    )
    print(
        f"baseline, AgentPy env + one-step look-ahead expert ({args.baseline_steps} steps timed): "
        f"{base:,.0f} transitions/s -> {base_s:,.0f} s ({base_s / 60:.1f} min) for {transitions:,}"
    )
    print(f"speed-up of flock generate over the baseline: {base_s / gen_s:,.0f}x")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
