"""The continuous expert a*_c (docs/spec.md, section 7): labelling and stepping with it, on one core.

    python benchmarks/bench_expert_continuous.py [--states 500000] [--worlds 10000] [--json out.json]

Measures, in one single-threaded process:

* the compiled path: ``--worlds`` random worlds run ``--states / --worlds`` steps,
  each step labelling a*_c (``Dynamics.label_continuous``, which labels a* and the
  Reynolds velocity in the same pass) and stepping with it
  (``Dynamics.transition_velocities``); label and step time are reported apart;
* the baseline, measured in the same run: the numpy reference
  (``flock.world.sim.label_continuous``, every world stepped once per grid velocity)
  on ``--reference-states`` of the same states, and the per-state ratio;
* the numba compile time of the kernels (a fresh cache, in a fresh process), which
  the timings above exclude (they warm up first).

Target: label and step 500,000 states in 30 s or less on one core.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from flock.config import EnvConfig  # noqa: E402
from flock.world import sim  # noqa: E402
from flock.world.dynamics import Dynamics  # noqa: E402

TARGET_S = 30.0

_COMPILE = """
import time
import numpy as np
t0 = time.perf_counter()
from flock.config import EnvConfig
from flock.world.dynamics import Dynamics
d = Dynamics(EnvConfig())
pos = np.random.default_rng(0).random((2, 10, 2)) * 50
vel = np.zeros((2, 10, 2))
lab = d.label_continuous(pos, vel)
d.transition_velocities(pos, vel, lab.velocity)
print(time.perf_counter() - t0)
"""


def compile_time() -> float:
    """Seconds to import, compile and run the a*_c and transition kernels once, with an empty cache."""
    with tempfile.TemporaryDirectory(prefix="flock-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", _COMPILE], env=env, check=True, capture_output=True)
    return float(out.stdout.decode().split()[-1])


def random_worlds(n: int, cfg: EnvConfig, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pairs = [sim.initial_state(rng, cfg) for _ in range(n)]
    return np.stack([p for p, _ in pairs]), np.stack([v for _, v in pairs])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--states", type=int, default=500_000, help="states to label and step")
    ap.add_argument("--worlds", type=int, default=10_000, help="worlds stepped side by side")
    ap.add_argument("--reference-states", type=int, default=200, help="states for the numpy reference")
    ap.add_argument("--update", choices=["sequential", "synchronous"], default="sequential")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()

    cfg = EnvConfig(update=args.update)
    dyn = Dynamics(cfg)
    steps = max(1, -(-args.states // args.worlds))
    pos, vel = random_worlds(args.worlds, cfg, seed=0)
    warm = dyn.label_continuous(pos[:4], vel[:4])  # compile / load the kernels
    dyn.transition_velocities(pos[:4], vel[:4], warm.velocity)

    label_s = step_s = 0.0
    done = 0
    sample: list[tuple[np.ndarray, np.ndarray]] = []  # states for the reference, spread over the steps
    per_step = max(1, -(-args.reference_states // steps))
    for _ in range(steps):
        m = min(args.worlds, args.states - done)
        if m <= 0:
            break
        p, v = pos[:m], vel[:m]
        t0 = time.perf_counter()
        lab = dyn.label_continuous(p, v)
        t1 = time.perf_counter()
        tr = dyn.transition_velocities(p, v, lab.velocity)
        t2 = time.perf_counter()
        label_s += t1 - t0
        step_s += t2 - t1
        sample.append((p[:per_step].copy(), v[:per_step].copy()))
        pos[:m], vel[:m] = tr.positions, tr.velocities
        done += m
    total_s = label_s + step_s

    ref_pos = np.concatenate([p for p, _ in sample])[: args.reference_states]
    ref_vel = np.concatenate([v for _, v in sample])[: args.reference_states]
    sim.label_continuous(ref_pos[:2], ref_vel[:2], cfg)  # warm-up
    t0 = time.perf_counter()
    ref = sim.label_continuous(ref_pos, ref_vel, cfg)
    ref_s = time.perf_counter() - t0
    fast = dyn.label_continuous(ref_pos, ref_vel)
    agree = float(np.mean(fast.index == ref.index))
    max_gap = float(np.abs(fast.reward - ref.reward).max())

    per_state_fast = label_s / done
    per_state_ref = ref_s / len(ref_pos)
    compile_s = compile_time()
    rows = [
        ("a*_c label + step, states", f"{done:,}"),
        ("  label (a*_c, a*, Reynolds)", f"{label_s:.2f} s"),
        ("  step with a*_c", f"{step_s:.2f} s"),
        ("  total", f"{total_s:.2f} s"),
        ("  label per state", f"{per_state_fast * 1e6:.1f} us"),
        (f"numpy reference, {len(ref_pos)} states", f"{ref_s:.2f} s"),
        ("  per state", f"{per_state_ref * 1e6:.0f} us"),
        ("ratio (reference / compiled, per state)", f"{per_state_ref / per_state_fast:.0f}x"),
        ("  same a*_c index / max reward gap", f"{agree:.3f} / {max_gap:.1e}"),
        ("numba compile (fresh cache, excluded)", f"{compile_s:.1f} s"),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"one core (NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}), update={args.update}")
    for k, val in rows:
        print(f"{k:<{width}}  {val:>12}")
    scaled = total_s * 500_000 / done
    reached = "reached" if scaled <= TARGET_S else "not reached"
    print(f"target {TARGET_S:.0f} s for 500,000 states: {reached} ({scaled:.1f} s scaled to 500,000)")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "states": done,
                    "label_s": label_s,
                    "step_s": step_s,
                    "total_s": total_s,
                    "reference_states": len(ref_pos),
                    "reference_s": ref_s,
                    "ratio_per_state": per_state_ref / per_state_fast,
                    "index_agreement": agree,
                    "compile_s": compile_s,
                    "target_s": TARGET_S,
                    "reached": scaled <= TARGET_S,
                },
                indent=2,
            )
        )


if __name__ == "__main__":
    main()
