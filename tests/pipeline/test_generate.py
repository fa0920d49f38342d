"""``flock generate`` and ``flock data``: determinism, resume after a kill, refusal to overwrite, CLI errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.config import Config, GenerateConfig
from flock.data import dataset as fd
from flock.errors import FlockError
from flock.pipeline.generate import default_dataset_id, generate

ARGS = ["--episodes", "5", "--shard-episodes", "2", "--seed", "3", "--no-progress"]
runner = CliRunner()


def small_config(**kw: object) -> Config:
    base = dict(episodes=5, shard_episodes=2, seed=3, batch_worlds=1000)
    base.update(kw)
    return Config(generate=GenerateConfig(**base))  # type: ignore[arg-type]


def invoke(*args: str | Path) -> object:
    return runner.invoke(app, [str(a) for a in args])


def file_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def assert_one_line_error(result: object, *needles: str) -> None:
    assert result.exit_code == 1, result.output
    err = result.stderr.strip()
    assert err.startswith("flock: error: ") and "Traceback" not in result.output
    for needle in needles:
        assert needle in err, err


@pytest.fixture(autouse=True)
def _no_params_file(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Run every command where no ./params.yaml is found: the paper's defaults unless a test says otherwise."""
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted run to compare every other run against."""
    out = tmp_path_factory.mktemp("clean") / "ds"
    generate(small_config(), out, progress=False)
    return out


# -- the command ----------------------------------------------------------------------


def test_cli_generate_info_check_export(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    res = invoke("generate", *ARGS, "--out", out)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == [f"shard-0000{i}.mcap" for i in range(3)]
    assert "5 episodes, 250 transitions" in res.stderr

    res = invoke("data", "info", out, "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert (info["files"], info["episodes"], info["steps"]) == (3, 5, 250)
    assert info["expert_agreement"] == 1.0 and sum(info["action_histogram"]) == 250
    tr = fd.load(out)
    assert info["return_mean"] == pytest.approx(tr.rewards.reshape(5, 50).sum(1).mean())
    assert info["datasets"][0]["dataset_id"] == "flock-expert-v0" and info["datasets"][0]["seed"] == "3"
    res = invoke("data", "info", out)
    assert res.exit_code == 0 and "expert_agreement" in res.stdout and "flock-expert-v0" in res.stdout

    res = invoke("data", "check", out)
    assert res.exit_code == 0, res.output
    assert res.stdout.count("ok ") == 3

    import pandas as pd

    res = invoke("data", "export", out, "--to", "parquet", "--world")
    assert res.exit_code == 0, res.output
    df = pd.read_parquet(tmp_path / "ds.parquet")
    assert len(df) == 250 and {"obs_p_x", "next_obs_n", "action", "expert_action", "x_9", "vy_0"} <= set(df)
    np.testing.assert_array_equal(df["reward"].to_numpy(), tr.rewards)
    res = invoke("data", "export", out, "--to", "csv", "--out", tmp_path / "t.csv")
    assert res.exit_code == 0, res.output
    assert len(pd.read_csv(tmp_path / "t.csv")) == 250
    assert_one_line_error(invoke("data", "export", out, "--to", "xlsx"), "--to xlsx")


def test_defaults_come_from_params(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("generate:\n  episodes: 3\n  shard_episodes: 2\n  seed: 5\n  epsilon: 0.25\n")
    res = invoke(
        "generate", "--params", params, "--set", "generate.seed=6", "--no-progress", "--out", tmp_path / "a"
    )
    assert res.exit_code == 0, res.output
    info = fd.read_shard_info(tmp_path / "a" / "shard-00001.mcap")
    assert (info.metadata["seed"], info.metadata["epsilon"], info.num_episodes) == ("6", "0.25", 1)
    assert info.dataset_id == "flock-expert-eps0.25-v0"
    res = invoke("generate", "--params", params, "--no-progress")  # default --out: data/<dataset id>
    assert res.exit_code == 0, res.output
    assert len(list(Path("data/flock-expert-eps0.25-v0").glob("*.mcap"))) == 2
    assert_one_line_error(
        invoke("generate", "--set", "generate.episodes=0", "--out", tmp_path / "z"), "episodes"
    )


def test_same_seed_same_bytes(tmp_path: Path, clean: Path) -> None:
    assert invoke("generate", *ARGS, "--out", tmp_path / "a").exit_code == 0
    assert file_bytes(tmp_path / "a") == file_bytes(clean)
    other = tmp_path / "b"
    assert invoke("generate", *ARGS[:-2], "4", "--no-progress", "--out", other).exit_code == 0
    assert file_bytes(other)["shard-00000.mcap"] != file_bytes(clean)["shard-00000.mcap"]


def test_epsilon_and_random_policies_are_reproducible(tmp_path: Path) -> None:
    cfg = small_config(epsilon=0.5, batch_worlds=1)
    a = generate(cfg, tmp_path / "a", progress=False)
    b = generate(cfg, tmp_path / "b", progress=False)
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    tr = fd.load(tmp_path / "a")
    agreement = (tr.actions == tr.expert_actions).mean()
    assert 0.3 < agreement < 0.8
    assert fd.read_shard_info(a[0]).dataset_id == "flock-expert-eps0.5-v0"
    r = generate(small_config(policy="random"), tmp_path / "r", progress=False)
    tr = fd.load(r)
    assert (tr.actions == tr.expert_actions).mean() < 0.5
    assert len(np.unique(tr.actions)) == 9
    again = generate(small_config(policy="random"), tmp_path / "r2", progress=False)
    assert [p.read_bytes() for p in r] == [p.read_bytes() for p in again]


def test_dataset_ids() -> None:
    assert default_dataset_id("expert", 0.0) == "flock-expert-v0"
    assert default_dataset_id("runs/bc/model.pt", 0.1) == "flock-model-eps0.1-v0"
    with pytest.raises(ValueError, match="name-vN"):
        generate(small_config(), Path("unused"), dataset_id="bad id", progress=False)


# -- never half-written -----------------------------------------------------------------


KILLER = textwrap.dedent(
    """
    import os, signal, sys
    import flock.data.dataset as fd
    mode, out = sys.argv[1], sys.argv[2]
    calls = {"n": 0}
    if mode == "before-rename":  # the second shard is complete in its .tmp file, not yet renamed
        real = os.replace
        def replace(src, dst):
            calls["n"] += 1
            if calls["n"] == 2:
                os.kill(os.getpid(), signal.SIGKILL)
            real(src, dst)
        os.replace = replace
    else:  # killed in the middle of writing the second shard's world messages
        import flock.data.writer as fw
        real = fw._add_messages
        def add(*args):
            calls["n"] += 1
            if calls["n"] == 4:
                if hasattr(args[0], "flush"):  # mcap >= 1.5
                    args[0].flush()
                os.kill(os.getpid(), signal.SIGKILL)
            real(*args)
        fw._add_messages = add
    from flock.cli import app
    app(["generate", "--episodes", "5", "--shard-episodes", "2", "--seed", "3", "--no-progress", "--out", out])
    """
)


@pytest.mark.parametrize("mode", ["before-rename", "mid-write"])
def test_resume_after_a_killed_run(tmp_path: Path, clean: Path, mode: str) -> None:
    out = tmp_path / "ds"
    res = subprocess.run(
        [sys.executable, "-c", KILLER, mode, str(out)], capture_output=True, text=True, cwd=tmp_path
    )
    assert res.returncode == -signal.SIGKILL, res.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["shard-00000.mcap", "shard-00001.mcap.tmp"]
    assert (out / "shard-00000.mcap").read_bytes() == (clean / "shard-00000.mcap").read_bytes()
    # what is there is valid, and the loader refuses the incomplete dataset instead of returning part of it
    assert fd.check(out / "shard-00000.mcap")[0].ok
    with pytest.raises(FlockError, match="incomplete dataset"):
        fd.load(out)
    assert_one_line_error(invoke("generate", *ARGS, "--out", out), "not empty", "--resume", "--force")
    res = invoke("generate", *ARGS, "--out", out, "--resume")
    assert res.exit_code == 0, res.output
    assert "removed shard-00001.mcap.tmp" in res.stderr and "kept 1 complete shard" in res.stderr
    assert file_bytes(out) == file_bytes(clean)


def test_resume_regenerates_damaged_and_missing_shards(tmp_path: Path, clean: Path) -> None:
    out = tmp_path / "ds"
    generate(small_config(), out, progress=False)
    raw = (out / "shard-00001.mcap").read_bytes()
    (out / "shard-00001.mcap").write_bytes(raw[: len(raw) // 2])
    (out / "shard-00002.mcap").unlink()
    notes: list[str] = []
    generate(small_config(), out, resume=True, progress=False, log=notes.append)
    assert any(n.startswith("regenerating shard-00001.mcap: damaged") for n in notes)
    assert file_bytes(out) == file_bytes(clean)
    notes.clear()
    generate(small_config(), out, resume=True, progress=False, log=notes.append)  # nothing to do
    assert notes == ["kept 3 complete shards"]
    assert file_bytes(out) == file_bytes(clean)


def test_resume_never_mixes_datasets(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    generate(small_config(), out, progress=False)
    before = file_bytes(out)
    with pytest.raises(FlockError, match=r"shard-00000\.mcap: belongs to another dataset \(config differs"):
        generate(small_config(seed=4), out, resume=True, progress=False)
    with pytest.raises(FlockError, match="not a shard of this dataset"):
        generate(small_config(episodes=2), out, resume=True, progress=False)
    assert file_bytes(out) == before
    res = invoke("generate", *ARGS[:-2], "4", "--no-progress", "--out", out, "--force")
    assert res.exit_code == 0, res.output
    assert fd.read_shard_info(out / "shard-00000.mcap").metadata["seed"] == "4"


def test_ctrl_c_leaves_only_complete_shards(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, clean: Path
) -> None:
    from flock.data import writer

    real = writer._add_messages
    calls = {"n": 0}

    def interrupt(*args: object) -> None:
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        real(*args)

    monkeypatch.setattr(writer, "_add_messages", interrupt)
    out = tmp_path / "ds"
    res = invoke("generate", *ARGS, "--out", out)
    assert res.exit_code == 130 and "flock: interrupted" in res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["shard-00000.mcap"]
    monkeypatch.setattr(writer, "_add_messages", real)  # (undo() would also undo the chdir)
    res = invoke("generate", *ARGS, "--out", out, "--resume")
    assert res.exit_code == 0, res.output
    assert file_bytes(out) == file_bytes(clean)


# -- one clear line for every bad input -------------------------------------------------------


def test_cli_bad_inputs(tmp_path: Path, clean: Path) -> None:
    assert_one_line_error(invoke("data", "info", tmp_path / "missing"), "missing: no such file or folder")
    (tmp_path / "empty").mkdir()
    assert_one_line_error(invoke("data", "check", tmp_path / "empty"), "empty: no *.mcap shards")
    assert_one_line_error(
        invoke("generate", *ARGS, "--out", tmp_path / "p", "--policy", "nope.pt"), "nope.pt"
    )

    ds = tmp_path / "ds"
    ds.mkdir()
    for name, content in file_bytes(clean).items():
        (ds / name).write_bytes(content)
    cut = ds / "shard-00001.mcap"
    cut.write_bytes(cut.read_bytes()[:-500])
    res = invoke("data", "info", ds)
    assert_one_line_error(res, str(cut), "damaged", "of 2 episodes readable")
    res = invoke("data", "check", ds)
    assert res.exit_code == 1
    assert f"DAMAGED  {cut}: damaged" in res.stdout and res.stdout.count("ok ") == 2
    assert "1 problem found checking 3 files" in res.stderr

    (ds / "notes.mcap").write_text("not a dataset")
    assert_one_line_error(invoke("data", "info", ds / "notes.mcap"), "notes.mcap: not an MCAP file")

    from flock.rollout import ExpertPolicy, rollout

    meta = {k: "1" for k in fd.DATASET_KEYS} | {"schema_version": 9, "config": "{}", "shard_index": 0}
    v9 = fd.write_shard(tmp_path / "v9.mcap", [(0, rollout(ExpertPolicy(), 1, label_continuous=True))], meta)
    res = invoke("data", "check", v9)
    assert (
        res.exit_code == 1
        and "v9.mcap: dataset schema version 9; this flock reads versions 1, 2, 3" in res.stdout
    )
    assert "1 problem found checking 1 file" in res.stderr
    assert_one_line_error(invoke("data", "info", v9), "v9.mcap: dataset schema version 9")
    assert invoke("generate", *ARGS, "--epsilon", "2").exit_code == 2  # a usage error, from typer


def test_help_is_fast_and_light() -> None:
    code = "import sys, flock.cli; print(sorted(m for m in ('mcap', 'pandas', 'torch', 'numba') if m in sys.modules))"
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=os.environ
    )
    assert res.stdout.strip() == "[]"
