"""DRQN update throughput against the feed-forward Double DQN update, and the offline DRQN update against its previous path, in one run.

    python benchmarks/bench_drqn.py [--repeats 5] [--seconds 2] [--offline]

Each update is timed on minibatches drawn from its own replay, with the settings of
``params.yaml``:

- ``ddqn``: one Double DQN update of the Table 2 network on ``dqn.batch_size`` (34) transitions,
  run eagerly through its TorchScript view, as the online driver does;
- ``drqn``: one update of the recurrent network (docs/spec.md, section 9) on
  ``drqn.batch_episodes`` (17) whole episodes unrolled from a zero state, Double DQN targets at
  every step, for LSTM and GRU;
- ``drqn offline``: one all-actions update (each step's nine next observations fed for one more
  step from the state the sequence had reached) on ``drqn.offline_batch_episodes`` (5) episodes,
  for LSTM and GRU, against the feed-forward all-actions update on ``offline.batch_size``
  transitions;
- ``drqn offline ... previous``: the same all-actions update by its previous path
  (:func:`previous_all_actions_update`): each net's LSTM stepped once per time step to collect
  every step's cell state (:meth:`RecurrentQNetwork.states_reference`), every state repeated nine
  times for :meth:`RecurrentQNetwork.step_from`, and the online net unrolled a second time for
  its states. The last column is the current update's speed-up over it.

Reports updates per second, transitions replayed per second and, for the online updates, the
update cost per environment step (DRQN updates every ``drqn.train_every`` steps, DDQN every step),
each as a ratio to the feed-forward update measured in the same run. ``--offline`` times the
offline updates only. The updates are timed in turns, one stretch of ``--seconds`` each per
round, and the best of ``--repeats`` rounds is kept: on a shared machine the fastest stretch is
the least disturbed, and turns spread a change of load over every update alike. The first line
printed names the CPU; the timings are one thread.

On a 2-core AMD EPYC (AVX-512), torch 2.13 CPU, one thread, with other jobs on both cores (load
4.8-5.9), the offline all-actions update with ``params.yaml``'s settings (5 episodes of 50 steps,
LSTM 64) ran at 15.1 updates per second by the previous path and 38.3 by the current one
(**2.53x**, best of 5 two-second stretches); the GRU's at 15.7 and 33.7 (**2.14x**). In thread
CPU time, which the other jobs disturb less, an LSTM update took 13.1 ms against 33.4 ms (2.55x)
and a GRU update 11.2 ms against 36.2 ms (3.2x); at a load of 2-3 the LSTM's wall-clock ratio was
2.8-3.0x. Where the LSTM update's time goes (thread CPU time): the step of the nine next
observations, about 3.5 ms for each of the two nets (of which the input product, 2,250 rows by
64 by 256, is 1.0-1.5 ms, and the sigmoid and the cell's element-wise operations over the 2,250
rows most of the rest); the online net's unroll and backward pass, 2.5 ms; the per-step states,
0.8 ms for the online net and 2.0 ms for the target net, which unrolls again.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from flock.config import Config, load_config  # noqa: E402
from flock.learn.algos.ddqn import DoubleDQN  # noqa: E402
from flock.learn.algos.drqn import DRQN  # noqa: E402
from flock.learn.losses import all_actions_loss, all_actions_target, cql_penalty  # noqa: E402
from flock.learn.optim import apply_loss  # noqa: E402
from flock.learn.recurrent import RecurrentQNetwork  # noqa: E402
from flock.world.sim import N_ACTIONS, OBS_DIM  # noqa: E402

torch.set_num_threads(1)

#: name, the update to time, transitions per update, environment steps per update (0: offline)
Case = tuple[str, Callable[[], object], int, int]


def best_rates(fns: list[Callable[[], object]], repeats: int, seconds: float) -> list[float]:
    """Calls per second of each of ``fns``: the best of ``repeats`` rounds, each timing every fn in turn."""
    for fn in fns:
        for _ in range(3):
            fn()
    best = [0.0] * len(fns)
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            n, start = 0, time.perf_counter()
            while (elapsed := time.perf_counter() - start) < seconds:
                fn()
                n += 1
            best[k] = max(best[k], n / elapsed)
    return best


def episodes(b: int, t: int, g: torch.Generator) -> tuple[torch.Tensor, ...]:
    return (
        torch.randn(1, b, t + 1, OBS_DIM, generator=g), torch.randint(0, N_ACTIONS, (1, b, t), generator=g),
        torch.randn(1, b, t, generator=g), torch.zeros(1, b, t, dtype=torch.bool),
    )  # fmt: skip


class _Rows:
    """Dataset rows of whole episodes in order, enough for the offline learners' constructors."""

    def __init__(self, e: int, t: int, rng: np.random.Generator) -> None:
        obs = rng.normal(size=(e, t + 1, OBS_DIM)).astype(np.float32)
        self.obs, self.next_obs = obs[:, :-1].reshape(-1, OBS_DIM), obs[:, 1:].reshape(-1, OBS_DIM)
        self.step = np.tile(np.arange(t), e)
        self.actions = rng.integers(0, N_ACTIONS, e * t)
        self.rewards, self.terminated = rng.normal(size=e * t), np.zeros(e * t, bool)


def previous_all_actions_update(algo: DRQN, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """The offline all-actions DRQN update by its previous path: the baseline of the current one.

    Each net's per-step states come from :meth:`RecurrentQNetwork.states_reference` (an LSTM
    stepped once per time step), every state is repeated nine times for
    :meth:`RecurrentQNetwork.step_from`, and the online net is unrolled once for its Q-values and
    again for its states. The loss and the optimizer step are the current update's.
    """
    obs, actions, rewards, next_obs = (x[0] for x in batch)
    seq = obs[:, :-1]
    b, t = seq.shape[:2]
    q, _ = algo.net(seq)
    with torch.no_grad():
        flat_next = next_obs.reshape(b * t * N_ACTIONS, -1)

        def next_values(net: RecurrentQNetwork) -> torch.Tensor:
            states = net.states_reference(seq)  # (L, B, T, H)
            rep = (
                states.unsqueeze(3)
                .expand(-1, -1, -1, N_ACTIONS, -1)
                .reshape(len(states), b * t * N_ACTIONS, -1)
            )
            return net.step_from(flat_next, rep).reshape(b, t, N_ACTIONS, N_ACTIONS)

        y = all_actions_target(next_values(algo.net), next_values(algo.target), rewards, algo.gamma)
    loss = all_actions_loss(q.reshape(1, -1, N_ACTIONS), y.reshape(1, -1, N_ACTIONS))
    if algo.cql_alpha > 0:
        loss = loss + algo.cql_alpha * cql_penalty(q.reshape(1, -1, N_ACTIONS), actions.reshape(1, -1))
    return apply_loss(algo.lean, loss)


def online_cases(cfg: Config, g: torch.Generator) -> list[Case]:
    """The feed-forward online update (the reference of the online rows) and DRQN's, LSTM and GRU."""
    dev, t = torch.device("cpu"), cfg.env.episode_steps
    mean, std = np.zeros(OBS_DIM), np.ones(OBS_DIM)
    ff = DoubleDQN.from_config(cfg, "online", device=dev, obs_mean=mean, obs_std=std)
    ff.ready()
    b = cfg.ddqn.batch_size
    batch = (torch.randn(1, b, OBS_DIM, generator=g), torch.randint(0, N_ACTIONS, (1, b), generator=g),
             torch.randn(1, b, generator=g), torch.randn(1, b, OBS_DIM, generator=g),
             torch.zeros(1, b, dtype=torch.bool))  # fmt: skip

    def ff_update() -> None:
        ff._done = 0
        ff.update(batch)

    cases: list[Case] = [("ddqn online", ff_update, b, cfg.ddqn.train_freq)]
    for cell in ("lstm", "gru"):
        c = dataclasses.replace(cfg, drqn=dataclasses.replace(cfg.drqn, cell=cell))
        rq = DRQN.from_config(c, "online", device=dev, obs_mean=mean, obs_std=std)
        rq.ready()
        seq = episodes(c.drqn.batch_episodes, t, g)
        cases.append((f"drqn online {cell}", lambda rq=rq, seq=seq: rq.update(seq),
                      c.drqn.batch_episodes * t, c.drqn.train_every))  # fmt: skip
    return cases


def offline_cases(cfg: Config) -> list[Case]:
    """The feed-forward all-actions update (the reference of the offline rows) and DRQN's, previous and current."""
    dev, t = torch.device("cpu"), cfg.env.episode_steps
    mean, std = np.zeros(OBS_DIM), np.ones(OBS_DIM)
    rows = _Rows(40, t, np.random.default_rng(0))
    n = len(rows.obs)
    rng = np.random.default_rng(1)
    outcomes = (rng.normal(size=(n, N_ACTIONS)), rng.normal(size=(n, N_ACTIONS, OBS_DIM)).astype(np.float32))
    off = DoubleDQN.from_config(cfg, "offline", device=dev, obs_mean=mean, obs_std=std, data=rows, outcomes=outcomes)
    off.ready()
    arrays = off.offline_arrays()
    idx = torch.as_tensor(rng.integers(0, n, (1, cfg.ddqn.offline_batch_size)))
    ff_batch = tuple(a[idx] for a in arrays)
    cases: list[Case] = [
        ("ddqn offline all-actions", lambda: off.update(ff_batch), cfg.ddqn.offline_batch_size, 0)
    ]
    for cell in ("lstm", "gru"):
        c = dataclasses.replace(cfg, drqn=dataclasses.replace(cfg.drqn, cell=cell))
        roff = DRQN.from_config(c, "offline", device=dev, obs_mean=mean, obs_std=std, data=rows, outcomes=outcomes)
        roff.ready()
        arrays = roff.offline_arrays()
        idx = torch.as_tensor(rng.integers(0, len(arrays[0]), (1, c.drqn.offline_batch_episodes)))
        r_batch = tuple(a[idx] for a in arrays)
        per = c.drqn.offline_batch_episodes * t
        cases.append(
            (
                f"drqn offline {cell} previous",
                lambda roff=roff, r_batch=r_batch: previous_all_actions_update(roff, r_batch),
                per,
                0,
            )
        )
        cases.append(
            (f"drqn offline {cell}", lambda roff=roff, r_batch=r_batch: roff.update(r_batch), per, 0)
        )
    return cases


def machine() -> str:
    """The CPU's model name and vector extension, as ``/proc/cpuinfo`` gives them, and its core count."""
    name, flags = "unknown CPU", set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and name == "unknown CPU":
                    name = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    simd = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    return f"{name} ({simd}), {os.cpu_count()} cores; torch {torch.__version__}, one thread"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--params", default="params.yaml")
    parser.add_argument("--offline", action="store_true", help="time the offline updates only")
    args = parser.parse_args()
    cfg = load_config(args.params if os.path.exists(args.params) else None)
    print(machine())
    g = torch.Generator().manual_seed(0)
    cases = ([] if args.offline else online_cases(cfg, g)) + offline_cases(cfg)
    rates = dict(zip([c[0] for c in cases], best_rates([c[1] for c in cases], args.repeats, args.seconds)))
    ref = {"online": "ddqn online", "offline": "ddqn offline all-actions"}
    head = f"{'update':32s} {'updates/s':>10s} {'transitions/s':>14s} {'vs ff':>7s} {'ms per env step':>16s} {'vs ff':>7s}"
    print(f"{head} {'vs previous':>12s}")
    for name, _, per, every in cases:
        base = next(c for c in cases if c[0] == ref["online" if every else "offline"])
        rate, tps, ref_tps = rates[name], rates[name] * per, rates[base[0]] * base[2]
        line = f"{name:32s} {rate:10.1f} {tps:14.0f} {tps / ref_tps:6.2f}x"
        if every:
            ms, ref_ms = 1e3 / (rate * every), 1e3 / (rates[base[0]] * base[3])
            line += f" {ms:16.3f} {ms / ref_ms:6.2f}x"
        if f"{name} previous" in rates:
            line = f"{line:{len(head)}s} {rate / rates[name + ' previous']:11.2f}x"
        print(line)


if __name__ == "__main__":
    main()
