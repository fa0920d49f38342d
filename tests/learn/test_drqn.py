"""DRQN and recurrent BC (docs/spec.md, section 9): the sequence maths by hand, memory per world, episode replay, the commands."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from flock.cli import app
from flock.config import EnvConfig, load_config
from flock.envs import AutoresetMode, FlockVectorEnv
from flock.errors import FlockError
from flock.learn import drivers, train
from flock.learn.algos import load_policy
from flock.learn.algos.drqn import DRQN, episodes_of, sequence_targets
from flock.learn.recurrent import RecurrentQNetwork, RecurrentQPolicy
from flock.learn.replay import EpisodeReplay, transition_fields

torch.set_num_threads(1)
runner = CliRunner()
SMALL = [
    "bc.eval_episodes=2", "offline.eval_episodes=2", "online.eval_episodes=2", "evaluate.episodes=2", "bc.epochs=3", "offline.steps=40", "offline.eval_every=20",
    "online.steps=400", "online.finetune_steps=400", "online.num_envs=4", "online.learning_starts=40",
    "online.checkpoint_every=100", "online.eval_every=200", "ddqn.target_update=150", "drqn.target_update=150", "drqn.batch_episodes=3",
    "drqn.train_every=5", "drqn.offline_batch_episodes=2",
]  # fmt: skip


def sets(*extra: str) -> list[str]:
    return [a for s in (*SMALL, *extra) for a in ("--set", s)]


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def assert_one_line_error(result, text):
    assert result.exit_code != 0, result.output
    assert text in result.output, result.output
    assert "Traceback" not in result.output


# -- the maths by hand --------------------------------------------------------------------------------


def test_sequence_targets_by_hand():
    # one episode of T = 2 steps, 3 actions: the online net picks at t + 1, the target net evaluates
    online_next = torch.tensor([[[0.0, 2.0, 1.0], [5.0, 0.0, 0.0]]])
    target_next = torch.tensor([[[7.0, 3.0, 9.0], [-1.0, 4.0, 4.0]]])
    rewards = torch.tensor([[0.5, -2.0]])
    terminated = torch.tensor([[False, False]])
    y = sequence_targets(online_next, target_next, rewards, terminated, 0.9)
    torch.testing.assert_close(y, torch.tensor([[0.5 + 0.9 * 3.0, -2.0 + 0.9 * -1.0]]))
    ended = sequence_targets(online_next, target_next, rewards, torch.tensor([[False, True]]), 0.9)
    torch.testing.assert_close(ended, torch.tensor([[0.5 + 0.9 * 3.0, -2.0]]))


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_one_step_at_a_time_equals_the_unrolled_episode(cell):
    torch.manual_seed(0)
    net = RecurrentQNetwork(cell=cell)
    obs = torch.randn(3, 7, 11)
    q, final = net(obs)
    state, steps = net.initial_state(3), []
    for t in range(7):
        qt, state = net(obs[:, t : t + 1], state)
        steps.append(qt[:, 0])
    torch.testing.assert_close(torch.stack(steps, 1), q, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(state, final, rtol=1e-5, atol=1e-6)
    # the per-step states give the same next values as the unroll: Q(obs[t+1] | obs[0..t])
    states = net.states(obs)
    assert states.shape == (2 if cell == "lstm" else 1, 3, 7, 64)
    nxt = net.step_from(obs[:, 1:].reshape(-1, 11), states[:, :, :-1].reshape(states.shape[0], -1, 64))
    torch.testing.assert_close(nxt.reshape(3, 6, 9), q[:, 1:], rtol=1e-5, atol=1e-6)


def test_the_memory_changes_the_values():
    """The test above could pass for a network that ignores its state: this one could not."""
    torch.manual_seed(0)
    net = RecurrentQNetwork()
    obs = torch.randn(1, 5, 11)
    q, _ = net(obs)
    alone, _ = net(obs[:, 4:5])
    assert not torch.allclose(q[:, 4], alone[:, 0])


def test_the_sequence_update_is_the_td_loss_of_every_step():
    cfg = load_config(None, ["online.steps=10"])
    algo = DRQN.from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11))
    torch.manual_seed(1)
    obs = torch.randn(1, 2, 4, 11)  # 2 episodes of T = 3
    actions = torch.tensor([[[0, 4, 8], [1, 1, 2]]])
    rewards = torch.randn(1, 2, 3)
    terminated = torch.zeros(1, 2, 3, dtype=torch.bool)
    with torch.no_grad():
        q, _ = algo.net(obs[0])
        qt, _ = algo.target(obs[0])
    expected = 0.0
    for b in range(2):
        for t in range(3):
            a_next = int(q[b, t + 1].argmax())
            y = float(rewards[0, b, t]) + 0.9 * float(qt[b, t + 1, a_next])
            d = float(q[b, t, actions[0, b, t]]) - y
            expected += 0.5 * d * d if abs(d) < 1 else abs(d) - 0.5
    loss = algo.update((obs, actions, rewards, terminated))["loss"]
    assert loss.shape == (1,)
    assert float(loss[0]) == pytest.approx(expected / 6, rel=1e-5)


# -- memory per world -------------------------------------------------------------------------------


def test_a_recurrent_policy_resets_each_world_where_its_episode_starts_in_an_autoresetting_env():
    torch.manual_seed(0)
    net = RecurrentQNetwork()
    policy = RecurrentQPolicy(net)
    env = FlockVectorEnv(3, EnvConfig(episode_steps=4), autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = env.reset(seed=[0, 1, 2])
    policy.reset(np.ones(3, bool))
    seen, values = [], []
    for _ in range(10):  # two whole episodes and part of a third, with autoresets between them
        seen.append(obs.copy())
        values.append(policy.q_values(obs))  # one step of every world's memory, as act() takes
        obs, _, terminated, truncated, _ = env.step(values[-1].argmax(1))
        policy.reset(terminated | truncated)
    seen_a, values_a = np.stack(seen), np.stack(values)
    for first in (0, 4, 8):
        episode = torch.as_tensor(seen_a[first : first + 4]).transpose(0, 1)
        with torch.no_grad():
            fresh, _ = net(episode)
        np.testing.assert_allclose(values_a[first : first + 4], fresh.transpose(0, 1).numpy(), rtol=1e-5, atol=1e-6)
    # without the reset, the third episode's first values would carry the second's memory
    with torch.no_grad():
        carried, _ = net(torch.as_tensor(seen_a[4:9]).transpose(0, 1))
    assert not np.allclose(values_a[8], carried[:, 4].numpy(), atol=1e-6)


def test_drqn_acting_state_is_zeroed_only_where_episodes_start():
    cfg = load_config(None, ["online.steps=10"])
    algo = DRQN.from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11))
    algo.reset(np.ones(4, bool))
    rngs = [np.random.default_rng(0)]
    algo.act(np.random.default_rng(1).normal(size=(4, 11)).astype(np.float32), 0, rngs, None)
    assert algo.hidden is not None and (algo.hidden.abs().sum((0, 2)) > 0).all()
    algo.reset(np.array([True, False, True, False]))
    norms = algo.hidden.abs().sum((0, 2))
    assert norms[0] == 0 and norms[2] == 0 and norms[1] > 0 and norms[3] > 0


# -- episode replay -----------------------------------------------------------------------------------


def test_episode_replay_stores_whole_episodes_with_their_final_observation():
    t, worlds = 3, 4
    buf = EpisodeReplay(5, transition_fields("discrete", 2), t, worlds, members=2)
    obs = np.zeros((worlds, 2), np.float32)
    for step in range(2 * t):
        nxt = obs + 1
        ended = np.full(worlds, (step + 1) % t == 0)
        buf.add(obs, np.full(worlds, step), np.full(worlds, float(step)), nxt + 100 * ended[:, None],
                np.zeros(worlds, bool), ended=ended)  # fmt: skip
        obs = np.where(ended[:, None], 0.0, nxt).astype(np.float32)  # autoreset: a fresh first observation
    assert buf.size == 4  # two episodes for each of the two worlds of a member
    o, a, r, term = buf.sample([np.random.default_rng(0), np.random.default_rng(1)], 3, 2)
    assert o.shape == (2, 6, t + 1, 2) and a.shape == (2, 6, t) and term.shape == (2, 6, t)
    np.testing.assert_array_equal(o[..., 0].numpy()[0, 0], [0, 1, 2, 103])  # final obs stored last
    assert set(a[..., 0].numpy().ravel()) <= {0, 3}
    state = buf.state()
    other = EpisodeReplay(5, transition_fields("discrete", 2), t, worlds, members=2)
    other.load(state)
    for x, y in zip(buf.arrays.values(), other.arrays.values()):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(FlockError, match="one length"):
        buf.add(obs, np.zeros(worlds), np.zeros(worlds), obs, np.zeros(worlds, bool), ended=np.ones(worlds, bool))


def test_episodes_of_refuses_rows_that_are_not_whole_episodes(tiny_data):
    t = 50
    eps = episodes_of(tiny_data, t)
    assert eps.shape == (tiny_data.num_episodes, t + 1, 11)
    np.testing.assert_array_equal(eps[0, -1], tiny_data.next_obs[t - 1])
    with pytest.raises(FlockError, match="whole episodes"):
        episodes_of(tiny_data.select(np.arange(1, len(tiny_data))), t)


# -- the commands -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("rdata") / "d"
    r = invoke("generate", "--episodes", "6", "--epsilon", "0.3", "--out", out, "--no-progress", "--no-record")
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def chain(data, tmp_path_factory):
    """Recurrent BC -> offline DRQN (from it) -> online DRQN fine-tuning (from that), by the command line."""
    root = tmp_path_factory.mktemp("chain")
    common = ["--no-progress", "--no-record", *sets()]
    r = invoke("train", "--stage", "bc", "--algo", "rbc", "--data", data, "--out", root / "rbc", *common)
    assert r.exit_code == 0, r.output
    r = invoke("train", "--stage", "offline", "--algo", "drqn", "--data", data, "--init", root / "rbc" / "model.pt",
               "--out", root / "off", *common)  # fmt: skip
    assert r.exit_code == 0, r.output
    r = invoke("train", "--stage", "online", "--algo", "drqn", "--data", data, "--init", root / "off" / "model.pt",
               "--out", root / "on", *common)  # fmt: skip
    assert r.exit_code == 0, r.output
    return root


@pytest.mark.parametrize("stage", ["rbc", "off", "on"])
def test_each_recurrent_stage_writes_a_recurrent_policy_that_evaluates_and_records(chain, stage, tmp_path):
    ckpt = torch.load(chain / stage / "model.pt", weights_only=True)
    assert ckpt["recurrent"] is True and ckpt["algo"] in ("rbc", "drqn")
    assert "rnn.weight_hh_l0" in ckpt["model"]
    policy = load_policy(chain / stage / "model.pt")
    assert isinstance(policy, RecurrentQPolicy)
    rrd = tmp_path / "eval.rrd"
    r = invoke("evaluate", "--policy", chain / stage / "model.pt", "--set", "evaluate.episodes=3", "--rrd", rrd)
    assert r.exit_code == 0, r.output
    assert rrd.stat().st_size > 1000


def test_online_drqn_learns_from_scratch_with_a_gru(tmp_path):
    cfg = load_config(None, [*SMALL, "drqn.cell=gru"])
    metrics = train.train_online(cfg, tmp_path / "g", algo="drqn")
    assert np.isfinite(metrics["normalized_score"])
    assert "rnn.weight_hh_l0" in torch.load(tmp_path / "g" / "model.pt", weights_only=True)["model"]
    policy = load_policy(tmp_path / "g" / "model.pt")  # the checkpoint says GRU; no --set needed
    assert isinstance(policy.net.rnn, torch.nn.GRU)


def test_a_feed_forward_checkpoint_is_refused_where_a_recurrent_one_is_expected(chain, data, tmp_path):
    r = invoke("train", "--stage", "offline", "--data", data, "--out", tmp_path / "ff", "--no-progress",
               "--no-record", *sets())  # fmt: skip
    assert r.exit_code == 0, r.output
    r = invoke("train", "--stage", "online", "--algo", "drqn", "--init", tmp_path / "ff" / "model.pt",
               "--out", tmp_path / "x", "--no-progress", "--no-record", *sets())  # fmt: skip
    assert_one_line_error(r, "a feed-forward checkpoint")


def test_a_recurrent_checkpoint_is_refused_where_a_feed_forward_one_is_expected(chain, data, tmp_path):
    for stage in ("offline", "online"):
        r = invoke("train", "--stage", stage, "--data", data, "--init", chain / "rbc" / "model.pt",
                   "--out", tmp_path / stage, "--no-progress", "--no-record", *sets())  # fmt: skip
        assert_one_line_error(r, "a recurrent checkpoint")


class Killed(BaseException):
    """Stands for a kill: nothing in flock catches it."""


def test_online_drqn_resumes_to_the_same_weights(tmp_path, monkeypatch):
    cfg = load_config(None, [*SMALL, "online.checkpoint_every=60"])
    train.train_online(cfg, tmp_path / "straight", algo="drqn")
    real = drivers.save_checkpoint

    def crash(path, **kw):
        real(path, **kw)
        if Path(path).name == "checkpoint.pt" and kw["step"] >= 120:
            raise Killed

    monkeypatch.setattr(drivers, "save_checkpoint", crash)
    with pytest.raises(Killed):
        train.train_online(cfg, tmp_path / "crashed", algo="drqn")
    monkeypatch.undo()
    train.train_online(cfg, tmp_path / "crashed", algo="drqn", resume=True)
    a = torch.load(tmp_path / "straight" / "model.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "crashed" / "model.pt", weights_only=True)["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert (tmp_path / "straight" / "curve.csv").read_bytes() == (tmp_path / "crashed" / "curve.csv").read_bytes()


def test_seeds_of_drqn_train_one_by_one_each_as_its_own_run(data, tmp_path):
    r = invoke("train", "--stage", "offline", "--algo", "drqn", "--data", data, "--seeds", "0,3",
               "--out", tmp_path / "s", "--no-progress", "--no-record", *sets())  # fmt: skip
    assert r.exit_code == 0, r.output
    r = invoke("train", "--stage", "offline", "--algo", "drqn", "--data", data, "--set", "offline.seed=3",
               "--out", tmp_path / "one", "--no-progress", "--no-record", *sets())  # fmt: skip
    assert r.exit_code == 0, r.output
    a = torch.load(tmp_path / "s" / "seed_3" / "model.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "one" / "model.pt", weights_only=True)["model"]
    c = torch.load(tmp_path / "s" / "seed_0" / "model.pt", weights_only=True)["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert any(not torch.equal(a[k], c[k]) for k in a)
    assert (tmp_path / "s" / "seed_0" / "evaluation.json").is_file()
