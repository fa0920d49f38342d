"""The DVC pipeline end to end on a tiny profile: outputs, metrics, and rebuilding only what changed."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from support.paths import ROOT

STAGES = [
    "generate", "bc", "offline", "online", "online_scratch",
    "generate_continuous", "cbc", "td3bc", "td3", "evaluate", "report",
]  # fmt: skip
TRAINED = ["bc", "offline", "online", "online_scratch", "cbc", "td3bc", "td3"]
POLICIES = ["random", "expert", "random_continuous", "expert_continuous", *TRAINED]

pytestmark = pytest.mark.slow


def tiny_profile(params: dict) -> dict:
    params["generate"].update(episodes=40, shard_episodes=20, batch_worlds=40)
    params["bc"].update(epochs=2, eval_episodes=4)
    params["offline"].update(steps=200, eval_every=100, eval_episodes=4)
    params["online"].update(
        steps=400, finetune_steps=300, learning_starts=100, checkpoint_every=200, eval_every=200,
        eval_episodes=4, buffer_size=5000,
    )  # fmt: skip
    params["ddqn"].update(offline_batch_size=64, target_update=100, eps_decay_steps=300, offline_eval_episodes=4,
                          finetune_eval_episodes=4)  # fmt: skip
    params["td3"].update(offline_batch_size=64, eval_episodes=4)
    params["evaluate"].update(episodes=4)
    params["td3"].update(random_steps=100, wsrl_steps=100, finetune_critic_warmup=50)
    return params


def git(cwd: Path, *args: str) -> None:
    subprocess.run(
        ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=cwd, check=True, capture_output=True
    )


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    pytest.importorskip("dvc")
    work = tmp_path_factory.mktemp("pipeline")
    for name in ("flock", "dvc.yaml", ".dvcignore", ".gitignore", ".dvc"):
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, work / name, ignore=shutil.ignore_patterns("__pycache__", "tmp", "cache"))
        else:
            shutil.copy(src, work / name)
    params = tiny_profile(yaml.safe_load((ROOT / "params.yaml").read_text()))
    (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    git(work, "init", "-q")
    git(work, "add", "-A")
    git(work, "commit", "-qm", "tiny pipeline")
    return work


def reproduce(work: Path) -> list[str]:
    """Run ``dvc repro`` in its own process; returns the stages that ran.

    In-process, DVC can leave SIGINT ignored (it restores the old handler only when
    that handler is truthy), which later subprocesses would inherit.
    """
    out = subprocess.run(["dvc", "repro"], cwd=work, capture_output=True, text=True, check=True).stdout
    return re.findall(r"Running stage '([^']+)'", out)


def test_pipeline_builds_then_rebuilds_only_what_changed(project, monkeypatch):
    monkeypatch.setenv("DVC_NO_ANALYTICS", "1")
    ran = reproduce(project)
    assert sorted(ran) == sorted(STAGES)
    data = project / "data"
    assert len(list((data / "dataset").glob("shard-*.mcap"))) == 2
    assert len(list((data / "dataset_continuous").glob("shard-*.mcap"))) == 2
    for stage in TRAINED:
        for name in ("model.pt", "metrics.json", "curve.csv", "curve.png", "run.rrd", "checkpoint.pt"):
            assert (data / stage / name).is_file(), (stage, name)
    for policy in POLICIES:
        result = json.loads((data / "evaluate" / f"{policy}.json").read_text())
        assert result["episodes"] == 4 and "mean_reward" in result and "normalized_score" in result
    assert json.loads((data / "evaluate" / "expert.json").read_text())["normalized_score"] == 1.0
    a_c = json.loads((data / "evaluate" / "expert_continuous.json").read_text())
    assert a_c["action_kind"] == "continuous" and a_c["normalized_score"] > 0.9
    report = (data / "report" / "report.md").read_text()
    assert "| Reynolds expert a* |" in report and "frame_strip.png" in report
    assert "| continuous Reynolds expert a*_c (33 x 33 grid) |" in report and "| TD3 fine-tuning" in report
    for figure in ("learning_curves.png", "continuous_curves.png"):
        assert (data / "report" / figure).read_bytes()[:4] == b"\x89PNG"

    shown = subprocess.run(
        ["dvc", "metrics", "show", "--json"], cwd=project, capture_output=True, text=True, check=True
    )
    metrics = json.loads(shown.stdout)
    files = next(iter(metrics.values()))["data"]
    for policy in POLICIES:
        assert "mean_reward" in files[f"data/evaluate/{policy}.json"]["data"]

    assert reproduce(project) == []  # nothing changed, nothing runs

    params = yaml.safe_load((project / "params.yaml").read_text())
    params["offline"]["steps"] = 150
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    # the offline section sets both offline stages' steps: both rerun, with what follows them
    assert sorted(reproduce(project)) == sorted(["offline", "online", "td3bc", "td3", "evaluate", "report"])

    # A change to the world's code reruns every stage that runs it (the from-scratch runs and
    # the evaluations included): the deps are code folders, not hand-picked files.
    with open(project / "flock" / "world" / "sim.py", "a") as f:
        f.write("\n# touched by the pipeline test\n")
    assert sorted(reproduce(project)) == sorted(STAGES)


def test_dag_lists_the_stages_in_order(project):
    out = subprocess.run(
        ["dvc", "dag", "--md"], cwd=project, capture_output=True, text=True, check=True
    ).stdout
    stages = yaml.safe_load((project / "dvc.yaml").read_text())["stages"]
    assert list(stages) == STAGES
    assert all(s in out for s in STAGES)
