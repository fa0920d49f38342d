"""``flock data export --to minari``: a flock dataset as a Minari dataset (Minari 0.5, HDF5).

The Minari dataset holds every episode (observations ``(T+1, 11)`` float32,
actions, rewards, terminations, truncations, and the episode's seed), the
observation and action spaces, the env spec of ``flock/Flock-v0`` with the
dataset's own env config as keyword arguments (so ``recover_environment()``
builds the world the data came from), and ``ref_min_score`` / ``ref_max_score``:
the mean episodic reward of the random policy and of the Reynolds expert a* on
the evaluation worlds (:func:`flock.evaluate.reference_returns`).

Datasets live under ``MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``).
The dataset is written into a hidden staging folder there and renamed into
place, so a failed export leaves nothing half-written behind.

Minari is optional (``pip install 'flock[minari]'``) and imported only here,
inside :func:`export_minari`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import json
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from flock.config import Config
from flock.errors import FlockError

#: The Minari dataset id's namespace when none is given.
DEFAULT_NAMESPACE = "flock"
#: How to install what the export needs.
INSTALL_HINT = "pip install 'flock[minari]'"
#: Minari's storage format (the ``minari[hdf5]`` extra).
DATA_FORMAT = "hdf5"
DATASETS_PATH_VAR = "MINARI_DATASETS_PATH"
_ID_FORM = "(namespace/)name-vN, e.g. flock/expert-v0"


def _import_minari() -> Any:
    try:
        import minari
    except ImportError:
        raise FlockError(f"--to minari needs the minari package: {INSTALL_HINT}") from None
    if importlib.util.find_spec("h5py") is None:
        raise FlockError(f"--to minari needs h5py (Minari's {DATA_FORMAT} storage): {INSTALL_HINT}")
    return minari


def check_dataset_id(dataset_id: str) -> str | None:
    """Raise FlockError unless Minari accepts ``dataset_id``; returns its namespace (or None)."""
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        namespace, _, _ = parse_dataset_id(dataset_id)
    except (ValueError, TypeError):  # TypeError: Minari's parser fails so on an id without -vN
        raise FlockError(f"{dataset_id!r}: not a Minari dataset id; use {_ID_FORM}") from None
    return namespace


@contextlib.contextmanager
def _datasets_root(path: Path) -> Iterator[None]:
    """Point Minari at another datasets folder for the duration (it reads the variable at each call)."""
    old = os.environ.get(DATASETS_PATH_VAR)
    os.environ[DATASETS_PATH_VAR] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(DATASETS_PATH_VAR, None)
        else:
            os.environ[DATASETS_PATH_VAR] = old


def _dataset_config(infos: list[Any]) -> Config:
    """The env config shared by all shards (the metadata ``config`` key); FlockError if they differ."""

    def env_section(info: Any) -> dict[str, Any]:
        try:
            return json.loads(info.metadata["config"])["env"]
        except (KeyError, TypeError, ValueError):
            raise FlockError(f"{info.path}: metadata 'config' holds no env config") from None

    first = env_section(infos[0])
    for info in infos[1:]:
        if env_section(info) != first:
            raise FlockError(
                f"{info.path}: env config differs from {infos[0].path}'s; export one dataset at a time"
            )
    return Config.from_dict({"env": first})


def export_minari(path: str | Path, dataset_id: str | None = None, *, force: bool = False) -> Path:
    """Write the flock dataset at ``path`` as the Minari dataset ``dataset_id``; returns its folder.

    ``dataset_id`` must have Minari's form ``(namespace/)name-vN``; by default it is
    the flock dataset's id in the namespace ``flock`` (``flock-expert-v0`` gives
    ``flock/expert-v0``). An existing Minari dataset of that id is
    refused unless ``force``, which replaces it once the new one is complete.
    Raises FlockError on damaged or incomplete input, a dataset of several learners, a
    continuous-action dataset (``flock/FlockContinuous-v0`` does not exist yet), or a missing
    minari package.
    """
    minari = _import_minari()
    from minari.data_collector.episode_buffer import EpisodeBuffer
    from minari.namespace import create_namespace, list_local_namespaces
    from minari.storage import get_dataset_path

    from flock.data import dataset as fd

    infos = fd.scan(path)
    several = [i for i in infos if i.learners > 1]
    if several:
        raise FlockError(
            f"{several[0].path}: a dataset of {several[0].learners} learners; a Minari dataset holds one "
            "agent's episodes, so only datasets of one learner export to Minari"
        )
    continuous = [i for i in infos if i.action_kind != "discrete"]
    if continuous:
        raise FlockError(
            f"{continuous[0].path}: {continuous[0].action_kind} actions; their env flock/FlockContinuous-v0 "
            "does not exist yet, so only discrete datasets export to Minari for now"
        )
    if dataset_id is None:
        dataset_id = f"{DEFAULT_NAMESPACE}/{infos[0].dataset_id.removeprefix('flock-')}"
    namespace = check_dataset_id(dataset_id)
    cfg = _dataset_config(infos)
    # The stored observations are the 11 values, whatever env.observe_radii the data was generated with.
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, observe_radii=False))
    root = Path(get_dataset_path())
    final = _target(root, dataset_id, force)

    episodes = [ep for info in infos for ep in fd.iter_shard(info.path, world=False)]
    buffers = [
        EpisodeBuffer(
            seed=ep.seed,
            observations=ep.obs,
            actions=ep.actions,
            rewards=ep.rewards,
            terminations=ep.terminated,
            truncations=ep.truncated,
        )
        for ep in episodes
    ]
    stage = Path(tempfile.mkdtemp(prefix=".flock-export-", dir=root))  # hidden: Minari lists skip it
    try:
        with _datasets_root(stage), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Minari warns of every optional field left empty
            minari.create_dataset_from_buffers(dataset_id, buffers, **_minari_fields(cfg, infos, episodes))
        _install(stage / dataset_id, final, stage)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    if namespace is not None and namespace not in list_local_namespaces():
        create_namespace(namespace)
    return final


def _target(root: Path, dataset_id: str, force: bool) -> Path:
    """The Minari folder of ``dataset_id``; an existing one only with ``force``, and only a Minari dataset."""
    final = root / dataset_id
    if final.exists() or final.is_symlink():
        if not force:
            raise FlockError(f"Minari dataset {dataset_id} already exists ({final}); --force replaces it")
        if not (final / "data").is_dir():
            raise FlockError(f"{final}: exists and is not a Minari dataset; not replacing it")
    return final


def _minari_fields(cfg: Any, infos: list, episodes: list) -> dict[str, Any]:
    """What Minari records beside the episodes: the envs, the spaces, the reference scores, a description."""
    import gymnasium as gym

    from flock import ENV_ID
    from flock.envs.boids import action_space, observation_space
    from flock.evaluate import evaluation_seeds, reference_returns

    seeds = evaluation_seeds(cfg)
    random_r, expert_r = reference_returns(cfg, seeds)
    spec = dataclasses.replace(
        gym.spec(ENV_ID), kwargs=dataclasses.asdict(cfg.env), max_episode_steps=cfg.env.episode_steps
    )
    meta = infos[0].metadata
    policy = meta.get("behaviour_policy", "?")
    epsilon = float(meta.get("epsilon", 0) or 0)
    algorithm = policy if epsilon == 0 else f"{policy} with epsilon {epsilon:g}"
    steps = sum(ep.num_steps for ep in episodes)
    description = (
        f"flock dataset {infos[0].dataset_id}: {len(episodes)} episodes, {steps} steps of one agent among "
        f"Reynolds boids, behaviour policy {algorithm}, flock {meta.get('flock_version', '?')} "
        f"(commit {meta.get('git_commit') or 'unknown'}). ref_min_score / ref_max_score: mean episodic "
        f"reward of the random policy / the Reynolds expert a* on {len(seeds)} evaluation worlds "
        f"(seeds {seeds[0]}..{seeds[-1]})."
    )
    return dict(
        env=spec,
        eval_env=spec,
        algorithm_name=algorithm,
        author="flock",
        action_space=action_space(),
        observation_space=observation_space(cfg.env),
        ref_min_score=random_r,
        ref_max_score=expert_r,
        num_episodes_average_score=len(seeds),
        description=description,
        data_format=DATA_FORMAT,
        requirements=["flock"],
    )


def _install(made: Path, final: Path, stage: Path) -> None:
    """Move the finished dataset into place; a replaced one goes back if the move fails."""
    final.parent.mkdir(parents=True, exist_ok=True)
    old = None
    if final.exists():
        old = stage / ".replaced"
        final.rename(old)
    try:
        made.rename(final)
    except BaseException:
        if old is not None:
            old.rename(final)
        raise
