"""``flock train`` and ``flock evaluate``: the training stages and the evaluation of any policy."""

from __future__ import annotations

import os
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from flock.config import Config
from flock.errors import FlockError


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
    algo: str | None = None,
) -> dict[str, Any]:
    """Run one training stage into ``out`` with ``algo`` (default: the stage's); behind ``flock train``."""
    from flock.data import dataset as datasets
    from flock.data.outcomes import outcomes_for_rows
    from flock.learn import algos, train

    stage = Stage(stage)
    algo = algo or algos.DEFAULT_ALGOS[stage.value]
    algos.get(algo, stage.value)  # a bad name or stage fails before any work
    _setup_torch(device)
    if init is not None and not Path(init).is_file():
        raise FlockError(f"--init {init}: no such checkpoint")
    if stage in (Stage.bc, Stage.offline) and not data:
        raise FlockError(f"--stage {stage.value} needs --data (a dataset written by flock generate)")
    kw = dict(algo=algo, device=device, progress=progress, on_eval=on_eval, resume=resume)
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
        return train.train_offline(cfg, transitions, out, init=init, outcomes=outcomes, **kw)
    dataset = datasets.load(data) if data else None
    return train.train_online(cfg, out, init=init, dataset=dataset, **kw)


def bc_targets(data: list[Path], tr: Any, cfg: Config) -> np.ndarray:
    """Soft BC targets for the training rows, from the nine rewards recomputed from the stored worlds."""
    from flock.data.outcomes import outcomes_for_rows
    from flock.world.expert import soft_targets

    rewards, _ = outcomes_for_rows(data, tr, cfg.env)
    return soft_targets(rewards, cfg.bc.label_temperature)


def run_evaluate(
    policy: str, cfg: Config, *, episodes: int | None, seed: int | None, device: str = "cpu"
) -> tuple[dict, Any]:
    """Evaluate a policy spec (random, expert or a checkpoint) on the evaluation worlds."""
    from flock.evaluate import evaluate
    from flock.pipeline.common import make_policy

    _setup_torch(device)
    pol = make_policy(policy, seed=cfg.evaluate.seed, device=device)
    return evaluate(pol, cfg, episodes=episodes, seed=seed)


class StageRecording:
    """A stage's Rerun recording: every evaluation rollout, then the training curves."""

    def __init__(self, path: Path, cfg: Config, name: str) -> None:
        from flock.viz.recorder import Recorder

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.recorder = Recorder(path, cfg, name=name)

    def on_eval(self, stage: str, step: int, roll: Any) -> None:
        self.recorder.add_rollout(roll, label=f"{stage} eval @ {step}", times={"train_step": int(step)})

    def add_curve(self, curve_csv: Path) -> None:
        """Every column of a stage's curve.csv as a scalar series on the ``train_step`` timeline."""
        from flock.pipeline.plots import read_curve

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
