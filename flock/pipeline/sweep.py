"""``flock sweep``: a grid of overrides x training seeds for one stage or the whole pipeline, on Ray Tune.

Ray Tune is the engine (``pip install 'flock[sweep]'``): each (group, seed) is one Tune trial
(``tune.grid_search`` over the groups and over the seeds), run on a local Ray instance, or
on an existing cluster (``address``, else ``RAY_ADDRESS``), one CPU per trial. Tune keeps
the experiment state in ``SWEEP/.ray/`` and ``Tuner.restore`` resumes a killed sweep: its
finished trials are kept, the others run again. What a trial has done lives in its run folder,
so a trial that runs again skips a finished run (its ``evaluation.json`` is there) and resumes
an interrupted one exactly from its ``checkpoint.pt`` (``run_train(..., resume=True)``).

A sweep folder::

    SWEEP/sweep.json                 format, flock version, stage, algo, grid, seeds, the config
    SWEEP/<group>/seed_<k>/          a usual run folder (model.pt, checkpoint.pt, metrics.json,
                                     curve.csv, config.yaml, timing.json) and evaluation.json
    SWEEP/<group>/seed_<k>/{dataset,bc,offline,online}/   for the whole pipeline: each stage's
                                     folder (with its evaluation.json); seed_<k>/evaluation.json
                                     is the pipeline's final policy's (its online stage's)
    SWEEP/.ray/                      Ray Tune's experiment state

``<group>`` names one combination of the grid's values (``offline.lr=0.001,offline.steps=200``;
``default`` for an empty grid); a seed ``k`` sets the stage's seed field (``bc.seed``,
``offline.seed``, ``online.seed``; all three for the pipeline, whose dataset keeps
``generate.seed``). :mod:`flock.pipeline.aggregate` reads the same layout.

Every trial reads its config from ``sweep.json`` (the parameters file and ``--set`` overrides
resolved when the sweep started), so a resumed sweep trains what the first run started. On a
cluster of several machines ``SWEEP`` must be a folder that all of them see at the same path
(a shared file system), as Tune's ``storage_path`` must be.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import os
import re
import socket
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from flock.config import Config, ConfigError, apply_overrides
from flock.errors import FlockError
from flock.files import write_atomic
from flock.pipeline.common import EVALUATION_FILE, resolve_config

#: The version of ``sweep.json`` and the layout it describes; another one is refused.
FORMAT = 1
SWEEP_FILE = "sweep.json"
#: Ray Tune's own state: ``SWEEP/.ray/<EXPERIMENT>``.
RAY_FOLDER = ".ray"
EXPERIMENT = "tune"
STAGES = ("bc", "offline", "online", "pipeline")
#: The config fields a sweep's seed sets, per stage.
SEED_FIELDS = {
    "bc": ("bc.seed",),
    "offline": ("offline.seed",),
    "online": ("online.seed",),
    "pipeline": ("bc.seed", "offline.seed", "online.seed"),
}
PIPELINE_STAGES = ("bc", "offline", "online")
DEFAULT_GROUP = "default"
#: How a trial's run got its result, as the progress shows it.
HOW = {"new": " (trained)", "resumed": " (resumed from its checkpoint)", "kept": " (kept: it had finished)"}
#: How long the reachability check of an ``--address`` waits for a TCP connection.
CONNECT_TIMEOUT_S = 5.0


# -- the grid -----------------------------------------------------------------------------


def _split_values(text: str) -> list[str]:
    """``1e-3,1e-4`` -> ``['1e-3', '1e-4']``; commas inside brackets stay (``[64, 32],[32, 16]``)."""
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur).strip())
    return parts


def parse_grid(items: list[str] | None) -> list[tuple[str, list[str]]]:
    """``--grid section.key=v1,v2`` options as ``[(key, [values])]``, in the order given."""
    grid: list[tuple[str, list[str]]] = []
    for item in items or []:
        key, sep, values = item.partition("=")
        key = key.strip()
        section, dot, name = key.partition(".")
        if not sep or not dot or not section or not name:
            raise FlockError(
                f"--grid {item}: expected section.key=value1,value2,... e.g. offline.lr=1e-3,1e-4"
            )
        vals = _split_values(values)
        if any(v == "" for v in vals):
            raise FlockError(f"--grid {item}: an empty value (values are separated by commas)")
        if len(set(vals)) != len(vals):
            raise FlockError(f"--grid {item}: a value is given twice")
        if any(k == key for k, _ in grid):
            raise FlockError(f"--grid {key}: given twice; list all its values in one --grid")
        grid.append((key, vals))
    return grid


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=,+\[\]-]+", "_", re.sub(r"\s+", "", text))


def group_name(overrides: list[str]) -> str:
    """A group's folder name from its overrides: readable and safe on any file system."""
    if not overrides:
        return DEFAULT_GROUP
    name = _safe(",".join(overrides))
    if len(name) > 120:  # file names stop at 255 bytes; keep it readable and unique
        name = name[:100] + "-" + hashlib.sha256(",".join(overrides).encode()).hexdigest()[:12]
    return name


def expand_grid(grid: list[tuple[str, list[str]]]) -> dict[str, list[str]]:
    """Every combination of the grid's values, by group name: ``{name: ['k1=v1', 'k2=v2']}``."""
    groups: dict[str, list[str]] = {}
    keys = [k for k, _ in grid]
    for combo in itertools.product(*(vals for _, vals in grid)):
        overrides = [f"{k}={v}" for k, v in zip(keys, combo)]
        name = group_name(overrides)
        if name in groups:
            raise FlockError(
                f"--grid: {', '.join(overrides)} and {', '.join(groups[name])} give the same folder name {name}"
            )
        groups[name] = overrides
    return groups


# -- what a sweep is ----------------------------------------------------------------------


@dataclass(frozen=True)
class Sweep:
    """A sweep as ``sweep.json`` holds it: everything its trials need, with absolute paths."""

    root: Path
    stage: str
    grid: list[tuple[str, list[str]]]
    seeds: list[int]
    config: dict[str, Any]  # the parameters file and the fixed --set overrides, resolved
    overrides: list[str] = field(default_factory=list)  # the fixed --set overrides, for the record
    params: str | None = None
    data: list[str] = field(default_factory=list)
    init: str | None = None
    algo: str | None = None
    flock_version: str = ""
    format: int = FORMAT

    @property
    def groups(self) -> dict[str, list[str]]:
        return expand_grid(self.grid)

    @property
    def trials(self) -> list[tuple[str, int]]:
        return [(g, s) for g in self.groups for s in self.seeds]

    def run_folder(self, group: str, seed: int) -> Path:
        return self.root / group / f"seed_{seed}"

    def trial_config(self, group: str, seed: int) -> Config:
        """The config of one trial: the sweep's, the group's overrides, then the seed."""
        seeds = [f"{f}={seed}" for f in SEED_FIELDS[self.stage]]
        return apply_overrides(Config.from_dict(self.config), [*self.groups[group], *seeds])

    def to_json(self) -> dict[str, Any]:
        return {
            "format": self.format,
            "flock_version": self.flock_version,
            "stage": self.stage,
            "algo": self.algo,
            "grid": [[k, list(v)] for k, v in self.grid],
            "seeds": list(self.seeds),
            "groups": self.groups,
            "overrides": list(self.overrides),
            "params": self.params,
            "data": list(self.data),
            "init": self.init,
            "config": self.config,
        }

    @classmethod
    def from_json(cls, root: Path, d: dict[str, Any]) -> Sweep:
        return cls(
            root=Path(root),
            stage=d["stage"],
            grid=[(k, list(v)) for k, v in d["grid"]],
            seeds=[int(s) for s in d["seeds"]],
            config=d["config"],
            overrides=list(d.get("overrides") or []),
            params=d.get("params"),
            data=list(d.get("data") or []),
            init=d.get("init"),
            algo=d.get("algo"),
            flock_version=d["flock_version"],
            format=d["format"],
        )


def _flock_version() -> str:
    from flock import __version__

    return __version__


def plan_sweep(
    root: Path,
    *,
    stage: str,
    grid: list[str] | None = None,
    seeds: int | list[int] = 1,
    params: Path | None = None,
    overrides: list[str] | None = None,
    data: list[Path] | None = None,
    init: Path | None = None,
    algo: str | None = None,
) -> Sweep:
    """Check a sweep's options and build it; every problem is one line, before Ray starts.

    ``seeds`` is a count (seeds ``0 .. seeds-1``) or the list of seeds.
    """
    if stage not in STAGES:
        raise FlockError(f"--stage {stage}: choose one of {', '.join(STAGES)}")
    if isinstance(seeds, int) and seeds < 1:
        raise FlockError(f"--seeds {seeds}: a sweep needs at least one seed")
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise FlockError("--seeds: a sweep needs at least one seed")
    if any(s < 0 for s in seed_list) or len(set(seed_list)) != len(seed_list):
        raise FlockError(f"--seeds {seed_list}: seeds must be distinct and >= 0")
    parsed = parse_grid(grid)
    seed_fields = SEED_FIELDS[stage]
    for key, _ in parsed:
        if key in seed_fields:
            raise FlockError(f"--grid {key}: a sweep sets {key} from --seeds")
    for item in overrides or []:
        if item.partition("=")[0].strip() in seed_fields:
            raise FlockError(f"--set {item}: a sweep sets {item.partition('=')[0].strip()} from --seeds")
    cfg = resolve_config(params, overrides)
    params_file = Path(params) if params is not None else None
    if params_file is None and Path("params.yaml").is_file():  # as resolve_config reads it
        params_file = Path("params.yaml")
    for group in expand_grid(parsed).values():
        try:
            apply_overrides(cfg, group)
        except ConfigError as exc:
            raise FlockError(f"--grid: {exc}") from None
    data_paths = [Path(p).resolve() for p in data or []]
    for given, p in zip(data or [], data_paths):
        if not p.exists():
            raise FlockError(f"--data {given}: no such file or folder")
    init_path = Path(init).resolve() if init is not None else None
    if init is not None and not init_path.is_file():  # type: ignore[union-attr]
        raise FlockError(f"--init {init}: no such checkpoint")
    if stage in ("bc", "offline") and not data_paths:
        raise FlockError(f"--stage {stage} needs --data (a dataset written by flock generate)")
    if stage == "bc" and init is not None:
        raise FlockError("--stage bc trains from scratch; --init is for offline and online")
    if stage == "pipeline" and (data_paths or init is not None):
        raise FlockError(
            "--stage pipeline generates its own dataset and starts from scratch: no --data or --init"
        )
    if algo is not None:
        from flock.learn import algos  # torch: only to check the name

        for s in PIPELINE_STAGES[1:] if stage == "pipeline" else (stage,):
            algos.get(algo, s)
    return Sweep(
        root=Path(root).resolve(),
        stage=stage,
        grid=parsed,
        seeds=seed_list,
        config=cfg.to_dict(),
        overrides=list(overrides or []),
        params=str(params_file.resolve()) if params_file is not None else None,
        data=[str(p) for p in data_paths],
        init=str(init_path) if init_path is not None else None,
        algo=algo,
        flock_version=_flock_version(),
    )


def read_sweep(root: Path) -> Sweep:
    """The sweep in folder ``root``; one line if it has none or another format or flock version wrote it."""
    path = Path(root) / SWEEP_FILE
    if not path.is_file():
        raise FlockError(f"--out {root}: no {SWEEP_FILE}, not a sweep folder (start one without --resume)")
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise FlockError(f"{path}: not valid JSON; not a sweep this flock can resume") from None
    if not isinstance(d, dict) or "format" not in d or "flock_version" not in d:
        raise FlockError(f"{path}: not a flock sweep (no format or flock_version)")
    version = _flock_version()
    if d["format"] != FORMAT or d["flock_version"] != version:
        raise FlockError(
            f"{path}: written by flock {d['flock_version']} (sweep format {d['format']}); this is flock "
            f"{version} (format {FORMAT}): resume it with that flock, or start a new sweep in another --out"
        )
    try:
        return Sweep.from_json(Path(root).resolve(), d)
    except (KeyError, TypeError, ValueError) as exc:
        raise FlockError(f"{path}: damaged ({exc!r})") from None


def reopen_sweep(
    root: Path,
    *,
    stage: str | None = None,
    grid: list[str] | None = None,
    seeds: int | None = None,
    params: Path | None = None,
    overrides: list[str] | None = None,
    data: list[Path] | None = None,
    init: Path | None = None,
    algo: str | None = None,
) -> Sweep:
    """The sweep in ``root``, to resume; the options given again must be those it was started with."""
    stored = read_sweep(root)
    check_same(
        stored,
        {
            "stage": stage,
            "grid": parse_grid(grid) if grid else None,
            "seeds": list(range(seeds)) if seeds is not None else None,
            "algo": algo,
            "data": [str(Path(p).resolve()) for p in data] if data else None,
            "init": str(Path(init).resolve()) if init is not None else None,
        },
    )
    if (params is not None or overrides) and resolve_config(params, overrides).to_dict() != stored.config:
        raise FlockError(
            f"--resume: {root} was started with other parameters; a resumed sweep runs with those in "
            "its sweep.json (leave --params and --set out)"
        )
    return stored


def check_same(stored: Sweep, requested: dict[str, Any]) -> None:
    """On ``--resume``: an option given again must say what the sweep was started with."""
    now = {
        "stage": stored.stage,
        "grid": stored.grid,
        "seeds": stored.seeds,
        "algo": stored.algo,
        "data": stored.data,
        "init": stored.init,
    }
    names = {"stage": "--stage", "grid": "--grid", "seeds": "--seeds", "algo": "--algo", "data": "--data",
             "init": "--init"}  # fmt: skip
    for key, value in requested.items():
        if value is not None and value != now[key]:
            raise FlockError(
                f"--resume: {stored.root} was started with {names[key]} {now[key]}, not {value}; "
                "a resumed sweep runs as it was started (leave the option out)"
            )


# -- one trial (runs in a Ray worker; plain Python, testable without Ray) ------------------

Report = Callable[..., None]


def read_json(path: Path) -> dict[str, Any]:
    """A run folder's JSON file (``evaluation.json``), or one line saying it is damaged."""
    try:
        data = json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise FlockError(f"{path}: not valid JSON; delete it to evaluate the run again") from None
    if not isinstance(data, dict) or "normalized_score" not in data:
        raise FlockError(f"{path}: no normalized_score; delete it to evaluate the run again")
    return data


def _mean_reward(roll: Any) -> float:
    return float(roll.rewards.sum(axis=0).mean())


def train_run(
    stage: str,
    cfg: Config,
    folder: Path,
    *,
    data: list[Path] | None = None,
    init: Path | None = None,
    algo: str | None = None,
    report: Report | None = None,
) -> tuple[dict[str, Any], str]:
    """Train one run folder to its evaluation: ``(evaluation, how)``, ``how`` being kept, resumed or new.

    A folder with ``evaluation.json`` is finished and kept; one with ``checkpoint.pt`` resumes
    from it exactly; otherwise the run starts.
    """
    from flock.pipeline.common import write_evaluation
    from flock.pipeline.train import run_train

    folder = Path(folder)
    if (folder / EVALUATION_FILE).is_file():
        return read_json(folder / EVALUATION_FILE), "kept"
    resume = (folder / "checkpoint.pt").is_file()
    folder.mkdir(parents=True, exist_ok=True)

    total = _total(stage, cfg, init)
    if report is not None:
        report(stage=stage, step=0, total=total)

    def on_eval(name: str, step: int, roll: Any) -> None:
        if report is not None:
            report(stage=stage, step=int(step), total=total, eval_reward=_mean_reward(roll))

    run_train(stage, cfg, folder, data=data, init=init, resume=resume, progress=False, algo=algo,
              on_eval=on_eval)  # fmt: skip
    return write_evaluation(folder, cfg), "resumed" if resume else "new"


def _pipeline_started(folder: Path) -> bool:
    return any((folder / s / "checkpoint.pt").is_file() for s in PIPELINE_STAGES) or (
        (folder / "dataset").is_dir() and any((folder / "dataset").iterdir())
    )


def run_trial(sweep: Sweep, group: str, seed: int, report: Report | None = None) -> dict[str, Any]:
    """Train one (group, seed) of the sweep into its run folder; its final metrics.

    For the pipeline: the dataset (``generate``, resumed shard by shard), then bc, offline from
    bc's model, online fine-tuning from offline's with the dataset in its replay, as ``dvc.yaml``.
    """
    cfg = sweep.trial_config(group, seed)
    folder = sweep.run_folder(group, seed)
    if sweep.stage != "pipeline":
        evaluation, how = train_run(
            sweep.stage, cfg, folder, data=[Path(p) for p in sweep.data] or None,
            init=Path(sweep.init) if sweep.init else None, algo=sweep.algo, report=report,
        )  # fmt: skip
    elif (folder / EVALUATION_FILE).is_file():
        evaluation, how = read_json(folder / EVALUATION_FILE), "kept"
    else:
        from flock.pipeline.generate import generate

        how = "resumed" if _pipeline_started(folder) else "new"
        dataset = folder / "dataset"
        if report is not None:
            report(stage="generate", step=0, total=cfg.generate.episodes)
        generate(cfg, dataset, resume=True, progress=False)
        data = [dataset]
        init: Path | None = None
        for stage in PIPELINE_STAGES:
            evaluation, _ = train_run(
                stage, cfg, folder / stage, data=data, init=init,
                algo=None if stage == "bc" else sweep.algo, report=report,
            )  # fmt: skip
            init = folder / stage / "model.pt"
        evaluation = {**evaluation, "stage": "online", "run": "online"}
        write_atomic(folder / EVALUATION_FILE, json.dumps(evaluation, indent=2) + "\n")
    return {
        "group": group,
        "seed": seed,
        "how": how,
        "normalized_score": float(evaluation["normalized_score"]),
        "mean_reward": float(evaluation["mean_reward"]),
    }


def trial_status(sweep: Sweep, group: str, seed: int) -> str:
    """What a trial will do when the sweep runs: kept (finished), resumes (interrupted) or new."""
    folder = sweep.run_folder(group, seed)
    if (folder / EVALUATION_FILE).is_file():
        return "kept"
    if sweep.stage == "pipeline":
        return "resumes" if _pipeline_started(folder) else "new"
    return "resumes" if (folder / "checkpoint.pt").is_file() else "new"


# -- Ray ----------------------------------------------------------------------------------


def _ray_trainable(config: dict[str, Any], sweep: dict[str, Any]) -> None:
    """The Tune trainable: one (group, seed), reporting each evaluation and the final score."""
    from ray import tune

    s = Sweep.from_json(Path(sweep["root"]), sweep)
    group, seed = config["group"], int(config["seed"])

    def report(**metrics: Any) -> None:
        tune.report({"normalized_score": float("nan"), "eval_reward": float("nan"), **metrics})

    result = run_trial(s, group, seed, report)
    tune.report({"stage": "evaluated", "step": -1, "eval_reward": result["mean_reward"], **result})


def _total(stage: str, cfg: Config, init: Path | None) -> int:
    """The steps (epochs for bc) a stage's run trains for, as its progress counts them."""
    if stage == "bc":
        return cfg.bc.epochs
    if stage == "offline":
        return cfg.offline.steps
    return cfg.online.finetune_steps if init is not None else cfg.online.steps


def progress_callback(console: Any = None) -> Any:
    """A Tune callback that shows each trial's progress: a live table on a terminal, else a line per event.

    Its class is made here, where Ray is imported; Tune keeps it (pickled by value) with the
    experiment, so a restored sweep shows its progress the same way.
    """
    from ray import tune

    class SweepProgress(tune.Callback):
        COLUMNS = ("trial", "status", "stage", "step", "eval reward", "score")

        def __init__(self, console: Any = None) -> None:
            self._console = console
            self._live: Any = None
            self.rows: dict[str, dict[str, str]] = {}

        def __getstate__(self) -> dict[str, Any]:
            return {}  # a console and a live display are this process's

        def __setstate__(self, state: dict[str, Any]) -> None:
            self.__init__()

        @property
        def console(self) -> Any:
            if self._console is None:
                from rich.console import Console

                self._console = Console(stderr=True)
            return self._console

        def _table(self) -> Any:
            from rich.table import Table

            done = sum(r["status"].startswith("done") for r in self.rows.values())
            table = Table(title=f"flock sweep: {done}/{len(self.rows)} trials done", title_justify="left")
            for c in self.COLUMNS:
                table.add_column(c, justify="right" if c in ("step", "eval reward", "score") else "left")
            for name, r in self.rows.items():
                table.add_row(name, *(r.get(c, "") for c in self.COLUMNS[1:]))
            return table

        def _row(self, trial: Any, status: str | None = None, result: dict | None = None) -> dict[str, str]:
            row = self.rows.setdefault(trial_name(trial), {"status": "pending"})
            if status is not None:
                row["status"] = status
            result = result or {}
            if result.get("stage"):
                row["stage"] = str(result["stage"])
            if isinstance(result.get("step"), int) and result["step"] >= 0:
                row["step"] = f"{result['step']}/{result.get('total', '?')}"
            reward = result.get("eval_reward")
            if isinstance(reward, float) and reward == reward:
                row["eval reward"] = f"{reward:.1f}"
            score = result.get("normalized_score")
            if isinstance(score, float) and score == score:
                row["score"] = f"{score:.3f}"
            if result.get("how") in HOW and row["status"] == "done":
                row["status"] = f"done ({result['how']})"
            return row

        def _show(self, trials: list[Any], event: str | None = None, trial: Any = None) -> None:
            for t in trials:
                if trial_name(t) not in self.rows:
                    done = t.status == "TERMINATED"
                    self._row(t, "done" if done else "pending", t.last_result if done else None)
            if self.console.is_terminal:
                if self._live is None:
                    from rich.live import Live

                    self._live = Live(self._table(), console=self.console, refresh_per_second=2)
                    self._live.start()
                self._live.update(self._table())
            elif event is not None:
                row = self.rows[trial_name(trial)]
                how = HOW.get((trial.last_result or {}).get("how"), "") if event == "finished" else ""
                score = f": normalized score {row['score']}" if event == "finished" and "score" in row else ""
                self.console.print(f"trial {trial_name(trial)} {event}{how}{score}", highlight=False)

        def on_trial_start(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            self._row(trial, "running")
            self._show(trials, "started", trial)

        def on_trial_result(
            self, iteration: int, trials: list, trial: Any, result: dict, **info: Any
        ) -> None:
            self._row(trial, "running", result)
            self._show(trials)

        def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            self._row(trial, "done", trial.last_result)
            self._show(trials, "finished", trial)

        def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            self._row(trial, "FAILED")
            self._show(trials, "failed", trial)

        def on_experiment_end(self, trials: list, **info: Any) -> None:
            if self._live is not None:
                self._live.update(self._table())
                self._live.stop()
                self._live = None

    return SweepProgress(console)


def trial_name(trial: Any) -> str:
    """Tune's name for a trial: its group and seed."""
    return f"{trial.config['group']}/seed_{trial.config['seed']}"


def trial_dirname(trial: Any) -> str:
    """Tune's folder for a trial (in ``SWEEP/.ray/``), safe and short."""
    name = f"{trial.config['group']}-seed_{trial.config['seed']}"
    return name if len(name) <= 120 else name[:100] + "-" + trial.trial_id


def resolve_address(address: str | None) -> tuple[str, str]:
    """``(address for ray.init, how to name it in messages)``: ``--address``, else ``RAY_ADDRESS``, else local."""
    if address:
        return address, f"--address {address}"
    env = os.environ.get("RAY_ADDRESS")
    if env:
        return env, f"RAY_ADDRESS={env}"
    return "local", "a local Ray instance"


def _dialled(address: str) -> str | None:
    """The host:port ``ray.init`` dials for ``address`` (it turns 127.0.0.1 into the node's IP), if known."""
    try:
        from ray._private.services import canonicalize_bootstrap_address

        return canonicalize_bootstrap_address(address)
    except Exception:  # a private helper of Ray's: without it, check the address as given
        return None


def check_reachable(address: str, label: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """One line, within ``timeout`` seconds, when nothing answers at ``address`` (host:port or ray://host:port).

    ``ray.init`` on a closed port retries for minutes; this TCP check fails at once.
    """
    if address in ("auto", "local"):
        return
    parts = urlsplit(address if "://" in address else f"//{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise FlockError(f"{label}: expected host:port (e.g. 127.0.0.1:6379) or ray://host:port")
    where = f"{host}:{port}"
    dialled = None if "://" in address else _dialled(where)
    if dialled and dialled != where:
        where = f"{dialled} (where Ray dials for {host}:{port})"
        host, _, dial_port = dialled.rpartition(":")
        host, port = host.strip("[]"), int(dial_port)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise FlockError(f"{label}: no Ray cluster answers at {where} ({reason})") from None


@contextlib.contextmanager
def _stderr_dropped() -> Iterator[None]:
    """File descriptor 2 into a throw-away file: Ray's C++ core logs each connection retry there."""
    import sys
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield
            finally:
                sys.stderr.flush()
                os.dup2(saved, 2)
    finally:
        os.close(saved)


@contextlib.contextmanager
def ray_session(address: str | None, log: Callable[[str], None]) -> Iterator[str]:
    """``ray.init`` on a local instance or the cluster at ``address``, quiet; ``ray.shutdown`` after."""
    import logging

    where, label = resolve_address(address)
    if where != "local":
        # A port that answers but is no Ray cluster: Ray's own retries (3 x 41 s) would take
        # minutes. One try with a 15 s GCS timeout (a user's own settings win); Ray's C++ warnings
        # of each retry stay off the terminal. Ray reads these when it is imported.
        os.environ.setdefault("RAY_gcs_server_port_wait_time_s", "1")
        os.environ.setdefault("RAY_py_gcs_connect_timeout_s", "15")
        os.environ.setdefault("RAY_BACKEND_LOG_LEVEL", "error")
    try:
        import ray
    except ImportError:
        raise FlockError("flock sweep needs Ray Tune: pip install 'flock[sweep]'") from None
    check_reachable(where, label)
    try:
        with _stderr_dropped() if where != "local" else contextlib.nullcontext():
            ray.init(
                address=where,
                log_to_driver=False,  # the trials' own output stays in Ray's logs
                logging_level=logging.ERROR,
                include_dashboard=False if where == "local" else None,
            )
    except (ConnectionError, RuntimeError, TimeoutError, ValueError) as exc:
        first = next((line for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        hint = (
            "; a cluster with token authentication also needs RAY_AUTH_MODE=token here"
            if where != "local" and "RAY_AUTH_MODE" not in os.environ
            else ""
        )
        raise FlockError(f"{label}: cannot join the Ray cluster ({first.strip()}{hint})") from None
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        log(f"Ray: {label if where != 'local' else 'local instance'}, {cpus} CPUs")
        yield label
    finally:
        ray.shutdown()


def _error_line(error: Any) -> str:
    cause = getattr(error, "cause", None)
    text = str(cause if isinstance(cause, BaseException) else error)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def check_new(root: Path) -> None:
    """A new sweep's folder must be new or empty (nothing is written until Ray is reached)."""
    root = Path(root)
    if (root / SWEEP_FILE).exists():
        raise FlockError(
            f"--out {root}: already holds a sweep; --resume continues it, or choose another --out"
        )
    if root.exists() and not root.is_dir():
        raise FlockError(f"--out {root}: is a file, not a folder")
    if root.is_dir() and any(root.iterdir()):
        raise FlockError(f"--out {root}: not empty and holds no {SWEEP_FILE}; choose an empty or new folder")


def write_sweep(sweep: Sweep) -> None:
    """Make the sweep folder and its ``sweep.json``."""
    try:
        sweep.root.mkdir(parents=True, exist_ok=True)
        write_atomic(sweep.root / SWEEP_FILE, json.dumps(sweep.to_json(), indent=2) + "\n")
    except OSError as exc:
        raise FlockError(f"--out {sweep.root}: cannot write ({exc.strerror})") from None


def run_sweep(
    sweep: Sweep,
    *,
    address: str | None = None,
    create: bool = False,
    log: Callable[[str], None] = lambda _msg: None,
    verbose: int = 0,
) -> dict[str, Any]:
    """Run (or continue) the sweep's trials on Ray Tune; returns each group's seeds' final scores.

    ``sweep`` comes from :func:`plan_sweep` (with ``create``: its folder, checked by
    :func:`check_new`, is written once Ray is reached) or :func:`read_sweep`. Raises :class:`FlockError` naming the first failed
    trial if any failed (the others finish first; ``--resume`` retries the failed ones).
    """
    statuses = {(g, s): trial_status(sweep, g, s) for g, s in sweep.trials}
    counts = {k: sum(v == k for v in statuses.values()) for k in ("kept", "resumes", "new")}
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")  # no TensorBoard/CSV files per trial
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # the legacy engine is silent at verbose=0
    start = time.perf_counter()
    with ray_session(address, log):
        from ray import tune

        if create:
            write_sweep(sweep)
        n_groups = len(sweep.groups)
        log(
            f"sweep {sweep.root}: {len(statuses)} trials ({n_groups} group{'s' * (n_groups != 1)} x "
            f"{len(sweep.seeds)} seed{'s' * (len(sweep.seeds) != 1)}) of --stage {sweep.stage}: "
            f"{counts['kept']} finished (kept), {counts['resumes']} resume from their checkpoints, "
            f"{counts['new']} to start"
        )

        trainable = tune.with_resources(
            tune.with_parameters(_ray_trainable, sweep={**sweep.to_json(), "root": str(sweep.root)}),
            {"cpu": 1},
        )
        storage = sweep.root / RAY_FOLDER
        experiment = storage / EXPERIMENT
        if tune.Tuner.can_restore(str(experiment)):
            tuner = tune.Tuner.restore(
                str(experiment), trainable, resume_unfinished=True, resume_errored=True
            )
        else:
            tuner = tune.Tuner(
                trainable,
                param_space={
                    "group": tune.grid_search(list(sweep.groups)),
                    "seed": tune.grid_search(list(sweep.seeds)),
                },
                tune_config=tune.TuneConfig(
                    num_samples=1, trial_name_creator=trial_name, trial_dirname_creator=trial_dirname
                ),
                run_config=tune.RunConfig(
                    name=EXPERIMENT,
                    storage_path=str(storage),
                    verbose=verbose,
                    callbacks=[progress_callback()],
                    failure_config=tune.FailureConfig(max_failures=0),
                ),
            )
        grid = tuner.fit()
        failed = []
        for result in grid:
            if result.error is not None:
                cfg = result.config or {}
                failed.append((cfg.get("group"), cfg.get("seed"), _error_line(result.error)))
    unfinished = [t for t in sweep.trials if not (sweep.run_folder(*t) / EVALUATION_FILE).is_file()]
    if unfinished and not failed:  # Tune stopped early (Ctrl-C): its state is saved
        raise FlockError(
            f"sweep stopped with {len(unfinished)} of {len(statuses)} trials unfinished; "
            f"flock sweep --resume --out {sweep.root} continues it"
        )
    if failed:
        group, seed, line = failed[0]
        more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
        raise FlockError(
            f"{len(failed)} of {len(statuses)} trials failed; {group}/seed_{seed}{more}: {line} "
            f"(the others are kept: --resume retries the failed ones)"
        )
    return summarize_sweep(sweep, counts, time.perf_counter() - start)


def summarize_sweep(
    sweep: Sweep, counts: dict[str, int] | None = None, seconds: float = 0.0
) -> dict[str, Any]:
    """Each group's seeds' final normalized scores and their mean, read from the run folders."""
    groups: dict[str, dict[str, Any]] = {}
    for group in sweep.groups:
        scores = {}
        for seed in sweep.seeds:
            path = sweep.run_folder(group, seed) / EVALUATION_FILE
            if path.is_file():
                scores[seed] = float(read_json(path)["normalized_score"])
        values = list(scores.values())
        groups[group] = {
            "seeds": list(scores),
            "scores": values,
            "mean": sum(values) / len(values) if values else float("nan"),
        }
    return {"root": str(sweep.root), "stage": sweep.stage, "groups": groups, "counts": counts or {},
            "seconds": seconds}  # fmt: skip
