"""``flock train`` and ``flock evaluate``: the training stages and the evaluation of any policy."""

from __future__ import annotations

import contextlib
import os
import sys
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from flock.config import Config, for_stage
from flock.errors import FlockError


class Stage(str, Enum):
    bc = "bc"
    offline = "offline"
    online = "online"
    dagger = "dagger"


def _setup_torch(device: str) -> None:
    import torch

    if os.environ.get("OMP_NUM_THREADS") is None:
        torch.set_num_threads(1)  # small networks: one thread is fastest on a shared 2-core machine
    if device != "cpu" and device.startswith("cuda") and not torch.cuda.is_available():
        raise FlockError(f"--device {device}: CUDA is not available to torch here")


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
    seeds: list[int] | None = None,
) -> Any:
    """Run one training stage into ``out`` with ``algo`` (default: the stage's); behind ``flock train``.

    ``seeds=None`` trains the configured seed into ``out`` and returns its metrics.
    A list of seeds trains each into ``out/seed_<k>/`` (together, as one ensemble,
    where the algorithm allows; BC one after the other), scores each on the
    evaluation worlds into its ``evaluation.json``, and returns their metrics. An
    ``init`` path may name each seed's checkpoint with ``{seed}``.
    """
    from flock.data.loader import load as load_rows
    from flock.data.outcomes import outcomes_for_rows, velocity_outcomes
    from flock.envs.common import trained_reward
    from flock.learn import algos, train
    from flock.pipeline.rewards import outcomes_reward, with_training_reward

    stage = Stage(stage)
    trained_reward(cfg.reward, cfg.env)  # a reward the stage cannot train on: one line before any work
    if stage is Stage.dagger:
        return _run_dagger(cfg, out, data, init, algo, device, resume, progress, seeds)
    algo = algo or algos.DEFAULT_ALGOS[stage.value]
    cls = algos.get(algo, stage.value)  # a bad name or stage fails before any work
    _setup_torch(device)
    inits = _inits(init, seeds)
    if stage in (Stage.bc, Stage.offline) and not data:
        raise FlockError(f"--stage {stage.value} needs --data (a dataset written by flock generate)")
    kw = dict(algo=algo, device=device, progress=progress, on_eval=on_eval, resume=resume)
    if stage is Stage.bc:
        if init is not None:
            raise FlockError("--stage bc trains from scratch; --init is for offline and online")
        if seeds is None:
            return clone(cfg, data, Path(out), **kw)

        def seed_k(cfg_k: Config, folder: Path, _init: None) -> dict:
            seed_eval = _labelled(on_eval, cfg_k.bc.seed) if on_eval is not None else None
            return clone(cfg_k, data, folder, **{**kw, "on_eval": seed_eval})

        # BC is not seed-batched: one seed after the other, each on its own validation split
        out_metrics = train.one_by_one(seed_k, "bc", cfg, out, seeds, None, resume)
        return _score_seeds(out, seeds, out_metrics, cfg, device)
    if stage is Stage.offline:
        transitions = load_rows(data)
        check_action_kind(transitions, cls, algo, data)
        check_learners(data, cls, cfg)
        transitions = with_training_reward(transitions, data, cfg)
        if cls.action == "continuous":
            own = for_stage(getattr(cfg, cls.section), "offline")
            velocities = cls.candidates(own, transitions) if len(transitions) else None
            outcomes = (
                None if velocities is None else velocity_outcomes(data, transitions, velocities, cfg.env)
            )
        elif for_stage(getattr(cfg, cls.section), "offline").all_actions and len(transitions):
            outcomes = outcomes_for_rows(data, transitions, cfg.env)
        else:
            outcomes = None
        outcomes = outcomes_reward(outcomes, cfg, "offline")
        metrics = train.train_offline(cfg, transitions, out, init=inits, outcomes=outcomes, seeds=seeds, **kw)
    else:
        dataset = load_rows(data) if data else None
        if dataset is not None:
            check_action_kind(dataset, cls, algo, data)
            dataset = with_training_reward(dataset, data, cfg)
        metrics = train.train_online(cfg, out, init=inits, dataset=dataset, seeds=seeds, **kw)
    return metrics if seeds is None else _score_seeds(out, seeds, metrics, cfg, device)


def _run_dagger(
    cfg: Config, out: Path, data: list[Path] | None, init: Path | None, algo: str | None, device: str,
    resume: bool, progress: bool, seeds: list[int] | None,
) -> Any:  # fmt: skip
    """DAgger's rounds (:mod:`flock.pipeline.dagger`), for one seed or one seed after another."""
    from flock.learn import train
    from flock.pipeline.dagger import run_dagger

    if data:
        raise FlockError("--stage dagger rolls out and labels its own datasets; drop --data")
    if init is not None:
        raise FlockError("--stage dagger starts with behaviour cloning on a*; drop --init")
    if cfg.env.learners > 1:
        raise FlockError(
            f"--stage dagger labels the states of one learner, got env.learners {cfg.env.learners}: "
            "train a flock from a dataset of several learners (docs/many_learners.md)"
        )
    _setup_torch(device)
    log = (lambda line: print(line, file=sys.stderr)) if progress else None
    kw = dict(algo=algo or "bc", device=device, progress=progress, log=log, resume=resume)
    if seeds is None:
        return run_dagger(cfg, out, **kw)
    return train.one_by_one(lambda c, f, _: run_dagger(c, f, **kw), "dagger", cfg, out, seeds, None, resume)


def clone(cfg: Config, data: list[Path], out: Path, *, algo: str, init: Path | None = None, **kw: Any) -> dict:
    """Behaviour cloning with ``algo`` (bc, cbc, rbc) on the datasets ``data`` into ``out``; its metrics.

    The rows are split by episode with ``bc.seed``; discrete cloning fits the soft targets of
    ``cloning.label_temperature``. ``init`` starts from a checkpoint of the same algorithm (DAgger's warm start).
    """
    from flock.data.loader import load as load_rows
    from flock.learn import algos, train

    cls = algos.get(algo, "bc")
    tr, val = load_rows(data, val_fraction=cfg.bc.val_fraction, seed=cfg.bc.seed)
    check_action_kind(tr, cls, algo, data)
    soft = cfg.cloning.label_temperature > 0 and cls.action == "discrete"  # soft targets: the nine actions
    targets = bc_targets(data, tr, cfg) if soft else None
    return train.train_bc(cfg, tr, val, out, algo=algo, targets=targets, init=init, **kw)


def option_overrides(
    stage: Stage, algo: str | None, init: Path | None, steps: int | None, cql_alpha: float | None,
    all_actions: bool | None,
) -> list[str]:  # fmt: skip
    """``flock train``'s shortcut options as the ``section.key=value`` overrides they stand for.

    ``--steps`` is the stage's driver setting (``finetune_steps`` online from ``--init``);
    ``--cql-alpha`` and ``--all-actions`` are the offline overlay of the algorithm's section.
    """
    out = []
    if steps is not None:
        if stage in (Stage.bc, Stage.dagger):
            runs = "bc.epochs" if stage is Stage.bc else "bc.epochs (and dagger.rounds)"
            raise FlockError(f"--steps is for offline and online; {stage.value} runs for {runs}")
        key = "finetune_steps" if stage is Stage.online and init is not None else "steps"
        out.append(f"{stage.value}.{key}={steps}")
    if cql_alpha is not None or all_actions is not None:
        from flock.learn import algos

        section = algos.get(algo or algos.DEFAULT_ALGOS[stage.value]).section
        if cql_alpha is not None:
            out.append(f"{section}.offline_cql_alpha={cql_alpha}")
        if all_actions is not None:
            out.append(f"{section}.offline_all_actions={str(all_actions).lower()}")
    return out


def check_action_kind(rows: Any, cls: Any, algo: str, data: list[Path] | None) -> None:
    """A dataset's actions must be the algorithm's kind: one clear line otherwise."""
    kind = rows.action_kind
    if len(rows) and kind != cls.action:
        where = ", ".join(str(p) for p in data or [])
        raise FlockError(
            f"--data {where}: a dataset of {kind} actions, but --algo {algo} learns {cls.action} ones "
            f"(flock generate --actions {cls.action}, or a {kind} algorithm)"
        )


def check_learners(data: list[Path], cls: Any, cfg: Config) -> None:
    """One line for a dataset of several learners given to an offline setting that steps its worlds for one."""
    from flock.data.loader import dataset_learners

    k = dataset_learners(data)
    own = for_stage(getattr(cfg, cls.section), "offline")
    if k > 1 and getattr(own, "actor_backups", False):
        raise FlockError(
            f"{cls.section}.actor_backups steps each stored world with the actor's velocity as one learner's, "
            f"and the dataset holds {k} learners: set {cls.section}.actor_backups=false (docs/many_learners.md)"
        )


def _inits(init: Path | None, seeds: list[int] | None) -> Any:
    """``--init``, checked: one path, or with seeds one per seed (``{seed}`` in the path names it)."""
    if init is None:
        return None
    paths = [Path(init)] if seeds is None else [Path(str(init).format(seed=s)) for s in seeds]
    for path in paths:
        if not path.is_file():
            raise FlockError(f"--init {path}: no such checkpoint")
    return paths[0] if seeds is None else paths


def _labelled(on_eval: Any, seed: int) -> Any:
    return lambda stage, step, roll: on_eval(f"{stage} seed {seed}", step, roll)


def _score_seeds(out: Path, seeds: list[int], metrics: list[dict], cfg: Config, device: str) -> list[dict]:
    """Each seed's final score on the evaluation worlds, into its folder's ``evaluation.json``."""
    from flock.config.seeds import seed_folders
    from flock.pipeline.common import write_evaluation

    for folder, m in zip(seed_folders(out, seeds), metrics):
        m["evaluation"] = write_evaluation(folder, cfg, device)
    return metrics


def bc_targets(data: list[Path], tr: Any, cfg: Config) -> np.ndarray:
    """Soft BC targets for the training rows, from the nine rewards recomputed from the stored worlds."""
    from flock.data.outcomes import outcomes_for_rows
    from flock.world.expert import soft_targets

    rewards, _ = outcomes_for_rows(data, tr, cfg.env)
    return soft_targets(rewards, cfg.cloning.label_temperature)


def run_evaluate(
    policy: str,
    cfg: Config,
    *,
    episodes: int | None,
    seed: int | None,
    device: str = "cpu",
    actions: str | None = None,
) -> tuple[dict, Any]:
    """Evaluate a policy spec (random, expert or a checkpoint) on the evaluation worlds.

    ``actions`` picks the kind of the built-in policies (``continuous``: uniform
    velocities, a*_c); a checkpoint must be of that kind when it is given.
    """
    from flock.evaluate import evaluate

    return evaluate(_evaluated_policy(policy, cfg, device, actions), cfg, episodes=episodes, seed=seed)


def run_evaluate_learners(
    policy: str,
    cfg: Config,
    learners: int,
    *,
    episodes: int | None,
    seed: int | None,
    device: str = "cpu",
    actions: str | None = None,
) -> tuple[dict, Any]:
    """A policy spec acting for each of ``learners`` learners of the evaluation worlds (docs/many_learners.md).

    ``boids`` is the all-Reynolds flock, every member a boid: the flock metrics only.
    Returns the result and the rollout.
    """
    import dataclasses

    from flock.config import ConfigError
    from flock.evaluate import evaluate_boids, evaluate_learners

    if policy == "boids":
        if actions is not None:
            raise FlockError("--policy boids: every member is a boid; --actions does not apply")
        return evaluate_boids(cfg, episodes, seed)
    try:
        dataclasses.replace(cfg.env, learners=learners)
    except ConfigError as err:
        raise FlockError(f"--learners {learners}: {err}") from None
    return evaluate_learners(_evaluated_policy(policy, cfg, device, actions), cfg, learners, episodes, seed)


def _evaluated_policy(policy: str, cfg: Config, device: str, actions: str | None) -> Any:
    """The policy a spec names, its ``--actions`` checked, with torch set up for it."""
    from flock.pipeline.common import make_policy

    if actions is not None and actions not in ("discrete", "continuous"):
        raise FlockError(f"--actions {actions}: choose discrete or continuous")
    _setup_torch(device)
    return make_policy(policy, seed=cfg.evaluate.seed, device=device, actions=actions)


def run_radii_grid(
    policy: str,
    cfg: Config,
    *,
    episodes: int | None,
    seed: int | None,
    device: str = "cpu",
    actions: str | None = None,
    out: Path | None = None,
) -> dict[str, Any]:
    """A policy spec on the radii grid (docs/spec.md, section 8); with ``out``, the grid as JSON and its heatmap beside it."""
    from flock.evaluate import evaluate_radii_grid

    grid = evaluate_radii_grid(_evaluated_policy(policy, cfg, device, actions), cfg, episodes, seed)
    if out is not None:
        from flock.pipeline.common import write_result
        from flock.pipeline.plots import plot_radii_grid

        out.parent.mkdir(parents=True, exist_ok=True)
        grid = write_result(out, policy, grid)
        plot_radii_grid(grid, out.with_suffix(".png"), f"{policy} on the radii grid")
    return grid


class StageRecording:
    """A stage's Rerun recording: every evaluation rollout, then the training curves.

    The file is opened at the first evaluation (or at :meth:`close`), so a run that
    fails while it checks its inputs (``--init``, ``--resume``, ``--data``) creates nothing.
    """

    def __init__(self, path: Path, cfg: Config, name: str) -> None:
        self.path = Path(path)
        self.cfg = cfg
        self.name = name
        self._recorder: Any = None

    @property
    def recorder(self) -> Any:
        if self._recorder is None:
            from flock.viz.recorder import Recorder

            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._recorder = Recorder(self.path, self.cfg, name=self.name)
        return self._recorder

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
        elif self._recorder is not None:
            self._recorder.discard()


def _open_recorder(enabled: bool, path: Path, cfg: Config, name: str) -> StageRecording | None:
    """The Rerun recording of a stage's evaluation rollouts, or None when recording is off."""
    return StageRecording(path, cfg, name) if enabled else None


class OutputFolders:
    """The folders a command writes into, made and tried before any work starts.

    On entry each folder is created if missing (with its missing parents) and a probe
    file is written in it and removed, so that an unwritable ``--out`` is one line
    before a minute of training, not a traceback after it. If the command then fails,
    the folders it created are removed again where they are still empty: a failed
    command leaves the disk as it found it. ``folders`` are ``(label, folder)`` pairs, the
    label naming the option in messages (``"--out runs/a"``).
    """

    def __init__(self, *folders: tuple[str, Path]) -> None:
        named: dict[Path, str] = {}
        for label, folder in folders:
            named.setdefault(Path(folder), label)
        self.folders = list(named.items())
        self.created: list[Path] = []

    def __enter__(self) -> OutputFolders:
        return self.make()

    def make(self) -> OutputFolders:
        """Create and try every folder now (what ``with`` does on entry); FlockError if one cannot be."""
        try:
            for folder, label in self.folders:
                self._make(folder, label)
        except BaseException:
            self._remove_created()
            raise
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            self._remove_created()

    def _make(self, folder: Path, label: str) -> None:
        import tempfile

        missing = [p for p in (folder, *folder.parents) if not p.exists()]
        existing = folder.parents[len(missing) - 1] if missing else folder
        if not existing.is_dir():
            raise FlockError(f"{label}: {existing} is a file, not a folder")
        for p in reversed(missing):
            try:
                p.mkdir()
            except FileExistsError:
                continue
            except OSError as exc:
                raise FlockError(f"{label}: cannot create folder {p} ({exc.strerror})") from None
            self.created.append(p)
        try:
            fd, probe = tempfile.mkstemp(prefix=".flock-probe-", dir=folder)
        except OSError as exc:
            raise FlockError(f"{label}: cannot write in {folder} ({exc.strerror})") from None
        os.close(fd)
        os.unlink(probe)

    def _remove_created(self) -> None:
        for p in reversed(self.created):
            with contextlib.suppress(OSError):
                p.rmdir()  # only when empty: never what the run wrote
        self.created = []
