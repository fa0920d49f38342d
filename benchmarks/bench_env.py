"""Environment throughput against the paper's AgentPy stack, in one run on one thread.

    python benchmarks/bench_env.py [--quick] [--json out.json]

Measures env-steps/s (one env step = the action world, the Reynolds world and the
reward) of: AgentPy's bare model, an env built on it (the baseline), FlockEnv as
``gym.make`` returns it, FlockVectorEnv at E = 1, 64, 1024, 4096, the plain-numpy
reference at E = 1024, FlockVectorEnv at E = 1024 with continuous actions and
with per-world radii (the ranges of docs/spec.md, section 8), and a* labelling plus stepping against a
one-step look-ahead over the AgentPy env. Reports ratios against the baseline measured in
the same run, and the kernels' first-call compile time (fresh cache) and cached
load time, each in a fresh process.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
import sys as _sys

_sys.path.insert(
    0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests")
)  # support.agentpy_ref: the test oracle

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import flock  # noqa: E402
from flock.config import EnvConfig  # noqa: E402
from flock.envs.boids import FlockVectorEnv  # noqa: E402
from flock.world import sim  # noqa: E402
from flock.world.dynamics import Dynamics  # noqa: E402

from support.agentpy_ref import AgentPyFlockEnv, make_model  # noqa: E402

TARGETS = {"vector_e1024": 1000.0, "flockenv": 50.0, "label_e1024": 1000.0}


def rate(fn: Callable[[], int], seconds: float, repeats: int = 3) -> float:
    """Best of ``repeats`` runs of items/s, each calling ``fn`` (which returns items done) for ``seconds``."""
    fn()  # warm-up (compilation, caches)
    best = 0.0
    for _ in range(repeats):
        done, t0 = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - t0) < seconds:
            done += fn()
        best = max(best, done / elapsed)
    return best


def compile_times() -> dict[str, float]:
    """Seconds to compile both kernels with an empty cache, then to load them from that cache."""
    code = (
        "import time, numpy as np; t=time.perf_counter();"
        "from flock.config import EnvConfig; from flock.world.dynamics import Dynamics;"
        "d=Dynamics(EnvConfig()); p=np.random.rand(2,10,2)*50; v=np.random.rand(2,10,2)-0.5;"
        "d.transition(p,v,np.zeros(2,np.int64)); d.label(p,v); print(time.perf_counter()-t)"
    )
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for key in ("compile_s", "cached_load_s"):
            res = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            out[key] = float(res.stdout.strip())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter timing windows")
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args()
    window = 0.3 if args.quick else 1.0
    cfg = EnvConfig()
    rng = np.random.default_rng(0)
    pos0, vel0 = sim.initial_state(rng, cfg)
    results: dict[str, float] = {}

    model = make_model(cfg, pos0, vel0)

    def agentpy_model() -> int:
        for _ in range(20):
            model.agent_velocity = sim.ACTIONS[rng.integers(9)]
            model.step()
        return 20

    base_env = AgentPyFlockEnv(cfg, pos0, vel0)

    def agentpy_env() -> int:
        for _ in range(20):
            base_env.step(int(rng.integers(9)))
        return 20

    def agentpy_lookahead() -> int:
        for _ in range(4):
            base_env.expert_step()
        return 4

    results["agentpy_model"] = rate(agentpy_model, window)
    results["agentpy_env"] = rate(agentpy_env, window)
    results["agentpy_lookahead"] = rate(agentpy_lookahead, window)

    env = gym.make(flock.ENV_ID)
    env.reset(seed=0)
    acts = rng.integers(0, 9, 1000)

    def flockenv() -> int:
        for t in range(1000):
            _, _, _, trunc, _ = env.step(int(acts[t]))
            if trunc:
                env.reset()
        return 1000

    results["flockenv"] = rate(flockenv, window)

    for e in (1, 64, 1024, 4096):
        venv = FlockVectorEnv(e)
        venv.reset(seed=0)
        a = rng.integers(0, 9, (100, e))
        steps = max(1, 20_000 // e)

        def vector(venv=venv, a=a, steps=steps, e=e) -> int:
            for t in range(steps):
                venv.step(a[t % 100])
            return steps * e

        results[f"vector_e{e}"] = rate(vector, window)

    cont = FlockVectorEnv(1024, continuous=True)
    cont.reset(seed=0)
    va = rng.uniform(-1, 1, (100, 1024, 2)).astype(np.float32)

    def continuous() -> int:
        for t in range(20):
            cont.step(va[t % 100])
        return 20 * 1024

    results["continuous_e1024"] = rate(continuous, window)

    radii = np.stack([rng.uniform(2, 4, 1024), rng.uniform(6, 14, 1024)], axis=1)
    mixed = FlockVectorEnv(1024, radii=radii)
    mixed.reset(seed=0)
    a_mixed = rng.integers(0, 9, (100, 1024))

    def mixed_radii() -> int:
        for t in range(20):
            mixed.step(a_mixed[t % 100])
        return 20 * 1024

    results["radii_e1024"] = rate(mixed_radii, window)

    numpy_dyn = Dynamics(cfg, "numpy")
    p, v = np.repeat(pos0[None], 1024, 0), np.repeat(vel0[None], 1024, 0)
    a1024 = rng.integers(0, 9, 1024)

    def numpy_ref() -> int:
        numpy_dyn.transition(p, v, a1024)
        return 1024

    results["numpy_e1024"] = rate(numpy_ref, window)

    lenv = FlockVectorEnv(1024, label_expert=True)
    _, info = lenv.reset(seed=0)

    def label_step() -> int:
        nonlocal info
        for _ in range(10):
            _, _, _, _, info = lenv.step(info["expert_action"])
        return 10 * 1024

    results["label_e1024"] = rate(label_step, window)
    results.update(compile_times())

    base, look = results["agentpy_env"], results["agentpy_lookahead"]
    ratios = {
        "flockenv": results["flockenv"] / base,
        **{f"vector_e{e}": results[f"vector_e{e}"] / base for e in (1, 64, 1024, 4096)},
        "numpy_e1024": results["numpy_e1024"] / base,
        "continuous_e1024": results["continuous_e1024"] / base,
        "radii_e1024": results["radii_e1024"] / base,
        "label_e1024": results["label_e1024"] / look,
    }
    print(f"{'measure':<28}{'per second':>14}{'x baseline':>12}{'target':>9}")
    print(f"{'AgentPy model step':<28}{results['agentpy_model']:>14,.0f}")
    print(f"{'AgentPy env (baseline)':<28}{base:>14,.0f}{1:>12.0f}")
    print(f"{'AgentPy 1-step look-ahead':<28}{look:>14,.1f}{'(baseline for a*)':>21}")
    rows = [("FlockEnv (gym.make)", "flockenv")]
    rows += [(f"FlockVectorEnv E={e}", f"vector_e{e}") for e in (1, 64, 1024, 4096)]
    rows += [("continuous actions E=1024", "continuous_e1024"), ("per-world radii E=1024", "radii_e1024")]
    rows += [("numpy reference E=1024", "numpy_e1024"), ("a* label + step E=1024", "label_e1024")]
    for label, key in rows:
        target = TARGETS.get(key)
        mark = "" if target is None else (f">={target:.0f} " + ("ok" if ratios[key] >= target else "MISSED"))
        print(f"{label:<28}{results[key]:>14,.0f}{ratios[key]:>12,.0f}  {mark}")
    print(
        f"numba first-call compile (both kernels, empty cache): {results['compile_s']:.2f} s;"
        f" later processes load them in {results['cached_load_s']:.2f} s"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"per_second": results, "ratios": ratios, "targets": TARGETS}, f, indent=2)


if __name__ == "__main__":
    main()
