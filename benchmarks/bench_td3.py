"""Online TD3 (and DDPG) throughput at one update per environment step, against a naive loop, in one run.

    python benchmarks/bench_td3.py [--steps 20000]

Both loops do the same work per environment step: the actor's velocity plus Gaussian
noise, an env step, a replay insert and one TD3 update (twin critics, target smoothing,
an actor and Polyak update every second step) on a batch of ``td3.batch_size`` after
``online.learning_starts`` warm-up steps. The baseline is written the obvious way: one
``gym.make("flock/FlockContinuous-v0")`` env, a Python list of tuples as replay,
``nn.Sequential`` networks of the same sizes, default Adam and a per-tensor Polyak
loop. flock's loop is :func:`flock.learn.train.train_online` with ``--algo td3`` at the
default ``online.num_envs`` and with one world, and ``--algo ddpg``. Reports
environment steps per second, the ratio to the naive loop, and the projected time of a
500,000-step run.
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

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

import flock  # noqa: E402
from flock.config import load_config  # noqa: E402
from flock.learn.train import train_online  # noqa: E402

torch.set_num_threads(1)
PAPER_STEPS = 500_000


def mlp(widths: list[int], slope: float, out: nn.Module | None = None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(widths[:-2], widths[1:-1]):
        layers += [nn.Linear(a, b), nn.LeakyReLU(slope)]
    layers.append(nn.Linear(widths[-2], widths[-1]))
    return nn.Sequential(*layers, *([out] if out is not None else []))


def naive_online(steps: int, cfg) -> float:
    """The obvious single-env TD3 loop; returns environment steps per second."""
    t, slope = cfg.td3, cfg.ddqn.negative_slope
    actor = mlp([11, *t.actor_hidden, 2], slope, nn.Tanh())
    critics = [mlp([13, *t.critic_hidden, 1], slope) for _ in range(2)]
    actor_t, critics_t = copy.deepcopy(actor), [copy.deepcopy(c) for c in critics]
    a_opt = torch.optim.Adam(actor.parameters(), lr=t.actor_lr)
    c_opt = torch.optim.Adam([p for c in critics for p in c.parameters()], lr=t.critic_lr)
    buffer: list = []
    env = gym.make(flock.CONTINUOUS_ENV_ID)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for step in range(steps):
        with torch.no_grad():
            a = actor(torch.tensor(obs)[None])[0].numpy()
        action = np.clip(a + rng.normal(0, t.explore_noise, 2), -1, 1).astype(np.float32)
        nxt, reward, term, trunc, info = env.step(action)
        buffer.append((obs, action, reward, info.get("final_obs", nxt) if trunc else nxt, term))
        if len(buffer) > cfg.online.buffer_size:
            buffer.pop(0)
        obs = env.reset()[0] if (term or trunc) else nxt
        if step >= cfg.online.learning_starts:
            batch = random.sample(buffer, t.batch_size)
            o, act, r, o2, d = (torch.tensor(np.array(x)) for x in zip(*batch))
            r, d = r.float(), d.float()
            with torch.no_grad():
                noise = (torch.randn_like(act) * t.target_noise).clamp(-t.noise_clip, t.noise_clip)
                a2 = (actor_t(o2) + noise).clamp(-1, 1)
                x2 = torch.cat([o2, a2], 1)
                q2 = torch.min(critics_t[0](x2), critics_t[1](x2)).squeeze(1)
                y = r + cfg.ddqn.gamma * (1 - d) * q2
            x = torch.cat([o, act], 1)
            loss = sum(nn.functional.mse_loss(c(x).squeeze(1), y) for c in critics)
            c_opt.zero_grad()
            loss.backward()
            c_opt.step()
            if step % t.policy_delay == 0:
                a_loss = -critics[0](torch.cat([o, actor(o)], 1)).mean()
                a_opt.zero_grad()
                a_loss.backward()
                a_opt.step()
                with torch.no_grad():
                    for net, tgt in [(actor, actor_t), *zip(critics, critics_t)]:
                        for p, pt in zip(net.parameters(), tgt.parameters()):
                            pt.mul_(1 - t.tau).add_(p, alpha=t.tau)
    return steps / (time.perf_counter() - t0)


def flock_online(steps: int, algo: str, *overrides: str) -> float:
    cfg = load_config(
        None,
        [f"online.steps={steps}", f"online.eval_every={steps}", f"online.checkpoint_every={steps}",
         "td3.random_steps=0", "bc.eval_episodes=1", "offline.eval_episodes=1", "online.eval_episodes=1", *overrides],
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        train_online(cfg, out, algo=algo)
        return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000, help="environment steps per loop")
    args = ap.parse_args()
    cfg = load_config(None, [])
    flock_online(2000, "td3")  # warm-up: kernel cache
    base = naive_online(args.steps, cfg)
    rows = [("naive TD3 (gym env, list buffer)", base)]
    rows.append(("flock td3, 1 world", flock_online(args.steps, "td3", "online.num_envs=1")))
    rows.append((f"flock td3, {cfg.online.num_envs} worlds", flock_online(args.steps, "td3")))
    rows.append((f"flock ddpg, {cfg.online.num_envs} worlds", flock_online(args.steps, "ddpg")))
    print(f"{'loop':<38}{'env steps/s':>12}{'x naive':>9}{'500k steps':>12}")
    for label, rate in rows:
        print(f"{label:<38}{rate:>12,.0f}{rate / base:>9.2f}{PAPER_STEPS / rate / 60:>10.1f} min")


if __name__ == "__main__":
    main()
