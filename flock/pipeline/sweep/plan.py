"""What a sweep is: its options checked (:func:`plan_sweep`), its ``sweep.json``, and resuming it."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flock.config import Config, ConfigError, apply_overrides
from flock.config.seeds import SEED_FIELDS, check_seeds, seed_folder, with_seed
from flock.errors import FlockError
from flock.files import write_atomic
from flock.pipeline.common import resolve_config
from flock.pipeline.stages import SWEEP_PIPELINE
from flock.pipeline.sweep.grid import expand_grid, parse_grid

#: The version of ``sweep.json`` and the layout it describes; another one is refused.
FORMAT = 1
SWEEP_FILE = "sweep.json"
STAGES = ("bc", "offline", "online", "pipeline")
PIPELINE_STAGES = SWEEP_PIPELINE  # the plan's chain: bc, offline, online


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
        return seed_folder(self.root / group, seed)

    def trial_config(self, group: str, seed: int) -> Config:
        """The config of one trial: the sweep's, the group's overrides, then the seed."""
        return with_seed(apply_overrides(Config.from_dict(self.config), self.groups[group]), self.stage, seed)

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
    check_seeds(seed_list, f"--seeds {seed_list}")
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
