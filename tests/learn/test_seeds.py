"""Seed-batched training: S seeds as one ensemble, each member equal to a run of its seed alone.

"Alone" is a one-member ensemble (``seeds=[k]``): the same arithmetic, so the
member's weights, ``curve.csv`` and ``metrics.json`` must match bit for bit. A
default run (``seeds=None``) trains on TorchScript and ``F.batch_norm`` and agrees
with the one-member ensemble to float tolerance.
"""

from __future__ import annotations

import filecmp
from pathlib import Path

import numpy as np
import pytest
import torch

from flock.config import load_config
from flock.errors import FlockError
from flock.learn import drivers, train
from flock.learn.nets import QEnsemble, QNetwork
from flock.pipeline.common import parse_seeds

torch.set_num_threads(1)


def cfg(*extra: str):
    return load_config(
        None,
        [
            "bc.eval_episodes=3", "offline.eval_episodes=3", "online.eval_episodes=3", "evaluate.episodes=3",
            "offline.steps=60", "offline.eval_every=30", "ddqn.offline_batch_size=32", "td3.offline_batch_size=32", "ddqn.offline_target_update=20", "drqn.offline_target_update=20",
            "online.steps=210", "online.finetune_steps=210", "online.num_envs=5", "online.learning_starts=40",
            "online.checkpoint_every=70", "online.eval_every=70", "ddqn.target_update=50", "drqn.target_update=50",
            "ddqn.eps_decay_steps=150", "drqn.eps_decay_steps=150", *extra,
        ],
    )  # fmt: skip


def weights(folder: Path) -> dict[str, torch.Tensor]:
    return torch.load(folder / "model.pt", weights_only=True)["model"]


def assert_same_run(a: Path, b: Path) -> None:
    wa, wb = weights(a), weights(b)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
    for name in ("curve.csv", "metrics.json", "config.yaml"):
        assert filecmp.cmp(a / name, b / name, shallow=False), name


def run(kind: str, out: Path, seeds, data, outcomes, init=None):
    if kind == "offline":
        return train.train_offline(cfg(), data, out, outcomes=outcomes, seeds=seeds, init=init)
    if kind == "offline_cql":
        c = cfg("ddqn.offline_all_actions=false", "drqn.offline_all_actions=false", "ddqn.offline_cql_alpha=0.5", "drqn.offline_cql_alpha=0.5")
        return train.train_offline(c, data, out, seeds=seeds, init=init)
    if kind == "online_dqn":
        return train.train_online(cfg(), out, seeds=seeds, algo="dqn")
    if kind == "finetune":
        return train.train_online(cfg(), out, seeds=seeds, init=init, dataset=data)
    return train.train_online(cfg(), out, seeds=seeds)


@pytest.fixture(scope="module")
def offline_inits(tmp_path_factory, tiny_data, tiny_outcomes):
    """Offline checkpoints of seeds 0 and 2, the starting points of fine-tuning (and of offline from init)."""
    root = tmp_path_factory.mktemp("inits")
    train.train_offline(cfg(), tiny_data, root, outcomes=tiny_outcomes, seeds=[0, 2])
    return {s: root / f"seed_{s}" / "model.pt" for s in (0, 2)}


@pytest.mark.parametrize("kind", ["offline", "offline_cql", "online", "online_dqn", "finetune"])
def test_each_member_of_a_seed_batch_equals_the_run_of_its_seed_alone(
    kind, tmp_path, tiny_data, tiny_outcomes, offline_inits
):
    init_both = [offline_inits[0], offline_inits[2]] if kind in ("finetune", "offline_cql") else None
    batch = run(kind, tmp_path / "batch", [0, 2], tiny_data, tiny_outcomes, init_both)
    alone = run(kind, tmp_path / "alone", [2], tiny_data, tiny_outcomes, init_both and init_both[1:])
    assert [m["algo"] for m in batch] == [alone[0]["algo"]] * 2
    assert_same_run(tmp_path / "batch" / "seed_2", tmp_path / "alone" / "seed_2")
    # the members are different runs: the comparison can fail
    w0, w2 = weights(tmp_path / "batch" / "seed_0"), weights(tmp_path / "batch" / "seed_2")
    assert not torch.equal(w0["head.weight"], w2["head.weight"])


def test_a_one_member_ensemble_agrees_with_a_default_run_to_float_tolerance(
    tmp_path, tiny_data, tiny_outcomes
):
    train.train_offline(cfg(), tiny_data, tmp_path / "default", outcomes=tiny_outcomes)
    train.train_offline(cfg(), tiny_data, tmp_path / "ens", outcomes=tiny_outcomes, seeds=[0])
    nets = []
    for folder in (tmp_path / "default", tmp_path / "ens" / "seed_0"):
        net = QNetwork()
        net.load_state_dict(weights(folder))
        nets.append(net.eval())
    obs = torch.as_tensor(tiny_data.obs[:500])
    with torch.no_grad():
        qa, qb = nets[0](obs), nets[1](obs)
    assert not torch.equal(qa, qb)  # different arithmetic (TorchScript, F.batch_norm) ...
    torch.testing.assert_close(qa, qb, rtol=0, atol=2e-3)  # ... the same function


def test_ensemble_forward_equals_its_members_and_splits_back(tmp_path):
    nets = []
    for s in range(3):
        torch.manual_seed(s)
        net = QNetwork()
        with torch.no_grad():
            net.obs_mean.uniform_()
            net.obs_std.uniform_(1, 2)
        nets.append(net)
    ens = QEnsemble.stack(nets)
    x = torch.randn(3, 17, 11)
    for train_bn in (False, True):
        y = ens(x, train_bn)
        ref = torch.stack([nets[k](x[k], train_bn) for k in range(3)])
        torch.testing.assert_close(y, ref, rtol=1e-5, atol=1e-5)
    back = ens.member(1).state_dict()  # with the running statistics updated by the train_bn pass
    for k, v in nets[1].state_dict().items():
        torch.testing.assert_close(back[k], v, rtol=1e-5, atol=1e-6, msg=k)


def test_a_killed_seed_batch_resumes_exactly(tmp_path, monkeypatch):
    class Killed(BaseException):
        pass

    train.train_online(cfg(), tmp_path / "straight", seeds=[1, 3])
    real = drivers.save_checkpoint
    calls = []

    def die_after_second(path, **kw):
        real(path, **kw)
        calls.append(path)
        if len(calls) == 2:
            raise Killed

    monkeypatch.setattr(drivers, "save_checkpoint", die_after_second)
    with pytest.raises(Killed):
        train.train_online(cfg(), tmp_path / "resumed", seeds=[1, 3])
    monkeypatch.undo()
    assert (tmp_path / "resumed" / "checkpoint.pt").is_file()
    assert not (tmp_path / "resumed" / "seed_1" / "model.pt").exists()
    train.train_online(cfg(), tmp_path / "resumed", seeds=[1, 3], resume=True)
    for s in (1, 3):
        assert_same_run(tmp_path / "straight" / f"seed_{s}", tmp_path / "resumed" / f"seed_{s}")
    with pytest.raises(FlockError, match=r"holds seeds \[1, 3\], cannot resume seeds \[1, 4\]"):
        train.train_online(cfg(), tmp_path / "resumed", seeds=[1, 4], resume=True)


def test_no_two_seeds_share_a_training_world():
    seen = [set(drivers.world_seeds(s, 8)) for s in range(5)]
    assert drivers.world_seeds(0, 8) == list(range(8))  # seed 0: the worlds of every earlier flock run
    for a in range(5):
        for b in range(a + 1, 5):
            assert not seen[a] & seen[b]


@pytest.mark.parametrize(
    ("text", "seeds"), [("5", [0, 1, 2, 3, 4]), ("10-12", [10, 11, 12]), ("0,3,7", [0, 3, 7]), ("1", [0])]
)
def test_parse_seeds(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0", "no seeds"),
        ("x", "give a count"),
        ("1,1", "distinct"),
        ("4-2", "no seeds"),
        ("2,-1", "distinct"),
    ],
)
def test_parse_seeds_refuses_bad_input(text, message):
    with pytest.raises(FlockError, match=message):
        parse_seeds(text)


def test_seeds_on_the_command_line(tmp_path):
    """``flock train --seeds``: seed folders with evaluation.json, {seed} in --init, one-line errors."""
    from typer.testing import CliRunner

    from flock.cli import app

    runner = CliRunner()
    data = tmp_path / "data"
    r = runner.invoke(
        app, ["generate", "--out", str(data), "--episodes", "6", "--no-progress", "--no-record"]
    )
    assert r.exit_code == 0, r.output
    common = ["--no-progress", "--no-record", "--set", "evaluate.episodes=3", "--set", "bc.eval_episodes=2", "--set", "offline.eval_episodes=2", "--set", "online.eval_episodes=2"]
    r = runner.invoke(app, ["train", "--stage", "bc", "--data", str(data), "--out", str(tmp_path / "bc"),
                            "--seeds", "2", "--set", "bc.epochs=2", *common])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "bc seed 1: normalized score" in r.output
    for s in (0, 1):
        ev = (tmp_path / "bc" / f"seed_{s}" / "evaluation.json").read_text()
        assert '"episodes": 3' in ev
    r = runner.invoke(app, ["train", "--stage", "offline", "--data", str(data), "--out", str(tmp_path / "off"),
                            "--init", str(tmp_path / "bc" / "seed_{seed}" / "model.pt"), "--seeds", "0,1",
                            "--steps", "20", "--set", "offline.eval_every=10", *common])  # fmt: skip
    assert r.exit_code == 0, r.output
    init0 = weights(tmp_path / "bc" / "seed_0")
    assert not torch.equal(init0["head.weight"], weights(tmp_path / "bc" / "seed_1")["head.weight"])
    r = runner.invoke(app, ["train", "--stage", "offline", "--data", str(data), "--out", str(tmp_path / "x"),
                            "--init", str(tmp_path / "bc" / "seed_{seed}" / "model.pt"), "--seeds", "3",
                            *common])  # fmt: skip
    assert r.exit_code == 1 and "seed_2/model.pt: no such checkpoint" in r.output
    assert len(r.output.strip().splitlines()) == 1
    r = runner.invoke(
        app, ["train", "--stage", "online", "--out", str(tmp_path / "y"), "--seeds", "0", *common]
    )
    assert r.exit_code == 1 and "--seeds 0: no seeds" in r.output


def test_curves_of_members_differ_but_share_their_evaluation_steps(tmp_path, tiny_data, tiny_outcomes):
    train.train_offline(cfg(), tiny_data, tmp_path, outcomes=tiny_outcomes, seeds=[0, 1, 2])
    curves = [
        np.genfromtxt(tmp_path / f"seed_{s}" / "curve.csv", delimiter=",", names=True) for s in range(3)
    ]
    assert all(np.array_equal(c["step"], curves[0]["step"]) for c in curves)
    assert len({float(c["loss"][-1]) for c in curves}) == 3
