"""``flock train`` and ``flock evaluate``: the training stages and the evaluation of any policy."""

from __future__ import annotations

import json
import os
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from flock.config import Config
from flock.errors import FlockError
from flock.files import write_atomic
from flock.pipeline.common import ParamsOpt, SetOpt, guarded, resolve_config


class Stage(str, Enum):
    bc = "bc"
    offline = "offline"
    online = "online"


def _setup_torch(device: str) -> None:
    import torch

    if os.environ.get("OMP_NUM_THREADS") is None:
        torch.set_num_threads(1)  # small networks: one thread is fastest on a shared 2-core machine
    if device != "cpu" and device.startswith("cuda") and not torch.cuda.is_available():
        raise FlockError(f"--device {device}: CUDA is not available on this machine")


def run_train(
    stage: Stage | str,
    cfg: Config,
    out: Path,
    *,
    data: list[Path] | None = None,
    init: Path | None = None,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = True,
    on_eval: Any = None,
) -> dict[str, Any]:
    """Run one training stage into ``out``; the library function behind ``flock train``."""
    from flock import data as datasets
    from flock import train
    from flock.expert import outcomes_for_rows

    stage = Stage(stage)
    _setup_torch(device)
    if init is not None and not Path(init).is_file():
        raise FlockError(f"--init {init}: no such checkpoint")
    if stage in (Stage.bc, Stage.offline) and not data:
        raise FlockError(f"--stage {stage.value} needs --data (a dataset written by flock generate)")
    kw = dict(device=device, progress=progress, on_eval=on_eval)
    if stage is Stage.bc:
        if init is not None:
            raise FlockError("--stage bc trains from scratch; --init is for offline and online")
        tr, val = datasets.load(data, val_fraction=cfg.bc.val_fraction, seed=cfg.bc.seed)
        targets = bc_targets(data, tr, cfg) if cfg.bc.label_temperature > 0 else None
        return train.train_bc(cfg, tr, val, out, targets=targets, **kw)
    if stage is Stage.offline:
        transitions = datasets.load(data)
        outcomes = (
            outcomes_for_rows(data, transitions, cfg.env)
            if cfg.offline.all_actions and len(transitions)
            else None
        )
        return train.train_offline(cfg, transitions, out, init=init, outcomes=outcomes, resume=resume, **kw)
    dataset = datasets.load(data) if data else None
    return train.train_online(cfg, out, init=init, dataset=dataset, resume=resume, **kw)


def bc_targets(data: list[Path], tr: Any, cfg: Config) -> np.ndarray:
    """Soft BC targets for the training rows, from the nine rewards recomputed from the stored worlds."""
    from flock.expert import outcomes_for_rows, soft_targets

    rewards, _ = outcomes_for_rows(data, tr, cfg.env)
    return soft_targets(rewards, cfg.bc.label_temperature)


def run_evaluate(
    policy: str, cfg: Config, *, episodes: int | None, seed: int | None, device: str = "cpu"
) -> tuple[dict, Any]:
    """Evaluate a policy spec (random, expert or a checkpoint) on the evaluation worlds."""
    from flock.evaluate import evaluate
    from flock.policy import make_policy

    _setup_torch(device)
    pol = make_policy(policy, seed=cfg.evaluate.seed, device=device)
    return evaluate(pol, cfg, episodes=episodes, seed=seed)


def register(app: typer.Typer) -> None:
    """Add ``train`` and ``evaluate`` to the CLI."""

    @app.command("train")
    @guarded
    def train_cmd(
        stage: Annotated[
            Stage,
            typer.Option(
                "--stage",
                help="bc: clone a*; offline: Double DQN on the data (all nine actions, or +CQL); online: Double DQN in the env",
            ),
        ],
        out: Annotated[
            Path,
            typer.Option(
                "--out", help="output folder (model.pt, checkpoint.pt, metrics.json, curve.csv/png)"
            ),
        ],
        data: Annotated[
            list[Path] | None,
            typer.Option(
                "--data", help="dataset files or folders (bc, offline; optional replay seed for online)"
            ),
        ] = None,
        init: Annotated[
            Path | None, typer.Option("--init", help="start from this checkpoint (offline, online)")
        ] = None,
        steps: Annotated[
            int | None, typer.Option("--steps", min=1, help="override offline.steps / online.steps")
        ] = None,
        cql_alpha: Annotated[
            float | None,
            typer.Option("--cql-alpha", min=0.0, help="offline: CQL weight (0 = plain Double DQN)"),
        ] = None,
        all_actions: Annotated[
            bool | None,
            typer.Option(
                "--all-actions/--dataset-actions",
                help="offline: back up all nine actions of every stored state (default: offline.all_actions)",
            ),
        ] = None,
        device: Annotated[str, typer.Option("--device", help="torch device: cpu, cuda, cuda:1 ...")] = "cpu",
        resume: Annotated[bool, typer.Option("--resume", help="continue from OUT/checkpoint.pt")] = False,
        progress: Annotated[
            bool, typer.Option("--progress/--no-progress", help="progress bar on stderr")
        ] = True,
        rrd: Annotated[
            Path | None,
            typer.Option("--rrd", help="record evaluation rollouts and curves here (default OUT/run.rrd)"),
        ] = None,
        record: Annotated[
            bool, typer.Option("--record/--no-record", help="write the Rerun recording")
        ] = True,
        params: ParamsOpt = None,
        set_: SetOpt = None,
    ) -> None:
        """Train a policy: behaviour cloning, offline or online Double DQN."""
        overrides = list(set_ or [])
        if steps is not None:
            if stage is Stage.bc:
                raise FlockError("--steps is for offline and online; bc runs for bc.epochs")
            key = "finetune_steps" if stage is Stage.online and init is not None else "steps"
            overrides.append(f"{stage.value}.{key}={steps}")
        if cql_alpha is not None:
            overrides.append(f"offline.cql_alpha={cql_alpha}")
        if all_actions is not None:
            overrides.append(f"offline.all_actions={str(all_actions).lower()}")
        cfg = resolve_config(params, overrides)
        recorder = _open_recorder(record, rrd or out / "run.rrd", cfg, f"train-{stage.value}")
        ok = False
        try:
            metrics = run_train(
                stage, cfg, out, data=data, init=init, device=device, resume=resume, progress=progress,
                on_eval=recorder.on_eval if recorder else None,
            )  # fmt: skip
            if recorder:
                recorder.add_curve(out / "curve.csv")
            ok = True
        finally:
            if recorder:
                recorder.close(ok)
        final = metrics["final"]
        typer.echo(
            f"{stage.value}: mean reward {final['mean_reward']:.1f}, normalized score {final['normalized_score']:.3f}"
            f" -> {out / 'model.pt'}"
        )

    @app.command("evaluate")
    @guarded
    def evaluate_cmd(
        policy: Annotated[
            str, typer.Option("--policy", help="random, expert, or a checkpoint path")
        ] = "expert",
        episodes: Annotated[
            int | None,
            typer.Option("--episodes", min=1, help="evaluation episodes (default evaluate.episodes)"),
        ] = None,
        seed: Annotated[
            int | None, typer.Option("--seed", min=0, help="first evaluation seed (default evaluate.seed)")
        ] = None,
        json_out: Annotated[
            Path | None, typer.Option("--json", help="also write the results as JSON here")
        ] = None,
        rrd: Annotated[
            Path | None, typer.Option("--rrd", help="record the evaluation rollouts to this .rrd")
        ] = None,
        device: Annotated[str, typer.Option("--device", help="torch device for checkpoints")] = "cpu",
        params: ParamsOpt = None,
        set_: SetOpt = None,
    ) -> None:
        """Score a policy on the fixed evaluation worlds: reward, normalized score, flocking metrics."""
        from rich.console import Console
        from rich.table import Table

        from flock.evaluate import RESULT_KEYS

        cfg = resolve_config(params, set_)
        result, roll = run_evaluate(policy, cfg, episodes=episodes, seed=seed, device=device)
        result = {"policy": policy, **result}
        if json_out is not None:
            json_out.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(json_out, json.dumps(result, indent=2) + "\n")
        if rrd is not None:
            from flock.viz import record_rollout

            rrd.parent.mkdir(parents=True, exist_ok=True)
            record_rollout(roll, rrd, cfg, name=f"evaluate-{Path(policy).stem}", label=f"evaluate {policy}")
        table = Table(title=f"evaluation of {policy} on {result['episodes']} worlds")
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key in (*RESULT_KEYS, "random_reward", "expert_reward"):
            table.add_row(key, f"{result[key]:.4g}")
        Console().print(table)


class StageRecording:
    """A stage's Rerun recording: every evaluation rollout, then the training curves."""

    def __init__(self, path: Path, cfg: Config, name: str) -> None:
        from flock.viz import Recorder

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.recorder = Recorder(path, cfg, name=name)

    def on_eval(self, stage: str, step: int, roll: Any) -> None:
        self.recorder.add_rollout(roll, label=f"{stage} eval @ {step}", times={"train_step": int(step)})

    def add_curve(self, curve_csv: Path) -> None:
        """Every column of a stage's curve.csv as a scalar series on the ``train_step`` timeline."""
        from flock.report import read_curve

        curve = read_curve(curve_csv)
        steps = curve.pop("step", None)
        if steps is None:
            return
        for name, values in curve.items():
            ok = ~np.isnan(values)
            self.recorder.add_scalars(f"train/{name}", steps[ok].astype(np.int64), values[ok])

    def close(self, ok: bool = True) -> None:
        if ok:
            self.recorder.close()
        else:
            self.recorder.discard()


def _open_recorder(enabled: bool, path: Path, cfg: Config, name: str) -> StageRecording | None:
    """The Rerun recording of a stage's evaluation rollouts, or None when recording is off."""
    return StageRecording(path, cfg, name) if enabled else None
