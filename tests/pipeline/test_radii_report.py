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


def test_seed_folders_give_iqm_intervals_and_the_probability_of_improvement(tmp_path):
    root = tmp_path / "seeds"
    cfg = load_config(None, ["evaluate.episodes=2"])
    base = evaluate_radii_grid(builtin_policy("expert", seed=0), cfg)
    means = {"online": [0.90, 0.92, 0.91], "drqn_online": [0.95, 0.96, 0.97]}
    for name, values in means.items():
        (root / "grid" / name).mkdir(parents=True)
        for k, v in enumerate(values):
            grid = {
                **base,
                "cells": [{**c, "normalized_score": v} for c in base["cells"]],
                "grid_mean": v,
                "grid_worst": v,
            }
            (root / "grid" / name / f"seed_{k}.json").write_text(json.dumps(grid))
    r = runner.invoke(app, ["report", "--radii", "--data", str(root), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "rep" / "radii.json").read_text())
    rec = summary["rows"]["drqn_online"]["grid_mean"]
    assert rec["n"] == 3 and rec["iqm"] == pytest.approx(0.96)
    assert 0.95 - 1e-9 <= rec["ci_low"] < rec["ci_high"] <= 0.97 + 1e-9
    assert summary["memory"]["grid_mean_gain"] == pytest.approx(0.05)
    assert summary["memory"]["grid_mean_poi"]["poi"] == 1.0
    text = (tmp_path / "rep" / "radii.md").read_text()
    assert "| DRQN fine-tuned | 3 | 0.960 [" in text and "P(a DRQN seed beats" in text
    (root / "grid" / "online.json").write_text(json.dumps(base))  # a second layout beside the first
    r = runner.invoke(app, ["report", "--radii", "--data", str(root), "--out", str(tmp_path / "rep2")])
    assert r.exit_code != 0 and "keep one layout" in r.output and "Traceback" not in r.output


def test_each_fine_tuned_policy_is_compared_with_the_offline_policy_it_started_from(tmp_path):
    root = tmp_path / "seeds"
    cfg = load_config(None, ["evaluate.episodes=2"])
    base = evaluate_radii_grid(builtin_policy("expert", seed=0), cfg)
    means = {
        "drqn_offline": [0.97, 0.96, 0.98],
        "drqn_online": [0.93, 0.95, 0.94],
        "drqn_online_wsrl": [0.975, 0.985, 0.99],
    }
    for name, values in means.items():
        (root / "grid" / name).mkdir(parents=True)
        for k, v in enumerate(values):
            grid = {**base, "cells": [{**c, "normalized_score": v} for c in base["cells"]], "grid_mean": v, "grid_worst": v}
            (root / "grid" / name / f"seed_{k}.json").write_text(json.dumps(grid))
    r = runner.invoke(app, ["report", "--radii", "--data", str(root), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    ft = json.loads((tmp_path / "rep" / "radii.json").read_text())["finetuning"]
    assert set(ft) == {"drqn_online", "drqn_online_wsrl"} and ft["drqn_online"]["start"] == "drqn_offline"
    assert ft["drqn_online"]["grid_mean_gain"] == pytest.approx(0.94 - 0.97)
    assert ft["drqn_online"]["grid_mean_poi"]["poi"] == 0.0
    assert ft["drqn_online_wsrl"]["grid_mean_poi"]["poi"] == pytest.approx(8 / 9)  # 8 of the 9 seed pairs
    text = (tmp_path / "rep" / "radii.md").read_text()
    assert "- DRQN fine-tuned against DRQN offline: -0.030 in grid mean, P(fine-tuned > offline) = 0.00" in text
