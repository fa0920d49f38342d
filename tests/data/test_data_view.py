"""flock data view: stored episodes drawn into a recording like every rollout."""

import numpy as np
import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.data.dataset import load_rollout
from flock.pipeline.generate import parse_episodes

runner = CliRunner()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "d"
    r = runner.invoke(app, ["generate", "--episodes", "8", "--out", str(out), "--no-progress", "--no-record"])
    assert r.exit_code == 0, r.output
    return out


def test_data_view_records_the_asked_episodes(dataset, tmp_path):
    from rerun.chunk import RrdReader

    rrd = tmp_path / "v.rrd"
    r = runner.invoke(
        app, ["data", "view", str(dataset), "--episodes", "1,4-5", "--rrd", str(rrd), "--no-open"]
    )
    assert r.exit_code == 0, r.output
    rows: dict[str, int] = {}
    for chunk in RrdReader(str(rrd)).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rows["/world/agent"] == 3 * 51 + 1  # three episodes of 51 frames, plus its static style row
    roll = load_rollout(dataset, episodes=[1, 4, 5])
    assert np.array_equal(roll.seeds, [1, 4, 5])


def test_data_view_bad_input_is_one_line(dataset):
    for args, needle in [
        (["--episodes", "5-2"], "runs backwards"),
        (["--episodes", "x"], "indices and ranges"),
        (["--episodes", "99"], "not in the given dataset"),
    ]:
        r = runner.invoke(app, ["data", "view", str(dataset), "--no-open", *args])
        assert r.exit_code == 1 and needle in r.stderr, r.output
    assert parse_episodes("0,3,10-12") == [0, 3, 10, 11, 12]


class Wobble:
    """A continuous policy: a velocity that turns with the agent's position."""

    name, action_kind = "wobble", "continuous"

    def reset(self, mask):
        pass

    def act(self, obs, info):
        return np.stack([np.sin(obs[:, 0]), np.cos(obs[:, 1]) * 1.5], 1)


@pytest.fixture(scope="module")
def continuous(tmp_path_factory):
    """A continuous dataset as flock generate would write one (its metadata), of real rollouts."""
    from flock.config import Config, GenerateConfig
    from flock.data import dataset as fd
    from flock.pipeline.generate import dataset_metadata
    from flock.rollout import rollout

    cfg = Config(generate=GenerateConfig(episodes=5, shard_episodes=3))
    meta = dataset_metadata(cfg, "flock-wobble-v0")
    out = tmp_path_factory.mktemp("cont") / "c"
    out.mkdir()
    r = rollout(Wobble(), list(range(5)), cfg.env)
    first, rest = split_worlds(r)
    fd.write_shard(out / fd.shard_name(0), [(0, first)], {**meta, "shard_index": 0})
    fd.write_shard(out / fd.shard_name(1), [(3, rest)], {**meta, "shard_index": 1})
    return out, r


def split_worlds(r):
    import dataclasses

    def part(sel):
        return dataclasses.replace(
            r,
            seeds=r.seeds[sel],
            **{
                name: getattr(r, name)[:, sel]
                for name in (
                    "obs",
                    "actions",
                    "expert_actions",
                    "reynolds_velocity",
                    "expert_velocity",
                    "radii",
                    "rewards",
                    "eps_f",
                    "eps_g",
                    "positions",
                    "velocities",
                )  # fmt: skip
            },
        )

    return part(slice(0, 3)), part(slice(3, 5))


def test_data_commands_on_a_continuous_dataset(continuous, tmp_path):
    import json

    from rerun.chunk import RrdReader

    out, r = continuous
    res = runner.invoke(app, ["data", "info", str(out), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["action_kind"] == "continuous" and info["steps"] == 250
    v = r.actions.reshape(-1, 2).astype(np.float64)
    np.testing.assert_allclose(info["action_velocity_mean"], v.mean(0), rtol=1e-9)
    np.testing.assert_allclose(info["action_velocity_std"], v.std(0), rtol=1e-9)
    res = runner.invoke(app, ["data", "info", str(out)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["data", "check", str(out)])
    assert res.exit_code == 0 and res.stdout.count("ok ") == 2, res.output
    csv = tmp_path / "c.csv"
    res = runner.invoke(app, ["data", "export", str(out), "--to", "csv", "--out", str(csv)])
    assert res.exit_code == 0, res.output
    header = csv.read_text().splitlines()[0].split(",")
    assert "action_vx" in header and "action" not in header
    rrd = tmp_path / "c.rrd"
    res = runner.invoke(app, ["data", "view", str(out), "--episodes", "0,4", "--rrd", str(rrd), "--no-open"])
    assert res.exit_code == 0, res.output
    back = load_rollout(out, episodes=[0, 4])
    np.testing.assert_array_equal(back.actions, r.actions[:, [0, 4]])
    texts = [
        chunk.to_record_batch().column("TextLog:text").to_pylist()
        for chunk in RrdReader(str(rrd)).stream()
        if chunk.entity_path == "/episodes" and not chunk.is_static
    ]
    assert any("continuous actions" in t[0] for part in texts for t in part)
