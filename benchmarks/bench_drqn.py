"""DRQN update throughput against the feed-forward Double DQN update, in one run (issue 12).

    python benchmarks/bench_drqn.py [--repeats 5] [--seconds 2]

Each update is timed on minibatches drawn from its own replay, with the settings of
``params.yaml``:

- ``ddqn``: one Double DQN update of the Table 2 network on ``dqn.batch_size`` (34) transitions,
  run eagerly through its TorchScript view, as the online driver does;
- ``drqn``: one update of the SPEC 9 recurrent network on ``drqn.batch_episodes`` (17) whole
  episodes unrolled from a zero state, Double DQN targets at every step, for LSTM and GRU;
- ``drqn offline``: one all-actions update (each step's nine next observations fed for one more
  step from the state the sequence had reached) on ``drqn.offline_batch_episodes`` episodes,
  against the feed-forward all-actions update on ``offline.batch_size`` transitions.

Reports updates per second, transitions replayed per second and, for the online updates, the
update cost per environment step (DRQN updates every ``drqn.train_every`` steps, DDQN every step),
each as a ratio to the feed-forward update measured in the same run. The best of ``--repeats``
timings is kept: the machine is shared, and the minimum is the least disturbed.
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
from flock.world.sim import N_ACTIONS, OBS_DIM  # noqa: E402

torch.set_num_threads(1)


def best_rate(fn: Callable[[], None], repeats: int, seconds: float) -> float:
    """Calls per second of ``fn``: the best of ``repeats`` timed stretches of about ``seconds`` each."""
    for _ in range(3):
        fn()
    best = 0.0
    for _ in range(repeats):
        n, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds:
            fn()
            n += 1
        best = max(best, n / elapsed)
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


def measure(cfg: Config, repeats: int, seconds: float) -> list[tuple[str, float, int, int]]:
    """(name, updates/s, transitions per update, environment steps per update) of every learner."""
    dev, t = torch.device("cpu"), cfg.env.episode_steps
    mean, std = np.zeros(OBS_DIM), np.ones(OBS_DIM)
    g = torch.Generator().manual_seed(0)
    out = []

    ff = DoubleDQN(cfg, "online", device=dev, obs_mean=mean, obs_std=std)
    ff.ready()
    b = cfg.dqn.batch_size
    batch = (torch.randn(1, b, OBS_DIM, generator=g), torch.randint(0, N_ACTIONS, (1, b), generator=g),
             torch.randn(1, b, generator=g), torch.randn(1, b, OBS_DIM, generator=g),
             torch.zeros(1, b, dtype=torch.bool))  # fmt: skip

    def ff_update() -> None:
        ff._done = 0
        ff.update(batch)

    out.append(("ddqn online", best_rate(ff_update, repeats, seconds), b, cfg.dqn.train_freq))
    for cell in ("lstm", "gru"):
        c = dataclasses.replace(cfg, drqn=dataclasses.replace(cfg.drqn, cell=cell))
        rq = DRQN(c, "online", device=dev, obs_mean=mean, obs_std=std)
        rq.ready()
        seq = episodes(c.drqn.batch_episodes, t, g)
        out.append((f"drqn online {cell}", best_rate(lambda rq=rq, seq=seq: rq.update(seq), repeats, seconds),
                    c.drqn.batch_episodes * t, c.drqn.train_every))  # fmt: skip

    rows = _Rows(40, t, np.random.default_rng(0))
    n = len(rows.obs)
    rng = np.random.default_rng(1)
    outcomes = (rng.normal(size=(n, N_ACTIONS)), rng.normal(size=(n, N_ACTIONS, OBS_DIM)).astype(np.float32))
    off = DoubleDQN(cfg, "offline", device=dev, obs_mean=mean, obs_std=std, data=rows, outcomes=outcomes)
    off.ready()
    arrays = off.offline_arrays()
    idx = torch.as_tensor(rng.integers(0, n, (1, cfg.offline.batch_size)))
    ff_batch = tuple(a[idx] for a in arrays)
    out.append(("ddqn offline all-actions", best_rate(lambda: off.update(ff_batch), repeats, seconds),
                cfg.offline.batch_size, 0))  # fmt: skip
    roff = DRQN(cfg, "offline", device=dev, obs_mean=mean, obs_std=std, data=rows, outcomes=outcomes)
    roff.ready()
    arrays = roff.offline_arrays()
    idx = torch.as_tensor(rng.integers(0, len(arrays[0]), (1, cfg.drqn.offline_batch_episodes)))
    r_batch = tuple(a[idx] for a in arrays)
    out.append((f"drqn offline all-actions {cfg.drqn.cell}", best_rate(lambda: roff.update(r_batch), repeats, seconds),
                cfg.drqn.offline_batch_episodes * t, 0))  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--params", default="params.yaml")
    args = parser.parse_args()
    cfg = load_config(args.params if os.path.exists(args.params) else None)
    rows = measure(cfg, args.repeats, args.seconds)
    base = {"online": rows[0], "offline": rows[3]}
    print(f"{'update':32s} {'updates/s':>10s} {'transitions/s':>14s} {'vs ff':>7s} {'ms per env step':>16s} {'vs ff':>7s}")
    for name, rate, per, every in rows:
        ref = base["offline" if "offline" in name else "online"]
        tps, ref_tps = rate * per, ref[1] * ref[2]
        line = f"{name:32s} {rate:10.0f} {tps:14.0f} {tps / ref_tps:6.2f}x"
        if every:
            ms, ref_ms = 1e3 / (rate * every), 1e3 / (ref[1] * ref[3])
            line += f" {ms:16.3f} {ms / ref_ms:6.2f}x"
        print(line)


if __name__ == "__main__":
    main()
