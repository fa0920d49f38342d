"""Learner-steps per second of worlds of k learners: k = 10 against k = 1, in one run on one thread.

    python benchmarks/bench_learners.py [--quick] [--worlds 1024] [--json out.json]

A learner-step is one learner's transition: its action applied, its observation and its
reward (which needs its own reference world, docs/many_learners.md). Measures
LearnersVectorEnv.step at E = 1024 worlds with k = 1 and k = 10 learners, without
labels and with a*_i labels (``label_expert=True``: nine one-step worlds per learner a
step), and reports learner-steps/s and the ratio k = 10 / k = 1 (targets: at least 1.5
without labels, at least 0.8 with). The single-learner FlockVectorEnv is measured beside them
(with labels it steps by reusing the label's nine candidate worlds, which the worlds of several
learners cannot: their actual world has the other learners at their actions). The parts of a step are timed on their own (the
transition kernel, the label kernel, the env's Python around them), so the report says
where the time goes. Every figure is the best of ``--repeats`` timed runs.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from flock.config import EnvConfig  # noqa: E402
from flock.envs.boids import FlockVectorEnv  # noqa: E402
from flock.envs.learners import LearnersVectorEnv  # noqa: E402
from flock.world import sim  # noqa: E402
from flock.world.dynamics import Dynamics  # noqa: E402

TARGETS = {"ratio_plain": 1.5, "ratio_labels": 0.8}


def best_seconds(fn: Callable[[], None], calls: int, repeats: int) -> float:
    """Best of ``repeats`` timings of ``calls`` calls of ``fn``, in seconds per call (after a warm-up call)."""
    fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return float(best)


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def measure(e: int, k: int, labels: bool, calls: int, repeats: int) -> dict[str, float]:
    """Seconds per step of the env and of its parts, for E worlds of k learners."""
    cfg = EnvConfig()
    env = LearnersVectorEnv(e, cfg, label_expert=labels, learners=k)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, sim.N_ACTIONS, (e, k))
    step = best_seconds(lambda: env.step(actions), calls, repeats)
    dyn = Dynamics(cfg)
    pos, vel = env.positions.copy(), env.velocities.copy()
    lv = sim.ACTIONS[actions]
    radii = np.repeat([[cfg.inner_radius, cfg.outer_radius]], e, axis=0)
    transition = best_seconds(lambda: dyn.transition_learners(pos, vel, lv, radii), calls, repeats)
    label = best_seconds(lambda: dyn.label_learners(pos, vel, k, radii), calls, repeats) if labels else 0.0
    return {
        "step_s": step,
        "transition_kernel_s": transition,
        "label_kernel_s": label,
        "python_s": max(step - transition - label, 0.0),
        "learner_steps_per_s": e * k / step,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer calls and repeats (a smoke run)")
    ap.add_argument("--worlds", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=str, default=None)
    args = ap.parse_args()
    calls, repeats = (3, 2) if args.quick else (20, args.repeats)
    e = args.worlds
    rows = {}
    for labels in (False, True):
        for k in (1, 10):
            rows[(k, labels)] = measure(e, k, labels, calls, repeats)
    single = {}
    for labels in (False, True):
        env = FlockVectorEnv(e, label_expert=labels)
        env.reset(seed=0)
        acts = np.random.default_rng(0).integers(0, sim.N_ACTIONS, e)
        single[labels] = e / best_seconds(lambda env=env, acts=acts: env.step(acts), calls, repeats)
    ratio_plain = rows[(10, False)]["learner_steps_per_s"] / rows[(1, False)]["learner_steps_per_s"]
    ratio_labels = rows[(10, True)]["learner_steps_per_s"] / rows[(1, True)]["learner_steps_per_s"]
    print(f"E = {e} worlds, one thread, best of {repeats} runs of {calls} steps; {cpu_name()}")
    print(f"{'':22}{'learner-steps/s':>16}{'step ms':>10}{'transition':>12}{'labels':>10}{'python':>10}")
    for (k, labels), r in rows.items():
        name = f"k = {k:2d}" + (", labels" if labels else "")
        print(
            f"{name:22}{r['learner_steps_per_s']:16,.0f}{1e3 * r['step_s']:10.2f}"
            f"{1e3 * r['transition_kernel_s']:12.2f}{1e3 * r['label_kernel_s']:10.2f}{1e3 * r['python_s']:10.2f}"
        )
    for labels in (False, True):
        name = "FlockVectorEnv" + (", labels" if labels else "")
        print(f"{name:22}{single[labels]:16,.0f}{1e3 * e / single[labels]:10.2f}")
    print(f"k = 10 / k = 1 without labels: {ratio_plain:.2f}x (target >= {TARGETS['ratio_plain']})")
    print(f"k = 10 / k = 1 with labels:    {ratio_labels:.2f}x (target >= {TARGETS['ratio_labels']})")
    vs_single = rows[(10, True)]["learner_steps_per_s"] / single[True]
    print(f"k = 10 with labels / FlockVectorEnv with labels: {vs_single:.2f}x")
    if args.json:
        out = {
            "cpu": cpu_name(),
            "worlds": e,
            "repeats": repeats,
            "calls": calls,
            "rows": {f"k{k}{'_labels' if lab else ''}": r for (k, lab), r in rows.items()},
            "ratio_plain": ratio_plain,
            "ratio_labels": ratio_labels,
            "flock_vector_env": {"plain": single[False], "labels": single[True]},
            "ratio_labels_vs_flock_vector_env": vs_single,
            "targets": TARGETS,
        }
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
