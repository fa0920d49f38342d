"""Training loops: behaviour cloning, offline Double DQN, online Double DQN.

One readable loop per algorithm; the torch maths (network, losses) lives in
:mod:`flock.agents`. Every stage writes into its output folder:

- ``model.pt``: the policy (weights, the whole config, the step), loadable with
  ``torch.load(..., weights_only=True)``;
- ``checkpoint.pt``: the latest resumable state (optimizer, RNG states, replay
  buffer for online), written atomically every so often; ``resume=True`` continues
  from it;
- ``config.yaml``: the config the run used;
- ``metrics.json``, ``curve.csv`` and ``curve.png`` (with the random and expert
  levels drawn in).

Hooks: a :class:`Logger` receives every logged row, an ``on_eval`` callback every
evaluation rollout (the recorder uses it).
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
import time
from collections.abc import Callable
from contextlib import nullcontext
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from flock.agents import (
    QNetwork,
    QPolicy,
    bc_loss,
    build_network,
    cql_penalty,
    double_dqn_target,
    init_from,
    load_checkpoint,
    save_checkpoint,
    td_loss,
)
from flock.config import Config
from flock.env import observation_space
from flock.errors import FlockError
from flock.evaluate import evaluate, training_levels
from flock.files import save_figure, write_atomic
from flock.policy import Rollout
from flock.sim import N_ACTIONS, OBS_DIM


class Logger(Protocol):
    """Receives every row a training loop logs (a curve point)."""

    def log(self, stage: str, step: int, values: dict[str, float]) -> None: ...


OnEval = Callable[[str, int, Rollout], None]


# -- shared plumbing -------------------------------------------------------------


class RunDir:
    """A stage's output folder: curve rows, metrics, config and plots, all written atomically."""

    def __init__(self, out: str | Path, stage: str, cfg: Config, logger: Logger | None = None) -> None:
        self.path = Path(out)
        self.path.mkdir(parents=True, exist_ok=True)
        self.stage = stage
        self.cfg = cfg
        self.logger = logger
        self.rows: list[dict[str, float]] = []
        self.started = time.perf_counter()

    @property
    def checkpoint(self) -> Path:
        return self.path / "checkpoint.pt"

    @property
    def model(self) -> Path:
        return self.path / "model.pt"

    def log(self, step: int, **values: float) -> None:
        row = {"step": step, **{k: float(v) for k, v in values.items()}}
        self.rows.append(row)
        if self.logger is not None:
            self.logger.log(self.stage, step, values)

    def write_config(self) -> None:
        import yaml

        write_atomic(self.path / "config.yaml", yaml.safe_dump(self.cfg.to_dict(), sort_keys=False).encode())

    def write_curve(self, levels: tuple[float, float] | None) -> None:
        keys: list[str] = []
        for row in self.rows:
            keys += [k for k in row if k not in keys]
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=keys, restval="")
        writer.writeheader()
        writer.writerows(self.rows)
        write_atomic(self.path / "curve.csv", buf.getvalue().encode())
        plot_curve(self.rows, self.path / "curve.png", f"flock {self.stage}", levels)

    def write_metrics(self, metrics: dict[str, Any]) -> None:
        metrics = {**metrics, "stage": self.stage, "wall_seconds": time.perf_counter() - self.started}
        write_atomic(
            self.path / "metrics.json", (json.dumps(metrics, indent=2, allow_nan=True) + "\n").encode()
        )


def plot_curve(
    rows: list[dict[str, float]], path: Path, title: str, levels: tuple[float, float] | None
) -> None:
    """Evaluation reward over steps as a PNG, with the random and expert levels as dashed lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [(r["step"], r["eval_reward"]) for r in rows if "eval_reward" in r]
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    if pts:
        x, y = zip(*pts)
        ax.plot(x, y, marker="o", ms=3, label="greedy policy")
    if levels is not None:
        ax.axhline(levels[1], color="tab:green", ls="--", label=f"expert a* ({levels[1]:.0f})")
        ax.axhline(levels[0], color="tab:red", ls="--", label=f"random ({levels[0]:.0f})")
    ax.set_xlabel("step")
    ax.set_ylabel("mean episodic reward")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)


def _start(
    stage: str, cfg: Config, out: str | Path, seed: int, logger: Logger | None, device: str
) -> tuple[RunDir, torch.device, np.random.Generator]:
    """A stage's output folder (with its config written), device, and seeded torch and numpy RNGs."""
    run = RunDir(out, stage, cfg, logger)
    run.write_config()
    torch.manual_seed(seed)
    return run, torch.device(device), np.random.default_rng(seed)


def _check_finite(loss: float, step: int, run: RunDir) -> None:
    if not math.isfinite(loss):
        kept = f"; last good checkpoint kept at {run.checkpoint}" if run.checkpoint.exists() else ""
        raise FlockError(f"{run.stage}: loss became {loss} at step {step}, stopping{kept}")


def _rng_state(rng: np.random.Generator) -> dict[str, Any]:
    return {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}


def _set_rng_state(rng: np.random.Generator, state: dict[str, Any]) -> None:
    rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch"])


def _resume_state(run: RunDir, stage: str) -> dict[str, Any] | None:
    if not run.checkpoint.exists():
        return None
    ckpt = load_checkpoint(run.checkpoint)
    if ckpt["stage"] != stage:
        raise FlockError(f"{run.checkpoint}: a {ckpt['stage']} checkpoint, cannot resume stage {stage}")
    if ckpt["config"] != run.cfg.to_dict():
        raise FlockError(
            f"{run.checkpoint}: was written with another config; resume needs the same parameters"
        )
    return ckpt


def _restore(
    state: dict[str, Any] | None,
    net: QNetwork,
    target: QNetwork,
    opt: torch.optim.Optimizer,
    rng: np.random.Generator,
    run: RunDir,
) -> int:
    """Load a resumable checkpoint's networks, optimizer, RNG states and curve; returns its step (0 if none)."""
    if state is None:
        return 0
    net.load_state_dict(state["model"])
    target.load_state_dict(state["target"])
    opt.load_state_dict(state["optimizer"])
    _set_rng_state(rng, state["rng"])
    run.rows = state["rows"]
    return int(state["step"])


def space_normalization(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Input scaling from the observation bounds (centre and half-width): for runs without data."""
    box = observation_space(cfg.env)
    return (box.low + box.high) / 2, (box.high - box.low) / 2


def _evaluate(
    net: QNetwork, cfg: Config, stage: str, step: int, on_eval: OnEval | None, device: torch.device
) -> dict[str, float]:
    was = net.training
    net.eval()
    metrics, roll = evaluate(QPolicy(net, stage, device), cfg, episodes=cfg.dqn.eval_episodes)
    net.train(was)
    if on_eval is not None:
        on_eval(stage, step, roll)
    return metrics


def _summary(rows: list[dict[str, float]], final: dict[str, float]) -> dict[str, Any]:
    """Final evaluation, best and mean of the last five evaluations (stability counts)."""
    evals = [r for r in rows if "eval_reward" in r]
    out: dict[str, Any] = {"final": final}
    if evals:
        best = max(evals, key=lambda r: r["eval_reward"])
        last = evals[-5:]
        out["best"] = {
            "step": best["step"],
            "mean_reward": best["eval_reward"],
            "normalized_score": best["eval_score"],
        }
        out["last5"] = {
            "mean_reward": float(np.mean([r["eval_reward"] for r in last])),
            "normalized_score": float(np.mean([r["eval_score"] for r in last])),
        }
    return out


def _finish(
    run: RunDir, net: QNetwork, cfg: Config, step: int, device: torch.device, **extra: Any
) -> dict[str, Any]:
    """Save the stage's policy, evaluate it, and write its curve and metrics; returns the metrics.

    ``extra`` goes into the checkpoint and the metrics alike.
    """
    save_checkpoint(run.model, net=net, config=cfg, stage=run.stage, step=step, **extra)
    final = _evaluate(net, cfg, run.stage, step, None, device)
    metrics = {**_summary(run.rows, final), **extra}
    metrics.update({k: final[k] for k in ("mean_reward", "normalized_score")})
    run.write_curve(training_levels(cfg))
    run.write_metrics(metrics)
    return metrics


def _progress(enabled: bool, total: int, description: str) -> Any:
    if not enabled:
        return nullcontext(None)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(
        TextColumn(description),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )


def _advance(bar: Any, task: Any, n: int = 1, info: str = "") -> None:
    if bar is not None:
        bar.update(task, advance=n, info=info)


# -- behaviour cloning -----------------------------------------------------------


def train_bc(
    cfg: Config,
    train: Any,
    val: Any,
    out: str | Path,
    *,
    device: str = "cpu",
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
    targets: np.ndarray | None = None,
) -> dict[str, Any]:
    """Cross-entropy on a* with early stopping on validation agreement with a*; returns metrics.

    ``train`` and ``val`` are :class:`flock.data.Transitions` (split by episode).
    ``targets`` (len(train), 9), when given, are soft action probabilities to fit
    instead of the one-hot a* (see :func:`flock.expert.soft_targets`).
    """
    bc = cfg.bc
    if len(train.obs) == 0 or len(val.obs) == 0:
        raise FlockError("bc: the dataset has no transitions to train or validate on")
    run, dev, rng = _start("bc", cfg, out, bc.seed, logger, device)
    net = build_network(cfg.dqn)
    net.set_normalization(train.obs.mean(0), train.obs.std(0))
    net.to(dev).train()
    opt = torch.optim.Adam(net.parameters(), lr=bc.lr)
    x = torch.as_tensor(train.obs, dtype=torch.float32, device=dev)
    if targets is not None and targets.shape != (len(train.obs), N_ACTIONS):
        raise FlockError(f"bc: targets of shape {targets.shape} for {len(train.obs)} transitions")
    y = (
        torch.as_tensor(train.expert_actions, dtype=torch.int64, device=dev)
        if targets is None
        else torch.as_tensor(targets, dtype=torch.float32, device=dev)
    )
    xv = torch.as_tensor(val.obs, dtype=torch.float32, device=dev)
    yv = torch.as_tensor(val.expert_actions, dtype=torch.int64, device=dev)
    best_acc, best_state, best_epoch, stale = -1.0, None, 0, 0
    with _progress(progress, bc.epochs, "bc") as bar:
        task = bar.add_task("bc", total=bc.epochs, info="") if bar else None
        for epoch in range(1, bc.epochs + 1):
            order = torch.as_tensor(rng.permutation(len(x)), device=dev)
            losses = []
            for start in range(0, len(x) - bc.batch_size + 1, bc.batch_size):
                idx = order[start : start + bc.batch_size]
                loss = bc_loss(net(x[idx], train_bn=True), y[idx])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                losses.append(loss.item())
                _check_finite(losses[-1], epoch, run)
            with torch.no_grad():
                acc = float((net(xv).argmax(1) == yv).float().mean())
            ev = _evaluate(net, cfg, "bc", epoch, on_eval, dev)
            run.log(
                epoch,
                loss=float(np.mean(losses)) if losses else math.nan,
                val_agreement=acc,
                eval_reward=ev["mean_reward"],
                eval_score=ev["normalized_score"],
            )
            _advance(bar, task, info=f"val agreement {acc:.3f}  score {ev['normalized_score']:.3f}")
            if acc > best_acc:
                best_acc, best_epoch, stale = acc, epoch, 0
                best_state = copy.deepcopy(net.state_dict())
            else:
                stale += 1
                if stale >= bc.patience:
                    break
    net.load_state_dict(best_state)
    return _finish(run, net, cfg, best_epoch, dev, best_epoch=best_epoch, val_agreement=best_acc)


# -- offline Double DQN -------------------------------------------------------------


class LeanAdam:
    """torch's fused Adam kernel, called without the per-step Python of ``Optimizer.step``.

    At a few hundred microseconds per update the optimizer's bookkeeping (hooks,
    profiler records, state lookups) is a fifth of the time. This keeps a real
    ``torch.optim.Adam`` for its state and hyperparameters (so checkpoints save
    and load it as usual) and hands the cached state lists to
    ``torch.optim.adam.adam`` directly. Falls back to ``opt.step()`` when the
    fused kernel is not available.
    """

    def __init__(self, opt: torch.optim.Adam) -> None:
        self.opt = opt
        self.params = [p for g in opt.param_groups for p in g["params"]]
        self._state: tuple[list[torch.Tensor], ...] | None = None

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    def step(self) -> None:
        group = self.opt.param_groups[0]
        if self._state is None or not group.get("fused"):
            self.opt.step()
            if group.get("fused") and all(p in self.opt.state for p in self.params):
                st = [self.opt.state[p] for p in self.params]
                self._state = (
                    [s["exp_avg"] for s in st],
                    [s["exp_avg_sq"] for s in st],
                    [s["step"] for s in st],
                )
            return
        from torch.optim.adam import adam

        exp_avg, exp_avg_sq, steps = self._state
        beta1, beta2 = group["betas"]
        adam(
            self.params, [p.grad for p in self.params], exp_avg, exp_avg_sq, [], steps,
            fused=True, amsgrad=False, beta1=beta1, beta2=beta2, lr=group["lr"],
            weight_decay=group["weight_decay"], eps=group["eps"], maximize=False,
            capturable=False, differentiable=False, grad_scale=None, found_inf=None, has_complex=False,
        )  # fmt: skip


def _dqn_update(
    online: torch.nn.Module,
    target: torch.nn.Module,
    opt: LeanAdam,
    batch: tuple[torch.Tensor, ...],
    gamma: float,
    cql_alpha: float = 0.0,
    train_bn: bool = True,
    online_next: torch.Tensor | None = None,
) -> float:
    """One Double DQN gradient step (plus the CQL penalty when alpha > 0); returns the loss.

    ``train_bn=False`` keeps BatchNorm on its running statistics (fine-tuning);
    ``online_next`` are the online net's values of the next states when already computed.
    """
    obs, actions, rewards, next_obs, terminated = batch
    with torch.no_grad():
        if online_next is None:
            online_next = online(next_obs, False)
        y = double_dqn_target(online_next, target(next_obs, False), rewards, terminated, gamma)
    q_all = online(obs, train_bn)
    loss = td_loss(q_all, actions, y)
    if cql_alpha > 0:
        loss = loss + cql_alpha * cql_penalty(q_all, actions)
    opt.zero_grad()
    loss.backward()
    opt.step()
    return loss.item()


def _new_q(cfg: Config, init: str | Path | None, mean: np.ndarray, std: np.ndarray) -> QNetwork:
    """The Table 2 network with this input normalisation, or the weights (and normalisation) of ``init``."""
    net = build_network(cfg.dqn)
    net.set_normalization(mean, std)
    if init is not None:
        init_from(net, init)
    return net


def train_offline(
    cfg: Config,
    data: Any,
    out: str | Path,
    *,
    init: str | Path | None = None,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
) -> dict[str, Any]:
    """Double DQN on the dataset's transitions and rewards, with a discrete CQL penalty."""
    off = cfg.offline
    if len(data.obs) == 0:
        raise FlockError("offline: the dataset has no transitions")
    run, dev, rng = _start("offline", cfg, out, off.seed, logger, device)
    net = _new_q(cfg, init, data.obs.mean(0), data.obs.std(0))
    net.to(dev).train()
    target = copy.deepcopy(net)
    opt = torch.optim.Adam(net.parameters(), lr=off.lr, fused=dev.type in ("cpu", "cuda"))
    state = _resume_state(run, "offline") if resume else None
    start = _restore(state, net, target, opt, rng, run)
    arrays = (
        torch.as_tensor(data.obs, dtype=torch.float32, device=dev),
        torch.as_tensor(data.actions, dtype=torch.int64, device=dev),
        torch.as_tensor(data.rewards, dtype=torch.float32, device=dev),
        torch.as_tensor(data.next_obs, dtype=torch.float32, device=dev),
        torch.as_tensor(data.terminated, dtype=torch.bool, device=dev),
    )
    fast, fast_target = net.compiled(), target.compiled()
    lean = LeanAdam(opt)
    n = len(data.obs)
    losses: list[float] = []
    with _progress(progress, off.steps, "offline") as bar:
        task = bar.add_task("offline", total=off.steps, completed=start, info="") if bar else None
        for step in range(start + 1, off.steps + 1):
            idx = torch.as_tensor(rng.integers(0, n, off.batch_size), device=dev)
            loss = _dqn_update(
                fast, fast_target, lean, tuple(a[idx] for a in arrays), cfg.dqn.gamma, off.cql_alpha
            )
            losses.append(loss)
            _check_finite(loss, step, run)
            if step % off.target_update == 0:
                target.load_state_dict(net.state_dict())
            if step % off.eval_every == 0 or step == off.steps:
                ev = _evaluate(net, cfg, "offline", step, on_eval, dev)
                run.log(
                    step,
                    loss=float(np.mean(losses)),
                    eval_reward=ev["mean_reward"],
                    eval_score=ev["normalized_score"],
                )
                losses = []
                save_checkpoint(
                    run.checkpoint, net=net, config=cfg, stage="offline", step=step,
                    target=target.state_dict(), optimizer=opt.state_dict(), rng=_rng_state(rng), rows=run.rows,
                )  # fmt: skip
                _advance(bar, task, 0, info=f"score {ev['normalized_score']:.3f}")
            _advance(bar, task)
    return _finish(run, net, cfg, off.steps, dev)


# -- online Double DQN ----------------------------------------------------------------


class ReplayBuffer:
    """A ring buffer of transitions in preallocated numpy arrays."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.obs = np.zeros((capacity, OBS_DIM), np.float32)
        self.next_obs = np.zeros((capacity, OBS_DIM), np.float32)
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, bool)
        self.size = 0
        self.pos = 0

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
    ) -> None:
        """Append a batch of transitions (overwriting the oldest when full)."""
        k = len(obs)
        idx = (self.pos + np.arange(k)) % self.capacity
        self.obs[idx], self.actions[idx], self.rewards[idx] = obs, actions, rewards
        self.next_obs[idx], self.terminated[idx] = next_obs, terminated
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int) -> tuple[torch.Tensor, ...]:
        idx = rng.integers(0, self.size, batch)
        return (
            torch.from_numpy(self.obs[idx]),
            torch.from_numpy(self.actions[idx]),
            torch.from_numpy(self.rewards[idx]),
            torch.from_numpy(self.next_obs[idx]),
            torch.from_numpy(self.terminated[idx]),
        )

    def state(self) -> dict[str, Any]:
        n = self.size
        return {
            "obs": torch.from_numpy(self.obs[:n].copy()),
            "next_obs": torch.from_numpy(self.next_obs[:n].copy()),
            "actions": torch.from_numpy(self.actions[:n].copy()),
            "rewards": torch.from_numpy(self.rewards[:n].copy()),
            "terminated": torch.from_numpy(self.terminated[:n].copy()),
            "pos": self.pos,
        }

    def load(self, state: dict[str, Any]) -> None:
        n = len(state["obs"])
        for name in ("obs", "next_obs", "actions", "rewards", "terminated"):
            getattr(self, name)[:n] = state[name].numpy()
        self.size, self.pos = n, int(state["pos"])


def epsilon_at(step: int, start: float, end: float, decay_steps: int) -> float:
    """Linear decay from ``start`` to ``end`` over ``decay_steps``, then constant."""
    return end + (start - end) * max(0.0, 1.0 - step / decay_steps)


def train_online(
    cfg: Config,
    out: str | Path,
    *,
    init: str | Path | None = None,
    dataset: Any = None,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
) -> dict[str, Any]:
    """Double DQN in FlockVectorEnv with Table 2 settings, from scratch or from ``init``.

    One gradient update per environment step; truncation bootstraps (the final
    observation is stored, ``terminated`` stays False). ``dataset`` (Transitions)
    optionally seeds the replay buffer. Fine-tuning from a checkpoint uses the
    ``online.finetune_*`` epsilon, learning rate and CQL weight: a pre-trained Q
    collapses under the from-scratch settings.
    """
    from gymnasium.vector import AutoresetMode

    from flock.env import FlockVectorEnv

    dq, on = cfg.dqn, cfg.online
    run, dev, rng = _start("online", cfg, out, on.seed, logger, device)
    if dataset is not None and len(dataset.obs):
        mean, std = dataset.obs.mean(0), dataset.obs.std(0)
    else:
        mean, std = space_normalization(cfg)
    net = _new_q(cfg, init, mean, std)
    net.to(dev).train()
    target = copy.deepcopy(net)
    finetune = init is not None
    total = on.finetune_steps if finetune else on.steps
    lr = on.finetune_lr if finetune else dq.lr
    cql_alpha = on.finetune_cql_alpha if finetune else 0.0
    train_bn = not (finetune and on.finetune_freeze_bn)
    batch_size = on.finetune_batch_size if finetune else dq.batch_size
    opt = torch.optim.Adam(net.parameters(), lr=lr, fused=dev.type in ("cpu", "cuda"))
    buffer = ReplayBuffer(dq.buffer_size)
    if dataset is not None and len(dataset.obs):
        keep = slice(-dq.buffer_size, None)
        buffer.add(
            dataset.obs[keep],
            dataset.actions[keep],
            dataset.rewards[keep],
            dataset.next_obs[keep],
            dataset.terminated[keep],
        )
    eps_start = on.finetune_eps_start if finetune else dq.eps_start
    env = FlockVectorEnv(on.num_envs, cfg.env, autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = env.reset(seed=on.seed)
    state = _resume_state(run, "online") if resume else None
    step = _restore(state, net, target, opt, rng, run)
    if state is not None:
        buffer.load(state["buffer"])
        env.positions, env.velocities = state["env"]["positions"].numpy(), state["env"]["velocities"].numpy()
        env.steps = state["env"]["steps"].numpy().copy()
        for g, s in zip(env._rngs, state["env"]["rngs"]):
            g.bit_generator.state = s
        obs = state["env"]["obs"].numpy()
    fast, fast_target = net.compiled(), target.compiled()
    lean = LeanAdam(opt)
    policy = QPolicy(fast, "online", dev)
    losses: list[float] = []
    episode_returns: list[float] = []
    running = np.zeros(on.num_envs)

    def save_state() -> None:
        save_checkpoint(
            run.checkpoint, net=net, config=cfg, stage="online", step=step,
            target=target.state_dict(), optimizer=opt.state_dict(), rng=_rng_state(rng), rows=run.rows,
            buffer=buffer.state(),
            env={
                "positions": torch.from_numpy(env.positions.copy()), "velocities": torch.from_numpy(env.velocities.copy()),
                "steps": torch.from_numpy(env.steps.copy()), "obs": torch.from_numpy(obs.copy()),
                "rngs": [g.bit_generator.state for g in env._rngs],
            },
        )  # fmt: skip

    with _progress(progress, total, "online") as bar:
        task = bar.add_task("online", total=total, completed=step, info="") if bar else None
        while step < total:
            eps = epsilon_at(step, eps_start, dq.eps_end, dq.eps_decay_steps)
            pending = None
            if step + 1 > on.learning_starts and (step + 1) % dq.train_freq == 0:
                # The next update's batch is drawn now, so that one forward pass of the online
                # net (BatchNorm on running statistics: rows independent) gives both its
                # next-state values and this step's greedy actions.
                batch = buffer.sample(rng, batch_size)
                with torch.no_grad():
                    q = fast(torch.cat([batch[3], torch.from_numpy(obs)]), False)
                pending = (batch, q[:batch_size])
                actions = q[batch_size:].argmax(1).numpy()
            else:
                actions = policy(obs)
            explore = rng.random(on.num_envs) < eps
            actions = np.where(explore, rng.integers(0, N_ACTIONS, on.num_envs), actions)
            next_obs, rewards, terminated, truncated, info = env.step(actions)
            stored_next = np.where(truncated[:, None], info.get("final_obs", next_obs), next_obs)
            buffer.add(obs, actions, rewards, stored_next, terminated)
            running += rewards
            for e in np.flatnonzero(truncated | terminated):
                episode_returns.append(float(running[e]))
                running[e] = 0.0
            obs = next_obs
            for _ in range(on.num_envs):
                if step >= total:
                    break
                step += 1
                if step > on.learning_starts and step % dq.train_freq == 0:
                    batch, online_next = (
                        pending if pending is not None else (buffer.sample(rng, batch_size), None)
                    )
                    pending = None
                    loss = _dqn_update(
                        fast, fast_target, lean, batch, dq.gamma, cql_alpha, train_bn, online_next
                    )
                    losses.append(loss)
                    _check_finite(loss, step, run)
                if step % dq.target_update == 0:
                    target.load_state_dict(net.state_dict())
                if step % dq.eval_every == 0 or step == total:
                    ev = _evaluate(net, cfg, "online", step, on_eval, dev)
                    run.log(
                        step,
                        loss=float(np.mean(losses)) if losses else math.nan,
                        epsilon=eps,
                        train_return=float(np.mean(episode_returns[-20:])) if episode_returns else math.nan,
                        eval_reward=ev["mean_reward"],
                        eval_score=ev["normalized_score"],
                    )
                    losses = []
                    _advance(bar, task, 0, info=f"eps {eps:.2f}  score {ev['normalized_score']:.3f}")
                if step % on.checkpoint_every == 0 or step == total:
                    save_state()
            _advance(bar, task, on.num_envs)
    return _finish(run, net, cfg, step, dev, steps=step)
