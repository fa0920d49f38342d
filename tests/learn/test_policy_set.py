"""The policy set (``td3.finetune_method`` pex, docs/finetuning.md): its choice, its target, its checkpoint,
its resume and its bad input."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from flock.cli import app
from flock.config import load_config
from flock.learn.actor_critic import PolicySet
from flock.learn.algos import load_policy
from flock.learn.algos.td3 import TD3
from flock.learn.continuous import actor_from_checkpoint
from flock.learn.losses import policy_set_choice

from support.resume import run_straight_and_killed, same_outputs

torch.set_num_threads(1)
runner = CliRunner()
SMALL = [
    "bc.eval_episodes=2", "online.eval_episodes=2", "td3.eval_episodes=2", "evaluate.episodes=2",
    "online.steps=160", "online.finetune_steps=160", "online.num_envs=4", "online.learning_starts=40",
    "online.checkpoint_every=80", "online.eval_every=80", "td3.random_steps=40", "td3.batch_size=16",
    "td3.finetune_critic_warmup=10", "td3.wsrl_steps=40",
]  # fmt: skip
PEX = "td3.finetune_method=pex"


def sets(*extra: str) -> list[str]:
    return [a for s in (*SMALL, *extra) for a in ("--set", s)]


def _train(out: Path, init: Path, *extra: str, algo: str = "td3", data: Path | None = None):
    more = ["--data", str(data)] if data is not None else []
    return runner.invoke(app, ["train", "--stage", "online", "--algo", algo, "--init", str(init), "--out", str(out),
                               "--no-progress", "--no-record", *more, *sets(*extra)])  # fmt: skip


@pytest.fixture(scope="module")
def start(tmp_path_factory) -> Path:
    """A tiny from-scratch TD3 run: the policy to fine-tune from."""
    out = tmp_path_factory.mktemp("start") / "run"
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", "td3", "--out", str(out), "--no-progress",
                            "--no-record", *sets()])  # fmt: skip
    assert r.exit_code == 0, r.output
    return out / "model.pt"


@pytest.fixture(scope="module")
def pex_run(start, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pex") / "run"
    r = _train(out, start, PEX, "td3.pex_margin=0.01")
    assert r.exit_code == 0, r.output
    return out / "model.pt"


def test_the_choice_takes_the_new_velocity_only_where_its_value_clears_the_margin():
    start = torch.zeros(1, 4, 2)
    new = torch.ones(1, 4, 2)
    q_start = torch.tensor([[1.0, 1.0, 1.0, 1.0]])
    q_new = torch.tensor([[0.5, 1.0, 1.05, 2.0]])
    assert policy_set_choice(start, new, q_start, q_new, 0.0)[0, :, 0].tolist() == [0, 0, 1, 1]
    assert policy_set_choice(start, new, q_start, q_new, 0.1)[0, :, 0].tolist() == [0, 0, 0, 1]


def test_a_policy_set_keeps_its_start_frozen_and_acts_by_its_critics(start, pex_run):
    ckpt = torch.load(pex_run, weights_only=True)
    first = torch.load(start, weights_only=True)
    own = {k[6:]: v for k, v in ckpt["model"].items() if k.startswith("start.")}
    theirs = {k[6:]: v for k, v in first["model"].items() if k.startswith("actor.")}
    assert own.keys() == theirs.keys() and all(torch.equal(own[k], theirs[k]) for k in own)  # frozen
    assert any(not torch.equal(ckpt["model"][f"actor.{k}"], theirs[k]) for k in theirs)  # the new one learned
    policy = load_policy(pex_run)
    assert isinstance(policy, PolicySet)
    obs = np.random.default_rng(0).normal(size=(64, 11)).astype(np.float32)
    new, old = (actor_from_checkpoint(ckpt, pex_run, p) for p in ("actor", "start"))
    x = torch.as_tensor(obs)[None]
    with torch.no_grad():
        a_new, a_old = new(x)[0].numpy(), old(x)[0].numpy()
        q = [policy.critic(x, torch.as_tensor(a)[None]).min(-2).values[0].numpy() for a in (a_old, a_new)]
    assert policy.margin == pytest.approx(0.01)  # the run's own margin, from its saved config
    want = np.where((q[1] > q[0] + 0.01)[:, None], a_new, a_old)  # the rule, written out once more
    assert np.array_equal(policy(obs), want)
    assert not np.allclose(a_new, a_old)


def test_the_critics_back_up_the_sets_choice_at_the_next_state(start):
    cfg = load_config(None, [*SMALL, PEX, "td3.pex_margin=0.05"])
    algo = TD3.from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11),
                           init=start)  # fmt: skip
    algo.ready()
    with torch.no_grad():  # move the learning actor away from the start, so that the choice matters
        for p in algo.actor_target.parameters():
            p.add_(0.3 * torch.randn_like(p))
    nxt = torch.randn(1, 200, 11, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        a_new, a_old = algo.actor_target(nxt), algo.start(nxt)
        q_new, q_old = (algo.critic_target(nxt, a).min(-2).values for a in (a_new, a_old))
        got = algo.target_actions(nxt, None)
    picked = q_new > q_old + 0.05
    assert 0 < picked.float().mean() < 1
    assert torch.equal(got[picked], a_new[picked]) and torch.equal(got[~picked], a_old[~picked])


def test_a_policy_set_run_killed_with_sigkill_resumes_to_the_same_bytes(start, tmp_path):
    """SIGKILL after a checkpoint, then --resume: the same start actor, actor, critics, metrics and curve."""
    args = [sys.executable, "-m", "flock.cli", "train", "--stage", "online", "--algo", "td3", "--init", str(start),
            "--no-progress", "--no-record", *sets(PEX, "online.finetune_steps=2400", "online.eval_every=1200",
                                                  "online.checkpoint_every=240")]  # fmt: skip
    straight, killed = run_straight_and_killed(args, tmp_path, wait_s=120)
    same_outputs(straight, killed)
    assert any(k.startswith("start.") for k in torch.load(killed / "model.pt", weights_only=True)["model"])


def _one_line(r, text: str) -> None:
    assert r.exit_code != 0 and text in r.output, r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1


def test_a_policy_set_is_not_a_start_for_another_fine_tuning(pex_run, tmp_path):
    r = _train(tmp_path / "o", pex_run)
    _one_line(r, "a policy set")
    assert not (tmp_path / "o" / "model.pt").exists()


def test_an_evaluation_takes_a_policy_set_as_its_chosen_policy(pex_run, tmp_path):
    r = runner.invoke(app, ["evaluate", "--policy", str(pex_run), "--episodes", "2", "--json",
                            str(tmp_path / "e.json")])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert (tmp_path / "e.json").is_file()


@pytest.mark.parametrize(
    ("algo", "extra", "text"),
    [
        ("ddpg", ("td3.wsrl_steps=160",), "td3.wsrl_steps (160) is not shorter than the run (160 steps)"),
        ("td3", ("td3.pex_margin=-1",), "td3.pex_margin"),
    ],
)
def test_a_policy_set_the_run_cannot_follow_is_one_line(start, tmp_path, algo, extra, text):
    _one_line(_train(tmp_path / "o", start, PEX, *extra, algo=algo), text)


def test_only_td3_and_ddpg_have_a_policy_set(tmp_path):
    out = tmp_path / "d"
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", "ddqn", "--out", str(out), "--no-progress",
                            "--no-record", "--set", "online.steps=60", "--set", "online.learning_starts=20",
                            "--set", "online.eval_episodes=2", "--set", "evaluate.episodes=2"])  # fmt: skip
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", "ddqn", "--init", str(out / "model.pt"), "--out",
                            str(tmp_path / "f"), "--no-progress", "--no-record", "--set", "ddqn.finetune_method=pex",
                            "--set", "online.finetune_steps=60"])  # fmt: skip
    _one_line(r, "ddqn.finetune_method: --algo ddqn has no method pex")
