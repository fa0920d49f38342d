"""Losses against hand computations, checkpoints, resume, NaN handling and tiny runs of each stage."""

import json

import numpy as np
import pytest
import torch

from flock.config import load_config
from flock.errors import FlockError
from flock.learn import checkpoint, drivers, losses, nets, train
from flock.learn.algos import ddqn, load_policy
from flock.learn.algos.dqn import dqn_target
from flock.learn.checkpoint import load_checkpoint
from flock.learn.losses import all_actions_target, cql_penalty, double_dqn_target, td_loss
from flock.rollout import ExpertPolicy, rollout

from support.rollouts import outcomes_from_rollout, transitions_from_rollout

torch.set_num_threads(1)


def test_double_dqn_target_uses_online_argmax_and_target_value():
    online_next = torch.tensor([[1.0, 5.0, 2.0], [3.0, 0.0, -1.0]])
    target_next = torch.tensor([[10.0, 20.0, 30.0], [7.0, 8.0, 9.0]])
    rewards = torch.tensor([1.0, -2.0])
    # online picks action 1 (row 0) and 0 (row 1); the target net values them 20 and 7
    y = double_dqn_target(online_next, target_next, rewards, torch.tensor([False, False]), gamma=0.9)
    torch.testing.assert_close(y, torch.tensor([1 + 0.9 * 20, -2 + 0.9 * 7]))
    # a terminal step does not bootstrap; a truncated one (terminated False) does, as above
    y = double_dqn_target(online_next, target_next, rewards, torch.tensor([True, False]), gamma=0.9)
    torch.testing.assert_close(y, torch.tensor([1.0, -2 + 0.9 * 7]))


def test_all_actions_target_backs_up_every_action():
    # 1 state, 2 actions (so 2 next states), 3 next actions
    online_next = torch.tensor([[[0.0, 4.0, 1.0], [9.0, 0.0, 0.0]]])
    target_next = torch.tensor([[[5.0, 6.0, 7.0], [1.0, 2.0, 3.0]]])
    rewards = torch.tensor([[-1.0, -3.0]])
    y = all_actions_target(online_next, target_next, rewards, gamma=0.5)
    # next state of action 0: online argmax 1 -> target 6; of action 1: argmax 0 -> target 1
    torch.testing.assert_close(y, torch.tensor([[-1 + 0.5 * 6, -3 + 0.5 * 1]]))


def test_all_actions_target_of_the_taken_action_is_the_double_dqn_target():
    r = rollout(ExpertPolicy(), 3, epsilon=0.5, seed=1)
    tr, (rewards, next_obs) = transitions_from_rollout(r), outcomes_from_rollout(r)
    online, target = nets.build_network(tiny_cfg().ddqn).eval(), nets.build_network(tiny_cfg().ddqn).eval()
    with torch.no_grad():
        flat = torch.from_numpy(next_obs).reshape(-1, 11)
        shape = (len(tr), 9, 9)
        y_all = all_actions_target(
            online(flat).reshape(shape), target(flat).reshape(shape), torch.from_numpy(rewards), 0.9
        )
        nxt = torch.from_numpy(tr.next_obs)
        y = double_dqn_target(online(nxt), target(nxt), torch.from_numpy(tr.rewards),
                              torch.zeros(len(tr), dtype=torch.bool), 0.9)  # fmt: skip
    taken = y_all[torch.arange(len(tr)), torch.from_numpy(tr.actions)]
    torch.testing.assert_close(taken.float(), y.float(), rtol=1e-5, atol=1e-4)


def test_td_loss_is_huber_on_the_taken_action():
    q = torch.tensor([[0.0, 2.0], [1.0, -1.0]])
    loss = td_loss(q, torch.tensor([1, 0]), torch.tensor([2.5, 4.0]))
    # |2 - 2.5| = 0.5 -> 0.5 * 0.25 ; |1 - 4| = 3 -> 3 - 0.5
    assert loss.item() == pytest.approx((0.125 + 2.5) / 2)


def test_cql_penalty_by_hand():
    q = torch.tensor([[0.0, 1.0, 2.0], [1.0, 1.0, 1.0]])
    expected = ((np.log(np.exp([0, 1, 2]).sum()) - 1.0) + (np.log(3 * np.e) - 1.0)) / 2
    assert cql_penalty(q, torch.tensor([1, 2])).item() == pytest.approx(expected, rel=1e-6)


def test_bc_loss_is_cross_entropy():
    logits = torch.tensor([[2.0, 0.0, 0.0]])
    expected = -np.log(np.exp(2) / (np.exp(2) + 2))
    assert losses.bc_loss(logits, torch.tensor([0])).item() == pytest.approx(expected, rel=1e-6)


def test_network_is_table_2_and_normalization_travels(tmp_path):
    cfg = load_config(None, [])
    net = nets.build_network(cfg.ddqn)
    widths = [b.linear.out_features for b in net.blocks] + [net.head.out_features]
    assert widths == [64, 32, 16, 9]
    assert all(b.negative_slope == 0.01 for b in net.blocks)
    net.set_normalization(np.full(11, 3.0), np.full(11, 2.0))
    checkpoint.save_checkpoint(tmp_path / "m.pt", net=net, config=cfg, stage="bc", step=3)
    raw = torch.load(tmp_path / "m.pt", weights_only=True)
    assert raw["step"] == 3 and raw["config"] == cfg.to_dict()
    pol = load_policy(tmp_path / "m.pt")
    assert torch.equal(pol.net.obs_mean, torch.full((11,), 3.0))
    obs = np.random.default_rng(0).random((5, 11)).astype(np.float32)
    net.eval()
    np.testing.assert_array_equal(pol(obs), net(torch.as_tensor(obs)).argmax(1).numpy())


def test_bad_checkpoints_get_clear_errors(tmp_path):
    cfg = load_config(None, [])
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(FlockError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"format": "flock-checkpoint", "version": 99}, tmp_path / "v99.pt")
    with pytest.raises(FlockError, match="version 99"):
        load_checkpoint(tmp_path / "v99.pt")
    small = load_config(None, ["ddqn.hidden=[8, 8]"])
    checkpoint.save_checkpoint(
        tmp_path / "small.pt", net=nets.build_network(small.ddqn), config=small, stage="bc", step=1
    )
    with pytest.raises(FlockError, match="another architecture"):
        checkpoint.init_from(nets.build_network(cfg.ddqn), tmp_path / "small.pt")
    with pytest.raises(FlockError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "none.pt")


def tiny_cfg(*extra):
    return load_config(
        None,
        [
            "evaluate.episodes=4",
            "bc.eval_episodes=4", "offline.eval_episodes=4", "online.eval_episodes=4",
            "bc.epochs=3",
            "offline.steps=60",
            "offline.eval_every=30",
            "ddqn.offline_batch_size=32", "td3.offline_batch_size=32",
            "online.steps=240",
            "online.finetune_steps=240",
            "online.learning_starts=40",
            "online.checkpoint_every=120",
            "online.eval_every=120",
            "ddqn.target_update=50", "drqn.target_update=50",
            "ddqn.eps_decay_steps=200", "drqn.eps_decay_steps=200",
            *extra,
        ],
    )


def test_tiny_runs_of_each_stage_write_their_outputs(tmp_path, tiny_data, tiny_outcomes):
    cfg = tiny_cfg()
    idx = tiny_data.episode < 25
    m_bc = train.train_bc(cfg, tiny_data.select(idx), tiny_data.select(~idx), tmp_path / "bc")
    m_off = train.train_offline(
        cfg, tiny_data, tmp_path / "off", init=tmp_path / "bc" / "model.pt", outcomes=tiny_outcomes
    )
    m_on = train.train_online(cfg, tmp_path / "on", init=tmp_path / "off" / "model.pt", dataset=tiny_data)
    for stage, m in [("bc", m_bc), ("off", m_off), ("on", m_on)]:
        out = tmp_path / stage
        for name in ("model.pt", "metrics.json", "curve.csv", "curve.png", "config.yaml"):
            assert (out / name).is_file(), (stage, name)
        assert (
            json.loads((out / "metrics.json").read_text())["final"]["mean_reward"]
            == m["final"]["mean_reward"]
        )
        assert (out / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert {"normalized_score", "mean_reward"} <= set(m["final"])
    assert m_on["steps"] == 240 and "last5" in m_on and "best" in m_on
    rows = (tmp_path / "on" / "curve.csv").read_text().splitlines()
    assert rows[0].startswith("step,") and len(rows) == 3  # header + evaluations at 120 and 240


def test_online_resume_continues_exactly(tmp_path):
    cfg = tiny_cfg()
    train.train_online(cfg, tmp_path / "straight")
    short = tiny_cfg("online.steps=120")
    train.train_online(short, tmp_path / "resumed")
    # the interrupted run's checkpoint is continued by a run with the full budget
    ckpt = torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=True)
    assert ckpt["step"] == 120
    ckpt["config"] = cfg.to_dict()  # same run, longer budget
    ckpt["resume"]["configs"] = [cfg.to_dict()]
    torch.save(ckpt, tmp_path / "resumed" / "checkpoint.pt")
    train.train_online(cfg, tmp_path / "resumed", resume=True)
    a = torch.load(tmp_path / "straight" / "model.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "resumed" / "model.pt", weights_only=True)["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)


def test_offline_with_dataset_actions_only_and_without_outcomes(tmp_path, tiny_data):
    with pytest.raises(FlockError, match="nine outcomes"):
        train.train_offline(tiny_cfg(), tiny_data, tmp_path / "a")
    m = train.train_offline(
        tiny_cfg("ddqn.offline_all_actions=false", "drqn.offline_all_actions=false", "ddqn.offline_cql_alpha=1", "drqn.offline_cql_alpha=1"), tiny_data, tmp_path / "b"
    )
    assert m["steps"] == 60 if "steps" in m else (tmp_path / "b" / "model.pt").is_file()


def test_online_resumes_exactly_after_a_crash_with_an_odd_number_of_worlds(tmp_path, monkeypatch):
    cfg = tiny_cfg("online.num_envs=7", "online.checkpoint_every=100")
    train.train_online(cfg, tmp_path / "straight")
    real = drivers.save_checkpoint

    def crash_after_saving(*args, **kwargs):
        real(*args, **kwargs)
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(drivers, "save_checkpoint", crash_after_saving)
    with pytest.raises(RuntimeError, match="simulated crash"):
        train.train_online(cfg, tmp_path / "resumed")
    monkeypatch.undo()
    # the checkpoint is taken at the end of the vector step holding step 100 (worlds of 7 steps)
    assert torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=True)["step"] == 105
    train.train_online(cfg, tmp_path / "resumed", resume=True)
    a = torch.load(tmp_path / "straight" / "model.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "resumed" / "model.pt", weights_only=True)["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)


def test_resume_refuses_another_config(tmp_path):
    train.train_online(tiny_cfg("online.steps=120"), tmp_path / "r")
    with pytest.raises(FlockError, match="another config"):
        train.train_online(tiny_cfg("online.steps=120", "ddqn.lr=0.01", "drqn.lr=0.01"), tmp_path / "r", resume=True)


def test_non_finite_loss_stops_and_keeps_the_checkpoint(tmp_path, tiny_data, tiny_outcomes, monkeypatch):
    cfg = tiny_cfg()
    train.train_offline(cfg, tiny_data, tmp_path / "off", outcomes=tiny_outcomes)  # leaves a good checkpoint
    good = (tmp_path / "off" / "checkpoint.pt").read_bytes()
    monkeypatch.setattr(ddqn, "all_actions_loss", lambda q, y: q.sum() * float("nan"))
    with pytest.raises(FlockError, match="loss became nan at step 1.*last good checkpoint kept"):
        train.train_offline(cfg, tiny_data, tmp_path / "off", outcomes=tiny_outcomes)
    assert (tmp_path / "off" / "checkpoint.pt").read_bytes() == good


def test_epsilon_schedule():
    assert train.epsilon_at(0, 0.9, 0.01, 100) == pytest.approx(0.9)
    assert train.epsilon_at(50, 0.9, 0.01, 100) == pytest.approx(0.455)
    assert train.epsilon_at(1000, 0.9, 0.01, 100) == pytest.approx(0.01)


def test_replay_buffer_wraps_around():
    buf = train.ReplayBuffer(5)
    for k in range(7):
        buf.add(np.full((1, 11), k, np.float32), np.array([k]), np.array([k], np.float32),
                np.full((1, 11), k + 1, np.float32), np.array([False]))  # fmt: skip
    assert buf.size == 5 and sorted(buf.arrays["actions"][0].tolist()) == [2, 3, 4, 5, 6]
    obs, act, rew, nxt, term = buf.sample(np.random.default_rng(0), 64)
    assert obs.shape == (1, 64, 11)
    assert torch.equal(obs[..., 0], act.float()) and torch.equal(nxt[..., 0], act.float() + 1)


def test_replay_buffer_members_fill_and_draw_their_own_rows():
    """Member k holds the k-th block of each add and draws from its own generator."""
    buf = train.ReplayBuffer(6, members=3)
    for t in range(4):  # 2 rows per member per add; member k's rows are 100 * k + t
        rows = np.repeat(100 * np.arange(3) + t, 2).astype(np.float32)
        buf.add(np.repeat(rows[:, None], 11, 1), rows.astype(np.int64), rows, np.repeat(rows[:, None], 11, 1),
                np.zeros(6, bool))  # fmt: skip
    assert buf.size == 6 and buf.pos == 2
    gens = [np.random.default_rng(s) for s in (5, 6, 7)]
    obs, act, *_ = buf.sample(gens, 4, count=2)
    assert obs.shape == (3, 8, 11) and act.shape == (3, 8)
    for k, seed in enumerate((5, 6, 7)):
        idx = np.random.default_rng(seed).integers(0, 6, 8)
        assert act[k].tolist() == buf.arrays["actions"][k][idx].tolist()
        assert set((act[k] // 100).tolist()) == {k}
    buf.add_shared(np.zeros((1, 11), np.float32), np.array([7]), np.array([7.0], np.float32),
                   np.zeros((1, 11), np.float32), np.array([False]))  # fmt: skip
    assert buf.arrays["actions"][:, 2].tolist() == [7, 7, 7]
    with pytest.raises(ValueError, match="2 generators for 3 members"):
        buf.sample(gens[:2], 4)


def test_replay_buffer_holds_other_fields_and_checks_them():
    fields = {"obs": ((11,), np.float32), "rewards": ((9,), np.float32), "next_obs": ((9, 11), np.float32)}
    buf = train.ReplayBuffer(4, fields)
    buf.add(np.zeros((3, 11), np.float32), np.ones((3, 9), np.float32), np.ones((3, 9, 11), np.float32))
    obs, rew, nxt = buf.sample(np.random.default_rng(0), 5, count=2)
    assert obs.shape == (1, 10, 11) and rew.shape == (1, 10, 9) and nxt.shape == (1, 10, 9, 11)
    with pytest.raises(ValueError, match="expected 3 fields"):
        buf.add(np.zeros((1, 11), np.float32))
    with pytest.raises(FlockError, match="other fields"):
        train.ReplayBuffer(4).load(buf.state())


def test_version_1_checkpoints_load_as_policies_but_do_not_resume(tmp_path):
    """A model.pt of flock 0.1 before the registry (no algo, no modules) still loads and acts."""
    cfg = tiny_cfg()
    net = nets.build_network(cfg.ddqn)
    v1 = {"format": "flock-checkpoint", "version": 1, "stage": "online", "step": 5,
          "config": cfg.to_dict(), "model": net.state_dict()}  # fmt: skip
    torch.save(v1, tmp_path / "model.pt")
    policy = load_policy(tmp_path / "model.pt")
    obs = np.zeros((3, 11), np.float32)
    assert policy.act(obs, {}).shape == (3,)
    assert load_checkpoint(tmp_path / "model.pt")["algo"] == "ddqn"
    (tmp_path / "run").mkdir()
    torch.save(v1, tmp_path / "run" / "checkpoint.pt")
    with pytest.raises(FlockError, match="version 1 checkpoint cannot be resumed"):
        train.train_online(cfg, tmp_path / "run", resume=True)
    torch.save({**v1, "version": 7}, tmp_path / "future.pt")
    with pytest.raises(FlockError, match="checkpoint version 7, this flock reads versions 1, 2, 3"):
        load_policy(tmp_path / "future.pt")


def test_a_checkpoint_names_its_algorithm_and_loading_dispatches_on_it(tmp_path):
    cfg = tiny_cfg("online.steps=60", "online.eval_every=60", "online.checkpoint_every=60")
    m = train.train_online(cfg, tmp_path / "dqn", algo="dqn")
    assert m["algo"] == "dqn"
    ckpt = load_checkpoint(tmp_path / "dqn" / "model.pt")
    assert ckpt["algo"] == "dqn" and ckpt["version"] == 3
    assert set(load_checkpoint(tmp_path / "dqn" / "checkpoint.pt")["modules"]) == {"net", "target", "optimizer"}
    torch.save({**ckpt, "algo": "nope"}, tmp_path / "alien.pt")
    with pytest.raises(FlockError, match="algorithm 'nope'"):
        load_policy(tmp_path / "alien.pt")
    with pytest.raises(FlockError, match="--algo bc runs stage bc, not --stage online"):
        train.train_online(cfg, tmp_path / "x", algo="bc")


def test_dqn_target_is_the_target_nets_max():
    target_next = torch.tensor([[10.0, 20.0, 30.0], [7.0, 8.0, 9.0]])
    y = dqn_target(target_next, torch.tensor([1.0, -2.0]), torch.tensor([False, True]), 0.5)
    assert torch.equal(y, torch.tensor([1.0 + 0.5 * 30.0, -2.0]))
