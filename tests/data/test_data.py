"""The MCAP dataset format: round trip, generic decoding, the loader, and every kind of bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from flock.config import Config, GenerateConfig
from flock.data import dataset as fd
from flock.errors import FlockError
from flock.pipeline.generate import generate
from flock.rollout import ExpertPolicy, rollout

from support.paths import FIXTURES
from support.rollouts import continuous_meta, continuous_rollout

EPISODES, SHARD, BATCH, SEED = 7, 3, 2, 11


def small_config(**generate_kw: object) -> Config:
    kw = dict(episodes=EPISODES, shard_episodes=SHARD, batch_worlds=BATCH, seed=SEED)
    kw.update(generate_kw)
    return Config(generate=GenerateConfig(**kw))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "expert"
    generate(small_config(), out, progress=False)
    return out


@pytest.fixture(scope="module")
def reference() -> object:
    """The same episodes rolled out directly, in one batch."""
    return rollout(ExpertPolicy(), list(range(SEED, SEED + EPISODES)), Config().env, label_continuous=True)


def copy_dataset(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# -- round trip ------------------------------------------------------------------


def test_shards_hold_the_planned_episodes(dataset: Path) -> None:
    files = sorted(dataset.glob("*.mcap"))
    assert [f.name for f in files] == ["shard-00000.mcap", "shard-00001.mcap", "shard-00002.mcap"]
    infos = [fd.read_shard_info(f) for f in files]
    assert [(i.first_episode, i.num_episodes) for i in infos] == [(0, 3), (3, 3), (6, 1)]
    meta = infos[0].metadata
    assert meta["dataset_id"] == "flock-expert-v0"
    assert meta["schema_version"] == str(fd.SCHEMA_VERSION)
    assert json.loads(meta["config"])["generate"]["seed"] == SEED
    assert set(json.loads(meta["config"])) == {"env", "generate"}
    assert set(fd.DATASET_KEYS + fd.SHARD_KEYS) <= set(meta)
    assert "time" not in " ".join(k for k in meta if k != "log_time")  # no wall clock anywhere


def test_load_matches_the_rollout(dataset: Path, reference) -> None:
    r = reference
    tr = fd.load(dataset)
    t = r.num_steps
    assert len(tr) == EPISODES * t and tr.num_episodes == EPISODES

    def flat(x: np.ndarray) -> np.ndarray:  # (T, E, ...) -> (E*T, ...) episode-major
        return np.swapaxes(x, 0, 1).reshape(-1, *x.shape[2:])

    np.testing.assert_array_equal(tr.obs, flat(r.obs[:-1]))
    np.testing.assert_array_equal(tr.next_obs, flat(r.obs[1:]))
    np.testing.assert_array_equal(tr.actions, flat(r.actions))
    np.testing.assert_array_equal(tr.expert_actions, flat(r.expert_actions))
    np.testing.assert_array_equal(tr.reynolds_velocity, flat(r.reynolds_velocity))
    np.testing.assert_array_equal(tr.rewards, flat(r.rewards))
    np.testing.assert_array_equal(tr.eps_f, flat(r.eps_f))
    np.testing.assert_array_equal(tr.eps_g, flat(r.eps_g))
    np.testing.assert_array_equal(tr.episode, np.repeat(np.arange(EPISODES), t))
    np.testing.assert_array_equal(tr.step, np.tile(np.arange(t), EPISODES))
    assert not tr.terminated.any()
    np.testing.assert_array_equal(tr.truncated, tr.step == t - 1)
    assert tr.obs.dtype == np.float32 and tr.actions.dtype == np.int64 and tr.rewards.dtype == np.float64


def test_load_rollout_is_the_rollout(dataset: Path, reference) -> None:
    back = fd.load_rollout(dataset)
    for name in ("seeds", "obs", "actions", "expert_actions", "reynolds_velocity", "rewards", "eps_f", "eps_g",
                 "positions", "velocities"):  # fmt: skip
        np.testing.assert_array_equal(getattr(back, name), getattr(reference, name), err_msg=name)
    some = fd.load_rollout(dataset, episodes=[5, 1])
    np.testing.assert_array_equal(some.positions, reference.positions[:, [5, 1]])
    np.testing.assert_array_equal(some.seeds, [SEED + 5, SEED + 1])
    with pytest.raises(FlockError, match="episode 99 is not in"):
        fd.load_rollout(dataset, episodes=[1, 99])


def test_iter_episodes_carries_world_and_seed(dataset: Path, reference) -> None:
    eps = list(fd.iter_episodes(dataset))
    assert [e.episode for e in eps] == list(range(EPISODES))
    e = eps[4]
    assert e.seed == SEED + 4
    assert e.positions.shape == (51, 10, 2) and e.velocities.shape == (51, 10, 2)
    np.testing.assert_array_equal(e.velocities, reference.velocities[:, 4])
    assert e.episode_return == pytest.approx(e.rewards.sum(), abs=1e-9)
    light = next(fd.iter_episodes(dataset, world=False))
    assert light.positions.size == 0 and light.obs.shape == (51, 11)


def test_to_torch(dataset: Path) -> None:
    import torch

    tr = fd.load(dataset)
    tt = tr.to_torch()
    assert tt["obs"].dtype == torch.float32 and tt["obs"].shape == (len(tr), 11)
    assert tt["rewards"].dtype == torch.float32 and tt["actions"].dtype == torch.int64
    assert tt["truncated"].dtype == torch.bool
    np.testing.assert_array_equal(tt["expert_actions"].numpy(), tr.expert_actions)
    assert fd.load(dataset).to_torch(float_dtype=torch.float64)["rewards"].dtype == torch.float64


def test_split_by_episode(dataset: Path) -> None:
    train, val = fd.load(dataset, val_fraction=0.3, seed=1)
    assert len(train) + len(val) == EPISODES * 50
    tr_eps, va_eps = set(train.episode.tolist()), set(val.episode.tolist())
    assert not tr_eps & va_eps and tr_eps | va_eps == set(range(EPISODES))
    assert len(va_eps) == 2  # round(0.3 * 7)
    again = fd.load(dataset, val_fraction=0.3, seed=1)[1]
    np.testing.assert_array_equal(again.episode, val.episode)
    others = {
        tuple(sorted(set(fd.load(dataset, val_fraction=0.3, seed=s)[1].episode.tolist()))) for s in range(6)
    }
    assert len(others) > 1
    with pytest.raises(ValueError, match="val_fraction"):
        fd.load(dataset, val_fraction=1.0)
    with pytest.raises(FlockError, match="no training episode"):
        fd.load(dataset / "shard-00002.mcap", val_fraction=0.5)


# -- the wire format -------------------------------------------------------------------


def test_varints_round_trip() -> None:
    rng = np.random.default_rng(0)
    for values in (
        np.arange(9),
        rng.integers(0, 2**32, 50),
        np.array([0, 127, 128, 300, 2**31]),
        np.zeros(0),
    ):
        np.testing.assert_array_equal(
            fd._decode_varints(fd._encode_varints(values)), values.astype(np.uint64)
        )
    with pytest.raises(ValueError):
        fd._decode_varints(b"\x80")


def test_encoding_is_what_protobuf_writes(reference) -> None:
    """Our column-wise encoder produces exactly the bytes of protobuf's own serializer."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    pool.Add(descriptor_pb2.FileDescriptorSet.FromString(fd.schema_data()).file[0])
    episode_cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(fd.SCHEMA_NAME))
    world_cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(fd.WORLD_SCHEMA_NAME))
    r = reference
    ours = fd._episode_messages(3, r)[2]
    t = r.num_steps
    theirs = episode_cls(
        episode=5,
        seed=int(r.seeds[2]),
        num_steps=t,
        obs_dim=11,
        obs=r.obs[:, 2].ravel().tolist(),
        action=r.actions[:, 2].tolist(),
        expert_action=r.expert_actions[:, 2].tolist(),
        reynolds_velocity=r.reynolds_velocity[:, 2].ravel().tolist(),
        expert_velocity=r.expert_velocity[:, 2].ravel().tolist(),
        radii=r.radii[:, 2].ravel().tolist(),
        reward=r.rewards[:, 2].tolist(),
        eps_f=r.eps_f[:, 2].tolist(),
        eps_g=r.eps_g[:, 2].tolist(),
        terminated=[False] * t,
        truncated=[False] * (t - 1) + [True],
        step=list(range(t)),
        episode_return=float(r.returns[2]),
    ).SerializeToString(deterministic=True)
    assert ours == theirs
    world = world_cls(
        episode=5,
        seed=int(r.seeds[2]),
        num_steps=t,
        num_members=10,
        positions=r.positions[:, 2].ravel().tolist(),
        velocities=r.velocities[:, 2].ravel().tolist(),
    ).SerializeToString(deterministic=True)
    assert fd._world_messages(3, r)[2] == world


def test_continuous_encoding_is_what_protobuf_writes() -> None:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    pool.Add(descriptor_pb2.FileDescriptorSet.FromString(fd.schema_data()).file[0])
    episode_cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(fd.SCHEMA_NAME))
    r = continuous_rollout(2, seed=3)
    t = r.num_steps
    theirs = episode_cls(
        episode=1,
        seed=int(r.seeds[1]),
        num_steps=t,
        obs_dim=11,
        obs=r.obs[:, 1].ravel().tolist(),
        expert_action=r.expert_actions[:, 1].tolist(),
        reynolds_velocity=r.reynolds_velocity[:, 1].ravel().tolist(),
        reward=r.rewards[:, 1].tolist(),
        eps_f=r.eps_f[:, 1].tolist(),
        eps_g=r.eps_g[:, 1].tolist(),
        terminated=[False] * t,
        truncated=[False] * (t - 1) + [True],
        step=list(range(t)),
        episode_return=float(r.returns[1]),
        action_velocity=r.actions[:, 1].ravel().tolist(),
        expert_velocity=r.expert_velocity[:, 1].ravel().tolist(),
        radii=r.radii[:, 1].ravel().tolist(),
    ).SerializeToString(deterministic=True)
    assert fd._episode_messages(0, r)[1] == theirs


GENERIC_READER = textwrap.dedent(
    """
    import json, sys
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    out = {"topics": {}, "rewards": [], "positions0": None, "meta": None, "docs": []}
    for path in sys.argv[1:]:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
                out["topics"][channel.topic] = out["topics"].get(channel.topic, 0) + 1
                if channel.topic == "/flock/episodes":
                    out["rewards"].append(list(decoded.reward))
                    assert len(decoded.obs) == (decoded.num_steps + 1) * 11
                    assert message.log_time == decoded.episode * decoded.num_steps * 10**9
                elif out["positions0"] is None:
                    out["positions0"] = list(decoded.positions)
                if not out["docs"]:
                    fds = FileDescriptorSet.FromString(schema.data)
                    out["docs"] = [loc.leading_comments for loc in fds.file[0].source_code_info.location]
            out["meta"] = [dict(m.metadata) for m in reader.iter_metadata()][0]
    out["flock_imported"] = any(m == "flock" or m.startswith("flock.") for m in sys.modules)
    print(json.dumps(out))
    """
)


def test_a_generic_mcap_reader_decodes_everything_without_flock(dataset: Path, reference) -> None:
    files = sorted(str(p) for p in dataset.glob("*.mcap"))
    res = subprocess.run(
        [sys.executable, "-c", GENERIC_READER, *files], capture_output=True, text=True, check=True, cwd="/"
    )
    out = json.loads(res.stdout)
    assert out["flock_imported"] is False
    assert out["topics"] == {"/flock/episodes": EPISODES, "/flock/world": EPISODES}
    np.testing.assert_array_equal(np.array(out["rewards"]), reference.rewards.T)
    np.testing.assert_array_equal(np.array(out["positions0"]), reference.positions[:, 0].ravel())
    assert out["meta"]["dataset_id"] == "flock-expert-v0"
    docs = " ".join(out["docs"])
    assert "world units/step" in docs and "(T+1, N, 2)" in docs and "log_time" in docs
    assert len(out["docs"]) == 2 + len(fd._EPISODE_FIELDS) + len(fd._WORLD_FIELDS)


# -- bad input ---------------------------------------------------------------------------


def test_missing_path_and_empty_folder(tmp_path: Path) -> None:
    with pytest.raises(FlockError, match=r"nope: no such file or folder"):
        fd.load(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FlockError, match=r"empty: no \*\.mcap shards"):
        fd.load(tmp_path / "empty")
    with pytest.raises(FlockError, match="no dataset path"):
        fd.load([])


def test_truncated_file_says_how_much_is_readable(dataset: Path, tmp_path: Path) -> None:
    ds = copy_dataset(dataset, tmp_path / "ds")
    shard = ds / "shard-00001.mcap"
    raw = shard.read_bytes()
    shard.write_bytes(raw[: len(raw) * 2 // 3])
    with pytest.raises(FlockError) as err:
        fd.load(ds)
    msg = str(err.value)
    assert msg.startswith(f"{shard}: damaged (truncated") and "of 3 episodes readable" in msg
    readable = int(msg.split("): ")[1].split(" of")[0])
    assert 0 <= readable <= 3
    ep, world, expected = fd.recover_count(shard)
    assert (ep, expected) == (readable, 3) and world <= ep


def test_corrupt_chunk_is_found(dataset: Path, tmp_path: Path) -> None:
    ds = copy_dataset(dataset, tmp_path / "ds")
    shard = ds / "shard-00000.mcap"
    raw = bytearray(shard.read_bytes())
    start = raw.index(b"(\xb5/\xfd")  # the first zstd frame: the episode messages
    for k in range(40, 60):
        raw[start + k] ^= 0xFF
    shard.write_bytes(bytes(raw))
    with pytest.raises(FlockError, match=r"shard-00000\.mcap: damaged \(.*\): 0 of 3 episodes readable"):
        fd.load(ds)
    results = fd.check(ds)
    assert [r.ok for r in results] == [False, True, True]
    assert "episodes readable" in results[0].message


def test_not_mcap_and_not_flock(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello, this is not an MCAP file at all")
    with pytest.raises(FlockError, match=r"junk\.mcap: not an MCAP file"):
        fd.load(junk)
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(b"\x89M")
    with pytest.raises(FlockError, match=r"tiny\.mcap: not an MCAP file"):
        fd.load(tiny)
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with open(other, "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    with pytest.raises(FlockError, match=r"other\.mcap: not a flock dataset"):
        fd.load(other)


def test_other_schema_version(reference, tmp_path: Path) -> None:
    meta = {k: "1" for k in fd.DATASET_KEYS} | {"schema_version": 5, "config": "{}", "shard_index": 0}
    path = fd.write_shard(tmp_path / "v5.mcap", [(0, reference)], meta)
    with pytest.raises(
        FlockError,
        match=r"^\S*v5\.mcap: dataset schema version 5; this flock reads versions 1, 2, 3, 4 \(a newer flock wrote it",
    ) as exc:
        fd.load(path)
    assert "\n" not in str(exc.value)
    meta["schema_version"] = 0
    path = fd.write_shard(tmp_path / "v0.mcap", [(0, reference)], meta)
    with pytest.raises(
        FlockError, match=r"v0\.mcap: dataset schema version 0; this flock reads versions 1, 2, 3, 4$"
    ):
        fd.check(path)[0].ok or fd.load(path)


# -- version 1, written by the flock of before version 2 -------------------------------------

V1 = FIXTURES / "dataset-v1"


def v1_expected() -> dict[str, np.ndarray]:
    """What the flock that wrote the version-1 fixture read back from it (saved with the fixture)."""
    with np.load(V1.with_name("dataset-v1-expected.npz")) as z:
        return dict(z)


def assert_same(got: object, expected: dict[str, np.ndarray], prefix: str, old: bool = True) -> None:
    from dataclasses import fields

    names = [f.name for f in fields(got) if f.name not in ("path", "learner")]  # type: ignore[arg-type]
    assert (np.asarray(getattr(got, "learner", 0)) == 0).all()  # schema version 4: one learner, learner 0
    # a*_c and the radii (schema version 3) are not in the version-1 fixture: read from it as NaN
    # and as the config's radii, written now
    later = {"expert_velocity", "radii"}
    assert sorted(set(names) - later) == sorted(k.removeprefix(prefix) for k in expected if k.startswith(prefix))
    a = np.asarray(got.expert_velocity)
    assert a.dtype == np.float64 and a.shape[-1] == 2
    assert np.isnan(a).all() if old else np.isfinite(a).all() and np.abs(a).max() <= 1
    radii = np.asarray(got.radii)
    assert radii.dtype == np.float64 and radii.shape[-1] == 2 and (radii == [3.0, 10.0]).all()
    for name in set(names) - later:
        a, b = np.asarray(getattr(got, name)), expected[prefix + name]
        assert a.dtype == b.dtype and a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_version_1_datasets_still_read() -> None:
    expected = v1_expected()
    infos = fd.scan(V1)
    assert [(i.schema_version, i.action_kind) for i in infos] == [(1, "discrete")] * 2
    tr = fd.load(V1)
    assert tr.action_kind == "discrete"
    assert_same(tr, expected, "load.")
    eps = list(fd.iter_episodes(V1))
    assert [e.episode for e in eps] == [0, 1, 2, 3]
    for e in eps:
        assert_same(e, expected, f"ep{e.episode}.")
    assert_same(fd.load_rollout(V1), expected, "rollout.")
    assert all(r.ok for r in fd.check(V1))
    before = json.loads(V1.with_name("dataset-v1-summary.json").read_text())
    now = fd.summarize(V1)
    assert now["action_kind"] == "discrete" and now["datasets"][0]["action_kind"] == "discrete"
    now["datasets"][0].pop("action_kind")
    assert now["learners"] == now["datasets"][0].pop("num_learners") == 1
    assert {k: v for k, v in now.items() if k not in ("action_kind", "learners")} == before


def test_version_1_exports_the_same_table() -> None:
    import pandas as pd

    before = pd.read_parquet(V1.with_name("dataset-v1-dataframe.parquet"))
    now = fd.to_dataframe(V1, world=True)
    assert list(now.columns) == fd.dataframe_columns("discrete", members=10)
    later = ["expert_vx", "expert_vy", "inner_radius", "outer_radius"]  # schema version 3
    assert now[later[:2]].isna().all().all()  # a*_c: NaN in a version-1 dataset; radii: the config's
    assert (now["inner_radius"] == 3.0).all() and (now["outer_radius"] == 10.0).all()
    assert (now["learner"] == 0).all()  # schema version 4
    pd.testing.assert_frame_equal(now.drop(columns=[*later, "learner"]), before)


def test_generate_still_writes_the_version_1_content(tmp_path: Path) -> None:
    """The command that wrote the fixture, run today: the same arrays, in a version-2 dataset."""
    cfg = Config(generate=GenerateConfig(episodes=4, shard_episodes=2, batch_worlds=4, epsilon=0.3))
    out = tmp_path / "now"
    generate(cfg, out, progress=False, dataset_id="flock-expert-eps0.3-v0")
    assert [i.schema_version for i in fd.scan(out)] == [fd.SCHEMA_VERSION] * 2
    expected = v1_expected()
    assert_same(fd.load(out), expected, "load.", old=False)
    for e in fd.iter_episodes(out):
        assert_same(e, expected, f"ep{e.episode}.", old=False)
    old, new = (
        fd.read_shard_info(V1 / "shard-00000.mcap").metadata,
        fd.read_shard_info(out / "shard-00000.mcap").metadata,
    )
    changed = {k for k in old.keys() | new.keys() if old.get(k) != new.get(k)}
    assert changed <= {"schema_version", "action_kind", "num_learners", "git_commit", "flock_version", "config"}
    old_cfg, new_cfg = json.loads(old["config"]), json.loads(new["config"])
    assert new_cfg["generate"].pop("actions") == "discrete"  # the settings added since
    assert new_cfg["env"].pop("radii") == "fixed"
    assert new_cfg["env"].pop("observe_radii") is False
    assert new_cfg["env"].pop("learners") == 1
    assert (new_cfg["env"].pop("inner_radius_range"), new_cfg["env"].pop("outer_radius_range")) == (
        [2.0, 4.0],
        [6.0, 14.0],
    )
    assert old_cfg == new_cfg


# -- continuous actions ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def continuous(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    """A folder of two continuous shards (3 + 2 episodes) and the rollouts written into it."""
    out = tmp_path_factory.mktemp("cont")
    parts = [continuous_rollout(3, seed=1), continuous_rollout(2, seed=2)]
    meta = continuous_meta(episodes_total=5, shard_episodes=3, num_shards=2)
    fd.write_shard(out / fd.shard_name(0), [(0, parts[0])], {**meta, "shard_index": 0})
    fd.write_shard(out / fd.shard_name(1), [(3, parts[1])], {**meta, "shard_index": 1})
    return out, parts


def test_continuous_round_trip_is_exact(continuous) -> None:
    from dataclasses import fields

    from flock import records

    out, parts = continuous
    assert [i.action_kind for i in fd.scan(out)] == ["continuous"] * 2
    eps = list(fd.iter_episodes(out))
    want = records.rollout_to_episodes(parts[0]) + records.rollout_to_episodes(parts[1], first_episode=3)
    for got, exp in zip(eps, want, strict=True):
        assert got.action_kind == "continuous" and got.actions.dtype == np.float32
        for f in fields(exp):
            if f.name != "path":
                a, b = getattr(got, f.name), getattr(exp, f.name)
                assert np.asarray(a).dtype == np.asarray(b).dtype, f.name
                np.testing.assert_array_equal(a, b, err_msg=f.name)
    tr = fd.load(out)
    ref = records.episodes_to_transitions(want)
    for f in fields(ref):
        np.testing.assert_array_equal(getattr(tr, f.name), getattr(ref, f.name), err_msg=f.name)
    assert tr.actions.shape == (250, 2) and tr.actions.dtype == np.float32
    back = fd.load_rollout(out, episodes=[4, 0])
    np.testing.assert_array_equal(back.actions, np.stack([parts[1].actions[:, 1], parts[0].actions[:, 0]], 1))
    assert back.action_kind == "continuous"
    import torch

    assert tr.to_torch()["actions"].shape == (250, 2)
    assert tr.to_torch()["actions"].dtype == torch.float32


def test_a_real_continuous_rollout_round_trips(tmp_path: Path) -> None:
    from flock.rollout import StatelessPolicy

    class Wobble(StatelessPolicy):
        name, action_kind = "wobble", "continuous"

        def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
            return np.stack([np.sin(obs[:, 0]), np.cos(obs[:, 1]) * 1.5], 1)

    r = rollout(Wobble(), [1, 2])
    path = fd.write_shard(tmp_path / "real.mcap", [(0, r)], continuous_meta(shard_index=0))
    back = fd.load_rollout(path)
    for name in ("seeds", "obs", "actions", "expert_actions", "reynolds_velocity", "rewards", "positions"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name), err_msg=name)
    assert back.actions.dtype == np.float32 and np.abs(back.actions).max() == 1.0


def test_continuous_metadata_summary_check_and_export(continuous, tmp_path: Path) -> None:
    out, parts = continuous
    meta = fd.read_shard_info(out / fd.shard_name(0)).metadata
    assert meta["schema_version"] == str(fd.SCHEMA_VERSION) and meta["action_kind"] == "continuous"
    assert all(r.ok for r in fd.check(out))
    s = fd.summarize(out)
    v = np.concatenate([p.actions.swapaxes(0, 1).reshape(-1, 2) for p in parts]).astype(np.float64)
    assert s["action_kind"] == "continuous" and s["action_histogram"] == [] and s["steps"] == 250
    np.testing.assert_allclose(s["action_velocity_mean"], v.mean(0), rtol=1e-12)
    np.testing.assert_allclose(s["action_velocity_std"], v.std(0), rtol=1e-12)
    from flock.records import nearest_discrete

    expert = np.concatenate([p.expert_actions.T.reshape(-1) for p in parts])
    assert s["expert_agreement"] == pytest.approx((nearest_discrete(v) == expert).mean())
    assert sum(s["expert_action_histogram"]) == 250 and s["datasets"][0]["action_kind"] == "continuous"
    df = fd.to_dataframe(out, world=True)
    assert list(df.columns) == fd.dataframe_columns("continuous", members=10)
    np.testing.assert_array_equal(df["action_vy"].to_numpy(), v[:, 1].astype(np.float32))
    written = fd.export(out, tmp_path / "c.csv", "csv")
    assert written.read_text().splitlines()[0].count("action_v") == 2


def test_kinds_do_not_mix(continuous, dataset: Path) -> None:
    out, parts = continuous
    with pytest.raises(FlockError, match="continuous actions, but .* holds discrete ones"):
        fd.load([out, dataset])
    with pytest.raises(FlockError, match="continuous actions, but"):
        fd.summarize([dataset, out])
    with pytest.raises(ValueError, match="mix continuous and discrete|mix discrete and continuous"):
        fd.write_shard(Path("/nonexistent/x.mcap"), [(0, parts[0]), (3, fd.load_rollout(dataset))], {})
    with pytest.raises(ValueError, match="metadata says discrete actions"):
        fd.write_shard(Path("/nonexistent/x.mcap"), [(0, parts[0])], {"action_kind": "discrete"})


def test_continuous_damage_is_reported(tmp_path: Path) -> None:
    import copy

    r = continuous_rollout(3, seed=5)
    bad = copy.deepcopy(r)
    bad.actions[3, 1, 0] = 1.5
    path = fd.write_shard(tmp_path / "big.mcap", [(0, bad)], continuous_meta(shard_index=0))
    with pytest.raises(
        FlockError, match=r"action_velocity has a value outside \[-1.0, 1.0\]\): 1 of 3 episodes"
    ):
        fd.load(path)
    bad.actions[3, 1, 0] = np.nan
    path = fd.write_shard(tmp_path / "nan.mcap", [(0, bad)], continuous_meta(shard_index=0))
    with pytest.raises(FlockError, match=r"episode 1: field action_velocity has a value that is not finite"):
        list(fd.iter_episodes(path))


def test_bad_values_are_damage_not_data(reference, tmp_path: Path) -> None:
    import copy

    meta = {k: "1" for k in fd.DATASET_KEYS} | {"config": "{}", "shard_index": 0, "num_members": 10}
    meta["schema_version"] = fd.SCHEMA_VERSION
    bad = copy.deepcopy(reference)
    bad.actions[7, 2] = 12
    path = fd.write_shard(tmp_path / "bad.mcap", [(0, bad)], meta)
    with pytest.raises(
        FlockError, match=r"bad\.mcap: damaged \(.*action has a value out of range.*\): 2 of 7 episodes"
    ):
        fd.load(path)
    bad = copy.deepcopy(reference)
    bad.rewards[0, 4] = np.nan
    path = fd.write_shard(tmp_path / "nan.mcap", [(0, bad)], meta)
    with pytest.raises(FlockError, match=r"reward has a value that is not finite.*: 4 of 7 episodes"):
        fd.load(path)
    with pytest.raises(FlockError, match=r"episode 4: field reward has a value that is not finite"):
        list(fd.iter_episodes(path))


def test_incomplete_folder_and_duplicates(dataset: Path, tmp_path: Path) -> None:
    ds = copy_dataset(dataset, tmp_path / "ds")
    (ds / "shard-00001.mcap").unlink()
    with pytest.raises(
        FlockError, match=r"incomplete dataset flock-expert-v0: shard-00001\.mcap \(episodes 3-5\)"
    ):
        fd.load(ds)
    fd.load([ds / "shard-00000.mcap", ds / "shard-00002.mcap"])  # files named one by one: the user's choice
    with pytest.raises(FlockError, match="given twice"):
        fd.load([dataset, dataset / "shard-00000.mcap"])
    twin = copy_dataset(dataset, tmp_path / "twin")
    with pytest.raises(FlockError, match="the same dataset twice"):
        fd.load([dataset, twin])


def test_check_reports_every_problem(dataset: Path, tmp_path: Path) -> None:
    ds = copy_dataset(dataset, tmp_path / "ds")
    assert all(r.ok for r in fd.check(ds))
    (ds / "shard-00002.mcap").unlink()
    (ds / "shard-00002.mcap.tmp").write_bytes(b"partial")
    raw = (ds / "shard-00000.mcap").read_bytes()
    (ds / "shard-00000.mcap").write_bytes(raw[:-100])
    results = fd.check(ds)
    text = "\n".join(f"{r.ok} {r.path.name}: {r.message}" for r in results)
    assert "False shard-00000.mcap: damaged" in text
    assert "True shard-00001.mcap: 3 episodes" in text
    assert "False shard-00002.mcap.tmp: unfinished shard" in text
    assert "incomplete dataset" in text
