"""The two training drivers, written once for every algorithm: offline (datasets) and online (worlds).

A driver owns the loop: minibatch draws from its seeded generator, stepping a
:class:`~flock.envs.FlockVectorEnv` and replay (online), evaluation cadence, the
curve, progress, NaN guards, atomic checkpoints at a round boundary and exact
resume. The algorithm (:class:`~flock.learn.algorithm.Algorithm`) only does maths.

Resume is exact: a checkpoint holds the algorithm's modules and state, both RNG
states, the curve rows, the losses and episode returns since the last row, and
(online) the replay buffer and every world, so ``resume=True`` after a crash
writes the same ``model.pt`` weights, ``metrics.json`` and ``curve.csv`` as a run
that never stopped.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch

from flock.errors import FlockError
from flock.evaluate import evaluate, training_levels
from flock.learn.algorithm import Algorithm
from flock.learn.checkpoint import READABLE_VERSIONS, load_checkpoint, save_checkpoint
from flock.learn.replay import ReplayBuffer, transition_fields
from flock.learn.run import LossMeter, OnEval, RunDir, advance, check_finite, progress, summary

#: Episode returns averaged into the curve's ``train_return``.
RETURN_WINDOW = 20


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    return {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}


def set_rng_state(rng: np.random.Generator, state: dict[str, Any]) -> None:
    rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch"])


def resume_state(run: RunDir, algo: Algorithm) -> dict[str, Any] | None:
    """The run folder's checkpoint, checked against this run, or None when there is none."""
    if not run.checkpoint.exists():
        return None
    ckpt = load_checkpoint(run.checkpoint)
    if ckpt["version"] != READABLE_VERSIONS[-1] or "resume" not in ckpt:
        raise FlockError(
            f"{run.checkpoint}: a version {ckpt['version']} checkpoint cannot be resumed by this flock "
            f"(version {READABLE_VERSIONS[-1]}); start the run again without --resume"
        )
    if ckpt["stage"] != run.stage:
        raise FlockError(f"{run.checkpoint}: a {ckpt['stage']} checkpoint, cannot resume stage {run.stage}")
    if ckpt["algo"] != algo.name:
        raise FlockError(
            f"{run.checkpoint}: written by --algo {ckpt['algo']}, cannot resume --algo {algo.name}"
        )
    if ckpt["config"] != run.cfg.to_dict():
        raise FlockError(
            f"{run.checkpoint}: was written with another config; resume needs the same parameters"
        )
    return ckpt


def restore(ckpt: dict[str, Any], algo: Algorithm, rng: np.random.Generator, run: RunDir) -> dict[str, Any]:
    """Load a checkpoint's modules, algorithm state, RNG states and curve; returns the driver's state."""
    algo.net.load_state_dict(ckpt["model"])
    for name, module in algo.modules().items():
        module.load_state_dict(ckpt["modules"][name])
    algo.load_state(ckpt["algo_state"])
    resume = ckpt["resume"]
    set_rng_state(rng, resume["rng"])
    run.rows = resume["rows"]
    return resume


def save_state(run: RunDir, algo: Algorithm, step: int, rng: np.random.Generator, **driver: Any) -> None:
    """The resumable checkpoint, at a round boundary."""
    save_checkpoint(
        run.checkpoint, net=algo.net, config=run.cfg, stage=run.stage, step=step, algo=algo.name,
        modules=algo.modules(), algo_state=algo.state(),
        resume={"rng": rng_state(rng), "rows": run.rows, **driver},
    )  # fmt: skip


def _evaluate(algo: Algorithm, run: RunDir, step: int, on_eval: OnEval | None) -> dict[str, float]:
    metrics, roll = evaluate(algo.policy(run.stage), run.cfg, episodes=run.cfg.dqn.eval_episodes)
    if on_eval is not None:
        on_eval(run.stage, step, roll)
    return metrics


def _log_eval(run: RunDir, step: int, values: dict[str, float], ev: dict[str, float]) -> dict[str, float]:
    row = {**values, "eval_reward": ev["mean_reward"], "eval_score": ev["normalized_score"]}
    run.log(step, row)
    return row


def finish(run: RunDir, algo: Algorithm, step: int, **extra: Any) -> dict[str, Any]:
    """Save the policy, evaluate it, and write config, curve and metrics; returns the metrics.

    ``extra`` (and the algorithm's own) goes into the policy checkpoint and the metrics alike.
    """
    step, own = algo.finish(step)
    extra = {**own, **extra}
    save_checkpoint(
        run.model, net=algo.net, config=run.cfg, stage=run.stage, step=step, algo=algo.name, **extra
    )
    final = _evaluate(algo, run, step, None)
    metrics = {**summary(run.rows, final), **extra, "algo": algo.name}
    metrics.update({k: final[k] for k in ("mean_reward", "normalized_score")})
    run.write_config()
    run.write_curve(training_levels(run.cfg))
    run.write_metrics(metrics)
    return metrics


def _info(values: dict[str, float]) -> str:
    return "  ".join(f"{k} {v:.3f}" for k, v in values.items() if k not in ("eval_reward",))


def run_offline(
    algo: Algorithm,
    run: RunDir,
    rng: np.random.Generator,
    *,
    device: torch.device,
    resume: bool = False,
    show_progress: bool = False,
    on_eval: OnEval | None = None,
) -> dict[str, Any]:
    """Train on a fixed set of rows: ``algo.schedule`` of steps or epochs, a checkpoint at every round."""
    arrays = algo.offline_arrays()
    n = len(arrays[0])
    ckpt = resume_state(run, algo) if resume else None
    start = 0
    meter = LossMeter()
    if ckpt is not None:
        meter = LossMeter(restore(ckpt, algo, rng, run)["losses"])
        start = int(ckpt["step"])
    algo.ready()
    total, b = algo.total, algo.batch_size

    def update(step: int, idx: torch.Tensor) -> None:
        losses = algo.update(tuple(a[idx] for a in arrays))
        meter.add(losses)
        check_finite(losses, step, run)

    def end_round(step: int) -> bool:
        values = {**meter.means(algo.loss_names), **algo.round_values(), **algo.log_values()}
        row = _log_eval(run, step, values, _evaluate(algo, run, step, on_eval))
        stop = algo.end_round(step, row)
        save_state(run, algo, step, rng, losses=meter.values)
        advance(bar, task, 1 if algo.schedule == "epochs" else 0, info=_info(row))
        return stop

    last = start
    with progress(show_progress, total, run.stage) as bar:
        task = bar.add_task(run.stage, total=total, completed=start, info="") if bar else None
        if algo.schedule == "epochs":
            for epoch in range(start + 1, total + 1):
                order = torch.as_tensor(rng.permutation(n), device=device)
                for first in range(0, n - b + 1, b):
                    update(epoch, order[first : first + b])
                last = epoch
                if end_round(epoch):
                    break
        else:
            for step in range(start + 1, total + 1):
                update(step, torch.as_tensor(rng.integers(0, n, b), device=device))
                algo.on_step(step)
                last = step
                if step % algo.eval_every == 0 or step == total:
                    end_round(step)
                advance(bar, task)
    return finish(run, algo, last)


def run_online(
    algo: Algorithm,
    run: RunDir,
    rng: np.random.Generator,
    *,
    dataset: Any = None,
    resume: bool = False,
    show_progress: bool = False,
    on_eval: OnEval | None = None,
) -> dict[str, Any]:
    """Train in ``online.num_envs`` worlds stepped together, one update per environment step.

    Truncation bootstraps: the final observation is stored and ``terminated`` stays
    False. ``dataset`` (Transitions) optionally seeds the replay buffer. Checkpoints
    are written at the end of a vector step, where the worlds and the buffer match
    the step count, so a resumed run continues exactly with any ``num_envs``.
    """
    from flock.envs import AutoresetMode, FlockVectorEnv  # gymnasium's, or flock's shim on gymnasium 1.0

    dq, on = run.cfg.dqn, run.cfg.online
    buffer = ReplayBuffer(dq.buffer_size, transition_fields(algo.action))
    if dataset is not None and len(dataset.obs):
        keep = slice(-dq.buffer_size, None)
        buffer.add(
            dataset.obs[keep], dataset.actions[keep], dataset.rewards[keep],
            dataset.next_obs[keep], dataset.terminated[keep],
        )  # fmt: skip
    env = FlockVectorEnv(
        on.num_envs,
        run.cfg.env,
        autoreset_mode=AutoresetMode.SAME_STEP,
        continuous=algo.action == "continuous",
    )
    obs, _ = env.reset(seed=on.seed)
    algo.reset(np.ones(on.num_envs, dtype=bool))
    ckpt = resume_state(run, algo) if resume else None
    step = 0
    meter = LossMeter()
    returns: deque[float] = deque(maxlen=RETURN_WINDOW)
    running = np.zeros(on.num_envs)
    if ckpt is not None:
        state = restore(ckpt, algo, rng, run)
        step = int(ckpt["step"])
        buffer.load(state["buffer"])
        saved = state["env"]
        env.set_state({k: v if k == "rngs" else v.numpy() for k, v in saved.items()})
        obs = saved["obs"].numpy()
        meter = LossMeter(state["losses"])
        returns.extend(state["returns"])
        running = state["running"].numpy().copy()
    algo.ready()
    total, b = algo.total, algo.batch_size

    def checkpoint() -> None:
        save_state(
            run, algo, step, rng, buffer=buffer.state(), losses=meter.values, returns=list(returns),
            running=torch.from_numpy(running.copy()),
            env={
                **{k: v if k == "rngs" else torch.from_numpy(v) for k, v in env.get_state().items()},
                "obs": torch.from_numpy(obs.copy()),
            },
        )  # fmt: skip

    with progress(show_progress, total, run.stage) as bar:
        task = bar.add_task(run.stage, total=total, completed=step, info="") if bar else None
        while step < total:
            chunk = range(step + 1, min(step + on.num_envs, total) + 1)
            updates = [s for s in chunk if s > on.learning_starts and s % dq.train_freq == 0]
            batches = buffer.sample(rng, b, len(updates)) if updates else None
            actions = algo.act(obs, step, rng, batches)
            next_obs, rewards, terminated, truncated, info = env.step(actions)
            stored_next = np.where(truncated[:, None], info.get("final_obs", next_obs), next_obs)
            buffer.add(obs, actions, rewards, stored_next, terminated)
            running += rewards
            ended = truncated | terminated
            for e in np.flatnonzero(ended):
                returns.append(float(running[e]))
                running[e] = 0.0
            algo.reset(ended)
            obs = next_obs
            done = 0
            for step in chunk:
                if done < len(updates) and step == updates[done]:
                    rows = slice(done * b, (done + 1) * b)
                    losses = algo.update(tuple(t[rows] for t in batches))  # type: ignore[union-attr]
                    done += 1
                    meter.add(losses)
                    check_finite(losses, step, run)
                algo.on_step(step)
                if step % dq.eval_every == 0 or step == total:
                    values = {
                        **meter.means(algo.loss_names),
                        **algo.log_values(),
                        "train_return": float(np.mean(returns)) if returns else float("nan"),
                    }
                    row = _log_eval(run, step, values, _evaluate(algo, run, step, on_eval))
                    advance(bar, task, 0, info=_info(row))
            if any(s % on.checkpoint_every == 0 for s in chunk) or step == total:
                checkpoint()
            advance(bar, task, len(chunk))
    return finish(run, algo, step, steps=step)


def seeded_run(
    stage: str, cfg: Any, out: str | Path, seed: int, logger: Any = None
) -> tuple[RunDir, np.random.Generator]:
    """A stage's run folder (nothing written yet) and its generator, with torch seeded the same."""
    torch.manual_seed(seed)
    return RunDir(out, stage, cfg, logger), np.random.default_rng(seed)
