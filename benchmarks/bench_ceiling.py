"""How far above the Reynolds expert a policy can go: d-step look-ahead planners beside the learned policies.

    python benchmarks/bench_ceiling.py [--depth 3] [--episodes 1000] [--policy data/online/model.pt ...]
                                       [--json out.json]

a* is greedy on the one-step reward. A planner that searches every sequence of
``d`` actions on the true dynamics (``flock.world.expert.lookahead_values``, 9**d world
steps per state) and takes the first action of the best one, again at every step,
shows how much reward a longer view can still collect. It plans on the full world
state; the learned policies see only the 11-feature observation. All rows are
scored on the same evaluation worlds as ``flock evaluate``, normalised against the
random policy and a* measured in the same run.

About a third of the evaluation episodes start with no neighbour within R_o. There
the observation holds only the agent's own position and velocity, while a* and the
planners see the whole world. The last rows bound what that costs: a*_c wherever the
agent has a neighbour, and, when it has none, only what the observation allows
(heading for the centre of the world at full speed: the isolation penalty is the
distance to it), or the cloned policy of ``--policy``. The columns ``alone`` and
``flock`` split each row's mean reward by how its episodes start. The default depth 3 takes about 20 s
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
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from flock.config import Config, load_config  # noqa: E402
from flock.envs.boids import FlockVectorEnv  # noqa: E402
from flock.errors import FlockError  # noqa: E402
from flock.evaluate import evaluation_seeds, reference_returns  # noqa: E402
from flock.files import write_atomic  # noqa: E402
from flock.metrics import normalized_score  # noqa: E402
from flock.rollout import Policy, StatelessPolicy, builtin_policy, rollout  # noqa: E402
from flock.world.expert import lookahead_values  # noqa: E402


def _actions(policy: Policy) -> Callable[[np.ndarray], np.ndarray]:
    return lambda obs: np.asarray(policy.act(obs, {}))


def starts_alone(cfg: Config, seeds: list[int]) -> np.ndarray:
    """Which evaluation worlds start with no neighbour of the agent within R_o: the same for every row."""
    obs, _ = FlockVectorEnv(len(seeds), cfg.env).reset(seed=seeds)
    return obs[:, 10] == 0


def plan(cfg: Config, seeds: list[int], depth: int, alone: np.ndarray) -> dict[str, float]:
    """One greedy episode per world of the depth-``depth`` look-ahead planner: mean reward, isolation, seconds."""
    env = FlockVectorEnv(len(seeds), cfg.env)
    env.reset(seed=seeds)
    total = np.zeros(len(seeds))
    isolated = 0
    t0 = time.perf_counter()
    for _ in range(cfg.env.episode_steps):
        actions = lookahead_values(env.positions, env.velocities, cfg.env, depth, cfg.ddqn.gamma).argmax(-1)
        _, reward, _, _, info = env.step(actions)
        total += reward
        isolated += int((info["eps_g"] < 0).sum())
    return {
        **split(total, alone),
        "isolated_steps": isolated / (len(seeds) * cfg.env.episode_steps),
        "seconds": time.perf_counter() - t0,
    }


def split(returns: np.ndarray, alone: np.ndarray) -> dict[str, float]:
    """Mean return over all episodes, those that start with no neighbour, and the others."""
    return {"mean_reward": float(returns.mean()), "alone": float(returns[alone].mean()),
            "flock": float(returns[~alone].mean())}  # fmt: skip


class AloneBound(StatelessPolicy):
    """a*_c where the agent has a neighbour; where it has none, ``alone`` (observations -> velocities)."""

    action_kind = "continuous"

    def __init__(self, name: str, alone: Callable[[np.ndarray], np.ndarray]) -> None:
        self.name, self.alone = name, alone

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        alone = obs[:, 10] == 0
        return np.where(alone[:, None], self.alone(obs), np.asarray(info["expert_velocity"]))


def to_centre(size: float) -> Callable[[np.ndarray], np.ndarray]:
    """Full speed (clipped to the box) towards the centre of the world, from the agent's own position."""
    return lambda obs: np.clip(10.0 * (size / 2 - obs[:, :2]), -1.0, 1.0)


def scored(policy: Policy, cfg: Config, seeds: list[int], alone: np.ndarray) -> dict[str, float]:
    r = rollout(policy, seeds, cfg.env)
    return {**split(r.returns, alone), "isolated_steps": float((r.eps_g < 0).mean())}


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
    alone = starts_alone(cfg, seeds)
    rows: dict[str, dict[str, float]] = {}
    for depth in range(1, args.depth + 1):
        name = "a* (1-step)" if depth == 1 else f"{depth}-step look-ahead"
        rows[name] = plan(cfg, seeds, depth, alone)
    for name, policy in policies.items():
        rows[name] = scored(policy, cfg, seeds, alone)
    rows["a*_c"] = scored(builtin_policy("expert", "continuous"), cfg, seeds, alone)
    if not cfg.env.observe_radii:
        bounds = {"a*_c, to the centre when alone": to_centre(cfg.env.size)}
        bounds.update({f"a*_c, {name} when alone": _actions(p) for name, p in policies.items()
                       if getattr(p, "action_kind", "discrete") == "continuous"})  # fmt: skip
        for name, when_alone in bounds.items():
            rows[name] = scored(AloneBound(name, when_alone), cfg, seeds, alone)
    print(
        f"{len(seeds)} evaluation episodes ({alone.mean():.0%} start alone); random {random_r:.1f}, a* {expert_r:.1f}"
    )
    print(
        f"{'policy':<44} {'mean reward':>12} {'score':>7} {'alone':>8} {'flock':>7} {'isolated':>9} {'seconds':>8}"
    )
    for name, row in rows.items():
        row["normalized_score"] = normalized_score(row["mean_reward"], random_r, expert_r)
        secs = f"{row['seconds']:8.1f}" if "seconds" in row else " " * 8
        print(
            f"{name:<44} {row['mean_reward']:12.1f} {row['normalized_score']:7.4f} {row['alone']:8.1f} "
            f"{row['flock']:7.1f} {row['isolated_steps']:9.2%} {secs}"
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
