"""`flock train` and `flock evaluate` from the command line: bad input, overrides, outputs."""

import json

import pytest
import torch
import yaml
from typer.testing import CliRunner

from flock.cli import app
from flock.config import load_config
from flock.learn import checkpoint, nets

runner = CliRunner()
TINY = ["--no-progress", "--no-record", "--set", "bc.eval_episodes=2", "--set", "offline.eval_episodes=2", "--set", "online.eval_episodes=2", "--set", "evaluate.episodes=2"]


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def assert_one_line_error(result, text):
    assert result.exit_code != 0, result.output
    assert text in result.output, result.output
    assert "Traceback" not in result.output


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "d"
    r = invoke(
        "generate", "--episodes", "4", "--epsilon", "0.3", "--out", out, "--no-progress", "--no-record"
    )
    assert r.exit_code == 0, r.output
    return out


def test_bad_arguments_get_one_clear_line(tmp_path, dataset):
    out = tmp_path / "o"
    assert_one_line_error(invoke("train", "--stage", "foo", "--out", out), "'foo' is not one of")
    assert_one_line_error(invoke("train", "--stage", "bc", "--out", out), "needs --data")
    assert_one_line_error(
        invoke("train", "--stage", "offline", "--data", tmp_path / "none", "--out", out), "no such file"
    )
    (tmp_path / "empty").mkdir()
    assert_one_line_error(
        invoke("train", "--stage", "bc", "--data", tmp_path / "empty", "--out", out), "no *.mcap shards"
    )
    assert_one_line_error(invoke("train", "--stage", "online", "--steps", "0", "--out", out), "--steps")
    assert_one_line_error(
        invoke("train", "--stage", "online", "--init", tmp_path / "none.pt", "--out", out),
        "no such checkpoint",
    )
    small = load_config(None, ["ddqn.hidden=[8, 8]"])
    checkpoint.save_checkpoint(
        tmp_path / "small.pt", net=nets.build_network(small.ddqn), config=small, stage="bc", step=1
    )
    assert_one_line_error(
        invoke(
            "train",
            "--stage",
            "online",
            "--init",
            tmp_path / "small.pt",
            "--steps",
            "10",
            "--out",
            out,
            *TINY,
        ),
        "another architecture",
    )
    assert_one_line_error(invoke("evaluate", "--policy", tmp_path / "nosuch.pt"), "not a policy")
    assert not (out / "model.pt").exists()


def test_offline_flags_reach_the_saved_config_and_evaluate_writes_its_keys(tmp_path, dataset):
    out = tmp_path / "off"
    args = [
        "--stage",
        "offline",
        "--data",
        dataset,
        "--out",
        out,
        "--steps",
        "20",
        "--set",
        "offline.eval_every=10",
    ]
    r = invoke("train", *args, "--dataset-actions", "--cql-alpha", "0.5", *TINY)
    assert r.exit_code == 0, r.output
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["ddqn"]["offline_all_actions"] is False and saved["ddqn"]["offline_cql_alpha"] == 0.5
    assert saved["offline"]["steps"] == 20
    assert torch.load(out / "model.pt", weights_only=True)["stage"] == "offline"
    r = invoke("train", *args, "--all-actions", *TINY)
    assert r.exit_code == 0, r.output
    assert yaml.safe_load((out / "config.yaml").read_text())["ddqn"]["offline_all_actions"] is True
    r = invoke("evaluate", "--policy", out / "model.pt", "--episodes", "3", "--json", tmp_path / "e.json")
    assert r.exit_code == 0, r.output
    result = json.loads((tmp_path / "e.json").read_text())
    required = {"mean_reward", "normalized_score", "expert_agreement", "neighbour_fraction", "alignment"}
    assert required | {"separation_violations", "polarization"} <= set(result)
    assert result["episodes"] == 3
