"""flock evaluate --learners k and --policy boids, and their bad input: one line, a non-zero exit."""

from __future__ import annotations

import json

import pytest

from support.cli import invoke, one_line

FEW = ["--episodes", "2"]


def test_evaluate_learners_writes_the_score_and_the_flock_metrics(tmp_path) -> None:
    out = tmp_path / "eval.json"
    r = invoke("evaluate", "--learners", "3", *FEW, "--json", out)
    assert r.exit_code == 0, r.output
    assert "as 3 learners" in r.stdout and "largest_cluster_fraction" in r.stdout
    result = json.loads(out.read_text())
    assert result["learners"] == 3 and result["normalized_score"] == 1.0 and result["policy"] == "expert"
    for key in ("flock_polarization", "nearest_neighbour_distance", "flock_isolated_fraction"):
        assert key in result


def test_env_learners_in_the_config_picks_the_learners_path(tmp_path) -> None:
    out = tmp_path / "eval.json"
    r = invoke("evaluate", "--policy", "random", "--set", "env.learners=4", *FEW, "--json", out)
    assert r.exit_code == 0, r.output
    result = json.loads(out.read_text())
    assert result["learners"] == 4 and result["normalized_score"] == 0.0


def test_evaluate_boids_reports_the_flock_metrics_only(tmp_path) -> None:
    out, rrd = tmp_path / "boids.json", tmp_path / "boids.rrd"
    r = invoke("evaluate", "--policy", "boids", *FEW, "--json", out, "--rrd", rrd, env={"RERUN": "on"})
    assert r.exit_code == 0, r.output
    result = json.loads(out.read_text())
    assert result["learners"] == 0 and "normalized_score" not in result
    assert 0 < result["largest_cluster_fraction"] <= 1 and rrd.stat().st_size > 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--learners", "0"], "--learners 0: env.learners: must be >= 1, got 0"),
        (["--learners", "11"], "--learners 11: env.learners: must not exceed env.population (11 > 10)"),
        (["--set", "env.learners=0"], "env.learners: must be >= 1, got 0"),
        (["--set", "env.learners=12"], "env.learners: must not exceed env.population (12 > 10)"),
        (["--learners", "3", "--radii-grid"], "--radii-grid cannot take several learners yet (--learners 3)"),
        (["--policy", "boids", "--radii-grid"], "--radii-grid cannot take --policy boids"),
        (
            ["--policy", "boids", "--learners", "3"],
            "--policy boids: every member is a boid; leave out --learners",
        ),
        (
            ["--policy", "boids", "--actions", "continuous"],
            "--policy boids: every member is a boid; --actions",
        ),
    ],
)
def test_bad_learner_options_are_one_line(args: list[str], message: str) -> None:
    line = one_line(invoke("evaluate", *args, *FEW))
    assert message in line, line


def test_a_checkpoint_of_another_observation_width_is_refused_in_one_line(tmp_path) -> None:
    data, bc = tmp_path / "data", tmp_path / "bc"
    r = invoke("generate", "--episodes", "4", "--no-record", "--no-progress", "--out", data)
    assert r.exit_code == 0, r.output
    r = invoke("train", "--stage", "bc", "--data", data, "--out", bc, "--no-progress", "--no-record",
               "--set", "bc.epochs=1", "--set", "evaluate.episodes=2", "--set", "env.observe_radii=true")  # fmt: skip
    assert r.exit_code == 0, r.output
    line = one_line(invoke("evaluate", "--policy", bc / "model.pt", "--learners", "3", *FEW))
    assert "takes 13 observation values, the env gives 11" in line, line
