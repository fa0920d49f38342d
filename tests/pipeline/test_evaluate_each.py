"""``flock evaluate --each``: several policies in one command score exactly as one command each."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.pipeline.evaluate import Entry, parse_entry

runner = CliRunner()
EP = ["--episodes", "6"]


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def one_line(result) -> str:
    assert result.exit_code != 0, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flock: error: "), result.stderr
    return lines[0]


@pytest.fixture(scope="module")
def bc_model(tmp_path_factory):
    root = tmp_path_factory.mktemp("each")
    r = invoke("generate", "--episodes", 10, "--no-record", "--no-progress", "--out", root / "data")
    assert r.exit_code == 0, r.output
    r = invoke(
        "train", "--stage", "bc", "--data", root / "data", "--out", root / "bc", "--no-progress", "--no-record",
        "--set", "bc.epochs=1", "--set", "bc.eval_episodes=2", "--set", "offline.eval_episodes=2", "--set", "online.eval_episodes=2",
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    return root / "bc" / "model.pt"


def test_parse_entry():
    assert parse_entry("bc=data/bc/model.pt") == Entry("bc", "data/bc/model.pt")
    assert parse_entry("rc=random:continuous") == Entry("rc", "random", "continuous")
    assert parse_entry("e=expert:discrete") == Entry("e", "expert", "discrete")
    assert parse_entry("odd=runs/a:b/model.pt") == Entry("odd", "runs/a:b/model.pt")


@pytest.mark.parametrize("workers", [1, 2])
def test_each_equals_one_command_per_policy(tmp_path, bc_model, workers):
    each = {"random": ("random", None), "expert_c": ("expert", "continuous"), "bc": (str(bc_model), None)}
    args = []
    for name, (policy, kind) in each.items():
        args += ["--each", f"{name}={policy}" + (f":{kind}" if kind else "")]
    many = invoke("evaluate", *args, *EP, "--out", tmp_path / "many", "--workers", workers, "--no-record")
    assert many.exit_code == 0, many.output
    for name, (policy, kind) in each.items():
        single = tmp_path / f"{name}.json"
        extra = ["--actions", kind] if kind else []
        r = invoke("evaluate", "--policy", policy, *extra, *EP, "--json", single)
        assert r.exit_code == 0, r.output
        assert json.loads((tmp_path / "many" / f"{name}.json").read_text()) == json.loads(single.read_text())
        assert not (tmp_path / "many" / f"{name}.rrd").exists()
        assert f"{name}: normalized score" in many.output


def test_each_records(tmp_path):
    r = invoke("evaluate", "--each", "a=expert", *EP, "--out", tmp_path)
    assert r.exit_code == 0, r.output
    assert "a: normalized score 1.0000" in r.output
    assert (tmp_path / "a.rrd").stat().st_size > 0
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--each", "nameonly", "--out", "X"], "write NAME=POLICY"),
        (["--each", "a b=expert", "--out", "X"], "names files"),
        (["--each", "a=random:sideways", "--out", "X"], "discrete or continuous"),
        (["--each", "a=expert", "--each", "a=random", "--out", "X"], "given twice"),
        (["--each", "a=missing/model.pt", "--out", "X"], "no such checkpoint"),
        (["--each", "a=expert"], "give --out"),
        (["--each", "a=expert", "--policy", "random", "--out", "X"], "leave out --policy"),
        (["--policy", "random", "--out", "X"], "go with --each"),
    ],
)
def test_bad_each(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    line = one_line(invoke("evaluate", *args, *EP))
    assert words in line, line
    assert not (tmp_path / "X").exists()
