"""The two training drivers, written once for every algorithm: offline (datasets) and online (worlds).

A driver owns the loop: minibatch draws from its seeded generator, stepping a
:class:`~flock.envs.FlockVectorEnv` and replay (online), evaluation cadence, the
curve, progress, NaN guards, atomic checkpoints at a round boundary and exact
resume. The algorithm (:class:`~flock.learn.algorithm.Algorithm`) only does maths.

Both drivers train every seed of the algorithm's ensemble at once (one member per
seed, :class:`~flock.learn.run.SeedRuns`): member k draws its minibatches and
exploration from its own generator and steps its own block of worlds, so it
follows the run that seed alone would (seed-batched training).

Resume is exact: a checkpoint holds the algorithm's modules and state, the RNG
states, the curve rows, the losses and episode returns since the last row, and
(online) the replay buffer and every world, so ``resume=True`` after a crash
writes the same ``model.pt`` weights, ``metrics.json`` and ``curve.csv`` as a run
that never stopped.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from flock.config import FROM_INIT_METHODS, Config
from flock.errors import FlockError
from flock.evaluate import evaluate, evaluation_seeds, reference_returns
from flock.learn.algorithm import Algorithm
from flock.learn.checkpoint import CHECKPOINT_VERSION, load_checkpoint, save_checkpoint
from flock.learn.compile import compile_seconds, compile_steps
from flock.learn.replay import EpisodeReplay, ReplayBuffer, transition_fields
from flock.learn.run import LossMeter, OnEval, RunDir, SeedRuns, advance, check_finite, progress, summary

#: Episode returns averaged into the curve's ``train_return``.
RETURN_WINDOW = 20


def world_seeds(seed: int, num_envs: int) -> list[int]:
    """The training worlds of a seed: ``seed * num_envs + e``, so no two seeds share a world."""
    return [seed * num_envs + e for e in range(num_envs)]


def resume_state(batch: SeedRuns, algo: Algorithm) -> dict[str, Any] | None:
    """The batch's checkpoint, checked against this run, or None when there is none."""
    path = batch.checkpoint
    if not path.exists():
        return None
    ckpt = load_checkpoint(path)
    if ckpt["version"] != CHECKPOINT_VERSION or "resume" not in ckpt:
        raise FlockError(
            f"{path}: a version {ckpt['version']} checkpoint cannot be resumed by this flock "
            f"(version {CHECKPOINT_VERSION}); start the run again without --resume"
        )
    if ckpt["stage"] != batch.stage:
        raise FlockError(f"{path}: a {ckpt['stage']} checkpoint, cannot resume stage {batch.stage}")
    if ckpt["algo"] != algo.name:
        raise FlockError(f"{path}: written by --algo {ckpt['algo']}, cannot resume --algo {algo.name}")
    if ckpt["resume"]["seeds"] != algo.seeds:
        raise FlockError(f"{path}: holds seeds {ckpt['resume']['seeds']}, cannot resume seeds {algo.seeds}")
    if ckpt["resume"]["configs"] != [r.cfg.to_dict() for r in batch.runs]:
        raise FlockError(f"{path}: was written with another config; resume needs the same parameters")
    return ckpt


def restore(
    ckpt: dict[str, Any], algo: Algorithm, rngs: list[np.random.Generator], batch: SeedRuns
) -> dict[str, Any]:
    """Load a checkpoint's modules, algorithm state, RNG states and curves; returns the driver's state."""
    for name, module in algo.modules().items():
        module.load_state_dict(ckpt["modules"][name])
    algo.load_state(ckpt["algo_state"])
    resume = ckpt["resume"]
    for rng, state in zip(rngs, resume["rngs"]):
        rng.bit_generator.state = state
    torch.set_rng_state(resume["torch_rng"])
    for run, rows in zip(batch.runs, resume["rows"]):
        run.rows = rows
    return resume


def save_state(
    batch: SeedRuns, algo: Algorithm, step: int, rngs: list[np.random.Generator], **driver: Any
) -> None:
    """The resumable checkpoint of every seed, at a round boundary."""
    save_checkpoint(
        batch.checkpoint, net=algo.member(0), config=batch.cfg, stage=batch.stage, step=step,
        algo=algo.name, action=algo.action, recurrent=algo.recurrent, modules=algo.modules(),
        algo_state=algo.state(),
        resume={
            "seeds": list(algo.seeds), "configs": [r.cfg.to_dict() for r in batch.runs],
            "rngs": [g.bit_generator.state for g in rngs], "torch_rng": torch.get_rng_state(),
            "rows": [r.rows for r in batch.runs], **driver,
        },
    )  # fmt: skip


def eval_episodes(algo: Algorithm, run: RunDir) -> int:
    """Episodes of an evaluation during training: the algorithm's own ``eval_episodes``, else the driver's."""
    return getattr(algo.own, "eval_episodes", 0) or run.cfg.run(run.stage).eval_episodes


def _evaluate(algo: Algorithm, run: RunDir, k: int, step: int, on_eval: OnEval | None) -> dict[str, float]:
    metrics, roll = evaluate(algo.policy(run.stage, k), run.cfg, episodes=eval_episodes(algo, run))
    if on_eval is not None:
        on_eval(run.stage if algo.seeds == [run.seed] else f"{run.stage} seed {run.seed}", step, roll)
    return metrics


def _log_evals(
    batch: SeedRuns, algo: Algorithm, step: int, values: list[dict[str, float]], on_eval: OnEval | None
) -> list[dict[str, float]]:
    """Evaluate every member and append its curve row; returns the rows."""
    rows = []
    for k, (run, own) in enumerate(zip(batch.runs, values)):
        ev = _evaluate(algo, run, k, step, on_eval)
        row = {**own, "eval_reward": ev["mean_reward"], "eval_score": ev["normalized_score"]}
        run.log(step, row)
        rows.append(row)
    return rows


def _add_losses(meter: LossMeter, losses: dict[str, torch.Tensor], step: int, batch: SeedRuns) -> None:
    values = {
        k: np.atleast_1d(v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v))
        for k, v in losses.items()
    }
    meter.add(values)
    check_finite(values, step, batch.runs, batch.checkpoint)


def finish(batch: SeedRuns, algo: Algorithm, step: int, **extra: Any) -> list[dict[str, Any]]:
    """Save each member's policy, evaluate it, and write its config, curve and metrics; returns the metrics.

    ``extra`` (and the algorithm's own) goes into each policy checkpoint and metrics alike.
    """
    out = []
    final_step, own = algo.finish(step)
    for k, run in enumerate(batch.runs):
        run.timing.update(compiled=algo.compiled, compile_seconds=round(compile_seconds(algo), 3))
        more = {**own, **extra}
        save_checkpoint(
            run.model, net=algo.member(k), config=run.cfg, stage=run.stage, step=final_step,
            algo=algo.name, action=algo.action, recurrent=algo.recurrent, **more,
        )  # fmt: skip
        final = _evaluate(algo, run, k, final_step, None)
        metrics = {**summary(run.rows, final), **more, "algo": algo.name}
        metrics.update({key: final[key] for key in ("mean_reward", "normalized_score")})
        run.write_config()
        run.write_curve(reference_returns(run.cfg, evaluation_seeds(run.cfg, eval_episodes(algo, run))))
        run.write_metrics(metrics)
        out.append(metrics)
    return out


def _info(rows: list[dict[str, float]]) -> str:
    if len(rows) == 1:
        return "  ".join(f"{k} {v:.3f}" for k, v in rows[0].items() if k not in ("eval_reward",))
    scores = [r["eval_score"] for r in rows]
    return f"eval_score {min(scores):.3f} to {max(scores):.3f} over {len(rows)} seeds"


def _rngs(algo: Algorithm) -> list[np.random.Generator]:
    return [np.random.default_rng(seed) for seed in algo.seeds]


def run_offline(
    algo: Algorithm,
    batch: SeedRuns,
    *,
    device: torch.device,
    resume: bool = False,
    show_progress: bool = False,
    on_eval: OnEval | None = None,
) -> list[dict[str, Any]]:
    """Train on a fixed set of rows: ``algo.schedule`` of steps or epochs, a checkpoint at every round.

    With the ``steps`` schedule, member k's minibatches are drawn from seed k's
    generator; the ``epochs`` schedule (an unbatched algorithm) trains one seed.
    """
    arrays = algo.offline_arrays()
    n = len(arrays[0])
    rngs = _rngs(algo)
    members = len(algo.seeds)
    if algo.schedule == "epochs" and members != 1:
        raise FlockError(f"{algo.name}: trains one seed at a time, got {members}")
    ckpt = resume_state(batch, algo) if resume else None
    start = 0
    meter = LossMeter()
    if ckpt is not None:
        meter = LossMeter(restore(ckpt, algo, rngs, batch)["losses"])
        start = int(ckpt["step"])
    total, b = algo.total, algo.batch_size
    updates = total * (n // b) if algo.schedule == "epochs" else total
    compile_steps(algo, batch.cfg.run(batch.stage), updates, device)
    algo.ready()

    def update(step: int, idx: torch.Tensor) -> None:
        _add_losses(meter, algo.update(tuple(a[idx] for a in arrays)), step, batch)

    def end_round(step: int) -> bool:
        shared = {**algo.round_values(), **algo.log_values()}
        values = [{**own, **shared} for own in meter.means(algo.loss_names, members)]
        rows = _log_evals(batch, algo, step, values, on_eval)
        stop = algo.end_round(step, rows[0])
        save_state(batch, algo, step, rngs, losses=meter.values)
        advance(bar, task, 1 if algo.schedule == "epochs" else 0, info=_info(rows))
        return stop

    last = start
    with progress(show_progress, total, batch.stage) as bar:
        task = bar.add_task(batch.stage, total=total, completed=start, info="") if bar else None
        if algo.schedule == "epochs":
            for epoch in range(start + 1, total + 1):
                order = torch.as_tensor(rngs[0].permutation(n), device=device)
                for first in range(0, n - b + 1, b):
                    update(epoch, order[first : first + b])
                last = epoch
                if end_round(epoch):
                    break
        else:
            for step in range(start + 1, total + 1):
                idx = np.stack([g.integers(0, n, b) for g in rngs])
                update(step, torch.as_tensor(idx, device=device))
                algo.on_step(step)
                last = step
                if step % algo.eval_every == 0 or step == total:
                    end_round(step)
                advance(bar, task)
    return finish(batch, algo, last)


Replay = ReplayBuffer | EpisodeReplay


def _draw(
    buffer: Replay, offline: Replay | None, fraction: float,
    rngs: list[np.random.Generator], b: int, count: int,
) -> tuple[torch.Tensor, ...]:  # fmt: skip
    """``count`` minibatches of ``b`` rows per member: from the replay, or ``fraction`` of each from ``offline``."""
    if offline is None:
        return buffer.sample(rngs, b, count)
    n_off = min(b - 1, max(1, round(b * fraction)))
    n_on = b - n_off
    on, off = buffer.sample(rngs, n_on, count), offline.sample(rngs, n_off, count)
    s = len(rngs)
    return tuple(
        torch.cat([x.reshape(s, count, n_on, *x.shape[2:]), y.reshape(s, count, n_off, *y.shape[2:])], 2)
        .reshape(s, count * b, *x.shape[2:])
        for x, y in zip(on, off)
    )


@dataclass
class _Online:
    """What the online loop carries between vector steps (and a checkpoint holds) beside the algorithm."""

    obs: np.ndarray
    step: int = 0
    meter: LossMeter = field(default_factory=LossMeter)
    returns: list[deque[float]] = field(default_factory=list)
    running: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _replays(
    algo: Algorithm, batch: SeedRuns, fields: dict[str, Any], dataset: Any, per: int
) -> tuple[Replay, Replay | None, float]:
    """The online replay, and the dataset as a replay of its own (RLPD) with its share of every minibatch.

    ``per``: the env rows of one member (its worlds times their learners).

    Without ``offline_fraction`` the dataset's last ``online.buffer_size`` rows seed the replay instead.
    """
    on, steps, members = batch.cfg.online, batch.cfg.env.episode_steps, len(algo.seeds)

    def replay(rows: int) -> Replay:
        """A replay of ``rows`` transitions: whole episodes for a recurrent algorithm."""
        if algo.recurrent:
            return EpisodeReplay(max(1, rows // steps), fields, steps, members * per, members)
        return ReplayBuffer(rows, fields, members=members)

    buffer = replay(on.buffer_size)
    if dataset is None or len(dataset.obs) == 0:
        return buffer, None, 0.0
    fraction = algo.offline_fraction
    keep = slice(None) if fraction > 0 else slice(-on.buffer_size, None)
    columns = (
        dataset.obs[keep], dataset.actions[keep], dataset.rewards[keep],
        dataset.next_obs[keep], dataset.terminated[keep],
    )  # fmt: skip
    if fraction == 0:
        buffer.add_shared(*columns)
        return buffer, None, 0.0
    offline = replay(len(columns[0]))
    offline.add_shared(*columns)
    return buffer, offline, fraction


def _restore_online(
    ckpt: dict[str, Any], algo: Algorithm, rngs: list[np.random.Generator], batch: SeedRuns,
    buffer: Replay, env: Any, run: _Online,
) -> None:  # fmt: skip
    """The online loop's state from a checkpoint: the algorithm's, the replay, every world, the curves."""
    state = restore(ckpt, algo, rngs, batch)
    run.step = int(ckpt["step"])
    buffer.load(state["buffer"])
    saved = state["env"]
    env.set_state({k: v if k == "rngs" else v.numpy() for k, v in saved.items()})
    run.obs = saved["obs"].numpy()
    run.meter = LossMeter(state["losses"])
    for window, saved_returns in zip(run.returns, state["returns"]):
        window.extend(saved_returns)
    run.running = state["running"].numpy().copy()


def _save_online(
    batch: SeedRuns, algo: Algorithm, rngs: list[np.random.Generator], buffer: Replay, env: Any, run: _Online
) -> None:
    """The resumable checkpoint at the end of a vector step: the worlds and the replay match ``run.step``."""
    save_state(
        batch, algo, run.step, rngs, buffer=buffer.state(), losses=run.meter.values,
        returns=[list(w) for w in run.returns], running=torch.from_numpy(run.running.copy()),
        env={
            **{k: v if k == "rngs" else torch.from_numpy(v) for k, v in env.get_state().items()},
            "obs": torch.from_numpy(run.obs.copy()),
        },
    )  # fmt: skip


def _env_step(env: Any, algo: Algorithm, buffer: Replay, run: _Online, actions: np.ndarray, per: int) -> None:
    """One vector step: store its transitions (truncation bootstraps from the final observation)."""
    next_obs, rewards, terminated, truncated, info = env.step(actions)
    stored_next = np.where(truncated[:, None], info.get("final_obs", next_obs), next_obs)
    ended = truncated | terminated
    buffer.add(run.obs, actions, rewards, stored_next, terminated, ended=ended)
    run.running += rewards
    for e in np.flatnonzero(ended):
        run.returns[e // per].append(float(run.running[e]))
        run.running[e] = 0.0
    algo.reset(ended)
    run.obs = next_obs


def _train_chunk(
    algo: Algorithm, batch: SeedRuns, run: _Online, chunk: range, updates: list[int],
    batches: tuple[torch.Tensor, ...] | None, on_eval: OnEval | None, bar: Any, task: Any,
) -> None:  # fmt: skip
    """The updates a vector step owes (one minibatch slice each), target syncs and evaluations, step by step."""
    b, members, on, done = algo.batch_size, len(algo.seeds), batch.cfg.online, 0
    for run.step in chunk:
        if done < len(updates) and run.step == updates[done]:
            rows = slice(done * b, (done + 1) * b)
            losses = algo.update(tuple(t[:, rows] for t in batches))  # type: ignore[union-attr]
            _add_losses(run.meter, losses, run.step, batch)
            done += 1
        algo.on_step(run.step)
        if run.step % on.eval_every == 0 or run.step == algo.total:
            shared = algo.log_values()
            values = [
                {**own, **shared, "train_return": float(np.mean(w)) if w else float("nan")}
                for own, w in zip(run.meter.means(algo.loss_names, members), run.returns)
            ]
            advance(bar, task, 0, info=_info(_log_evals(batch, algo, run.step, values, on_eval)))


def check_finetune(algo: Algorithm, dataset: Any) -> None:
    """One line for a fine-tuning run given a dataset its method does not use (docs/finetuning.md); the
    method's own settings are checked where the algorithm reads them (:class:`Algorithm`)."""
    if algo.finetune_method in FROM_INIT_METHODS and dataset is not None:
        key = f"{algo.section}.finetune_method"
        raise FlockError(
            f"{key} is {algo.finetune_method}, which fine-tunes without --data: drop --data, or set {key}=dataset"
        )


def run_online(
    algo: Algorithm,
    batch: SeedRuns,
    *,
    dataset: Any = None,
    resume: bool = False,
    show_progress: bool = False,
    on_eval: OnEval | None = None,
) -> list[dict[str, Any]]:
    """Train in ``online.num_envs`` worlds per seed stepped together, one update per environment step.

    With ``env.learners`` k > 1 every world holds k learners of one shared policy: a step of a
    member's worlds is ``num_envs * k`` learner-steps, each a row of its replay, and the step
    counts (``steps``, ``learning_starts``, ``train_freq``) count learner-steps.

    Member k steps worlds ``world_seeds(seed_k, num_envs)``, the k-th block of one
    vector env. Truncation bootstraps: the final observation is stored and
    ``terminated`` stays False. The worlds return ``reward``'s reward (docs/rewards.md); the
    evaluations score the world's. ``dataset`` (Transitions) optionally seeds every
    member's replay buffer or, when the algorithm sets ``offline_fraction`` (RLPD's
    symmetric sampling), stays a replay of its own that fills that share of every minibatch. Checkpoints are written at the end of a vector step,
    where the worlds and the buffer match the step count.
    """
    from flock.envs import AutoresetMode, FlockVectorEnv  # gymnasium's, or flock's shim on gymnasium 1.0
    from flock.envs.learners import FoldedLearnersEnv

    check_finetune(algo, dataset)
    on = batch.cfg.online
    learners = batch.cfg.env.learners
    members, per = len(algo.seeds), on.num_envs * learners  # env rows a member steps: its worlds' learners
    rngs = _rngs(algo)
    continuous = algo.action == "continuous"
    if learners > 1:  # every learner's transition is a row (docs/many_learners.md, "Learning as a flock")
        env: Any = FoldedLearnersEnv(
            members * on.num_envs, batch.cfg.env, continuous=continuous, reward=batch.cfg.reward
        )
    else:
        env = FlockVectorEnv(
            members * per, batch.cfg.env, autoreset_mode=AutoresetMode.SAME_STEP, continuous=continuous,
            reward=batch.cfg.reward,
        )  # fmt: skip
    fields = transition_fields(algo.action, env.single_observation_space.shape[0])
    buffer, offline, fraction = _replays(algo, batch, fields, dataset, per)
    obs, _ = env.reset(seed=[w for seed in algo.seeds for w in world_seeds(seed, on.num_envs)])
    algo.reset(np.ones(members * per, dtype=bool))
    returns = [deque(maxlen=RETURN_WINDOW) for _ in range(members)]
    run = _Online(obs, returns=returns, running=np.zeros(members * per))
    ckpt = resume_state(batch, algo) if resume else None
    if ckpt is not None:
        _restore_online(ckpt, algo, rngs, batch, buffer, env, run)
    total, b, freq = algo.total, algo.batch_size, algo.train_freq
    compile_steps(algo, on, max(0, total - algo.learning_starts) // freq, torch.device(algo.device))
    algo.ready()
    with progress(show_progress, total, batch.stage) as bar:
        task = bar.add_task(batch.stage, total=total, completed=run.step, info="") if bar else None
        while run.step < total:
            chunk = range(run.step + 1, min(run.step + per, total) + 1)
            ready = buffer.size > 0  # a recurrent replay holds nothing until the first episodes end
            updates = [s for s in chunk if ready and s > algo.learning_starts and s % freq == 0]
            batches = _draw(buffer, offline, fraction, rngs, b, len(updates)) if updates else None
            _env_step(env, algo, buffer, run, algo.act(run.obs, run.step, rngs, batches), per)
            _train_chunk(algo, batch, run, chunk, updates, batches, on_eval, bar, task)
            if any(s % on.checkpoint_every == 0 for s in chunk) or run.step == total:
                _save_online(batch, algo, rngs, buffer, env, run)
            advance(bar, task, len(chunk))
    return finish(batch, algo, run.step, steps=run.step)


def seeded_runs(
    stage: str, cfgs: list[Config], outs: list[str | Path], checkpoint: Path | None = None,
    logger: Any = None,
) -> SeedRuns:  # fmt: skip
    """The run folders of seeds trained together (nothing written yet), each with its own config."""
    seeds = [getattr(cfg, stage).seed for cfg in cfgs]
    return SeedRuns(
        [RunDir(out, stage, cfg, logger, seed=s) for out, cfg, s in zip(outs, cfgs, seeds)], checkpoint
    )
