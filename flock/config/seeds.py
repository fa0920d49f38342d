"""What a training seed is, written once for every way flock runs seeds (docs/seeds_sweeps.md).

A stage's seeds train together as one ensemble (``flock train --seeds`` where the algorithm is
seed-batched), one after another (``--seeds`` otherwise), or one per trial of a Ray sweep
(``flock sweep``). In all three, seed k of a stage is the same run: the stage's config with its
seed fields set to k (:func:`with_seed`), written into the folder ``seed_<k>`` (:func:`seed_folder`),
which ``flock aggregate`` reads back (:func:`folder_seed`).
"""

from __future__ import annotations

import re
from pathlib import Path

from flock.config.load import Config, apply_overrides
from flock.errors import FlockError

#: The config fields that a seed sets, per stage; ``pipeline`` is a sweep's bc, offline and online chain.
SEED_FIELDS: dict[str, tuple[str, ...]] = {
    "bc": ("bc.seed",),
    "offline": ("offline.seed",),
    "online": ("online.seed",),
    "pipeline": ("bc.seed", "offline.seed", "online.seed"),
    "dagger": ("bc.seed",),  # its rounds clone with the bc driver
}

_FOLDER = re.compile(r"seed_(\d+)")


def check_seeds(seeds: list[int], given: str | None = None) -> list[int]:
    """``seeds`` when there are some, distinct and non-negative; otherwise one line that starts
    with ``given``, how the user wrote them (default ``seeds [...]``)."""
    given = given or f"seeds {list(seeds)}"
    if not seeds:
        raise FlockError(f"{given}: give at least one seed")
    if min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise FlockError(f"{given}: seeds must be distinct and >= 0")
    return list(seeds)


def with_seed(cfg: Config, stage: str, seed: int) -> Config:
    """The config of seed ``seed`` of ``stage``: ``cfg`` with the stage's seed fields set to it."""
    return apply_overrides(cfg, [f"{field}={seed}" for field in SEED_FIELDS[stage]])


def seed_folder(out: str | Path, seed: int) -> Path:
    """The run folder of seed ``seed`` under ``out``: ``out/seed_<seed>``."""
    return Path(out) / f"seed_{seed}"


def seed_folders(out: str | Path, seeds: list[int]) -> list[Path]:
    """The run folder of each of ``seeds`` under ``out``."""
    return [seed_folder(out, s) for s in seeds]


def folder_seed(path: str | Path) -> int | None:
    """The seed whose run folder ``path`` is (``.../seed_<k>``), or None for another name."""
    m = _FOLDER.fullmatch(Path(path).name)
    return int(m.group(1)) if m else None
