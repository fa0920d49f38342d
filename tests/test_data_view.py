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
