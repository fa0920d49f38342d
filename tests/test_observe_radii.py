"""``env.observe_radii`` (docs/spec.md, section 8): the world's (inner, outer) radii as the observation's last two values.

The env, rollouts, datasets (which keep the 11 values), training data, networks,
checkpoints and evaluation all honour it; with it off nothing changes.
"""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from typer.testing import CliRunner

from flock import records
from flock.cli import app
from flock.config import EnvConfig, load_config
from flock.data import dataset as fd
from flock.envs import FlockEnv, FlockVectorEnv, observation_dim, observation_space
from flock.errors import FlockError
from flock.learn import checkpoint, nets, train
from flock.learn.algos import load_policy
from flock.rollout import ExpertPolicy, RandomPolicy, rollout
from flock.world import sim
from flock.world.spaces import OBS_DIM, OBS_DIM_WITH_RADII, append_radii

torch.set_num_threads(1)
runner = CliRunner()
ON = EnvConfig(observe_radii=True)
PER_EPISODE = EnvConfig(observe_radii=True, radii="per_episode", episode_steps=5)
TINY = ["--no-progress", "--no-record", "--set", "bc.eval_episodes=2", "--set", "offline.eval_episodes=2", "--set", "online.eval_episodes=2", "--set", "td3.eval_episodes=2", "--set", "evaluate.episodes=2"]
SMALL = [
    "bc.epochs=2", "offline.steps=20", "offline.eval_every=10", "ddqn.offline_batch_size=16", "td3.offline_batch_size=16",
    "online.steps=80", "online.num_envs=4", "online.learning_starts=20", "online.checkpoint_every=40",
    "online.eval_every=40", "ddqn.batch_size=16", "td3.random_steps=20", "td3.batch_size=16",
    "td3.sampled_actions=3", "td3.critic_warmup=4", "td3.actor_backups=true",
]  # fmt: skip


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def sets(*values: str) -> list[str]:
    return [a for v in (*SMALL, *values) for a in ("--set", v)]


def assert_one_line_error(result, *needles: str) -> None:
    assert result.exit_code != 0, result.output
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def radii_of(obs: np.ndarray) -> np.ndarray:
    return obs[..., OBS_DIM:]


# -- the pure helper -------------------------------------------------------------------------------


def test_append_radii_broadcasts_each_rows_radii_over_its_further_axes() -> None:
    obs = np.arange(3 * 9 * 11, dtype=np.float32).reshape(3, 9, 11)
    radii = np.array([[2.0, 6.0], [3.0, 10.0], [4.0, 14.0]])
    out = append_radii(obs, radii)
    assert out.shape == (3, 9, 13) and out.dtype == np.float32
    np.testing.assert_array_equal(out[..., :11], obs)
    np.testing.assert_array_equal(out[..., 11:], np.broadcast_to(radii[:, None], (3, 9, 2)))
    np.testing.assert_array_equal(append_radii(obs[:, 0], radii)[:, 11:], radii)
    for bad_obs, bad_radii in [(obs, radii[:2]), (obs[..., :10], radii), (obs[0, 0], radii)]:
        with pytest.raises(ValueError, match="append_radii"):
            append_radii(bad_obs, bad_radii)


def test_observation_dim_and_space_widen_with_the_radius_bounds() -> None:
    assert observation_dim(EnvConfig()) == OBS_DIM == 11 and observation_dim(ON) == OBS_DIM_WITH_RADII == 13
    off, on = observation_space(EnvConfig()), observation_space(ON)
    assert off.shape == (11,) and on.shape == (13,)
    np.testing.assert_array_equal(on.low[:11], off.low)
    np.testing.assert_array_equal(on.high[:11], off.high)
    np.testing.assert_array_equal(on.low[11:], [3, 10])
    np.testing.assert_array_equal(on.high[11:], [3, 10])
    ranges = observation_space(dataclasses.replace(ON, radii="per_episode"))
    np.testing.assert_array_equal(ranges.low[11:], [2, 6])
    np.testing.assert_array_equal(ranges.high[11:], [4, 14])
    env = FlockVectorEnv(2, PER_EPISODE)
    np.testing.assert_array_equal(env.single_observation_space.low[11:], [2, 6])
    np.testing.assert_array_equal(env.single_observation_space.high[11:], [4, 14])


# -- the envs --------------------------------------------------------------------------------------


@pytest.mark.parametrize("cfg", [ON, PER_EPISODE], ids=["fixed", "per_episode"])
def test_single_env_appends_the_radii_it_reports(cfg: EnvConfig) -> None:
    env = FlockEnv(cfg)
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        assert obs.shape == (13,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
        np.testing.assert_array_equal(radii_of(obs), info["radii"].astype(np.float32))
        for _ in range(3):
            obs, _, _, _, info = env.step(4)
            np.testing.assert_array_equal(radii_of(obs), info["radii"].astype(np.float32))
            assert env.observation_space.contains(obs)
    obs, info = env.reset(seed=9, options={"radii": (2.5, 7.0)})
    np.testing.assert_array_equal(radii_of(obs), [2.5, 7.0])
    obs, *_ = env.step(0)
    np.testing.assert_array_equal(radii_of(obs), [2.5, 7.0])
    assert env.observation_space.contains(obs)
    obs = env.set_radii((4.5, 15.0))  # beyond the ranges: the space widens
    np.testing.assert_array_equal(radii_of(obs), [4.5, 15.0])
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_vector_env_appends_each_worlds_radii_across_autoresets(mode: str) -> None:
    env = FlockVectorEnv(3, PER_EPISODE, autoreset_mode=mode, label_expert=True)
    obs, info = env.reset(seed=0)
    seen = [info["radii"].copy()]
    finals = 0
    for _ in range(3 * PER_EPISODE.episode_steps + 2):
        assert obs.shape == (3, 13) and env.observation_space.contains(obs)
        np.testing.assert_array_equal(radii_of(obs), info["radii"].astype(np.float32))
        np.testing.assert_array_equal(
            radii_of(info["action_obs"]),
            np.broadcast_to(info["radii"][:, None], (3, 9, 2)).astype(np.float32),
        )
        before = env.radii.copy()
        obs, _, _, truncated, info = env.step(info["expert_action"])
        if "final_obs" in info:  # the ending episodes' own radii, not the next ones'
            finals += 1
            assert info["final_obs"].shape == (3, 13)
            np.testing.assert_array_equal(radii_of(info["final_obs"]), before.astype(np.float32))
        seen.append(info["radii"].copy())
    np.testing.assert_array_equal(radii_of(obs), info["radii"].astype(np.float32))
    assert len(np.unique(np.concatenate(seen), axis=0)) > 3  # new radii were drawn at the autoresets
    assert finals == (3 if mode == "SameStep" else 0)


def test_pinned_radii_are_observed_and_stay_through_autoreset_with_fixed_radii() -> None:
    pinned = np.array([[2.0, 6.0], [3.0, 10.0], [4.0, 14.0]])
    env = FlockVectorEnv(3, dataclasses.replace(ON, episode_steps=4), autoreset_mode="SameStep")
    obs, info = env.reset(seed=1, options={"radii": pinned})
    np.testing.assert_array_equal(radii_of(obs), pinned)
    finals = 0
    for _ in range(6):
        obs, _, _, _, info = env.step(np.zeros(3, np.int64))
        np.testing.assert_array_equal(radii_of(obs), pinned)
        assert env.observation_space.contains(obs)
        if "final_obs" in info:
            finals += 1
            np.testing.assert_array_equal(radii_of(info["final_obs"]), pinned)
    assert finals == 1
    obs, _ = env.set_radii([2.5, 8.0])
    np.testing.assert_array_equal(radii_of(obs), np.tile([2.5, 8.0], (3, 1)))


def test_without_observe_radii_the_observations_are_bit_identical() -> None:
    cfg = EnvConfig(radii="per_episode", episode_steps=5)
    off = FlockVectorEnv(3, cfg, autoreset_mode="SameStep", label_expert=True)
    on = FlockVectorEnv(
        3, dataclasses.replace(cfg, observe_radii=True), autoreset_mode="SameStep", label_expert=True
    )
    a, ia = off.reset(seed=3)
    b, ib = on.reset(seed=3)
    assert a.shape == (3, 11)
    np.testing.assert_array_equal(
        a, sim.observe(off.positions, off.velocities, cfg, off.radii).astype(np.float32)
    )
    for _ in range(12):
        assert a.tobytes() == b[:, :11].tobytes()
        assert ia["action_obs"].tobytes() == ib["action_obs"][..., :11].tobytes()
        a, ra, *_, ia = off.step(ia["expert_action"])
        b, rb, *_, ib = on.step(ib["expert_action"])
        assert ra.tobytes() == rb.tobytes()
        if "final_obs" in ia:
            assert ia["final_obs"].tobytes() == ib["final_obs"][:, :11].tobytes()
    single_off, single_on = FlockEnv(cfg), FlockEnv(dataclasses.replace(cfg, observe_radii=True))
    x, _ = single_off.reset(seed=5)
    y, _ = single_on.reset(seed=5)
    assert x.shape == (11,) and x.tobytes() == y[:11].tobytes()
    box = FlockEnv(EnvConfig()).observation_space  # the 11-value Box of docs/spec.md, section 2, as it always was
    np.testing.assert_array_equal(box.low, np.array([0, 0, -1, -1, -1, -1, -10, -10, -3, -3, 0], np.float32))
    np.testing.assert_array_equal(box.high, np.array([50, 50, 1, 1, 1, 1, 10, 10, 3, 3, 9], np.float32))
    np.testing.assert_array_equal(single_off.observation_space.low[6:10], [-14, -14, -4, -4])


@pytest.mark.parametrize("cfg", [ON, PER_EPISODE], ids=["fixed", "per_episode"])
def test_gymnasium_env_checker_passes_with_observed_radii(cfg: EnvConfig) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # fixed radii: the radius columns' low equals their high
        check_env(FlockEnv(cfg), skip_render_check=True)
        check_env(FlockEnv(cfg, continuous=True), skip_render_check=True)


# -- rollouts and datasets ------------------------------------------------------------------------


def test_rollouts_carry_13_values_and_datasets_store_the_11() -> None:
    cfg = dataclasses.replace(PER_EPISODE, episode_steps=6)
    seen = rollout(ExpertPolicy(), [4, 5, 6], cfg)
    plain = rollout(ExpertPolicy(), [4, 5, 6], dataclasses.replace(cfg, observe_radii=False))
    records.check_rollout(seen)
    assert seen.obs.shape == (7, 3, 13) and plain.obs.shape == (7, 3, 11)
    np.testing.assert_array_equal(seen.obs[:-1, :, 11:], seen.radii.astype(np.float32))
    np.testing.assert_array_equal(seen.obs[..., :11], plain.obs)
    stored = records.without_observed_radii(seen)
    assert stored.obs.tobytes() == plain.obs.tobytes()
    assert records.without_observed_radii(plain) is plain
    bad = dataclasses.replace(seen, obs=seen.obs.copy())
    bad.obs[2, 1, 12] += 1
    with pytest.raises(ValueError, match="not the world's radii"):
        records.without_observed_radii(bad)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    """The same 6 episodes (per-episode radii) generated with and without observe_radii."""
    root = tmp_path_factory.mktemp("obs-radii-data")
    out = {}
    for name, on in [("seen", "true"), ("plain", "false")]:
        out[name] = root / name
        r = invoke("generate", "--episodes", "6", "--epsilon", "0.3", "--out", out[name], "--no-progress",
                   "--no-record", "--set", "env.radii=per_episode", "--set", f"env.observe_radii={on}")  # fmt: skip
        assert r.exit_code == 0, r.output
    return out


def test_generate_with_observe_radii_stores_the_11_values(datasets) -> None:
    seen, plain = fd.load(datasets["seen"]), fd.load(datasets["plain"])
    assert seen.obs.shape[1] == plain.obs.shape[1] == 11
    for name in ("obs", "next_obs", "radii", "actions", "rewards"):
        np.testing.assert_array_equal(getattr(seen, name), getattr(plain, name))
    assert len(np.unique(seen.radii, axis=0)) == 6


# -- training data ----------------------------------------------------------------------------------


def test_training_rows_and_outcomes_get_their_radii_appended(datasets) -> None:
    from flock.data.outcomes import outcomes_for_rows

    rows = fd.load(datasets["plain"])
    cfg_on = load_config(None, ["env.observe_radii=true", "env.radii=per_episode"])
    cfg_off = load_config(None, ["env.radii=per_episode"])
    assert train.observed_rows(cfg_off, rows) is rows
    seen = train.observed_rows(cfg_on, rows)
    assert seen.obs.shape == seen.next_obs.shape == (len(rows), 13)
    np.testing.assert_array_equal(seen.obs[:, :11], rows.obs)
    np.testing.assert_array_equal(seen.obs[:, 11:], rows.radii.astype(np.float32))
    np.testing.assert_array_equal(seen.next_obs[:, 11:], rows.radii.astype(np.float32))
    assert train.observed_rows(cfg_on, seen) is seen  # already observed: left as is
    rewards, nxt = outcomes_for_rows(datasets["plain"], rows, cfg_on.env)
    got = train.observed_outcomes(cfg_on, rows, (rewards, nxt))
    assert got[0] is rewards and got[1].shape == (len(rows), 9, 13)
    np.testing.assert_array_equal(
        got[1][..., 11:], np.broadcast_to(rows.radii[:, None], (len(rows), 9, 2)).astype(np.float32)
    )
    vel = np.zeros((len(rows), 2, 2))
    cont = train.observed_outcomes(cfg_on, rows, (vel, rewards[:, :2], nxt[:, :2]))
    assert cont[0] is vel and cont[2].shape == (len(rows), 2, 13)
    assert train.observed_outcomes(cfg_off, rows, (rewards, nxt))[1] is nxt


# -- training and evaluation through the CLI --------------------------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory, datasets):
    root = tmp_path_factory.mktemp("obs-radii-runs")
    on = ["env.observe_radii=true", "env.radii=per_episode"]
    bc, off = root / "bc", root / "off"
    r = invoke("train", "--stage", "bc", "--data", datasets["plain"], "--out", bc, *TINY, *sets(*on))
    assert r.exit_code == 0, r.output
    r = invoke("train", "--stage", "offline", "--all-actions", "--data", datasets["plain"], "--init",
               bc / "model.pt", "--out", off, *TINY, *sets(*on))  # fmt: skip
    assert r.exit_code == 0, r.output
    return {"bc": bc, "off": off}


def test_bc_and_offline_train_and_evaluate_on_13_inputs(runs, tmp_path) -> None:
    for name, folder in runs.items():
        ckpt = torch.load(folder / "model.pt", weights_only=True)
        assert ckpt["model"]["obs_mean"].shape == (13,), name
        assert ckpt["config"]["env"]["observe_radii"] is True
        policy = load_policy(folder / "model.pt")
        assert policy.obs_dim == 13 and policy.net.blocks[0].linear.in_features == 13
        evaluation = json.loads((folder / "metrics.json").read_text())
        assert np.isfinite(evaluation["mean_reward"])
    r = invoke("evaluate", "--policy", runs["off"] / "model.pt", "--episodes", "2", "--set",
               "env.observe_radii=true", "--json", tmp_path / "e.json")  # fmt: skip
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "e.json").read_text())["episodes"] == 2


def test_an_observing_policy_sees_each_grid_cells_radii(runs) -> None:
    from flock.evaluate import evaluate_radii_grid

    policy = load_policy(runs["off"] / "model.pt")
    seen: list[np.ndarray] = []
    act = policy.act
    policy.act = lambda obs, info: (seen.append(obs[:, 11:].copy()), act(obs, info))[1]
    cfg = load_config(None, ["env.observe_radii=true", "evaluate.episodes=2"])
    grid = evaluate_radii_grid(policy, cfg, inner=(2.0, 4.0), outer=(6.0,))
    assert len(grid["cells"]) == 2
    cells = {tuple(np.unique(s, axis=0).reshape(-1)) for s in seen}
    assert cells == {(2.0, 6.0), (4.0, 6.0)}


def test_a_width_mismatch_is_one_line_naming_observe_radii(runs, datasets, tmp_path) -> None:
    model = runs["off"] / "model.pt"
    assert_one_line_error(invoke("evaluate", "--policy", model, "--episodes", "2"), "env.observe_radii", "13")
    assert_one_line_error(
        invoke("evaluate", "--policy", model, "--episodes", "2", "--radii-grid"), "env.observe_radii"
    )
    plain = tmp_path / "plain"
    r = invoke("train", "--stage", "bc", "--data", datasets["plain"], "--out", plain, *TINY, *sets())
    assert r.exit_code == 0, r.output
    r = invoke(
        "evaluate", "--policy", plain / "model.pt", "--episodes", "2", "--set", "env.observe_radii=true"
    )
    assert_one_line_error(r, "env.observe_radii", "11")
    # --init of a 13-input checkpoint into an 11-input run, and the reverse
    r = invoke("train", "--stage", "offline", "--data", datasets["plain"], "--init", model, "--out",
               tmp_path / "x", *TINY, *sets())  # fmt: skip
    assert_one_line_error(r, "env.observe_radii")
    r = invoke("train", "--stage", "offline", "--data", datasets["plain"], "--init", plain / "model.pt",
               "--out", tmp_path / "y", *TINY, *sets("env.observe_radii=true"))  # fmt: skip
    assert_one_line_error(r, "env.observe_radii")
    assert not (tmp_path / "x" / "model.pt").exists() and not (tmp_path / "y" / "model.pt").exists()
    with pytest.raises(FlockError, match="env.observe_radii"):
        rollout(load_policy(model), 2, EnvConfig())
    rollout(RandomPolicy(0), 2, ON)  # built-in policies take any width


def test_continuous_bc_and_td3bc_train_on_13_inputs(tmp_path) -> None:
    data = tmp_path / "c"
    on = ["env.observe_radii=true"]
    r = invoke("generate", "--actions", "continuous", "--episodes", "4", "--epsilon", "0.3", "--out", data,
               "--no-progress", "--no-record", *sets(*on))  # fmt: skip
    assert r.exit_code == 0, r.output
    assert fd.load(data).obs.shape[1] == 11
    r = invoke("train", "--stage", "bc", "--algo", "cbc", "--data", data, "--out", tmp_path / "cbc",
               *TINY, *sets(*on))  # fmt: skip
    assert r.exit_code == 0, r.output
    r = invoke("train", "--stage", "offline", "--algo", "td3bc", "--data", data, "--init",
               tmp_path / "cbc" / "model.pt", "--out", tmp_path / "td3bc", *TINY, *sets(*on))  # fmt: skip
    assert r.exit_code == 0, r.output
    for name in ("cbc", "td3bc"):
        policy = load_policy(tmp_path / name / "model.pt")
        assert policy.action_kind == "continuous" and policy.obs_dim == 13
        assert policy.act(np.zeros((2, 13), np.float32), {}).shape == (2, 2)
    state = torch.load(tmp_path / "td3bc" / "model.pt", weights_only=True)["model"]
    assert state["critic.obs_mean"].shape[-1] == 13
    assert_one_line_error(
        invoke("evaluate", "--policy", tmp_path / "td3bc" / "model.pt", "--episodes", "2"),
        "env.observe_radii",
    )


def test_init_refuses_another_input_width_in_one_line(tmp_path) -> None:
    cfg = load_config(None, [])
    wide = nets.build_network(cfg.ddqn, 13)
    checkpoint.save_checkpoint(tmp_path / "wide.pt", net=wide, config=cfg, stage="bc", step=1)
    with pytest.raises(FlockError, match="env.observe_radii must be true") as err:
        checkpoint.init_from(nets.build_network(cfg.ddqn), tmp_path / "wide.pt")
    assert len(str(err.value).splitlines()) == 1
    assert (
        checkpoint.network_from_checkpoint(torch.load(tmp_path / "wide.pt", weights_only=True)).obs_dim == 13
    )


# -- online (last: it needs the replay to take the env's observation width) --------------------------


def test_a_tiny_online_run_trains_and_evaluates_on_13_inputs(tmp_path, runs, datasets) -> None:
    on = ["env.observe_radii=true", "env.radii=per_episode"]
    r = invoke("train", "--stage", "online", "--out", tmp_path / "on", *TINY, *sets(*on))
    assert r.exit_code == 0, r.output
    r = invoke("train", "--stage", "online", "--init", runs["off"] / "model.pt", "--data", datasets["plain"],
               "--out", tmp_path / "ft", *TINY, *sets(*on, "online.finetune_steps=40"))  # fmt: skip
    assert r.exit_code == 0, r.output
    for name in ("on", "ft"):
        ckpt = torch.load(tmp_path / name / "model.pt", weights_only=True)
        assert ckpt["model"]["obs_mean"].shape == (13,)
        assert load_policy(tmp_path / name / "model.pt").obs_dim == 13
