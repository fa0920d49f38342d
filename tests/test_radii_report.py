"""The radii study's report: its table and memory answer come from the grids, and bad input is one line."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.config import load_config
from flock.evaluate import evaluate_radii_grid
from flock.rollout import builtin_policy

runner = CliRunner()


@pytest.fixture(scope="module")
def grids(tmp_path_factory):
    root = tmp_path_factory.mktemp("radii")
    (root / "grid").mkdir()
    cfg = load_config(None, ["evaluate.episodes=2"])
    for name, policy in (("online", "random"), ("drqn_online", "expert")):
        grid = evaluate_radii_grid(builtin_policy(policy, seed=0), cfg)
        (root / "grid" / f"{name}.json").write_text(json.dumps(grid))
    return root


def test_the_report_answers_the_memory_question_from_the_grids(grids, tmp_path):
    r = runner.invoke(app, ["report", "--radii", "--data", str(grids), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "rep" / "radii.json").read_text())
    ff = json.loads((grids / "grid" / "online.json").read_text())
    rec = json.loads((grids / "grid" / "drqn_online.json").read_text())
    assert summary["memory"]["grid_mean_gain"] == pytest.approx(rec["grid_mean"] - ff["grid_mean"])
    assert summary["rows"]["drqn_online"]["grid_mean"] == pytest.approx(1.0)  # a* on its own scale
    text = (tmp_path / "rep" / "radii.md").read_text()
    assert "| DRQN fine-tuned | 1.000 |" in text and "Does memory help?" in text
    assert (tmp_path / "rep" / "grid_drqn_online.png").stat().st_size > 0


def test_a_folder_without_grids_is_one_line(tmp_path):
    r = runner.invoke(app, ["report", "--radii", "--data", str(tmp_path), "--out", str(tmp_path / "rep")])
    assert r.exit_code != 0 and "no radii grids" in r.output and "Traceback" not in r.output
    (tmp_path / "grid").mkdir()
    (tmp_path / "grid" / "online.json").write_text("{not json")
    r = runner.invoke(app, ["report", "--radii", "--data", str(tmp_path), "--out", str(tmp_path / "rep")])
    assert r.exit_code != 0 and "not a readable result" in r.output and "Traceback" not in r.output
