"""flock aggregate: results over seeds from hand-made run folders (evaluation.json, curve.csv)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.pipeline.aggregate import aggregate, compare, run_aggregate

runner = CliRunner()

# Final normalized scores, by hand. Five seeds each: the IQM drops the lowest and the highest.
BC = [0.95, 0.99, 0.97, 0.96, 0.98]  # mean 0.97, IQM (0.96 + 0.97 + 0.98) / 3 = 0.97
OFFLINE = [0.97, 0.98, 1.01, 0.99, 1.00]  # mean 0.99, IQM 0.99
# P(offline > bc) over the 25 pairs: offline's 0.97 beats bc's 0.95 and 0.96 and ties its 0.97, and
# so on: 19 wins and 3 ties (0.97, 0.98, 0.99 on both sides) -> (19 + 3/2) / 25 = 0.82
POI_OFFLINE_BC = 0.82


def make_run(
    folder: Path,
    score: float | None,
    curve: list[tuple[int, float]] | None = None,
    stage: str | None = None,
    episodes: int = 1000,
) -> Path:
    folder.mkdir(parents=True)
    if score is not None:
        result = {
            "policy": str(folder / "model.pt"),
            "mean_reward": -60.0,
            "normalized_score": score,
            "random_reward": -885.3,
            "expert_reward": -54.5,
            "episodes": episodes,
        }
        (folder / "evaluation.json").write_text(json.dumps(result))
    if stage is not None:
        (folder / "metrics.json").write_text(json.dumps({"stage": stage, "final": {}}))
    if curve is not None:
        rows = ["step,loss,eval_reward,eval_score"] + [f"{s},0.5,-70.0,{v}" for s, v in curve]
        (folder / "curve.csv").write_text("\n".join(rows) + "\n")
    (folder / "config.yaml").write_text("evaluate:\n  episodes: 1000\n")
    return folder


@pytest.fixture
def results(tmp_path) -> Path:
    """bc and offline groups of five seeds; bc's curves: three on one step grid, one on another, one without."""
    root = tmp_path / "results"
    bc_curves = {
        0: [(1, 0.5), (2, 0.8), (3, 0.90)],
        1: [(1, 0.6), (2, 0.7), (3, 0.95)],
        2: [(1, 0.7), (2, 0.9), (3, 1.00)],
        3: [(1, 0.6), (2, 0.8)],  # stopped early: another step grid
        4: None,
    }
    for k, score in enumerate(BC):
        make_run(root / "bc" / f"seed_{k}", score, bc_curves[k], stage="bc")
    for k, score in enumerate(OFFLINE):
        make_run(root / "offline" / f"seed_{k + 10}", score, [(5000, score - 0.1), (10000, score)], "offline")
    (root / "offline" / "notes").mkdir()  # not a seed folder: ignored
    return root


def test_aggregate_values(results):
    agg = aggregate(results)
    assert list(agg) == ["bc", "offline"]  # the pipeline's order
    bc, off = agg["bc"], agg["offline"]
    assert bc["n_seeds"] == 5 and bc["seeds"] == [0, 1, 2, 3, 4]
    assert bc["scores"] == BC
    assert off["seeds"] == [10, 11, 12, 13, 14] and off["scores"] == OFFLINE
    assert bc["label"] == "behaviour cloning" and bc["stage"] == "bc"
    assert bc["summary"]["mean"] == pytest.approx(0.97)
    assert bc["summary"]["iqm"] == pytest.approx(0.97)
    assert off["summary"]["mean"] == pytest.approx(0.99)
    assert off["summary"]["iqm"] == pytest.approx(0.99)
    for g in (bc, off):
        s = g["summary"]
        assert min(g["scores"]) <= s["ci_low"] < s["iqm"] < s["ci_high"] <= max(g["scores"])


def test_aggregate_curve_band(results):
    c = aggregate(results)["bc"]["curve"]
    assert c["step"] == [1, 2, 3]
    assert c["seeds"] == [0, 1, 2, 3]  # seed 3 stopped early: it counts up to its last evaluation
    assert c["n"] == [4, 4, 3]
    assert set(c["left_out"]) == {"seed_4"}
    assert "no curve.csv" in c["left_out"]["seed_4"]
    # four seeds: int(0.25 * 4) = 1 cut from each end; three seeds at step 3: the IQM is the mean
    np.testing.assert_allclose(c["iqm"], [0.6, 0.8, 0.95])
    assert all(lo <= m <= hi for lo, m, hi in zip(c["ci_low"], c["iqm"], c["ci_high"]))
    # step 1's values 0.5, 0.6, 0.7: a resample's mean is at least 0.5 and at most 0.7
    assert 0.5 <= c["ci_low"][0] < 0.6 < c["ci_high"][0] <= 0.7


def test_compare_headline_pairs(results):
    agg = aggregate(results)
    (c,) = compare(agg)  # online and online_scratch are missing: only offline vs bc
    assert (c["x"], c["y"]) == ("offline", "bc")
    assert c["poi"] == pytest.approx(POI_OFFLINE_BC)
    assert c["ci_low"] <= c["poi"] <= c["ci_high"]
    assert c["n_x"] == c["n_y"] == 5
    (rev,) = compare(agg, [("bc", "offline")])
    assert rev["poi"] == pytest.approx(1 - POI_OFFLINE_BC)
    assert compare(agg, [("online", "offline")]) == []


def test_run_aggregate_writes_json_markdown_and_figures(results, tmp_path):
    out = tmp_path / "out"
    run_aggregate(results, out)
    data = json.loads((out / "aggregate.json").read_text())
    assert data["statistics"]["n_resamples"] == 10_000
    assert data["groups"]["bc"]["scores"] == BC
    assert data["groups"]["offline"]["summary"]["iqm"] == pytest.approx(0.99)
    assert data["comparisons"][0]["poi"] == pytest.approx(POI_OFFLINE_BC)
    for name in ("learning_curves.png", "scores.png"):
        png = (out / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    md = (out / "results.md").read_text()
    assert "| policy | seeds | mean | IQM | 95% CI |" in md
    assert "| behaviour cloning | 5 | 0.970 | 0.970 |" in md
    row = next(line for line in md.splitlines() if line.startswith("| offline Double DQN") and "0.82" in line)
    c = data["comparisons"][0]
    expected = "real at 95%" if c["ci_low"] > 0.5 or c["ci_high"] < 0.5 else "within noise"
    assert expected in row
    assert "![learning curves](learning_curves.png)" in md and "![scores](scores.png)" in md
    assert "seed_4" in md  # the curve left out is named
    # reproducible: the same folder gives the same file
    run_aggregate(results, tmp_path / "again")
    assert (tmp_path / "again" / "aggregate.json").read_bytes() == (out / "aggregate.json").read_bytes()


def test_a_clear_difference_is_real_and_a_small_one_is_noise(tmp_path):
    root = tmp_path / "r"
    for k, (on, off, scratch) in enumerate(
        zip(
            [0.990, 0.992, 0.991, 0.993, 0.989],
            [0.988, 0.993, 0.990, 0.991, 0.992],
            [0.90, 0.93, 0.88, 0.95, 0.91],
        )
    ):
        make_run(root / "online" / f"seed_{k}", on)
        make_run(root / "offline" / f"seed_{k}", off)
        make_run(root / "online_scratch" / f"seed_{k}", scratch)
    data = run_aggregate(root)
    by_pair = {(c["x"], c["y"]): c for c in data["comparisons"]}
    assert set(by_pair) == {("online", "offline"), ("online", "online_scratch")}
    assert (
        by_pair[("online", "online_scratch")]["poi"] == 1.0
    )  # every fine-tuned seed beats every scratch seed
    assert by_pair[("online", "online_scratch")]["verdict"] == "real at 95%"
    assert by_pair[("online", "online_scratch")]["better"] == "online"
    assert by_pair[("online", "offline")]["verdict"] == "within noise"
    md = (root / "results.md").read_text()
    assert "within noise" in md and "real at 95%" in md


def test_one_seed_and_equal_seeds(tmp_path):
    root = tmp_path / "r"
    make_run(root / "bc" / "seed_0", 0.97)  # one seed: no interval
    for k in range(3):
        make_run(root / "offline" / f"seed_{k}", 0.98)  # all equal: [x, x]
    run_aggregate(root)
    data = json.loads((root / "aggregate.json").read_text())  # strict JSON: null, never NaN
    bc, off = data["groups"]["bc"]["summary"], data["groups"]["offline"]["summary"]
    assert bc["n"] == 1 and bc["mean"] == 0.97 and bc["ci_low"] is None and bc["ci_high"] is None
    assert off["ci_low"] == pytest.approx(0.98) and off["ci_high"] == pytest.approx(0.98)
    (c,) = data["comparisons"]
    assert c["poi"] == 1.0 and c["ci_low"] is None and c["significant"] is None
    md = (root / "results.md").read_text()
    assert "| behaviour cloning | 1 | 0.970 | 0.970 | n/a |" in md
    assert "fewer than 2 seeds" in md
    assert data["groups"]["bc"]["curve"] is None  # no curve.csv anywhere: no band, still a figure
    assert (root / "learning_curves.png").is_file()


def test_a_group_folder_given_directly(results):
    agg = aggregate(results / "offline")
    assert list(agg) == ["offline"] and agg["offline"]["scores"] == OFFLINE


def test_a_sweep_folder(tmp_path):
    root = tmp_path / "sweep"
    for k, score in enumerate([0.9, 0.92, 0.94]):
        make_run(root / "lr_0.001" / f"seed_{k}", score, [(100, score)], stage="online")
        make_run(root / "lr_0.0001" / f"seed_{k}", score - 0.05, [(100, score)], stage="online")
    (root / "sweep.json").write_text(json.dumps({"trials": 2}))
    data = run_aggregate(root, pairs=[("lr_0.001", "lr_0.0001")])
    assert data["sweep"] is True
    assert sorted(data["groups"]) == ["lr_0.0001", "lr_0.001"]
    assert data["groups"]["lr_0.001"]["summary"]["mean"] == pytest.approx(0.92)
    (c,) = data["comparisons"]
    # 0.9, 0.92, 0.94 against 0.85, 0.87, 0.89: every one of the nine pairs is a win -> 1
    assert (c["x"], c["y"], c["poi"]) == ("lr_0.001", "lr_0.0001", 1.0)


def test_different_evaluation_worlds_are_warned(tmp_path):
    root = tmp_path / "r"
    make_run(root / "bc" / "seed_0", 0.97)
    make_run(root / "bc" / "seed_1", 0.96, episodes=20)
    data = run_aggregate(root)
    assert data["warnings"] and "different numbers of episodes" in data["warnings"][0]
    assert "Warning:" in (root / "results.md").read_text()


# -- the command line ---------------------------------------------------------------------------


def invoke(*args):
    return runner.invoke(app, ["aggregate", *[str(a) for a in args]])


def one_line(result) -> str:
    assert result.exit_code == 1, (result.exit_code, result.output)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("flock: error: ") and "Traceback" not in result.output
    return lines[0]


def test_cli(results, tmp_path):
    out = tmp_path / "report"
    r = invoke(results, "--out", out, "--compare", "bc:offline", "--resamples", 2000)
    assert r.exit_code == 0, r.output
    assert "bc: 5 seeds, mean 0.970, IQM 0.970" in r.stdout
    assert "P(offline > bc) = 0.82" in r.stdout and "P(bc > offline) = 0.18" in r.stdout
    data = json.loads((out / "aggregate.json").read_text())
    assert data["statistics"]["n_resamples"] == 2000
    assert {(c["x"], c["y"]) for c in data["comparisons"]} == {("offline", "bc"), ("bc", "offline")}
    assert not (results / "aggregate.json").exists()  # --out, not ROOT


def test_cli_no_seed_runs(tmp_path):
    (tmp_path / "empty" / "bc").mkdir(parents=True)
    assert "no seed runs" in one_line(invoke(tmp_path / "empty"))
    assert "not a folder" in one_line(invoke(tmp_path / "missing"))


def test_cli_missing_evaluation(results):
    (results / "offline" / "seed_12" / "evaluation.json").unlink()
    line = one_line(invoke(results))
    run = results / "offline" / "seed_12"
    assert f"{run}: no evaluation.json" in line
    assert f"flock evaluate --policy {run}/model.pt --json {run}/evaluation.json" in line
    assert not (results / "aggregate.json").exists()


@pytest.mark.parametrize(
    ("path", "text", "said"),
    [
        ("bc/seed_1/evaluation.json", '{"normalized_score": 0.9', "not valid JSON"),
        ("bc/seed_1/evaluation.json", "[0.9]", "expected a JSON object"),
        ("bc/seed_1/evaluation.json", '{"mean_reward": -60}', "normalized_score is None"),
        ("bc/seed_1/evaluation.json", '{"normalized_score": "high"}', "not a finite number"),
        ("bc/seed_1/metrics.json", "{stage: bc", "not valid JSON"),
        ("bc/seed_0/curve.csv", "step,eval_score\n1,abc\n", "not a curve"),
        ("sweep.json", "{", "not valid JSON"),
    ],
)
def test_cli_damaged_files(results, path, text, said):
    (results / path).write_text(text)
    line = one_line(invoke(results))
    assert said in line and str(results / path) in line


def test_cli_bad_compare(results):
    assert "expected two group names as X:Y" in one_line(invoke(results, "--compare", "online"))
    line = one_line(invoke(results, "--compare", "continuous:bc"))
    assert "no group continuous" in line and "bc, offline" in line


def test_nan_free_json(results):
    run_aggregate(results)
    text = (results / "aggregate.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert not math.isnan(json.loads(text)["groups"]["bc"]["summary"]["ci_low"])


def test_a_curve_on_other_steps_is_left_out_of_the_band(tmp_path):
    root = tmp_path / "r"
    make_run(root / "bc" / "seed_0", 0.9, [(1, 0.5), (2, 0.7)], stage="bc")
    make_run(root / "bc" / "seed_1", 0.9, [(1, 0.7), (2, 0.9)], stage="bc")
    make_run(root / "bc" / "seed_2", 0.9, [(1, 0.1), (5, 0.2)], stage="bc")  # not a prefix of the grid
    c = aggregate(root)["bc"]["curve"]
    assert c["seeds"] == [0, 1] and c["n"] == [2, 2]
    assert "differ" in c["left_out"]["seed_2"]
    np.testing.assert_allclose(c["iqm"], [0.6, 0.8])


def test_flock_metrics_are_summarized_where_every_seed_has_them(tmp_path):
    root = tmp_path / "metrics"
    for k, (polar, align) in enumerate([(0.5, 0.7), (0.6, 0.8), (0.7, 0.9)]):
        run = make_run(root / "a" / f"seed_{k}", 0.9 + k / 100)
        data = json.loads((run / "evaluation.json").read_text())
        data.update(polarization=polar, alignment=align if k else float("nan"))
        (run / "evaluation.json").write_text(json.dumps(data))
    result = run_aggregate(root, tmp_path / "out", n_resamples=200)
    metrics = result["groups"]["a"]["metrics"]
    assert set(metrics) == {"polarization"}  # alignment is NaN for one seed: left out
    assert metrics["polarization"]["iqm"] == pytest.approx(0.6)
    assert metrics["polarization"]["values"] == [0.5, 0.6, 0.7]
    text = (tmp_path / "out" / "results.md").read_text()
    assert "## Flock metrics" in text and "| policy | polarization |" in text and "| a | 0.600 [" in text


def test_groups_taken_in_order_with_their_labels(results, tmp_path):
    out = tmp_path / "only"
    r = invoke(results, "--out", out, "--group", "offline=offline, relabelled", "--group", "bc")
    assert r.exit_code == 0, r.output
    data = json.loads((out / "aggregate.json").read_text())
    assert list(data["groups"]) == ["offline", "bc"]
    assert data["groups"]["offline"]["label"] == "offline, relabelled"
    assert data["groups"]["bc"]["label"] == "behaviour cloning"
    r = invoke(results, "--out", tmp_path / "one", "--group", "bc")
    assert list(json.loads((tmp_path / "one" / "aggregate.json").read_text())["groups"]) == ["bc"]


def test_cli_bad_group(results, tmp_path):
    line = one_line(invoke(results, "--out", tmp_path / "o", "--group", "online"))
    assert "--group online: no group online" in line and "bc, offline" in line
    assert "expected a group name, or NAME=LABEL" in one_line(invoke(results, "--group", "bc="))
    assert not (tmp_path / "o").exists()
