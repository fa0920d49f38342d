"""Seed-batched online fine-tuning: S seeds in one process against one seed, in the same run.

    python benchmarks/bench_seeds.py [--steps 100000] [--seeds 5] [--repeats 1]

Each run is :func:`flock.learn.train.train_online` fine-tuning from a checkpoint with a
1000-episode dataset in replay, at the pipeline's settings (``online.finetune_*``, 8
worlds per seed, one update per environment step, an evaluation every 10,000 steps
and the final one): once for one seed on the default path (TorchScript, the run
``dvc repro`` makes), once for one seed as a one-member ensemble, and once for S
seeds as one ensemble. The runs alternate, ``--repeats`` times, so machine load
hits them alike. Target: S = 5 seeds take at most 1.5x the wall time of
one seed.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402

from flock.config import load_config  # noqa: E402
from flock.data.dataset import Transitions  # noqa: E402
from flock.learn.checkpoint import save_checkpoint  # noqa: E402
from flock.learn.nets import build_network  # noqa: E402
from flock.learn.train import train_online  # noqa: E402
from flock.records import rollout_to_transitions  # noqa: E402
from flock.rollout import ExpertPolicy, rollout  # noqa: E402

torch.set_num_threads(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--steps", type=int, default=100_000, help="fine-tuning steps per run (the stage's 100,000)"
    )
    ap.add_argument("--seeds", type=int, default=5, help="seeds of the batched run")
    ap.add_argument("--repeats", type=int, default=1, help="alternating repeats of the three runs")
    args = ap.parse_args()
    cfg = load_config(None, [f"online.finetune_steps={args.steps}"])
    data = rollout_to_transitions(rollout(ExpertPolicy(), 1000, epsilon=0.3, seed=0), cls=Transitions)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        net = build_network(cfg.ddqn)
        net.set_normalization(data.obs.mean(0), data.obs.std(0))
        init = root / "init.pt"
        save_checkpoint(init, net=net, config=cfg, stage="offline", step=0, algo="ddqn")
        runs = {
            "1 seed (default path)": dict(seeds=None, init=init),
            "1 seed (ensemble of 1)": dict(seeds=[0], init=[init]),
            f"{args.seeds} seeds (one ensemble)": dict(
                seeds=list(range(args.seeds)), init=[init] * args.seeds
            ),
        }
        times: dict[str, list[float]] = {k: [] for k in runs}
        for rep in range(args.repeats):
            for name, kw in runs.items():
                t = time.perf_counter()
                train_online(cfg, root / f"{rep}-{len(times[name])}-{name[:2]}", dataset=data, **kw)
                times[name].append(time.perf_counter() - t)
                print(f"  {name}: {times[name][-1]:.1f} s", flush=True)
    base = min(times["1 seed (default path)"])
    print(f"\nonline fine-tuning, {args.steps} steps per seed, best of {args.repeats}:")
    for name, ts in times.items():
        print(f"  {name:28s} {min(ts):7.1f} s   {min(ts) / base:5.2f}x one seed")
    batched = min(times[f"{args.seeds} seeds (one ensemble)"])
    verdict = "reached" if batched <= 1.5 * base else "NOT reached"
    print(f"target: {args.seeds} seeds <= 1.5x one seed: {batched / base:.2f}x, {verdict}")


if __name__ == "__main__":
    main()
