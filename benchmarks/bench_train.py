"""Online Double DQN throughput at Table 2 settings, against a naive loop, in one run.

    python benchmarks/bench_train.py [--steps 20000]

Both loops do the same work per environment step: an epsilon-greedy action, an env
step, a replay insert and one Double DQN update on a batch of 34 (after 1000
warm-up steps). The baseline is written the obvious way: one ``gym.make`` env, a
Python deque of tuples as replay buffer, ``nn.Sequential`` with train/eval toggles
and a default Adam. flock's loop is :func:`flock.learn.train.train_online` at the default
``online.num_envs`` (8 worlds stepped together, still one update per environment
step), and also with one world, to show what each part brings. Reports
environment steps per second, the ratio, and the projected time of the paper's
500,000-step run (target: under 6 minutes on a 2-core machine).

    python benchmarks/bench_train.py --compile --steps 500000

times the paper's run itself with ``train.compile=off`` and then ``on`` with an empty compile
cache, so the compiled figure includes the compile a fresh machine pays.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import random  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import deque  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

import flock  # noqa: E402
from flock.config import load_config  # noqa: E402
from flock.learn.train import train_online  # noqa: E402

torch.set_num_threads(1)
PAPER_STEPS = 500_000


def naive_online(steps: int, cfg) -> float:
    """The obvious single-env loop; returns environment steps per second."""
    dq = cfg.ddqn
    layers: list[nn.Module] = []
    width = 11
    for h in dq.hidden:
        layers += [nn.Linear(width, h), nn.BatchNorm1d(h), nn.LeakyReLU(dq.negative_slope)]
        width = h
    q = nn.Sequential(*layers, nn.Linear(width, 9))
    target = copy.deepcopy(q).eval()
    opt = torch.optim.Adam(q.parameters(), lr=dq.lr)
    buffer: deque = deque(maxlen=cfg.online.buffer_size)
    env = gym.make(flock.ENV_ID)
    obs, _ = env.reset(seed=0)
    t0 = time.perf_counter()
    for step in range(steps):
        eps = dq.eps_end + (dq.eps_start - dq.eps_end) * max(0.0, 1 - step / dq.eps_decay_steps)
        if random.random() < eps:
            action = env.action_space.sample()
        else:
            q.eval()
            with torch.no_grad():
                action = int(q(torch.tensor(obs)[None]).argmax())
            q.train()
        nxt, reward, term, trunc, _ = env.step(action)
        buffer.append((obs, action, reward, nxt, term))
        obs = env.reset()[0] if (term or trunc) else nxt
        if step >= cfg.online.learning_starts:
            batch = random.sample(buffer, dq.batch_size)
            o, a, r, o2, d = (torch.tensor(np.array(x)) for x in zip(*batch))
            with torch.no_grad():
                q.eval()
                best = q(o2).argmax(1, keepdim=True)
                q.train()
                y = r.float() + dq.gamma * (1 - d.float()) * target(o2).gather(1, best).squeeze(1)
            loss = nn.functional.smooth_l1_loss(q(o).gather(1, a[:, None]).squeeze(1), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
        if (step + 1) % dq.target_update == 0:
            target.load_state_dict(q.state_dict())
    return steps / (time.perf_counter() - t0)


def flock_online(steps: int, *overrides: str) -> float:
    cfg = load_config(
        None,
        [f"online.steps={steps}", f"online.eval_every={steps}", f"online.checkpoint_every={steps}", *overrides],
    )
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        train_online(cfg, out)
        return steps / (time.perf_counter() - t0)


def compiled_against_eager(steps: int) -> None:
    """The paper's online run for ``steps`` steps, eager and compiled (cold: a fresh compile cache), in turn."""
    times = {}
    for mode in ("off", "on"):
        with tempfile.TemporaryDirectory() as cache:
            rate = flock_online(steps, f"bc.compile={mode}", "offline.compile={mode}", "online.compile={mode}", f"bc.compile_cache={cache}", "offline.compile_cache={cache}", "online.compile_cache={cache}")
        times[mode] = steps / rate
    print(f"{'online Double DQN, ' + format(steps, ',') + ' steps':<44}{'wall s':>9}{'500k steps':>12}")
    for mode, label in (("off", "eager (train.compile=off)"), ("on", "compiled, cold cache (train.compile=on)")):
        print(f"{label:<44}{times[mode]:>9.0f}{times[mode] * PAPER_STEPS / steps / 60:>10.1f} min")
    print(f"speed-up, cold compile included: {times['off'] / times['on']:.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000, help="environment steps per loop")
    ap.add_argument(
        "--compile", action="store_true",
        help="instead: the paper's run eager against compiled (cold compile included), --steps each",
    )  # fmt: skip
    args = ap.parse_args()
    if args.compile:
        compiled_against_eager(args.steps)
        return
    cfg = load_config(None, [])
    flock_online(2000)  # warm-up: kernel cache, TorchScript
    base = naive_online(args.steps, cfg)
    one = flock_online(args.steps, "online.num_envs=1")
    ours = flock_online(args.steps)
    print(f"{'loop':<38}{'env steps/s':>12}{'x naive':>9}{'500k steps':>12}")
    print(f"{'naive (gym env, list buffer)':<38}{base:>12,.0f}{1:>9.2f}{PAPER_STEPS / base / 60:>10.1f} min")
    print(
        f"{'flock train_online, 1 world':<38}{one:>12,.0f}{one / base:>9.2f}{PAPER_STEPS / one / 60:>10.1f} min"
    )
    label = f"flock train_online, {cfg.online.num_envs} worlds"
    print(f"{label:<38}{ours:>12,.0f}{ours / base:>9.2f}{PAPER_STEPS / ours / 60:>10.1f} min")
    print("target: 500,000 steps in under 6 min: " + ("ok" if PAPER_STEPS / ours < 360 else "MISSED"))


if __name__ == "__main__":
    main()
