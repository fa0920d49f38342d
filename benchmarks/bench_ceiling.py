"""How far above the Reynolds expert a policy can go: d-step look-ahead planners beside the learned policies.

    python benchmarks/bench_ceiling.py [--depth 3] [--episodes 1000] [--policy data/online/model.pt ...]
                                       [--json out.json]

a* is greedy on the one-step reward. A planner that searches every sequence of
``d`` actions on the true dynamics (``flock.world.expert.lookahead_values``, 9**d world
steps per state) and takes the first action of the best one, again at every step,
shows how much reward a longer view can still collect. It plans on the full world
state; the learned policies see only the 11-feature observation. All rows are
scored on the same evaluation worlds as ``flock evaluate``, normalised against the
random policy and a* measured in the same run. The default depth 3 takes about 20 s
for 1000 episodes on one core; each further step of depth takes nine times as long.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from flock.config import Config, load_config  # noqa: E402
from flock.envs.boids import FlockVectorEnv  # noqa: E402
from flock.errors import FlockError  # noqa: E402
from flock.evaluate import evaluate, evaluation_seeds, reference_returns  # noqa: E402
from flock.files import write_atomic  # noqa: E402
from flock.metrics import normalized_score  # noqa: E402
from flock.world.expert import lookahead_values  # noqa: E402


def plan(cfg: Config, seeds: list[int], depth: int) -> dict[str, float]:
    """One greedy episode per world of the depth-``depth`` look-ahead planner: mean reward, isolation, seconds."""
    env = FlockVectorEnv(len(seeds), cfg.env)
    env.reset(seed=seeds)
    total = np.zeros(len(seeds))
    isolated = 0
    t0 = time.perf_counter()
    for _ in range(cfg.env.episode_steps):
        actions = lookahead_values(env.positions, env.velocities, cfg.env, depth, cfg.dqn.gamma).argmax(-1)
        _, reward, _, _, info = env.step(actions)
        total += reward
        isolated += int((info["eps_g"] < 0).sum())
    return {
        "mean_reward": float(total.mean()),
        "isolated_steps": isolated / (len(seeds) * cfg.env.episode_steps),
        "seconds": time.perf_counter() - t0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--depth", type=int, default=3, help="deepest planner (default 3; 1 is a* itself)")
    parser.add_argument(
        "--episodes", type=int, default=None, help="evaluation episodes (default evaluate.episodes)"
    )
    parser.add_argument(
        "--policy", type=Path, action="append", default=[], help="a checkpoint to score beside them"
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    if args.depth < 1:
        parser.error("--depth: must be >= 1")
    try:
        cfg = load_config("params.yaml") if Path("params.yaml").is_file() else Config()
        seeds = evaluation_seeds(cfg, args.episodes)
        policies = {}
        if args.policy:
            from flock.learn.algos import load_policy  # torch: only when a checkpoint is asked for

            policies = {str(path): load_policy(path) for path in args.policy}
    except (FlockError, ValueError) as err:
        sys.exit(f"bench_ceiling: {err}")
    random_r, expert_r = reference_returns(cfg, seeds)
    rows: dict[str, dict[str, float]] = {}
    for depth in range(1, args.depth + 1):
        name = "a* (1-step)" if depth == 1 else f"{depth}-step look-ahead"
        rows[name] = plan(cfg, seeds, depth)
    for name, policy in policies.items():
        m, r = evaluate(policy, cfg, episodes=len(seeds))
        rows[name] = {"mean_reward": m["mean_reward"], "isolated_steps": float((r.eps_g < 0).mean())}
    print(f"{len(seeds)} evaluation episodes; random {random_r:.1f}, a* {expert_r:.1f}")
    print(f"{'policy':<32} {'mean reward':>12} {'score':>7} {'isolated':>9} {'seconds':>8}")
    for name, row in rows.items():
        row["normalized_score"] = normalized_score(row["mean_reward"], random_r, expert_r)
        secs = f"{row['seconds']:8.1f}" if "seconds" in row else " " * 8
        print(
            f"{name:<32} {row['mean_reward']:12.1f} {row['normalized_score']:7.4f} "
            f"{row['isolated_steps']:9.2%} {secs}"
        )
    if args.json is not None:
        try:
            write_atomic(
                args.json, json.dumps({"random": random_r, "expert": expert_r, "rows": rows}, indent=2)
            )
        except OSError as err:
            sys.exit(f"bench_ceiling: --json {args.json}: {err.strerror}")


if __name__ == "__main__":
    main()
