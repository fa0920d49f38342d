"""The DVC pipelines and the sweep follow the one plan of the pipeline (flock.pipeline.stages)."""

from __future__ import annotations

import copy

import yaml

from flock.pipeline import stages as plan
from flock.pipeline.sweep import PIPELINE_STAGES

from support.paths import ROOT


def load(name: str) -> dict[str, dict]:
    return yaml.safe_load((ROOT / name).read_text())["stages"]


def test_dvc_yaml_follows_the_plan():
    assert plan.check_main(load("dvc.yaml")) == []


def test_the_seed_study_follows_the_plan():
    assert plan.check_seed_study(load("studies/dvc.yaml")) == []


def test_the_sweep_runs_the_plans_chain():
    assert PIPELINE_STAGES == plan.SWEEP_PIPELINE == ("bc", "offline", "online")


def test_a_rewired_stage_fails_the_check():
    main = load("dvc.yaml")
    rewired = copy.deepcopy(main)
    rewired["td3"]["cmd"] = rewired["td3"]["cmd"].replace("data/td3bc/model.pt", "data/cbc/model.pt")
    problems = plan.check_main(rewired)
    assert any("dvc.yaml:td3: --init data/cbc/model.pt, the plan says data/td3bc/model.pt" in p for p in problems)
    dropped = {k: v for k, v in main.items() if k != "cbc"}
    assert any("the plan runs" in p for p in plan.check_main(dropped))
    unevaluated = copy.deepcopy(main)
    unevaluated["evaluate"]["cmd"] = unevaluated["evaluate"]["cmd"].replace("--each td3=data/td3/model.pt", "")
    assert "dvc.yaml:evaluate: does not evaluate td3" in plan.check_main(unevaluated)
    study = load("studies/dvc.yaml")
    study["seeds_offline"]["deps"] = [d for d in study["seeds_offline"]["deps"] if d != "data/seeds/bc"]
    assert plan.check_seed_study(study) == [
        "studies/dvc.yaml:seeds_offline: does not depend on data/seeds/bc/seed_{seed}/model.pt"
    ]


def test_the_radii_study_follows_the_plan():
    assert plan.check_radii_study(load("studies/dvc.yaml")) == []


def test_a_radii_stage_that_leaves_the_plan_fails_the_check():
    study = load("studies/dvc.yaml")
    study["radii_gru_offline"]["cmd"] = study["radii_gru_offline"]["cmd"].replace("--set drqn.cell=gru", "")
    study["radii_seeds_drqn_online"]["cmd"] = study["radii_seeds_drqn_online"]["cmd"].replace("0-2", "0-4")
    study["radii_grid"]["cmd"] = study["radii_grid"]["cmd"][1:]  # bc is no longer scored on the grid
    study["radii_seeds_grid"]["deps"].remove("data/radii_seeds/online")
    del study["radii_observe_online"]
    assert plan.check_radii_study(study) == [
        "studies/dvc.yaml:radii_seeds_drqn_online: --seeds 0-4, the plan says 0-2",
        "studies/dvc.yaml:radii_gru_offline: no --set drqn.cell=gru",
        "studies/dvc.yaml: no stage radii_observe_online",
        "studies/dvc.yaml:radii_grid: does not score bc on the radii grid",
        "studies/dvc.yaml:radii_seeds_grid: does not depend on data/radii_seeds/online",
    ]
