"""``flock data export --to minari``: the Minari dataset, its env, d3rlpy on it, and bad input.

Needs the optional extra (``pip install 'flock[minari]'``) and d3rlpy; the tests that
need them skip without them. Each test sets ``MINARI_DATASETS_PATH`` to a temporary folder.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.config import Config
from flock.data import dataset as fd

from support.rollouts import continuous_meta, continuous_rollout

runner = CliRunner()
ID = "flock/tiny-v0"


def invoke(*args: str | Path) -> object:
    return runner.invoke(app, [str(a) for a in args])


def assert_one_line_error(result: object, *needles: str) -> None:
    assert result.exit_code == 1, result.output
    err = result.stderr.strip()
    assert err.startswith("flock: error: ") and "\n" not in err, err
    assert "Traceback" not in result.output
    for needle in needles:
        assert needle in err, err


def listing(root: Path) -> list[str]:
    """Everything under ``root``, hidden staging folders included."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture
def minari() -> object:
    return pytest.importorskip("minari", reason="minari not installed: pip install 'flock[minari]'")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """6 expert episodes in 2 shards, written by ``flock generate`` where no params.yaml is found."""
    out = tmp_path_factory.mktemp("ds") / "tiny"
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path_factory.mktemp("cwd"))
        res = invoke(
            "generate",
            "--episodes",
            "6",
            "--shard-episodes",
            "3",
            "--out",
            out,
            "--no-record",
            "--no-progress",
        )
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory, dataset: Path) -> Path:
    """The Minari datasets folder after ``flock data export DATASET --to minari --out flock/tiny-v0``."""
    pytest.importorskip("minari", reason="minari not installed: pip install 'flock[minari]'")
    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        mp.chdir(tmp_path_factory.mktemp("cwd"))
        res = invoke("data", "export", dataset, "--to", "minari", "--out", ID)
    assert res.exit_code == 0, res.output
    assert res.stderr.strip() == str(root / ID)
    return root


@pytest.fixture(autouse=True)
def _where(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """No ./params.yaml; Minari datasets in a fresh temporary folder unless a test points elsewhere."""
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
    root = tmp_path_factory.mktemp("minari-root")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.fixture
def loaded(minari: object, exported: Path, monkeypatch: pytest.MonkeyPatch) -> object:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(exported))
    return minari.load_dataset(ID)


# -- the dataset ----------------------------------------------------------------------------------


def test_episodes_equal_flocks_own_loader(loaded: object, dataset: Path) -> None:
    want = list(fd.iter_episodes(dataset, world=False))
    got = list(loaded.iterate_episodes())
    assert loaded.total_episodes == len(got) == len(want) == 6
    assert loaded.total_steps == sum(e.num_steps for e in want) == 300
    for g, w in zip(got, want, strict=True):
        assert g.observations.shape == (51, 11) and g.observations.dtype == np.float32
        np.testing.assert_array_equal(g.observations, w.obs)
        np.testing.assert_array_equal(g.actions, w.actions)
        np.testing.assert_array_equal(g.rewards, w.rewards)
        np.testing.assert_array_equal(g.terminations, w.terminated)
        np.testing.assert_array_equal(g.truncations, w.truncated)
    tr = fd.load(dataset)
    np.testing.assert_array_equal(np.concatenate([g.observations[:-1] for g in got]), tr.obs)
    np.testing.assert_array_equal(np.concatenate([g.observations[1:] for g in got]), tr.next_obs)
    np.testing.assert_array_equal(np.concatenate([g.actions for g in got]), tr.actions)
    np.testing.assert_array_equal(np.concatenate([g.rewards for g in got]), tr.rewards)


def test_spaces_spec_and_reference_scores(loaded: object, dataset: Path) -> None:
    from gymnasium import spaces

    from flock.envs.boids import action_space, observation_space
    from flock.evaluate import evaluation_seeds, reference_returns

    env_cfg = json.loads(fd.scan(dataset)[0].metadata["config"])["env"]
    cfg = Config.from_dict({"env": env_cfg})
    assert loaded.action_space == action_space() == spaces.Discrete(9)
    assert loaded.observation_space == observation_space(cfg.env)
    assert loaded.spec.env_spec.id == "flock/Flock-v0"
    assert loaded.spec.env_spec.kwargs == env_cfg
    assert loaded.spec.env_spec.max_episode_steps == 50
    meta = loaded.storage.metadata
    random_r, expert_r = reference_returns(cfg, evaluation_seeds(cfg))
    assert meta["ref_min_score"] == pytest.approx(random_r)
    assert meta["ref_max_score"] == pytest.approx(expert_r)
    assert meta["ref_min_score"] < meta["ref_max_score"]
    assert meta["num_episodes_average_score"] == cfg.evaluate.episodes
    assert meta["dataset_id"] == ID and meta["data_format"] == "hdf5"


def test_recovered_environment_replays_the_episodes(loaded: object, dataset: Path) -> None:
    from flock.envs.boids import FlockEnv

    env = loaded.recover_environment()
    assert isinstance(env.unwrapped, FlockEnv)
    for stored, ep in zip(fd.iter_episodes(dataset, world=False), loaded.iterate_episodes(), strict=True):
        obs, _ = env.reset(seed=stored.seed)
        np.testing.assert_array_equal(obs, ep.observations[0])
        for t in range(5):
            obs, reward, terminated, truncated, _ = env.step(int(ep.actions[t]))
            np.testing.assert_allclose(obs, ep.observations[t + 1], rtol=1e-6, atol=1e-5)
            assert reward == pytest.approx(ep.rewards[t], rel=1e-6, abs=1e-6)
            assert not terminated and not truncated
    env.close()


def test_d3rlpy_trains_on_it(loaded: object) -> None:
    d3rlpy = pytest.importorskip("d3rlpy", reason="d3rlpy not installed (pip install --no-deps d3rlpy)")
    import torch

    torch.set_num_threads(1)
    # d3rlpy 2.8.1's own reader (d3rlpy.datasets.get_minari) concatenates Minari's T+1
    # observations against T actions, which shifts every episode after the first: build
    # the dataset from the episodes' arrays instead, dropping each final observation.
    eps = list(loaded.iterate_episodes())
    data = d3rlpy.dataset.MDPDataset(
        observations=np.concatenate([e.observations[:-1] for e in eps]),
        actions=np.concatenate([e.actions for e in eps]),
        rewards=np.concatenate([e.rewards for e in eps]).astype(np.float32),
        terminals=np.concatenate([e.terminations for e in eps]).astype(np.float32),
        timeouts=np.concatenate([e.truncations for e in eps]).astype(np.float32),
        action_space=d3rlpy.ActionSpace.DISCRETE,
        action_size=int(loaded.action_space.n),
    )
    assert data.size() == 6
    for d, e in zip(data.episodes, eps, strict=True):  # aligned: each episode's own steps
        np.testing.assert_array_equal(d.observations, e.observations[:-1])
        np.testing.assert_array_equal(d.actions.ravel(), e.actions)
    cql = d3rlpy.algos.DiscreteCQLConfig(batch_size=32).create(device="cpu:0")
    results = cql.fit(
        data,
        n_steps=200,
        n_steps_per_epoch=100,
        show_progress=False,
        logger_adapter=d3rlpy.logging.NoopAdapterFactory(),
    )
    assert len(results) == 2 and all(np.isfinite(v) for _, m in results for v in m.values())
    actions = cql.predict(eps[0].observations[:10])
    assert actions.shape == (10,) and ((actions >= 0) & (actions < 9)).all()


# -- refusals ----------------------------------------------------------------------------------


def test_without_minari_names_the_extra(dataset: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "minari", None)  # `import minari` raises ImportError
    res = invoke("data", "export", dataset, "--to", "minari", "--out", ID)
    assert_one_line_error(res, "pip install 'flock[minari]'")


def test_existing_dataset_is_refused_unless_force(minari: object, dataset: Path, _where: Path) -> None:
    assert invoke("data", "export", dataset, "--to", "minari", "--out", ID).exit_code == 0
    data = _where / ID / "data" / "main_data.hdf5"
    before = data.read_bytes()
    assert_one_line_error(
        invoke("data", "export", dataset, "--to", "minari", "--out", ID), ID, "already exists", "--force"
    )
    assert data.read_bytes() == before
    res = invoke("data", "export", dataset, "--to", "minari", "--out", ID, "--force")
    assert res.exit_code == 0, res.output
    assert minari.load_dataset(ID).total_episodes == 6
    assert [p.name for p in _where.iterdir()] == ["flock"]  # no staging folder left behind


def test_default_id_is_the_datasets_own(minari: object, dataset: Path, _where: Path) -> None:
    res = invoke("data", "export", dataset, "--to", "minari")
    assert res.exit_code == 0, res.output
    assert res.stderr.strip() == str(_where / "flock" / "expert-v0")
    assert "flock/expert-v0" in minari.list_local_datasets()


@pytest.mark.parametrize("name", ["tiny", "flock/tiny", "flock/tiny-v", "../tiny-v0", "/tiny-v0", "a b-v0"])
def test_names_minari_rejects(minari: object, dataset: Path, _where: Path, name: str) -> None:
    assert_one_line_error(
        invoke("data", "export", dataset, "--to", "minari", "--out", name), "not a Minari dataset id"
    )
    assert listing(_where) == []


def test_missing_damaged_and_incomplete_datasets(
    minari: object, dataset: Path, _where: Path, tmp_path: Path
) -> None:
    assert_one_line_error(
        invoke("data", "export", tmp_path / "nope", "--to", "minari", "--out", ID), "no such file"
    )
    cut = tmp_path / "cut"
    shutil.copytree(dataset, cut)
    shard = cut / fd.shard_name(1)
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])
    assert_one_line_error(invoke("data", "export", cut, "--to", "minari", "--out", ID), str(shard))
    (cut / fd.shard_name(1)).unlink()
    assert_one_line_error(invoke("data", "export", cut, "--to", "minari", "--out", ID), "incomplete dataset")
    assert listing(_where) == []


def test_continuous_dataset_is_refused(minari: object, _where: Path, tmp_path: Path) -> None:
    roll = continuous_rollout(2)
    meta = continuous_meta(
        config=json.dumps({"env": {}}), episodes_total=2, shard_episodes=2, num_shards=1, shard_index=0
    )
    folder = tmp_path / "cont"
    folder.mkdir()
    fd.write_shard(folder / fd.shard_name(0), [(0, roll)], meta)
    assert fd.scan(folder)[0].action_kind == "continuous"
    assert_one_line_error(
        invoke("data", "export", folder, "--to", "minari", "--out", ID),
        "FlockContinuous-v0",
        "does not exist",
    )
    assert listing(_where) == []


def test_failed_write_leaves_nothing_and_keeps_the_old(
    minari: object, dataset: Path, _where: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert invoke("data", "export", dataset, "--to", "minari", "--out", ID).exit_code == 0
    before = listing(_where)
    real = minari.create_dataset_from_buffers

    def half_then_fail(dataset_id: str, buffer: list, **kw: object) -> None:
        real(dataset_id, buffer[:2], **kw)
        raise OSError("No space left on device")

    monkeypatch.setattr(minari, "create_dataset_from_buffers", half_then_fail)
    res = invoke("data", "export", dataset, "--to", "minari", "--out", "flock/other-v0")
    assert_one_line_error(res, "No space left on device")
    assert listing(_where) == before
    res = invoke("data", "export", dataset, "--to", "minari", "--out", ID, "--force")
    assert_one_line_error(res, "No space left on device")
    assert listing(_where) == before
    assert minari.load_dataset(ID).total_episodes == 6


def test_world_and_force_flags_belong_to_their_formats(dataset: Path) -> None:
    assert_one_line_error(invoke("data", "export", dataset, "--to", "minari", "--world"), "--world")
    assert_one_line_error(invoke("data", "export", dataset, "--to", "csv", "--force"), "--force")
    assert_one_line_error(invoke("data", "export", dataset, "--to", "xlsx"), "--to xlsx", "minari")
