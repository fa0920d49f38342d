"""TD3, DDPG, TD3+BC and continuous BC: the maths by hand, the switches, every command, resume, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from flock.cli import app
from flock.config import load_config
from flock.errors import FlockError
from flock.learn import drivers, losses, train
from flock.learn.actor_critic import Actor, Critic
from flock.learn.algos import get, load_policy
from flock.learn.algos.td3 import DDPG, TD3, TD3BC

torch.set_num_threads(1)
runner = CliRunner()
TINY = ["--no-progress", "--no-record", "--set", "bc.eval_episodes=2", "--set", "offline.eval_episodes=2", "--set", "online.eval_episodes=2", "--set", "td3.eval_episodes=2", "--set", "evaluate.episodes=2"]
SMALL = [
    "bc.eval_episodes=2", "offline.eval_episodes=2", "online.eval_episodes=2", "evaluate.episodes=2", "bc.epochs=3", "offline.steps=40", "offline.eval_every=20",
    "ddqn.offline_batch_size=16", "td3.offline_batch_size=16", "online.steps=240", "online.finetune_steps=240", "online.num_envs=4",
    "online.learning_starts=40", "online.checkpoint_every=80", "online.eval_every=80", "td3.random_steps=60",
    "td3.batch_size=16", "td3.sampled_actions=3", "td3.critic_warmup=10", "td3.finetune_critic_warmup=10",
    "td3.wsrl_steps=40",
]  # fmt: skip


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def assert_one_line_error(result, text):
    assert result.exit_code != 0, result.output
    assert text in result.output, result.output
    assert "Traceback" not in result.output


def small_cfg(*extra: str):
    return load_config(None, [*SMALL, *extra])


def sets(*extra: str) -> list[str]:
    return [a for s in (*SMALL, *extra) for a in ("--set", s)]


@pytest.fixture(scope="module")
def cdata(tmp_path_factory):
    out = tmp_path_factory.mktemp("cds") / "d"
    r = invoke("generate", "--actions", "continuous", "--episodes", "6", "--epsilon", "0.3", "--out", out,
               "--no-progress", "--no-record")  # fmt: skip
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def ddata(tmp_path_factory):
    out = tmp_path_factory.mktemp("dds") / "d"
    r = invoke(
        "generate", "--episodes", "4", "--epsilon", "0.3", "--out", out, "--no-progress", "--no-record"
    )
    assert r.exit_code == 0, r.output
    return out


# -- the maths by hand ------------------------------------------------------------------------------


def test_td3_target_takes_the_twin_minimum_and_bootstraps_through_truncation():
    q_next = torch.tensor([[[1.0, 5.0, -2.0], [3.0, 4.0, -1.0]]])  # (S=1, C=2, B=3)
    rewards = torch.tensor([[0.5, -1.0, 2.0]])
    terminated = torch.tensor([[False, True, False]])
    y = losses.td3_target(q_next, rewards, terminated, 0.9)
    torch.testing.assert_close(y, torch.tensor([[0.5 + 0.9 * 1.0, -1.0, 2.0 + 0.9 * -2.0]]))
    one = losses.td3_target(q_next[:, :1], rewards, terminated, 0.9)  # DDPG: the one critic
    torch.testing.assert_close(one, torch.tensor([[0.5 + 0.9, -1.0, 2.0 - 1.8]]))


def test_target_smoothing_clips_the_noise_then_the_action():
    a = torch.tensor([[[0.9, 0.0], [-0.2, 0.3]]])
    noise = torch.tensor([[[0.7, -0.1], [-2.0, 0.4]]])
    out = losses.smoothed_target_actions(a, noise, 0.5)
    torch.testing.assert_close(out, torch.tensor([[[1.0, -0.1], [-0.7, 0.7]]]))


def test_critic_loss_sums_the_critics_mean_squared_errors():
    q = torch.tensor([[[1.0, 2.0], [0.0, 4.0]]])  # (1, 2, 2)
    y = torch.tensor([[1.0, 1.0]])
    torch.testing.assert_close(losses.critic_loss(q, y), torch.tensor([(0 + 1) / 2 + (1 + 9) / 2]))


def test_td3_bc_actor_loss_is_lambda_q_plus_mse_with_lambda_alpha_over_mean_abs_q():
    q = torch.tensor([[2.0, -4.0]], requires_grad=True)
    pi = torch.tensor([[[0.5, 0.0], [1.0, -1.0]]])
    a = torch.tensor([[[0.0, 0.0], [1.0, 0.0]]])
    loss = losses.td3_bc_actor_loss(q, pi, a, alpha=2.5)
    lam = 2.5 / 3.0
    want = -lam * (-1.0) + (0.25 + 0 + 0 + 1) / 4
    torch.testing.assert_close(loss, torch.tensor([want]))
    loss.sum().backward()  # lambda is a constant: dL/dq = -lambda / B
    torch.testing.assert_close(q.grad, torch.full((1, 2), -lam / 2))


def _algo(cls, *extra: str, **kw):
    cfg = small_cfg(*extra)
    algo = cls.from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11), **kw)
    algo.ready()
    return algo


def _batch(b: int = 16, s: int = 1, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(s, b, 11, generator=g), torch.rand(s, b, 2, generator=g) * 2 - 1,
        torch.randn(s, b, generator=g), torch.randn(s, b, 11, generator=g), torch.zeros(s, b, dtype=torch.bool),
    )  # fmt: skip


def test_one_td3_update_regresses_on_the_hand_computed_target():
    algo = _algo(TD3)
    batch = _batch()
    obs, act, rew, nxt, term = batch
    gen = torch.Generator().manual_seed(0)
    gen.set_state(algo.gens[0].get_state())
    with torch.no_grad():
        a2 = algo.actor_target(nxt)
        noise = (torch.randn(a2.shape[1:], generator=gen) * 0.2).clamp(-0.5, 0.5)
        a2 = (a2 + noise).clamp(-1, 1)
        q1, q2 = algo.critic_target(nxt, a2)[0]
        y = rew[0] + 0.9 * torch.minimum(q1, q2)
        q = algo.critic(obs, act)[0]
        want = ((q[0] - y) ** 2).mean() + ((q[1] - y) ** 2).mean()
    out = algo.update(batch)
    torch.testing.assert_close(out["critic_loss"], want.reshape(1))


def test_policy_delay_moves_the_actor_and_targets_every_second_update_only():
    algo = _algo(TD3)
    actor0 = algo.actor_opt.flat.detach().clone()
    target0 = algo._critic_target_flat.clone()
    out = algo.update(_batch(seed=1))
    assert "actor_loss" not in out
    assert torch.equal(algo.actor_opt.flat, actor0) and torch.equal(algo._critic_target_flat, target0)
    out = algo.update(_batch(seed=2))
    assert "actor_loss" in out
    assert not torch.equal(algo.actor_opt.flat, actor0) and not torch.equal(algo._critic_target_flat, target0)
    # Polyak: target <- (1 - tau) target + tau online
    torch.testing.assert_close(
        algo._critic_target_flat, torch.lerp(target0, algo.critic_opt.flat.detach(), 0.005), rtol=0, atol=1e-6
    )


def test_critic_warmup_holds_the_actor_while_the_critics_and_their_targets_learn():
    cfg = small_cfg("td3.critic_warmup=4")
    algo = TD3.from_config(cfg, "offline", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11))
    algo.ready()
    actor0, actor_target0 = algo.actor_opt.flat.detach().clone(), algo._actor_target_flat.clone()
    for k in range(1, 5):
        critic_target = algo._critic_target_flat.clone()
        out = algo.update(_batch(seed=k))
        assert "actor_loss" not in out
        assert torch.equal(algo.actor_opt.flat, actor0) and torch.equal(algo._actor_target_flat, actor_target0)
        moved = not torch.equal(algo._critic_target_flat, critic_target)
        assert moved == (k % 2 == 0)  # the critics' targets follow at TD3's delayed rate
    algo.update(_batch(seed=5))
    assert "actor_loss" in algo.update(_batch(seed=6))
    assert not torch.equal(algo.actor_opt.flat, actor0)
    online = _algo(TD3, "td3.critic_warmup=4")  # online runs do not warm up
    online.update(_batch(seed=1))
    assert "actor_loss" in online.update(_batch(seed=2))


def test_actor_backups_step_the_stored_worlds_with_the_actors_velocity(cdata):
    import gymnasium as gym

    import flock
    from flock.data import dataset as datasets
    from flock.data.outcomes import velocity_outcomes

    cfg = small_cfg("td3.actor_backups=true")
    rows = datasets.load(cdata)
    outcomes = velocity_outcomes(cdata, rows, TD3BC.candidates(cfg.td3, rows), cfg.env)
    algo = TD3BC.from_config(cfg, "offline", device=torch.device("cpu"), obs_mean=rows.obs.mean(0),
                 obs_std=rows.obs.std(0) + 1e-6, data=rows, outcomes=outcomes)  # fmt: skip
    arrays = algo.offline_arrays()
    idx = torch.tensor([[3, 0, 57, 120]])
    batch = tuple(a[idx] for a in arrays)
    obs, pi, rew, nxt, term = algo.actor_outcomes(batch[0], batch[-1])
    with torch.no_grad():
        torch.testing.assert_close(pi, algo.actor(batch[0]))
    env = gym.make(flock.CONTINUOUS_ENV_ID).unwrapped
    for j, row in enumerate(idx[0].tolist()):
        o, _ = env.reset(options={"positions": outcomes.positions[row], "velocities": outcomes.world_velocities[row]})
        np.testing.assert_allclose(o, obs[0, j].numpy(), rtol=1e-6, atol=1e-5)  # the row's own world
        o2, r, *_ = env.step(pi[0, j].numpy())
        assert r == pytest.approx(float(rew[0, j]), rel=1e-5, abs=1e-5)
        np.testing.assert_allclose(o2, nxt[0, j].numpy(), rtol=1e-6, atol=1e-5)
    assert not term.any()
    # the critics see the stored row, the sampled velocities and the actor's, in that order
    critic_obs, critic_vel = algo.critic_rows(batch)[:2]
    k = 1 + cfg.td3.sampled_actions
    assert critic_vel.shape == (1, 4 * k + 4, 2)
    torch.testing.assert_close(critic_vel[0, -4:], pi[0])
    torch.testing.assert_close(critic_obs[0, -4:], batch[0][0])


def test_ddpg_is_td3_with_the_three_switches_off():
    td3, ddpg = _algo(TD3), _algo(DDPG)
    assert (td3.critic.per, td3.policy_delay, td3.target_noise) == (2, 2, 0.2)
    assert (ddpg.critic.per, ddpg.policy_delay, ddpg.target_noise) == (1, 1, 0.0)
    assert "actor_loss" in ddpg.update(_batch())  # no delay
    nxt = _batch()[3]
    with torch.no_grad():  # no smoothing: the target action is the target actor's
        assert ddpg.target_noise_draw(nxt) is None
        torch.testing.assert_close(ddpg.target_actions(nxt, None), ddpg.actor_target(nxt), rtol=0, atol=0)
    # and the same switches through the config make td3 compute the same
    same = _algo(TD3, "td3.twin_critics=false", "td3.policy_delay=1", "td3.target_noise=0")
    ddpg = _algo(DDPG)
    for a, b in zip(same.critic.state_dict().values(), ddpg.critic.state_dict().values()):
        assert torch.equal(a, b)
    batch = _batch(seed=3)
    torch.testing.assert_close(same.update(batch)["critic_loss"], ddpg.update(batch)["critic_loss"])


def test_the_actor_gradient_leaves_the_critic_alone():
    algo = _algo(DDPG)
    critic0 = algo.critic_opt.flat.detach().clone()
    algo.critic_opt.zero_grad()
    obs = _batch()[0]
    pi = algo.actor(obs)
    losses.actor_loss(algo.critic(obs, pi, detach=True, first=True)[:, 0]).sum().backward()
    assert torch.count_nonzero(algo.critic_opt.flat.grad) == 0
    assert torch.equal(algo.critic_opt.flat, critic0)
    assert torch.count_nonzero(algo.actor_opt.flat.grad) > 0


def test_an_ensemble_member_is_the_network_of_its_seed():
    cfg = small_cfg()
    one = Actor.cat([Actor(1), Actor(1)])
    assert one.member(1).net.weights[0].shape == (1, 11, 64)
    c = Critic.cat([Critic(1, 2), Critic(1, 2)])
    x, a = torch.randn(2, 5, 11), torch.rand(2, 5, 2)
    torch.testing.assert_close(c(x, a)[1:], c.member(1)(x[1:], a[1:]))
    torch.testing.assert_close(c(x, a, first=True), c(x, a)[:, :1])
    assert cfg.td3.actor_hidden == (64, 32, 16)


# -- every command, through the CLI -----------------------------------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory, cdata):
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for name, args in [
        ("cbc", ["--stage", "bc", "--algo", "cbc", "--data", cdata]),
        ("td3bc", ["--stage", "offline", "--algo", "td3bc", "--data", cdata]),
        ("td3", ["--stage", "online", "--algo", "td3"]),
        ("ddpg", ["--stage", "online", "--algo", "ddpg"]),
    ]:
        if name == "td3bc":
            args += ["--init", out["cbc"] / "model.pt"]
        r = invoke("train", *args, "--out", root / name, *TINY, *sets())
        assert r.exit_code == 0, r.output
        out[name] = root / name
    r = invoke("train", "--stage", "online", "--algo", "td3", "--init", out["td3bc"] / "model.pt",
               "--data", cdata, "--out", root / "ft", *TINY, *sets("td3.finetune_method=dataset"))  # fmt: skip
    assert r.exit_code == 0, r.output
    out["ft"] = root / "ft"
    return out


def test_every_continuous_command_runs_and_its_policy_evaluates(runs, tmp_path):
    for name, folder in runs.items():
        ckpt = torch.load(folder / "model.pt", weights_only=True)
        assert ckpt["action"] == "continuous" and ckpt["algo"] == {"ft": "td3"}.get(name, name)
        policy = load_policy(folder / "model.pt")
        assert policy.action_kind == "continuous"
        act = policy.act(np.zeros((3, 11), np.float32), {})
        assert act.shape == (3, 2) and np.all(np.abs(act) <= 1)
        r = invoke(
            "evaluate",
            "--policy",
            folder / "model.pt",
            "--episodes",
            "2",
            "--json",
            tmp_path / f"{name}.json",
        )
        assert r.exit_code == 0, r.output
    ft = torch.load(runs["ft"] / "model.pt", weights_only=True)["model"]
    assert any(k.startswith("critic.") for k in ft)  # a fine-tuning run can start from it again


def test_fine_tuning_starts_from_the_td3bc_actor_and_critics(runs):
    cfg = small_cfg()
    algo = TD3.from_config(cfg, "online", device=torch.device("cpu"), obs_mean=np.zeros(11), obs_std=np.ones(11),
               init=runs["td3bc"] / "model.pt")  # fmt: skip
    saved = torch.load(runs["td3bc"] / "model.pt", weights_only=True)["model"]
    for k, v in algo.member(0).state_dict().items():  # the policy set's frozen start is the same actor
        assert torch.equal(v, saved[k.replace("start.", "actor.", 1)]), k
    assert algo.total == cfg.online.finetune_steps
    assert algo.actor_opt.opt.param_groups[0]["lr"] == cfg.td3.finetune_actor_lr
    assert algo.offline_fraction == 0.0 and algo.finetune_method == "pex"  # the default: no dataset
    rlpd = TD3.from_config(small_cfg("td3.finetune_method=dataset"), "online", device=torch.device("cpu"),
                           obs_mean=np.zeros(11), obs_std=np.ones(11), init=runs["td3bc"] / "model.pt")  # fmt: skip
    assert rlpd.offline_fraction == 0.5 and rlpd.learning_starts == cfg.online.learning_starts


def test_symmetric_sampling_draws_half_of_each_batch_from_the_dataset():
    from flock.learn.replay import ReplayBuffer, transition_fields

    fields = transition_fields("continuous")
    online, offline = ReplayBuffer(100, fields), ReplayBuffer(100, fields)
    z = np.zeros((10, 11), np.float32)
    online.add(z, np.zeros((10, 2), np.float32), np.zeros(10), z, np.zeros(10, bool))
    offline.add(z, np.ones((10, 2), np.float32), np.ones(10), z, np.zeros(10, bool))
    rngs = [np.random.default_rng(0)]
    batches = drivers._draw(online, offline, 0.5, rngs, 8, 3)
    rewards = batches[2][0].reshape(3, 8)
    assert torch.equal(rewards, torch.tensor([[0.0] * 4 + [1.0] * 4] * 3))


# -- exact resume and bad input ---------------------------------------------------------------------


class Killed(BaseException):
    pass


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_a_killed_online_run_resumes_to_the_same_bytes(algo, tmp_path, monkeypatch):
    cfg = small_cfg()
    train.train_online(cfg, tmp_path / "straight", algo=algo)
    real = drivers.save_checkpoint
    calls = {"n": 0}

    def crash(path, **kw):
        real(path, **kw)
        if Path(path).name == "checkpoint.pt":
            calls["n"] += 1
            if calls["n"] == 2:
                raise Killed

    monkeypatch.setattr(drivers, "save_checkpoint", crash)
    with pytest.raises(Killed):
        train.train_online(cfg, tmp_path / "killed", algo=algo)
    monkeypatch.undo()
    assert not (tmp_path / "killed" / "model.pt").exists()
    train.train_online(cfg, tmp_path / "killed", algo=algo, resume=True)
    a = torch.load(tmp_path / "straight" / "model.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "killed" / "model.pt", weights_only=True)["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    for name in ("metrics.json", "curve.csv"):
        assert (tmp_path / "straight" / name).read_bytes() == (tmp_path / "killed" / name).read_bytes()


def test_bad_input_gets_one_clear_line(tmp_path, cdata, ddata, runs):
    out = tmp_path / "o"
    assert_one_line_error(
        invoke("train", "--stage", "bc", "--data", cdata, "--out", out, *TINY),
        "a dataset of continuous actions",
    )
    assert_one_line_error(
        invoke("train", "--stage", "offline", "--data", cdata, "--out", out, *TINY),
        "--algo ddqn learns discrete",
    )
    assert_one_line_error(
        invoke("train", "--stage", "bc", "--algo", "cbc", "--data", ddata, "--out", out, *TINY),
        "a dataset of discrete actions",
    )
    assert_one_line_error(
        invoke("train", "--stage", "offline", "--algo", "td3bc", "--data", ddata, "--out", out, *TINY),
        "--algo td3bc learns continuous",
    )
    assert_one_line_error(
        invoke("train", "--stage", "online", "--algo", "td3", "--data", ddata, "--out", out, *TINY),
        "a dataset of discrete actions",
    )
    r = invoke("train", "--stage", "online", "--steps", "60", "--out", tmp_path / "dq", *TINY,
               "--set", "online.learning_starts=20", "--set", "online.eval_every=60")  # fmt: skip
    assert r.exit_code == 0, r.output
    assert_one_line_error(
        invoke("train", "--stage", "online", "--algo", "td3", "--init", tmp_path / "dq" / "model.pt", "--out", out,
               *TINY),
        "a checkpoint of discrete actions",
    )  # fmt: skip
    assert_one_line_error(
        invoke("train", "--stage", "online", "--init", runs["td3"] / "model.pt", "--out", out, *TINY),
        "a checkpoint of continuous actions",
    )
    assert_one_line_error(
        invoke("train", "--stage", "offline", "--init", runs["td3bc"] / "model.pt", "--data", ddata, "--out", out,
               *TINY),
        "a checkpoint of continuous actions",
    )  # fmt: skip
    assert_one_line_error(
        invoke("train", "--stage", "offline", "--algo", "td3", "--data", cdata, "--out", out, *TINY),
        "--algo td3 runs stage online",
    )


def test_the_registry_knows_the_continuous_algorithms():
    assert get("td3", "online") is TD3 and get("ddpg", "online") is DDPG and get("td3bc", "offline") is TD3BC
    assert get("cbc", "bc").action == "continuous"
    with pytest.raises(FlockError, match="runs stage online"):
        get("ddpg", "offline")


def test_a_seed_batch_member_trains_the_weights_of_its_single_seed_run(tmp_path):
    """Seed batching: member 0 of seeds [0, 1] ends with the single-seed run's weights, bit for bit."""
    cfg = small_cfg()
    train.train_online(cfg, tmp_path / "one", algo="td3")
    train.train_online(cfg, tmp_path / "two", algo="td3", seeds=[0, 1])
    a = torch.load(tmp_path / "one" / "model.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "two" / "seed_0" / "model.pt", weights_only=True)["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
