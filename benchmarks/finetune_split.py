"""What fine-tuning changed: each seed's score on episodes that start alone and in a flock, and its agreement with its start.

    python benchmarks/finetune_split.py --start data/seeds/td3bc data/seeds/td3 data/seeds/td3_critic_warmup ...
                                        [--episodes 1000] [--json out.json]

Every group is a folder of seed runs (``seed_<k>/model.pt``); seed k is compared with seed k of
``--start``, the policy it was fine-tuned from. Each policy is rolled out greedily on the same
evaluation worlds as ``flock evaluate``. About a third of them start with no neighbour within R_o,
where the observation cannot tell where the flock is; the score is split by how the episode starts,
each part normalised by the random policy's and a*'s rewards on the same episodes. Agreement is
measured on the states the fine-tuned policy visits: the share of them where its velocity lies
within 0.1 (max norm) of the start's, and the mean distance between the two. A policy that has
not moved from its start agrees on every state; one that learned something does not.
The table gives the IQM over seeds with its 95% bootstrap interval.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from flock.config import Config, load_config  # noqa: E402
from flock.config.seeds import folder_seed  # noqa: E402
from flock.envs.boids import FlockVectorEnv  # noqa: E402
from flock.errors import FlockError  # noqa: E402
from flock.evaluate import evaluation_seeds  # noqa: E402
from flock.files import write_atomic  # noqa: E402
from flock.learn.algos import load_policy  # noqa: E402
from flock.metrics import normalized_score  # noqa: E402
from flock.rollout import ExpertPolicy, RandomPolicy, rollout  # noqa: E402
from flock.stats import summarize  # noqa: E402

#: Two velocities agree when no coordinate differs by more than this.
AGREE = 0.1


def seed_models(group: Path) -> dict[int, Path]:
    """``seed -> model.pt`` of a group folder; FlockError if it holds none."""
    out = {}
    for folder in sorted(group.glob("seed_*")):
        seed = folder_seed(folder)
        if seed is not None and (folder / "model.pt").is_file():
            out[seed] = folder / "model.pt"
    if not out:
        raise FlockError(f"{group}: no seed_<k>/model.pt")
    return out


def split_scores(returns: np.ndarray, alone: np.ndarray, random_r: np.ndarray, expert_r: np.ndarray) -> dict:
    """The normalized score over all episodes, those that start alone and those that start in a flock."""

    def score(mask: np.ndarray) -> float:
        return normalized_score(returns[mask].mean(), random_r[mask].mean(), expert_r[mask].mean())

    every = np.ones(len(returns), dtype=bool)
    return {"score": score(every), "alone": score(alone), "flock": score(~alone)}


def agreement(policy, start, obs: np.ndarray) -> dict[str, float]:
    """On the visited states ``obs`` (T, E, D): the share where the two velocities agree, their mean distance."""
    flat = obs[:-1].reshape(-1, obs.shape[-1])
    a, b = np.asarray(policy.act(flat, {})), np.asarray(start.act(flat, {}))
    gap = np.abs(a - b).max(-1)
    return {"agreement": float((gap <= AGREE).mean()), "distance": float(np.linalg.norm(a - b, axis=-1).mean())}


def run(groups: list[Path], start: Path, cfg: Config, episodes: int) -> dict:
    """Every group's per-seed split scores and agreement with its start, and their summaries over seeds."""
    seeds = evaluation_seeds(cfg, episodes)
    obs0, _ = FlockVectorEnv(len(seeds), cfg.env).reset(seed=seeds)
    alone = obs0[:, 10] == 0
    random_r = rollout(RandomPolicy(seeds[0]), seeds, cfg.env).returns
    expert_r = rollout(ExpertPolicy(), seeds, cfg.env).returns
    starts = seed_models(start)
    out = {"episodes": len(seeds), "alone_fraction": float(alone.mean()), "groups": {}}
    for group in [start, *groups]:
        rows = {}
        for seed, model in seed_models(group).items():
            if seed not in starts:
                raise FlockError(f"{model}: no seed {seed} in --start {start}")
            policy = load_policy(model)
            r = rollout(policy, seeds, cfg.env)
            rows[seed] = {**split_scores(r.returns, alone, random_r, expert_r),
                          **agreement(policy, load_policy(starts[seed]), np.asarray(r.obs))}  # fmt: skip
        keys = next(iter(rows.values())).keys()
        out["groups"][group.name] = {
            "seeds": rows, "summary": {k: summarize([row[k] for row in rows.values()]) for k in keys},
        }
    return out


def markdown(result: dict) -> str:
    """One row per group: IQM [95% CI] over seeds of each column."""
    cols = ("score", "alone", "flock", "agreement", "distance")
    lines = [f"| group | seeds | {' | '.join(cols)} |", "|---|---:|" + "---:|" * len(cols)]
    for name, g in result["groups"].items():
        s = g["summary"]
        cells = [f"{s[c]['iqm']:.3f} [{s[c]['ci_low']:.3f}, {s[c]['ci_high']:.3f}]" for c in cols]
        lines.append(f"| {name} | {s['score']['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("groups", nargs="+", type=Path, help="folders of fine-tuned seed runs (seed_<k>/model.pt)")
    parser.add_argument("--start", type=Path, required=True, help="the folder of the seeds they started from")
    parser.add_argument("--episodes", type=int, default=1000, help="evaluation episodes (default 1000)")
    parser.add_argument("--json", type=Path, help="write the per-seed values and summaries here")
    args = parser.parse_args(argv)
    try:
        result = run(args.groups, args.start, load_config(None), args.episodes)
    except FlockError as e:
        print(f"finetune_split: error: {e}", file=sys.stderr)
        return 1
    print(f"{result['episodes']} evaluation episodes, {result['alone_fraction']:.0%} of them start alone")
    print(markdown(result))
    if args.json:
        write_atomic(args.json, json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
