"""Continuous-action datasets (docs/spec.md, section 7): ``flock generate --actions continuous`` and the labels both kinds carry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.config import Config, GenerateConfig
from flock.data import dataset as fd
from flock.pipeline.generate import default_dataset_id, generate
from flock.world.expert import continuous_expert, label
from flock.world.spaces import GRID_STEP

runner = CliRunner()


def config(**kw: object) -> Config:
    base = dict(episodes=6, shard_episodes=4, seed=11, epsilon=0.3, batch_worlds=1000)
    base.update(kw)
    return Config(generate=GenerateConfig(**base))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def datasets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The same six worlds as a continuous and as a discrete dataset."""
    root = tmp_path_factory.mktemp("kinds")
    out = {}
    for kind in ("continuous", "discrete"):
        out[kind] = root / kind
        generate(config(actions=kind), out[kind], progress=False)
    return out


def test_continuous_dataset_stores_velocities_and_both_expert_labels(datasets) -> None:
    path = datasets["continuous"]
    assert [i.action_kind for i in fd.scan(path)] == ["continuous", "continuous"]
    assert fd.read_shard_info(path / fd.shard_name(0)).metadata["dataset_id"] == default_dataset_id(
        "expert", 0.3, "continuous"
    ) == "flock-expert-continuous-eps0.3-v0"
    episodes = list(fd.iter_episodes(path))
    pos = np.concatenate([e.positions[:-1] for e in episodes])
    vel = np.concatenate([e.velocities[:-1] for e in episodes])
    tr = fd.load(path)
    assert tr.actions.dtype == np.float32 and tr.actions.shape == (300, 2)
    # the stored labels are those of the stored worlds: a*_c, a* and the Reynolds velocity
    lab = continuous_expert(pos, vel, Config().env)
    np.testing.assert_array_equal(tr.expert_velocity, lab.velocity)
    np.testing.assert_array_equal(tr.expert_actions, label(pos, vel, Config().env).expert_action)
    on_grid = tr.expert_velocity / GRID_STEP
    np.testing.assert_array_equal(on_grid, np.rint(on_grid))
    # the behaviour: a*_c, or with probability epsilon a uniform velocity off the grid
    took_expert = (tr.actions == tr.expert_velocity.astype(np.float32)).all(-1)
    assert 0.55 < took_expert.mean() < 0.85
    other = tr.actions[~took_expert] / GRID_STEP
    assert (np.abs(other - np.rint(other)) > 1e-3).any(-1).mean() > 0.9
    assert np.abs(tr.actions).max() <= 1.0


def test_discrete_datasets_carry_a_star_c_too_on_the_same_worlds(datasets) -> None:
    cont, disc = fd.load(datasets["continuous"]), fd.load(datasets["discrete"])
    assert disc.action_kind == "discrete" and np.isfinite(disc.expert_velocity).all()
    first = disc.step == 0  # the same seeds: the same first world, so the same labels there
    np.testing.assert_array_equal(disc.obs[first], cont.obs[first])
    np.testing.assert_array_equal(disc.expert_velocity[first], cont.expert_velocity[first])
    np.testing.assert_array_equal(disc.expert_actions[first], cont.expert_actions[first])


def test_the_generate_and_evaluate_commands_take_actions(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "c"
    res = runner.invoke(
        app, ["generate", "--actions", "continuous", "--episodes", "2", "--out", str(out), "--no-progress",
              "--no-record"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert fd.scan(out)[0].action_kind == "continuous"
    res = runner.invoke(app, ["generate", "--actions", "sideways", "--episodes", "2", "--out", str(tmp_path / "x")])
    assert res.exit_code == 1 and res.stderr.strip().count("\n") == 0
    assert "generate.actions: must be discrete or continuous" in res.stderr and not (tmp_path / "x").exists()

    results = {}
    for kind in ("discrete", "continuous"):
        for policy in ("random", "expert"):
            path = tmp_path / f"{policy}_{kind}.json"
            res = runner.invoke(
                app, ["evaluate", "--policy", policy, "--actions", kind, "--episodes", "6", "--json", str(path)]
            )
            assert res.exit_code == 0, res.output
            results[policy, kind] = json.loads(path.read_text())
            assert results[policy, kind]["action_kind"] == kind
    # one scale: random discrete 0, a* 1; a*_c beats a*, random velocities are near random actions
    assert results["expert", "discrete"]["normalized_score"] == 1.0
    assert results["random", "discrete"]["normalized_score"] == 0.0
    assert results["expert", "continuous"]["normalized_score"] > 1.0
    assert abs(results["random", "continuous"]["normalized_score"]) < 0.3
    res = runner.invoke(app, ["evaluate", "--policy", "expert", "--actions", "diagonal", "--episodes", "2"])
    assert res.exit_code == 1 and "--actions diagonal: choose discrete or continuous" in res.stderr
