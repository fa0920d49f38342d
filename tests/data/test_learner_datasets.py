"""Datasets of k learners (schema version 4): layout, round trip, exploration, tools, old versions."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from flock import records
from flock.config import Config, EnvConfig, GenerateConfig
from flock.data import dataset as fd
from flock.errors import FlockError
from flock.pipeline.generate import generate
from flock.rollout import ContinuousExpertPolicy, ExpertPolicy, rollout, rollout_learners

from support.cli import invoke

K, EPISODES, SHARD, STEPS, SEED, EPSILON = 3, 4, 2, 5, 7, 0.3
SMALL = ("--set", f"generate.episodes={EPISODES}", "--set", f"generate.shard_episodes={SHARD}",
         "--set", f"env.episode_steps={STEPS}", "--set", f"generate.seed={SEED}")  # fmt: skip


@pytest.fixture(autouse=True)
def _no_params_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The commands read the defaults and ``--set``, not the repository's params.yaml."""
    monkeypatch.chdir(tmp_path)


def small_config(learners: int = K, epsilon: float = EPSILON, **generate_kw: object) -> Config:
    kw = dict(episodes=EPISODES, shard_episodes=SHARD, seed=SEED, epsilon=epsilon) | generate_kw
    env = EnvConfig(episode_steps=STEPS, learners=learners)
    return Config(env=env, generate=GenerateConfig(**kw))  # type: ignore[arg-type]


def generated(out: Path, cfg: Config) -> list[tuple[int, records.LearnersRollout]]:
    """Generate ``cfg``'s dataset into ``out``; returns the batches written, as ``(first episode, rollout)``."""
    batches: list = []
    generate(cfg, out, progress=False, on_rollout=lambda first, r: batches.append((first, r)))
    return batches


@pytest.fixture(scope="module")
def k3(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, records.LearnersRollout]:
    """A dataset of 3 learners (two shards of two episodes) and the rollout of its four worlds."""
    out = tmp_path_factory.mktemp("k3") / "ds"
    batches = generated(out, small_config())
    assert [first for first, _ in batches] == [0, 2]
    parts = [r for _, r in batches]
    whole = records.LearnersRollout(
        **{
            f.name: np.concatenate([getattr(r, f.name) for r in parts], axis=0 if f.name == "seeds" else 1)
            for f in dataclasses.fields(records.LearnersRollout)
        }
    )
    return out, whole


def per_learner_rows(x: np.ndarray, k: int = K, world_wide: bool = False) -> np.ndarray:
    """(T, E, k, ...) -> (E*k*T, ...): episode by episode, learner by learner, step by step."""
    if world_wide:  # (T, E, ...): the same for every learner of a world
        x = np.repeat(x[:, :, None], k, axis=2)
    return np.moveaxis(x, 0, 2).reshape(-1, *x.shape[3:])


# -- round trip ---------------------------------------------------------------------------------


def test_loaded_rows_are_every_learners_steps(k3) -> None:
    out, r = k3
    assert (
        r.learners == K and r.num_worlds == EPISODES and np.array_equal(r.seeds, SEED + np.arange(EPISODES))
    )
    tr = fd.load(out)
    assert len(tr) == EPISODES * K * STEPS and tr.num_episodes == EPISODES * K
    for name in (
        "actions",
        "expert_actions",
        "reynolds_velocity",
        "expert_velocity",
        "rewards",
        "eps_f",
        "eps_g",
    ):
        np.testing.assert_array_equal(getattr(tr, name), per_learner_rows(getattr(r, name)), err_msg=name)
    np.testing.assert_array_equal(tr.obs, per_learner_rows(r.obs[:-1]))
    np.testing.assert_array_equal(tr.next_obs, per_learner_rows(r.obs[1:]))
    np.testing.assert_array_equal(tr.radii, per_learner_rows(r.radii, world_wide=True))
    np.testing.assert_array_equal(tr.episode, np.repeat(np.arange(EPISODES), K * STEPS))
    np.testing.assert_array_equal(tr.learner, np.tile(np.repeat(np.arange(K), STEPS), EPISODES))
    np.testing.assert_array_equal(tr.step, np.tile(np.arange(STEPS), EPISODES * K))
    assert tr.learner.dtype == np.int64 and tr.to_torch()["learner"].shape == (len(tr),)
    # the learners differ: each row is its own learner's view
    assert not np.array_equal(tr.obs[tr.learner == 0], tr.obs[tr.learner == 1])


def test_the_records_conversion_is_what_the_loader_reads(k3) -> None:
    out, r = k3
    episodes = records.learners_rollout_to_episodes(r)
    assert [(e.episode, e.learner, e.seed) for e in episodes[:4]] == [
        (0, 0, SEED),
        (0, 1, SEED),
        (0, 2, SEED),
        (1, 0, SEED + 1),
    ]
    mine, stored = records.episodes_to_transitions(episodes), fd.load(out)
    for f in dataclasses.fields(stored):
        np.testing.assert_array_equal(getattr(stored, f.name), getattr(mine, f.name), err_msg=f.name)
    back = records.episodes_to_learners_rollout(episodes)
    for f in dataclasses.fields(r):
        np.testing.assert_array_equal(getattr(back, f.name), getattr(r, f.name), err_msg=f.name)
    with pytest.raises(ValueError, match="learners 0..2 in order"):
        records.episodes_to_learners_rollout([episodes[1], episodes[0], episodes[2]])


def test_each_learners_episode_carries_its_world_in_member_order(k3) -> None:
    out, r = k3
    eps = list(fd.iter_episodes(out))
    assert [(e.episode, e.learner) for e in eps] == [(w, i) for w in range(EPISODES) for i in range(K)]
    for e in eps:
        assert e.seed == SEED + e.episode
        np.testing.assert_array_equal(e.positions, r.positions[:, e.episode])  # not swapped
        np.testing.assert_array_equal(e.velocities, r.velocities[:, e.episode])
        np.testing.assert_array_equal(e.obs, r.obs[:, e.episode, e.learner])
        assert e.episode_return == pytest.approx(r.returns[e.episode, e.learner], abs=1e-9)
    light = list(fd.iter_episodes(out, world=False))
    assert [e.learner for e in light] == [e.learner for e in eps] and light[4].positions.size == 0


def test_stored_worlds_come_back_as_a_learners_rollout(k3) -> None:
    out, r = k3
    back = fd.load_learners_rollout(out)
    for f in dataclasses.fields(r):
        np.testing.assert_array_equal(getattr(back, f.name), getattr(r, f.name), err_msg=f.name)
    some = fd.load_learners_rollout(out, episodes=[3, 1])
    np.testing.assert_array_equal(some.positions, r.positions[:, [3, 1]])
    np.testing.assert_array_equal(some.actions, r.actions[:, [3, 1]])
    with pytest.raises(FlockError, match=r"a dataset of 3 learners; read it with load_learners_rollout$"):
        fd.load_rollout(out)
    with pytest.raises(FlockError, match="episode 9 is not in"):
        fd.load_learners_rollout(out, episodes=[9])


def test_shard_layout_and_metadata(k3) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out, r = k3
    info = fd.read_shard_info(out / fd.shard_name(1))
    meta = info.metadata
    assert info.learners == K and meta["num_learners"] == "3" and meta["schema_version"] == "4"
    assert (meta["num_episodes"], meta["num_steps"]) == ("2", str(2 * K * STEPS))
    assert float(meta["return_mean"]) == pytest.approx(r.returns[2:].mean(), abs=1e-9)  # every learner's
    assert float(meta["return_min"]) == pytest.approx(r.returns[2:].min(), abs=1e-9)
    assert meta["dataset_id"] == "flock-expert-learners3-eps0.3-v0"
    topics: dict[str, list] = {}
    with open(out / fd.shard_name(1), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            topics.setdefault(channel.topic, []).append((decoded.episode, getattr(decoded, "learner", None)))
            assert message.log_time == decoded.episode * STEPS * fd.NS_PER_STEP
    assert topics[fd.TOPIC] == [
        (e, i) for e in (2, 3) for i in range(K)
    ]  # learner 0..k-1, one after the other
    assert [e for e, _ in topics[fd.WORLD_TOPIC]] == [2, 3]  # one world message an episode


def test_the_split_keeps_every_learner_of_an_episode_together(k3) -> None:
    out, _ = k3
    train, val = fd.load(out, val_fraction=0.5, seed=3)
    assert len(train) + len(val) == EPISODES * K * STEPS
    tr_eps, va_eps = set(train.episode.tolist()), set(val.episode.tolist())
    assert not tr_eps & va_eps and len(va_eps) == 2
    for part, eps in ((train, tr_eps), (val, va_eps)):
        assert len(part) == len(eps) * K * STEPS
        for e in eps:
            assert sorted(set(part.learner[part.episode == e].tolist())) == list(range(K))


def test_cli_learners_is_env_learners(k3, tmp_path: Path) -> None:
    out, _ = k3
    a, b = tmp_path / "a", tmp_path / "b"
    for dst, how in ((a, ("--learners", "3")), (b, ("--set", "env.learners=3"))):
        res = invoke(
            "generate", *SMALL, "--epsilon", str(EPSILON), *how, "--out", dst, "--no-progress", "--no-record"
        )
        assert res.exit_code == 0, res.output
        assert "4 episodes of 3 learners, 60 transitions" in res.stderr
    for name in (fd.shard_name(0), fd.shard_name(1)):
        assert (a / name).read_bytes() == (b / name).read_bytes() == (out / name).read_bytes()
    res = invoke("generate", "--learners", "11", "--out", tmp_path / "c")
    assert res.exit_code == 1 and "--learners 11: env.learners: must not exceed env.population" in res.stderr


# -- exploration ----------------------------------------------------------------------------------


def test_epsilon_draws_each_learners_action_on_its_own() -> None:
    cfg = EnvConfig(episode_steps=6, learners=K)
    r = rollout_learners(ExpertPolicy(), [1, 2], cfg, epsilon=1.0, seed=5, label_continuous=True)
    rng = np.random.default_rng(5)  # the documented draws: per step a coin, then an index, per learner
    for t in range(6):
        rng.random(2 * K)
        np.testing.assert_array_equal(r.actions[t].reshape(-1), rng.integers(0, 9, size=2 * K))
    assert (r.actions[:, :, 0] != r.actions[:, :, 1]).any() and (r.actions != r.expert_actions).any()
    again = rollout_learners(ExpertPolicy(), [1, 2], cfg, epsilon=1.0, seed=5)
    np.testing.assert_array_equal(again.actions, r.actions)
    other = rollout_learners(ExpertPolicy(), [1, 2], cfg, epsilon=1.0, seed=6)
    assert not np.array_equal(other.actions, r.actions)
    none = rollout_learners(ExpertPolicy(), [1, 2], cfg, epsilon=0.0, seed=5)
    np.testing.assert_array_equal(none.actions, none.expert_actions)
    with pytest.raises(ValueError, match="epsilon"):
        rollout_learners(ExpertPolicy(), [1], cfg, epsilon=1.5)


def test_continuous_epsilon_draws_uniform_velocities_per_learner() -> None:
    cfg = EnvConfig(episode_steps=4, learners=2)
    r = rollout_learners(ContinuousExpertPolicy(), [3], cfg, epsilon=1.0, seed=2)
    rng = np.random.default_rng(2)
    for t in range(4):
        rng.random(2)
        np.testing.assert_array_equal(r.actions[t, 0], rng.uniform(-1.0, 1.0, size=(2, 2)).astype(np.float32))
    assert r.actions.dtype == np.float32 and not np.array_equal(r.actions[:, 0, 0], r.actions[:, 0, 1])


def test_epsilon_in_a_generated_dataset_of_learners(tmp_path: Path) -> None:
    generate(small_config(epsilon=1.0), tmp_path / "ds", progress=False)
    tr = fd.load(tmp_path / "ds")
    rows = tr.actions.reshape(EPISODES, K, STEPS)
    assert (rows[:, 0] != rows[:, 1]).any() and (tr.actions != tr.expert_actions).mean() > 0.5


# -- one learner: the same data as before ------------------------------------------------------------


def test_one_learner_data_is_what_rollout_gives(tmp_path: Path) -> None:
    cfg = small_config(learners=1, batch_worlds=SHARD)
    out = tmp_path / "one"
    generate(cfg, out, progress=False)
    expected = []
    for shard, first in enumerate(range(0, EPISODES, SHARD)):  # generate's seeds: one batch a shard
        eps_seed = int(np.random.SeedSequence([SEED, shard, 0]).generate_state(2)[1])
        seeds = list(range(SEED + first, SEED + first + SHARD))
        roll = rollout(ExpertPolicy(), seeds, cfg.env, epsilon=EPSILON, seed=eps_seed, label_continuous=True)
        expected.append(records.rollout_to_transitions(roll, first))
    want, got = records.Transitions.concatenate(expected), fd.load(out)
    for f in dataclasses.fields(want):
        np.testing.assert_array_equal(getattr(got, f.name), getattr(want, f.name), err_msg=f.name)
    assert not got.learner.any()
    info = fd.read_shard_info(out / fd.shard_name(0))
    assert (info.schema_version, info.learners, info.metadata["num_learners"]) == (4, 1, "1")
    assert info.metadata["dataset_id"] == "flock-expert-eps0.3-v0"
    # the split of one learner's data: the episodes of the seeded permutation, as ever
    _, val = fd.load(out, val_fraction=0.5, seed=4)
    chosen = np.random.default_rng(4).permutation(EPISODES)[:2]
    assert set(val.episode.tolist()) == set(chosen.tolist())
    assert fd.dataset_learners(out) == 1


def test_one_learners_messages_have_no_learner_field() -> None:
    r = rollout(ExpertPolicy(), [1, 2], EnvConfig(episode_steps=3), label_continuous=True)
    # episode (field 1), seed (2), then num_steps (3): no learner (19) in between
    assert [m[:5] for m in fd._episode_messages(0, r)] == [bytes([8, e, 16, e + 1, 3 << 3]) for e in (0, 1)]
    lr = rollout_learners(
        ExpertPolicy(), [1, 2], EnvConfig(episode_steps=3, learners=2), label_continuous=True
    )
    tag = bytes([(19 << 3) | 0x80, 1])  # field 19 as a varint tag: 0x98 0x01
    assert [m[:7] for m in fd._episode_messages(0, lr)] == [
        bytes([8, e, 16, e + 1, *tag, i]) for e in (0, 1) for i in (0, 1)
    ]


# -- reading what other versions wrote ------------------------------------------------------------


def write_version_3(path: Path, r: records.Rollout, first: int = 0) -> Path:
    """A shard as flock wrote schema version 3: package flock.v3, no learner field, no num_learners."""
    from google.protobuf import descriptor_pb2
    from mcap.writer import CompressionType, Writer

    from flock.data import writer as fw

    files = descriptor_pb2.FileDescriptorSet.FromString(fd.schema_data())
    proto = files.file[0]
    proto.package, proto.name = "flock.v3", "flock/v3/episode.proto"
    proto.ClearField("source_code_info")
    fields = proto.message_type[0].field
    del fields[[f.name for f in fields].index("learner")]
    schema = files.SerializeToString()
    meta = {k: "1" for k in fd.DATASET_KEYS} | {"config": "{}", "shard_index": 0, "num_members": 10}
    record = fw._shard_record([(first, r)], meta | {"schema_version": fd.SCHEMA_VERSION})
    del record["num_learners"]
    record["schema_version"] = "3"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=fd.CHUNK_SIZE, compression=CompressionType.ZSTD)
        w.start(profile="", library="flock")
        ep = w.register_channel(
            fd.TOPIC, "protobuf", w.register_schema("flock.v3.Episode", "protobuf", schema)
        )
        world = w.register_channel(
            fd.WORLD_TOPIC, "protobuf", w.register_schema("flock.v3.World", "protobuf", schema)
        )
        w.add_metadata(fd.METADATA_NAME, record)
        fw._add_messages(w, ep, first, r, fd._episode_messages(first, r))
        if hasattr(w, "flush"):  # episode and world messages in chunks of their own, as flock writes them
            w.flush()
        fw._add_messages(w, world, first, r, fd._world_messages(first, r))
        w.finish()
    return path


def test_version_3_datasets_still_read(tmp_path: Path) -> None:
    r = rollout(ExpertPolicy(), [4, 5, 6], EnvConfig(episode_steps=STEPS), label_continuous=True)
    path = write_version_3(tmp_path / "v3.mcap", r)
    info = fd.read_shard_info(path)
    assert (info.schema_version, info.learners, "num_learners" in info.metadata) == (3, 1, False)
    want, got = records.rollout_to_transitions(r), fd.load(path)
    for f in dataclasses.fields(want):
        np.testing.assert_array_equal(getattr(got, f.name), getattr(want, f.name), err_msg=f.name)
    eps = list(fd.iter_episodes(path))
    assert [(e.episode, e.learner) for e in eps] == [(0, 0), (1, 0), (2, 0)]
    np.testing.assert_array_equal(fd.load_rollout(path).positions, r.positions)
    assert fd.check(path)[0].ok and fd.summarize(path)["learners"] == 1
    assert (fd.to_dataframe(path)["learner"] == 0).all()


def test_an_unknown_schema_version_is_one_line(tmp_path: Path) -> None:
    r = rollout(ExpertPolicy(), [1], EnvConfig(episode_steps=STEPS), label_continuous=True)
    meta = {k: "1" for k in fd.DATASET_KEYS} | {"schema_version": 5, "config": "{}", "shard_index": 0}
    path = fd.write_shard(tmp_path / "v5.mcap", [(0, r)], meta)
    line = "dataset schema version 5; this flock reads versions 1, 2, 3, 4 (a newer flock wrote it: upgrade flock)"
    with pytest.raises(
        FlockError, match=r"^\S*v5\.mcap: " + line.replace("(", r"\(").replace(")", r"\)") + "$"
    ):
        fd.load(path)
    res = invoke("data", "info", path)
    assert res.exit_code == 1 and line in res.stderr and res.stderr.count("\n") == 1


# -- resuming ---------------------------------------------------------------------------------------


def test_resume_refuses_another_number_of_learners(k3, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    generate(small_config(), out, progress=False)
    (out / fd.shard_name(1)).unlink()
    leftover = out / (fd.shard_name(1) + fd.TMP_SUFFIX)
    leftover.write_bytes(b"partial")
    before = (out / fd.shard_name(0)).read_bytes()
    for k in (2, 1):
        with pytest.raises(FlockError) as err:
            generate(small_config(learners=k), out, resume=True, progress=False)
        assert str(err.value) == (
            f"{out}: holds a dataset of 3 learners; this run writes {k} (use --force to overwrite or another --out)"
        )
    assert leftover.exists() and (out / fd.shard_name(0)).read_bytes() == before  # refused before any work
    res = invoke(
        "generate", *SMALL, "--learners", "2", "--out", out, "--resume", "--no-record", "--no-progress"
    )
    assert res.exit_code == 1 and "holds a dataset of 3 learners; this run writes 2" in res.stderr
    generate(small_config(), out, resume=True, progress=False)  # the same k: carries on
    assert not leftover.exists()
    assert (out / fd.shard_name(1)).read_bytes() == (k3[0] / fd.shard_name(1)).read_bytes()


# -- the tools ----------------------------------------------------------------------------------------


def test_export_has_one_row_per_learner_and_step(k3, tmp_path: Path) -> None:
    import pandas as pd

    out, r = k3
    df = fd.to_dataframe(out, world=True)
    assert list(df.columns)[:5] == ["dataset_id", "episode", "learner", "step", "seed"]
    assert list(df.columns) == fd.dataframe_columns("discrete", members=10)
    assert len(df) == EPISODES * K * STEPS
    np.testing.assert_array_equal(df["learner"], fd.load(out).learner)
    np.testing.assert_array_equal(df["reward"], per_learner_rows(r.rewards))
    np.testing.assert_array_equal(df["x_2"], per_learner_rows(r.positions[:-1, :, 2, 0], world_wide=True))
    written = fd.export(out, tmp_path / "t.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(written), fd.to_dataframe(out))
    res = invoke("data", "export", out, "--to", "csv", "--out", tmp_path / "t.csv")
    assert res.exit_code == 0, res.output
    assert pd.read_csv(tmp_path / "t.csv")["learner"].tolist() == df["learner"].tolist()


def test_info_shows_the_learners(k3) -> None:
    out, r = k3
    summary = fd.summarize(out)
    assert (summary["episodes"], summary["learners"], summary["steps"]) == (EPISODES, K, EPISODES * K * STEPS)
    assert summary["return_mean"] == pytest.approx(r.returns.mean(), abs=1e-9)  # over every learner's episode
    assert summary["datasets"][0]["num_learners"] == K
    res = invoke("data", "info", out)
    assert res.exit_code == 0, res.output
    assert "learners " in res.stdout and "steps (of every learner)" in res.stdout
    row = next(line for line in res.stdout.splitlines() if "learners " in line and "steps" not in line)
    assert row.split()[-2:] == ["3", "│"]
    res = invoke("data", "info", out, "--json")
    assert json.loads(res.stdout)["learners"] == K


def test_check_passes_and_finds_damage(k3, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from flock.data import writer as fw

    out, r = k3
    results = fd.check(out)
    assert all(x.ok for x in results) and "2 episodes of 3 learners, 30 steps" in results[0].message
    res = invoke("data", "check", out)
    assert res.exit_code == 0 and "2 files ok, 4 episodes" in res.stderr
    cut = tmp_path / "cut.mcap"
    raw = (out / fd.shard_name(0)).read_bytes()
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    verdict = fd.check(cut)[0]
    assert not verdict.ok and "of 6 learner episodes readable" in verdict.message
    meta = {
        k: v for k, v in fd.read_shard_info(out / fd.shard_name(0)).metadata.items() if k in fd.DATASET_KEYS
    }
    meta["shard_index"] = 0
    real = fw._episode_messages
    swapped = lambda first, roll: (lambda m: [m[1], m[0], *m[2:]])(real(first, roll))  # noqa: E731
    monkeypatch.setattr(fw, "_episode_messages", swapped)
    bad = fd.write_shard(tmp_path / "swapped.mcap", [(0, records_worlds(r, [0, 1]))], meta)
    verdict = fd.check(bad)[0]
    assert not verdict.ok
    assert "episode 0 learner 1 where episode 0 learner 0 was expected" in verdict.message
    assert verdict.message.endswith("0 of 6 learner episodes readable")
    monkeypatch.setattr(fw, "_episode_messages", lambda first, roll: real(first, roll)[:-1])
    short = fd.write_shard(tmp_path / "short.mcap", [(0, records_worlds(r, [0, 1]))], meta)
    with pytest.raises(
        FlockError, match=r"'/flock/episodes' has 5 messages, metadata says 2 episodes of 3 learners"
    ):
        fd.load(short)


def records_worlds(r: records.LearnersRollout, worlds: list[int]) -> records.LearnersRollout:
    return dataclasses.replace(
        r,
        seeds=r.seeds[worlds],
        **{f.name: getattr(r, f.name)[:, worlds] for f in dataclasses.fields(r) if f.name != "seeds"},
    )


def test_dataset_learners_and_mixed_datasets(k3, tmp_path: Path) -> None:
    out, _ = k3
    one = tmp_path / "one"
    generate(small_config(learners=1), one, progress=False)
    assert fd.dataset_learners(out) == K and fd.dataset_learners(one) == 1
    with pytest.raises(
        FlockError, match=r"a dataset of 3 learners, but \S+ holds 1 learner: read them apart$"
    ):
        fd.dataset_learners([one, out])


def test_view_draws_every_learner(k3, tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    out, _ = k3
    rrd = tmp_path / "v.rrd"
    res = invoke("data", "view", out, "--episodes", "1,3", "--rrd", rrd, "--no-open")
    assert res.exit_code == 0, res.output
    assert "wrote 2 episodes" in res.stdout
    rows: dict[str, int] = {}
    for chunk in RrdReader(str(rrd)).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rows["/world/agent"] == 2 * (STEPS + 1) + 1 and "/world/learners" in rows


def test_generate_records_every_learner(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    rrd = tmp_path / "g.rrd"
    res = invoke("generate", *SMALL, "--learners", "2", "--out", tmp_path / "ds", "--rrd", rrd,
                 "--record-every", "3", "--no-progress")  # fmt: skip
    assert res.exit_code == 0, res.output
    rows: dict[str, int] = {}
    for chunk in RrdReader(str(rrd)).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rows["/world/agent"] == 2 * (STEPS + 1) + 1 and "/world/learners" in rows  # episodes 0 and 3


def test_minari_refuses_several_learners(k3) -> None:
    pytest.importorskip("minari", reason="minari not installed: pip install 'flock[minari]'")
    from flock.pipeline.minari_export import export_minari

    with pytest.raises(
        FlockError, match=r"a dataset of 3 learners; a Minari dataset holds one agent's episodes"
    ):
        export_minari(k3[0], "flock/learners-v0")
