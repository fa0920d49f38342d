"""Config by concern: old keys are one line naming the new ones, old checkpoints and sweep.json still load."""

from __future__ import annotations

import pytest
import torch
import yaml
from typer.testing import CliRunner

from flock.cli import app
from flock.config import (
    RENAMED,
    Config,
    ConfigError,
    apply_overrides,
    config_from_saved,
    for_stage,
    load_config,
)

from support.paths import FIXTURES, ROOT

OLD = FIXTURES / "old-checkpoints"


@pytest.mark.parametrize("old", sorted(k for k, v in RENAMED.items() if v != (k,)))
def test_every_old_override_is_one_line_naming_the_new_key(old):
    with pytest.raises(ConfigError) as err:
        apply_overrides(Config(), [f"{old}=1"])
    line = str(err.value)
    assert "\n" not in line and line.startswith(f"{old}: renamed; use ") and RENAMED[old][0] in line


def test_an_old_key_in_a_params_file_names_the_new_one(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("dqn:\n  eval_every: 5\n")
    with pytest.raises(ConfigError, match=r"dqn.eval_every: renamed; use online.eval_every$"):
        load_config(p)


def test_the_cli_refuses_an_old_key_in_one_line_with_a_nonzero_exit(tmp_path):
    r = CliRunner().invoke(
        app, ["train", "--stage", "online", "--out", str(tmp_path / "o"), "--set", "offline.batch_size=3"]
    )
    assert r.exit_code != 0 and "Traceback" not in r.output
    assert "offline.batch_size: renamed; use ddqn.offline_batch_size, td3.offline_batch_size" in r.output


def test_an_old_params_file_moves_to_the_same_numbers():
    old = yaml.safe_load((OLD / "params.yaml").read_text())
    # td3.eval_episodes and drqn.eval_episodes are newer than the old file, which takes their defaults; its fine-tuning BC
    # weight is the one it was written with (0 then)
    newer = ["td3.eval_episodes=0", "drqn.eval_episodes=0", "td3.finetune_bc_weight=0"]
    now = apply_overrides(load_config(ROOT / "params.yaml"), newer)
    assert config_from_saved(old) == now


def test_overlays_pick_each_stages_numbers():
    d = Config().ddqn
    off, ft, on = for_stage(d, "offline"), for_stage(d, "online", finetune=True), for_stage(d, "online")
    assert (off.lr, off.batch_size, off.target_update, off.all_actions) == (1e-4, 256, 2000, True)
    assert (ft.lr, ft.batch_size, ft.eps_start, ft.cql_alpha, ft.freeze_bn) == (1e-4, 34, 0.05, 0.1, True)
    assert on == d and for_stage(d, "bc") == d
    t = for_stage(Config().td3, "online", finetune=True)
    assert (t.actor_lr, t.explore_noise, t.random_steps) == (1e-4, 0.05, 0)


@pytest.mark.parametrize("name", ["ddqn-offline.pt", "cbc.pt"])
def test_old_checkpoints_still_load(name):
    from flock.learn.algos import load_policy

    path = OLD / name
    ckpt = torch.load(path, weights_only=False)
    assert "dqn" in ckpt["config"]  # written by a flock with the old sections
    policy = load_policy(path)
    obs = torch.zeros(3, 11).numpy()
    assert len(policy.act(obs)) == 3


def test_an_old_sweep_json_says_in_one_line_why_not(tmp_path):
    from flock.pipeline.sweep.plan import Sweep  # noqa: F401  (a trial config is Config.from_dict of its sweep.json)

    old = yaml.safe_load((OLD / "params.yaml").read_text())
    with pytest.raises(ConfigError, match=r"^dqn.hidden: renamed; use ddqn.hidden$"):
        Config.from_dict(old)
