"""Training loops: behaviour cloning, offline Double DQN, online Double DQN.

One readable loop per algorithm; the torch maths (network, losses) lives in
:mod:`flock.learn.nets`. Every stage writes into its output folder:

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

from flock.config import Config
from flock.envs.boids import observation_space
from flock.errors import FlockError
from flock.evaluate import evaluate, training_levels
from flock.files import save_figure, write_atomic
from flock.learn.nets import (
    QNetwork,
    QPolicy,
    all_actions_loss,
    all_actions_target,
    bc_loss,
    build_network,
    cql_penalty,
    double_dqn_target,
    init_from,
    load_checkpoint,
    save_checkpoint,
    td_loss,
)
from flock.records import Rollout
from flock.world.sim import N_ACTIONS, OBS_DIM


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

    ``train`` and ``val`` are :class:`flock.data.dataset.Transitions` (split by episode).
    ``targets`` (len(train), 9), when given, are soft action probabilities to fit
    instead of the one-hot a* (see :func:`flock.world.expert.soft_targets`).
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
    """Adam over one flat copy of a network's parameters: one fused kernel per update.

    At a few hundred microseconds per update, the per-tensor work of ``Optimizer.step``
    (hooks, grouping, one step counter and kernel launch per tensor) is a fifth of the
    time. Here the parameters and their gradients become views of two flat buffers
    (autograd accumulates into the gradient views in place), so torch's fused Adam
    kernel runs once, on one tensor, called through ``torch.optim.adam.adam``. ``opt`` is
    an ordinary ``torch.optim.Adam`` over the flat parameter, for checkpoints and
    hyperparameters. Build it after the module is on its device and before any
    TorchScript view of it.
    """

    def __init__(self, module: torch.nn.Module, lr: float) -> None:
        params = [p for p in module.parameters() if p.requires_grad]
        flat = torch.cat([p.detach().reshape(-1) for p in params])
        self.flat = torch.nn.Parameter(flat)
        self.flat.grad = torch.zeros_like(flat)
        offset = 0
        for p in params:
            n = p.numel()
            p.data = self.flat.data[offset : offset + n].view_as(p)
            p.grad = self.flat.grad[offset : offset + n].view_as(p)
            offset += n
        fused = flat.device.type in ("cpu", "cuda")
        self.opt = torch.optim.Adam([self.flat], lr=lr, fused=fused)
        self._state: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    def zero_grad(self) -> None:
        self.flat.grad.zero_()

    def step(self) -> None:
        group = self.opt.param_groups[0]
        if not group.get("fused"):
            self.opt.step()
            return
        if self._state is None:  # the first step creates the state (also after a restore)
            self.opt.step()
            st = self.opt.state[self.flat]
            self._state = (st["exp_avg"], st["exp_avg_sq"], st["step"])
            return
        from torch.optim.adam import adam

        exp_avg, exp_avg_sq, steps = self._state
        beta1, beta2 = group["betas"]
        adam(
            [self.flat], [self.flat.grad], [exp_avg], [exp_avg_sq], [], [steps],
            fused=True, amsgrad=False, beta1=beta1, beta2=beta2, lr=group["lr"],
            weight_decay=group["weight_decay"], eps=group["eps"], maximize=False,
            capturable=False, differentiable=False, grad_scale=None, found_inf=None, has_complex=False,
        )  # fmt: skip


def _apply(opt: LeanAdam, loss: torch.Tensor) -> float:
    """One optimizer step on ``loss``; returns its value."""
    opt.zero_grad()
    loss.backward()
    opt.step()
    return loss.item()


def _dqn_update(
    online: torch.nn.Module,
    target: torch.nn.Module,
    opt: LeanAdam,
    batch: tuple[torch.Tensor, ...],
    gamma: float,
    cql_alpha: float = 0.0,
    train_bn: bool = True,
    online_next: torch.Tensor | None = None,
    target_next: torch.Tensor | None = None,
) -> float:
    """One Double DQN gradient step (plus the CQL penalty when alpha > 0); returns the loss.

    ``train_bn=False`` keeps BatchNorm on its running statistics (fine-tuning);
    ``online_next`` and ``target_next`` are the online and target nets' values of the
    next states, when the caller has already computed them.
    """
    obs, actions, rewards, next_obs, terminated = batch
    with torch.no_grad():
        if online_next is None:
            online_next = online(next_obs, False)
        if target_next is None:
            target_next = target(next_obs, False)
        y = double_dqn_target(online_next, target_next, rewards, terminated, gamma)
    q_all = online(obs, train_bn)
    loss = td_loss(q_all, actions, y)
    if cql_alpha > 0:
        loss = loss + cql_alpha * cql_penalty(q_all, actions)
    return _apply(opt, loss)


def _all_actions_update(
    online: torch.nn.Module,
    target: torch.nn.Module,
    opt: LeanAdam,
    batch: tuple[torch.Tensor, ...],
    gamma: float,
    cql_alpha: float = 0.0,
) -> float:
    """One Double DQN step that backs up all nine actions of each state; returns the loss.

    ``batch`` is (obs (B, 11), actions (B,), rewards (B, 9), next_obs (B, 9, 11)): every
    action's reward and next observation, as :func:`flock.world.expert.action_outcomes`
    recomputes them from stored worlds.
    """
    obs, actions, rewards, next_obs = batch
    flat = next_obs.reshape(-1, next_obs.shape[-1])
    shape = (*rewards.shape, -1)
    with torch.no_grad():
        y = all_actions_target(
            online(flat, False).reshape(shape), target(flat, False).reshape(shape), rewards, gamma
        )
    q_all = online(obs, True)
    loss = all_actions_loss(q_all, y)
    if cql_alpha > 0:
        loss = loss + cql_alpha * cql_penalty(q_all, actions)
    return _apply(opt, loss)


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
    outcomes: tuple[np.ndarray, np.ndarray] | None = None,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = False,
    logger: Logger | None = None,
    on_eval: OnEval | None = None,
) -> dict[str, Any]:
    """Double DQN on the dataset, with an optional discrete CQL penalty.

    With ``offline.all_actions`` each minibatch state backs up all nine actions:
    ``outcomes`` holds their rewards (M, 9) and next observations (M, 9, 11), recomputed
    from the stored worlds (:func:`flock.data.outcomes.outcomes_for_rows`). Otherwise
    only the dataset's own transitions are used.
    """
    off = cfg.offline
    if len(data.obs) == 0:
        raise FlockError("offline: the dataset has no transitions")
    if off.all_actions and (outcomes is None or len(outcomes[0]) != len(data.obs)):
        raise FlockError("offline.all_actions: needs every stored state's nine outcomes (pass outcomes)")
    run, dev, rng = _start("offline", cfg, out, off.seed, logger, device)
    net = _new_q(cfg, init, data.obs.mean(0), data.obs.std(0))
    net.to(dev).train()
    target = copy.deepcopy(net)
    lean = LeanAdam(net, off.lr)
    opt = lean.opt
    state = _resume_state(run, "offline") if resume else None
    start = _restore(state, net, target, opt, rng, run)
    obs = torch.as_tensor(data.obs, dtype=torch.float32, device=dev)
    actions = torch.as_tensor(data.actions, dtype=torch.int64, device=dev)
    if off.all_actions:
        rewards, next_obs = outcomes  # type: ignore[misc]
        arrays = (
            obs, actions,
            torch.as_tensor(rewards, dtype=torch.float32, device=dev),
            torch.as_tensor(next_obs, dtype=torch.float32, device=dev),
        )  # fmt: skip
        update = _all_actions_update
    else:
        arrays = (
            obs, actions,
            torch.as_tensor(data.rewards, dtype=torch.float32, device=dev),
            torch.as_tensor(data.next_obs, dtype=torch.float32, device=dev),
            torch.as_tensor(data.terminated, dtype=torch.bool, device=dev),
        )  # fmt: skip
        update = _dqn_update
    fast, fast_target = net.compiled(), target.compiled()
    n = len(data.obs)
    losses: list[float] = []
    with _progress(progress, off.steps, "offline") as bar:
        task = bar.add_task("offline", total=off.steps, completed=start, info="") if bar else None
        for step in range(start + 1, off.steps + 1):
            idx = torch.as_tensor(rng.integers(0, n, off.batch_size), device=dev)
            loss = update(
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


#: The fields of a one-action transition (``_dqn_update``'s batch), with per-row shapes.
TRANSITION_FIELDS: dict[str, tuple[tuple[int, ...], Any]] = {
    "obs": ((OBS_DIM,), np.float32),
    "actions": ((), np.int64),
    "rewards": ((), np.float32),
    "next_obs": ((OBS_DIM,), np.float32),
    "terminated": ((), np.bool_),
}


class ReplayBuffer:
    """A ring buffer of transitions in preallocated numpy arrays, one per field.

    ``fields`` maps each field to its per-row shape and dtype; :meth:`sample` returns
    them as tensors in that order.
    """

    def __init__(self, capacity: int, fields: dict[str, tuple[tuple[int, ...], Any]] | None = None) -> None:
        self.capacity = capacity
        self.fields = dict(fields or TRANSITION_FIELDS)
        self.arrays = {k: np.zeros((capacity, *shape), dt) for k, (shape, dt) in self.fields.items()}
        self.size = 0
        self.pos = 0

    def add(self, *columns: np.ndarray) -> None:
        """Append a batch of transitions, one array per field in order (overwriting the oldest when full)."""
        if len(columns) != len(self.arrays):
            raise ValueError(f"ReplayBuffer.add: expected {len(self.arrays)} fields, got {len(columns)}")
        k = len(columns[0])
        idx = (self.pos + np.arange(k)) % self.capacity
        for array, column in zip(self.arrays.values(), columns):
            array[idx] = column
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int, count: int = 1) -> tuple[torch.Tensor, ...]:
        """``count`` minibatches of ``batch`` uniform draws, stacked: rows ``[k*batch, (k+1)*batch)``."""
        idx = rng.integers(0, self.size, batch * count)
        return tuple(torch.from_numpy(a[idx]) for a in self.arrays.values())

    def state(self) -> dict[str, Any]:
        n = self.size
        return {**{k: torch.from_numpy(a[:n].copy()) for k, a in self.arrays.items()}, "pos": self.pos}

    def load(self, state: dict[str, Any]) -> None:
        if set(state) - {"pos"} != set(self.arrays):
            raise FlockError("checkpoint: its replay buffer holds other fields than this run's")
        n = len(state["obs"])
        for k, a in self.arrays.items():
            a[:n] = state[k].numpy()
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

    One gradient update per environment step, with ``online.num_envs`` worlds stepped
    together; truncation bootstraps (the final observation is stored, ``terminated``
    stays False). ``dataset`` (Transitions) optionally seeds the replay buffer.
    Fine-tuning from a checkpoint uses the ``online.finetune_*`` settings: a
    pre-trained Q collapses under the from-scratch ones.
    """
    from gymnasium.vector import AutoresetMode

    from flock.envs.boids import FlockVectorEnv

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
    lean = LeanAdam(net, lr)
    opt = lean.opt
    buffer = ReplayBuffer(dq.buffer_size)
    if dataset is not None and len(dataset.obs):
        keep = slice(-dq.buffer_size, None)
        buffer.add(
            dataset.obs[keep], dataset.actions[keep], dataset.rewards[keep],
            dataset.next_obs[keep], dataset.terminated[keep],
        )  # fmt: skip
    eps_start = on.finetune_eps_start if finetune else dq.eps_start
    env = FlockVectorEnv(on.num_envs, cfg.env, autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = env.reset(seed=on.seed)
    state = _resume_state(run, "online") if resume else None
    step = _restore(state, net, target, opt, rng, run)
    if state is not None:
        buffer.load(state["buffer"])
        saved = state["env"]
        env.set_state({k: v if k == "rngs" else v.numpy() for k, v in saved.items()})
        obs = saved["obs"].numpy()
    fast, fast_target = net.compiled(), target.compiled()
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
                **{k: v if k == "rngs" else torch.from_numpy(v) for k, v in env.get_state().items()},
                "obs": torch.from_numpy(obs.copy()),
            },
        )  # fmt: skip

    with _progress(progress, total, "online") as bar:
        task = bar.add_task("online", total=total, completed=step, info="") if bar else None
        while step < total:
            eps = epsilon_at(step, eps_start, dq.eps_end, dq.eps_decay_steps)
            chunk = range(step + 1, min(step + on.num_envs, total) + 1)
            updates = [s for s in chunk if s > on.learning_starts and s % dq.train_freq == 0]
            if updates:
                # This vector step's minibatches are drawn up front: one forward pass of the
                # online net (BatchNorm on running statistics: rows independent) gives the
                # first update's next-state values and the greedy actions, and one pass of
                # the target net (fixed until its next sync) serves every update.
                batches = buffer.sample(rng, batch_size, len(updates))
                with torch.no_grad():
                    q = fast(torch.cat([batches[3][:batch_size], torch.from_numpy(obs)]), False)
                    target_next: torch.Tensor | None = fast_target(batches[3], False)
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
            done = 0
            for step in chunk:
                if done < len(updates) and step == updates[done]:
                    rows = slice(done * batch_size, (done + 1) * batch_size)
                    loss = _dqn_update(
                        fast, fast_target, lean, tuple(t[rows] for t in batches), dq.gamma,
                        cql_alpha, train_bn,
                        online_next=q[:batch_size] if done == 0 else None,
                        target_next=None if target_next is None else target_next[rows],
                    )  # fmt: skip
                    done += 1
                    losses.append(loss)
                    _check_finite(loss, step, run)
                if step % dq.target_update == 0:
                    target.load_state_dict(net.state_dict())
                    target_next = None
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
            # At the end of the vector step, where the worlds and the buffer match the step count.
            if any(s % on.checkpoint_every == 0 for s in chunk) or step == total:
                save_state()
            _advance(bar, task, len(chunk))
    return _finish(run, net, cfg, step, dev, steps=step)
