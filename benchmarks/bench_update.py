"""Microseconds per update of every algorithm's step: the eager path against the compiled one, in one run.

    python benchmarks/bench_update.py [--repeats 3] [--updates 400] [--only ddqn,td3]

Each row builds one algorithm twice from the same seed, as the drivers do: eagerly (TorchScript
views for a single-seed Double DQN, LeanAdam's fused kernel, a vector step's shared next-state
values computed while acting) and with ``train.compile=on`` (:mod:`flock.learn.compile`). Both
run the same minibatches with ``params.yaml``'s settings; the best of ``--repeats`` timed
stretches is kept, since the machine is shared and the minimum is the least disturbed. The compile
column is the first call's time with an empty compile cache (a fresh folder per run): the cold
compile a fresh machine pays.

Rows:

- one update of each algorithm at its pipeline batch size;
- ``... vector step``: what one vector step of ``online.num_envs`` worlds costs in updates: acting
  (which shares work with the updates on the eager path) and the ``num_envs`` updates it owes.

The last lines put the paper's Double DQN update against its arithmetic: its multiply-adds at
50 GFLOP/s, a round figure for one core.
"""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", tempfile.mkdtemp(prefix="flock-bench-compile-"))

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from types import SimpleNamespace  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from flock.config import Config, apply_overrides, load_config  # noqa: E402
from flock.learn.algos import get  # noqa: E402
from flock.learn.compile import compile_seconds, compile_steps  # noqa: E402
from flock.world.sim import N_ACTIONS, OBS_DIM  # noqa: E402

torch.set_num_threads(1)
CPU = torch.device("cpu")


def _transitions(s: int, b: int, continuous: bool, g: torch.Generator) -> tuple[torch.Tensor, ...]:
    actions = (
        torch.rand(s, b, 2, generator=g) * 2 - 1
        if continuous
        else torch.randint(0, N_ACTIONS, (s, b), generator=g)
    )
    return (
        torch.randn(s, b, OBS_DIM, generator=g), actions, torch.randn(s, b, generator=g),
        torch.randn(s, b, OBS_DIM, generator=g), torch.zeros(s, b, dtype=torch.bool),
    )  # fmt: skip


def _dataset(rows: int, rng: np.random.Generator) -> SimpleNamespace:
    """Dataset rows enough for the offline and BC constructors (discrete actions, a*_c labels)."""
    obs = rng.normal(size=(rows, OBS_DIM)).astype(np.float32)
    return SimpleNamespace(
        obs=obs, next_obs=rng.normal(size=(rows, OBS_DIM)).astype(np.float32),
        actions=rng.integers(0, N_ACTIONS, rows), expert_actions=rng.integers(0, N_ACTIONS, rows),
        expert_velocity=rng.uniform(-1, 1, (rows, 2)).astype(np.float32), rewards=rng.normal(size=rows),
        terminated=np.zeros(rows, bool), step=np.tile(np.arange(50), rows // 50),
    )  # fmt: skip


@dataclasses.dataclass
class Case:
    """One row: how to build the algorithm and draw its minibatches."""

    label: str
    algo: str
    stage: str
    overrides: tuple[str, ...] = ()
    seeds: list[int] | None = None
    vector_step: bool = False


CASES = [
    Case("ddqn online (the paper's)", "ddqn", "online"),
    Case("ddqn online, vector step", "ddqn", "online", vector_step=True),
    Case("ddqn online, 5 seeds", "ddqn", "online", seeds=[0, 1, 2, 3, 4]),
    Case("dqn online", "dqn", "online"),
    Case("ddqn offline, all nine actions", "ddqn", "offline"),
    Case(
        "ddqn offline, CQL on dataset actions",
        "ddqn",
        "offline",
        ("ddqn.offline_all_actions=false", "drqn.offline_all_actions=false", "ddqn.offline_cql_alpha=1", "drqn.offline_cql_alpha=1"),
    ),
    Case("td3 online", "td3", "online"),
    Case("td3 online, vector step", "td3", "online", vector_step=True),
    Case("ddpg online", "ddpg", "online"),
    Case("td3bc offline", "td3bc", "offline", ("td3.sampled_actions=0", "td3.critic_warmup=0")),
    Case("bc", "bc", "bc"),
    Case("cbc", "cbc", "bc"),
]


def build(case: Case, cfg: Config, compiled: bool) -> Any:
    rng = np.random.default_rng(0)
    data = _dataset(5000, rng)
    if case.algo == "td3bc":
        data.actions = data.expert_velocity
    kw: dict[str, Any] = {"device": CPU}
    if case.stage == "bc":
        kw.update(train=data, val=data)
    else:
        kw.update(obs_mean=data.obs.mean(0), obs_std=data.obs.std(0), seeds=case.seeds)
        if case.stage == "offline":
            kw["data"] = data
            if case.algo == "ddqn" and cfg.ddqn.offline_all_actions:
                kw["outcomes"] = (
                    rng.normal(size=(5000, 9)),
                    rng.normal(size=(5000, 9, OBS_DIM)).astype(np.float32),
                )
    algo = get(case.algo).from_config(cfg, case.stage, **kw)
    train = dataclasses.replace(cfg.offline, compile="on" if compiled else "off")
    compile_steps(algo, train, 10**9, CPU)
    algo.ready()
    return algo


def batches(case: Case, algo: Any, n: int) -> list[tuple[torch.Tensor, ...]]:
    g = torch.Generator().manual_seed(0)
    s = len(algo.seeds)
    if case.stage == "online":
        return [_transitions(s, algo.batch_size * (algo.run.num_envs if case.vector_step else 1),
                             algo.action == "continuous", g) for _ in range(n)]  # fmt: skip
    arrays = algo.offline_arrays()
    rng = np.random.default_rng(0)
    shape = (algo.batch_size,) if case.stage == "bc" else (s, algo.batch_size)
    return [
        tuple(a[torch.as_tensor(rng.integers(0, len(arrays[0]), shape))] for a in arrays) for _ in range(n)
    ]


def stepper(case: Case, algo: Any) -> Callable[[tuple[torch.Tensor, ...]], None]:
    """One update, or one vector step's acting and its updates."""
    if not case.vector_step:
        return algo.update
    per, b = algo.run.num_envs, algo.batch_size
    rngs = [np.random.default_rng(seed) for seed in algo.seeds]
    obs = np.random.default_rng(1).normal(size=(per * len(algo.seeds), OBS_DIM)).astype(np.float32)

    def vector_step(batch: tuple[torch.Tensor, ...]) -> None:
        algo.act(obs, 10**6, rngs, batch)
        for k in range(per):
            algo.update(tuple(t[:, k * b : (k + 1) * b] for t in batch))

    return vector_step


def best_us(fn: Callable[[Any], None], data: list[Any], repeats: int) -> float:
    """Microseconds per call: the best of ``repeats`` passes over ``data``."""
    for batch in data[:5]:
        fn(batch)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for batch in data:
            fn(batch)
        best = min(best, (time.perf_counter() - start) / len(data))
    return best * 1e6


def ddqn_macs(cfg: Config) -> int:
    """Multiply-adds of one Double DQN update: three forward passes and a backward pass (twice a forward)."""
    widths = (OBS_DIM, *cfg.ddqn.hidden, N_ACTIONS)
    per_row = sum(a * b for a, b in zip(widths[:-1], widths[1:]))
    return per_row * cfg.ddqn.batch_size * (3 + 2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed passes per row; the best is kept")
    ap.add_argument("--updates", type=int, default=400, help="updates (or vector steps) per pass")
    ap.add_argument("--only", default="", help="comma-separated algorithm names to run (default: all)")
    args = ap.parse_args()
    cfg = load_config("params.yaml" if os.path.exists("params.yaml") else None)
    only = {x for x in args.only.split(",") if x}
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} thread, compile cache {os.environ['TORCHINDUCTOR_CACHE_DIR']}"
    )
    print(f"{'step':<40}{'eager us':>10}{'compiled us':>13}{'speed-up':>10}{'compile s':>11}")
    paper = None
    for case in CASES:
        if only and case.algo not in only:
            continue
        c = apply_overrides(cfg, list(case.overrides))
        eager, comp = build(case, c, False), build(case, c, True)
        data = batches(case, eager, args.updates)
        fe, fc = stepper(case, eager), stepper(case, comp)
        fc(data[0])  # the first call compiles
        seconds = compile_seconds(comp)
        te, tc = best_us(fe, data, args.repeats), best_us(fc, data, args.repeats)
        print(f"{case.label:<40}{te:>10.0f}{tc:>13.0f}{te / tc:>9.2f}x{seconds:>11.1f}")
        if case.label.startswith("ddqn online (the paper"):
            paper = tc
    if paper is not None:
        floor = ddqn_macs(cfg) * 2 / 50e9 * 1e6
        print(f"the paper's update: {ddqn_macs(cfg) * 2 / 1e6:.2f} MFLOP, {floor:.0f} us at 50 GFLOP/s; "
              f"compiled it takes {paper / floor:.0f}x that")  # fmt: skip


if __name__ == "__main__":
    main()
