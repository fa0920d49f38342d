"""The flock study's report: deployed scores over seeds, training as a flock against alone, against the boids."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from flock.errors import FlockError
from flock.pipeline.flock_study import FLOCK_COLUMNS, read_groups, run_flock_report

from support.cli import invoke, one_line


def _write(path: Path, score: float | None, learners: int = 10, **flock: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    row = {key: flock.get(key, 0.5) for key in FLOCK_COLUMNS}
    row.update(learners=learners, episodes=1000, policy=str(path.with_suffix(".pt")))
    if score is not None:
        row["normalized_score"] = score
    path.write_text(json.dumps(row))


def _study(root: Path) -> None:
    for s, (alone, flock) in enumerate(
        [(0.90, 0.95), (0.91, 0.96), (0.92, 0.97), (0.905, 0.955), (0.915, 0.965)]
    ):
        _write(root / "bc_k1" / f"seed_{s}.json", alone, flock_polarization=0.40 + 0.01 * s)
        _write(root / "bc_k10" / f"seed_{s}.json", flock, flock_polarization=0.60 + 0.01 * s)
        _write(root / "cbc_k1" / f"seed_{s}.json", 0.97 + 0.001 * s)
        _write(root / "cbc_k10" / f"seed_{s}.json", 0.97 + 0.001 * (4 - s))
    _write(root / "reference" / "boids.json", None, learners=0, flock_polarization=0.61)
    _write(root / "reference" / "expert.json", 1.0)


def test_the_report_finds_real_differences_and_calls_ties_noise(tmp_path: Path) -> None:
    _study(tmp_path / "deployed")
    md = run_flock_report(tmp_path / "deployed", tmp_path / "report")
    result = json.loads((tmp_path / "report" / "report.json").read_text())
    pairs = {(p["x"], p["y"]): p for p in result["comparisons"]}
    assert pairs[("bc_k10", "bc_k1")]["poi"] == 1.0 and pairs[("bc_k10", "bc_k1")]["significant"]
    assert not pairs[("cbc_k10", "cbc_k1")]["significant"]  # the same five values in another order
    assert result["groups"]["bc_k10"]["score"]["iqm"] == pytest.approx(0.96, abs=1e-9)
    # boids' polarization 0.61 lies inside bc_k10's 0.60..0.64, above bc_k1's 0.40..0.44
    assert result["against_boids"]["bc_k10"]["flock_polarization"] == "as boids"
    assert result["against_boids"]["bc_k1"]["flock_polarization"] == "below"
    text = md.read_text()
    assert "| bc_k10 | bc_k1 | 1.00 |" in text and "X higher" in text
    assert (tmp_path / "report" / "scores.png").stat().st_size > 1000


def test_groups_must_be_deployed_as_one_flock(tmp_path: Path) -> None:
    _study(tmp_path)
    _write(tmp_path / "bc_k10" / "seed_5.json", 0.9, learners=3)
    with pytest.raises(FlockError, match="mix flocks of"):
        read_groups(tmp_path)


def test_bad_study_folders_are_one_line(tmp_path: Path) -> None:
    line = one_line(invoke("report", "--flock", "--data", tmp_path / "absent", "--out", tmp_path / "r"))
    assert "no such folder" in line
    (tmp_path / "empty").mkdir()
    line = one_line(invoke("report", "--flock", "--data", tmp_path / "empty", "--out", tmp_path / "r"))
    assert "run the flock study first" in line
    bad = tmp_path / "bad" / "bc_k1" / "seed_0.json"
    bad.parent.mkdir(parents=True)
    bad.write_text("{not json")
    line = one_line(invoke("report", "--flock", "--data", tmp_path / "bad", "--out", tmp_path / "r"))
    assert "not a readable evaluation" in line
    line = one_line(invoke("report", "--flock", "--radii", "--data", tmp_path, "--out", tmp_path / "r"))
    assert "give one" in line


def test_a_variant_is_compared_with_its_algorithm_at_the_same_k(tmp_path: Path) -> None:
    from flock.pipeline.flock_study import comparisons

    for s in range(3):
        _write(tmp_path / "online_k10" / f"seed_{s}.json", 0.95 + 0.001 * s)
        _write(tmp_path / "onlinews_k10" / f"seed_{s}.json", 0.90 + 0.001 * s)
    pairs = {(p["x"], p["y"]): p["poi"] for p in comparisons(read_groups(tmp_path))}
    assert pairs == {("onlinews_k10", "online_k10"): 0.0}


def test_a_group_on_other_data_is_compared_with_its_plain_group_and_with_one_learner(tmp_path: Path) -> None:
    from flock.pipeline.flock_study import comparisons

    _study(tmp_path)
    for s in range(5):
        _write(tmp_path / "bc_k10_x10" / f"seed_{s}.json", 0.99 + 0.001 * s)
        _write(tmp_path / "bc_k1_x10" / f"seed_{s}.json", 0.995 + 0.001 * s)
    _write(tmp_path / "bc_k10_other" / "seed_0.json", 0.5)  # a suffix the report does not know: not a group
    groups = read_groups(tmp_path)
    assert "bc_k10_other" not in groups and groups["bc_k10_x10"]["suffix"] == "x10"
    pairs = {(p["x"], p["y"]): p["poi"] for p in comparisons(groups)}
    assert pairs[("bc_k10_x10", "bc_k10")] == 1.0 and pairs[("bc_k10_x10", "bc_k1")] == 1.0
    assert pairs[("bc_k10_x10", "bc_k1_x10")] == 0.0 and pairs[("bc_k1_x10", "bc_k1")] == 1.0
    assert ("bc_k1_x10", "bc_k1_x10") not in pairs
    md = run_flock_report(tmp_path, tmp_path / "out").read_text()
    assert "| BC | k = 10, ten times the steps | 5 |" in md
