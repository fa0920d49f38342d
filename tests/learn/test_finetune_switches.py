"""Fine-tuning switches of TD3 (docs/finetuning.md): the critic warm-up, and evaluations of their own size."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from flock.cli import app
from flock.config import load_config
from flock.learn import drivers
from flock.learn.algos.td3 import TD3

torch.set_num_threads(1)
runner = CliRunner()
SMALL = [
    "bc.eval_episodes=2", "offline.eval_episodes=2", "online.eval_episodes=2", "td3.eval_episodes=2", "evaluate.episodes=2",
    "online.steps=120", "online.finetune_steps=120", "online.num_envs=4", "online.learning_starts=40",
    "online.checkpoint_every=120", "online.eval_every=60", "td3.random_steps=40", "td3.batch_size=16",
]  # fmt: skip


def sets(*extra: str) -> list[str]:
    return [a for s in (*SMALL, *extra) for a in ("--set", s)]


@pytest.fixture(scope="module")
def td3_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("td3") / "run"
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", "td3", "--out", str(out), "--no-progress",
                            "--no-record", *sets()])  # fmt: skip
    assert r.exit_code == 0, r.output
    return out / "model.pt"


def _batch(seed: int, b: int = 16):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(1, b, 11, generator=g), torch.rand(1, b, 2, generator=g) * 2 - 1,
        torch.randn(1, b, generator=g), torch.randn(1, b, 11, generator=g), torch.zeros(1, b, dtype=torch.bool),
    )  # fmt: skip


def _finetuning(init, *extra: str) -> TD3:
    cfg = load_config(None, [*SMALL, *extra])
    algo = TD3.from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11),
                           init=init)  # fmt: skip
    algo.ready()
    return algo


def test_a_fine_tuning_critic_warmup_holds_the_start_actor(td3_model):
    algo = _finetuning(td3_model, "td3.finetune_critic_warmup=4", "td3.critic_warmup=0")
    assert algo.warmup == 4
    actor0 = algo.actor_opt.flat.detach().clone()
    critic0 = algo.critic_opt.flat.detach().clone()
    for k in range(1, 5):
        assert "actor_loss" not in algo.update(_batch(k))
    assert torch.equal(algo.actor_opt.flat, actor0) and not torch.equal(algo.critic_opt.flat, critic0)
    algo.update(_batch(5))
    assert "actor_loss" in algo.update(_batch(6))
    assert not torch.equal(algo.actor_opt.flat, actor0)


def test_fine_tuning_moves_the_actor_at_once_by_default(td3_model):
    algo = _finetuning(td3_model, "td3.critic_warmup=9")  # the offline warm-up is not the fine-tuning one
    assert algo.warmup == 0
    algo.update(_batch(1))
    assert "actor_loss" in algo.update(_batch(2))
    assert _finetuning(None, "td3.finetune_critic_warmup=9").warmup == 0  # from scratch: no warm-up


@pytest.mark.parametrize(("extra", "want"), [(("td3.eval_episodes=0",), 2), (("td3.eval_episodes=3",), 3)])
def test_training_evaluations_take_the_algorithms_episodes(tmp_path, monkeypatch, extra, want):
    seen = []
    real = drivers.evaluate

    def counting(policy, cfg, episodes=None, **kw):
        seen.append(episodes)
        return real(policy, cfg, episodes=episodes, **kw)

    monkeypatch.setattr(drivers, "evaluate", counting)
    r = runner.invoke(app, ["train", "--stage", "online", "--algo", "td3", "--out", str(tmp_path / "o"),
                            "--no-progress", "--no-record", *sets(*extra)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert len(seen) >= 3 and set(seen) == {want}  # every evaluation during training and the final one
    curve = (tmp_path / "o" / "curve.csv").read_text().splitlines()
    assert len(curve) >= 3
