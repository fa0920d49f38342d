"""Variable radii (docs/spec.md, section 8): each episode draws its own (inner, outer), seeding stays exact, everything follows them."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from flock.cli import app
from flock.config import Config, ConfigError, EnvConfig, GenerateConfig, apply_overrides
from flock.envs.boids import AutoresetMode, FlockEnv, FlockVectorEnv
from flock.world import sim
from flock.world.dynamics import Dynamics

VARIABLE = EnvConfig(radii="per_episode")


def test_fixed_radii_draw_nothing_so_worlds_stay_as_they_were() -> None:
    a, b = FlockVectorEnv(4), FlockVectorEnv(4, config=VARIABLE)
    oa, ia = a.reset(seed=7)
    ob, ib = b.reset(seed=7)
    # the world comes first from each world's generator, then the radii: the same first worlds
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.velocities, b.velocities)
    np.testing.assert_array_equal(ia["radii"], np.tile([3.0, 10.0], (4, 1)))
    fixed_rng = np.random.default_rng(0)
    sim.initial_state(fixed_rng, EnvConfig())
    assert sim.draw_radii(fixed_rng, EnvConfig()) is None


def test_per_episode_radii_lie_in_the_ranges_and_change_at_every_reset() -> None:
    env = FlockVectorEnv(6, config=VARIABLE, autoreset_mode=AutoresetMode.SAME_STEP)
    _, info = env.reset(seed=3)
    seen = [info["radii"]]
    for _ in range(2 * VARIABLE.episode_steps):
        _, _, _, trunc, info = env.step(np.zeros(6, np.int64))
        if trunc.any():
            seen.append(info["radii"])
    seen = np.array(seen)  # (3 episodes, 6 worlds, 2)
    assert seen.shape == (3, 6, 2)
    assert (seen[..., 0] >= 2).all() and (seen[..., 0] <= 4).all()
    assert (seen[..., 1] >= 6).all() and (seen[..., 1] <= 14).all()
    assert len(np.unique(seen.reshape(-1, 2), axis=0)) == 18  # every world, every episode its own
    # world e of the vector env is FlockEnv(seed=s + e), radii included, later episodes too
    single = FlockEnv(VARIABLE)
    for e in (0, 5):
        _, i0 = single.reset(seed=3 + e)
        np.testing.assert_array_equal(i0["radii"], seen[0, e])
        np.testing.assert_array_equal(single.radii, seen[0, e])


def test_a_world_s_radii_drive_its_rule_observation_and_reward() -> None:
    """The world of radii (ri, ro) is the world of a config with inner_radius=ri, outer_radius=ro."""
    env = FlockVectorEnv(3, config=VARIABLE)
    env.reset(seed=11)
    actions = np.random.default_rng(0).integers(0, 9, (20, 3))
    starts = env.positions.copy(), env.velocities.copy()
    radii = env.radii.copy()
    got = [env.step(a) for a in actions]
    for e in range(3):
        own = FlockEnv(EnvConfig(inner_radius=radii[e, 0], outer_radius=radii[e, 1]))
        own.reset(options={"positions": starts[0][e], "velocities": starts[1][e]})
        for a, (obs, rew, _, _, info) in zip(actions[:, e], got):
            o, r, _, _, i = own.step(int(a))
            np.testing.assert_array_equal(obs[e], o)
            assert rew[e] == r and info["eps_f"][e] == i["eps_f"]
            np.testing.assert_array_equal(info["radii"][e], radii[e])


@pytest.mark.parametrize("update", ["sequential", "synchronous"])
def test_kernels_equal_the_reference_over_trajectories_across_the_ranges(update: str) -> None:
    cfg = dataclasses.replace(VARIABLE, update=update)
    env = FlockVectorEnv(16, config=cfg)
    env.reset(seed=100)
    fast, ref = Dynamics(cfg, "numba"), Dynamics(cfg, "numpy")
    rng = np.random.default_rng(1)
    for _ in range(30):
        pos, vel, radii = env.positions, env.velocities, env.radii.copy()
        v = rng.uniform(-1, 1, (16, 2))
        a, b = fast.transition_velocities(pos, vel, v, radii), ref.transition_velocities(pos, vel, v, radii)
        np.testing.assert_allclose(a.obs, b.obs, atol=1e-12)
        np.testing.assert_allclose(a.reward, b.reward, atol=1e-12)
        la, lb = fast.label(pos, vel, radii), ref.label(pos, vel, radii)
        np.testing.assert_array_equal(la.expert_action, lb.expert_action)
        env.step(la.expert_action)


def test_agentpy_with_the_drawn_radius_parameters_agrees() -> None:
    pytest.importorskip("agentpy", reason="agentpy is a test dependency")
    from support.agentpy_ref import AgentPyFlockEnv

    env = FlockVectorEnv(4, config=VARIABLE)
    env.reset(seed=21)
    refs = [
        AgentPyFlockEnv(EnvConfig(inner_radius=ri, outer_radius=ro), env.positions[e], env.velocities[e])
        for e, (ri, ro) in enumerate(env.radii)
    ]
    actions = np.random.default_rng(2).integers(0, 9, (VARIABLE.episode_steps - 1, 4))
    for a in actions:
        obs, rew, _, _, _ = env.step(a)
        for e, ref in enumerate(refs):
            ref_obs, ref_r, _, _ = ref.step(int(a[e]))
            np.testing.assert_allclose(obs[e], ref_obs.astype(np.float32), atol=1e-5)
            np.testing.assert_allclose(rew[e], ref_r, atol=1e-9)


def test_reset_options_pin_the_radii_and_bad_ones_are_refused() -> None:
    env = FlockEnv(VARIABLE)
    _, info = env.reset(seed=0, options={"radii": (2.5, 7.0)})
    assert env.radii == (2.5, 7.0) and tuple(info["radii"]) == (2.5, 7.0)
    venv = FlockVectorEnv(2, config=VARIABLE)
    _, info = venv.reset(seed=0, options={"radii": (4.0, 12.0)})
    np.testing.assert_array_equal(info["radii"], [[4.0, 12.0]] * 2)
    with pytest.raises(ValueError, match="radii"):
        env.reset(seed=0, options={"radii": (5.0, 3.0)})


@pytest.mark.parametrize(
    "override, match",
    [
        ("env.inner_radius_range=[4, 2]", "env.inner_radius_range: is inverted"),
        ("env.outer_radius_range=[0, 10]", "env.outer_radius_range: must be positive"),
        ("env.outer_radius_range=[-6, 10]", "env.outer_radius_range: must be positive"),
        ("env.inner_radius_range=[]", "env.inner_radius_range: must be two finite numbers"),
        ("env.inner_radius_range=[3]", "env.inner_radius_range: must be two finite numbers"),
        ("env.inner_radius_range=[2, 7]", "must lie below env.outer_radius_range"),
        ("env.radii=sometimes", "env.radii: must be one of fixed, per_episode"),
    ],
)
def test_bad_radius_ranges_get_one_clear_line(override: str, match: str, tmp_path: Path, monkeypatch) -> None:
    with pytest.raises(ConfigError, match=match):
        apply_overrides(Config(), [override])
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["generate", "--episodes", "1", "--out", "ds", "--set", override])
    assert res.exit_code == 1 and res.stderr.strip().count("\n") == 0 and match in res.stderr
    assert "Traceback" not in res.output and not (tmp_path / "ds").exists()


@pytest.fixture(scope="module")
def variable_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from flock.pipeline.generate import generate

    out = tmp_path_factory.mktemp("radii") / "ds"
    cfg = Config(env=VARIABLE, generate=GenerateConfig(episodes=6, shard_episodes=3, epsilon=0.3))
    generate(cfg, out, progress=False)
    return out


def test_datasets_store_each_episode_s_radii_and_backups_use_them(variable_dataset: Path) -> None:
    from flock.data import dataset as fd
    from flock.data.outcomes import outcomes_for_rows
    from flock.world.expert import action_outcomes

    episodes = list(fd.iter_episodes(variable_dataset))
    for ep in episodes:
        single = FlockEnv(VARIABLE)
        _, info = single.reset(seed=ep.seed)
        np.testing.assert_array_equal(ep.radii, np.tile(info["radii"], (ep.num_steps, 1)))
        np.testing.assert_array_equal(ep.obs[0], single._obs())
    assert len({tuple(ep.radii[0]) for ep in episodes}) == 6
    tr = fd.load(variable_dataset)
    rewards, _ = outcomes_for_rows(variable_dataset, tr, VARIABLE)
    pos = np.concatenate([e.positions[:-1] for e in episodes])
    vel = np.concatenate([e.velocities[:-1] for e in episodes])
    own, _ = action_outcomes(pos, vel, VARIABLE, radii=tr.radii)
    np.testing.assert_array_equal(rewards, own)
    # the stored reward of the action taken is that of the episode's own radii
    np.testing.assert_allclose(rewards[np.arange(len(tr)), tr.actions], tr.rewards, atol=1e-12)
    paper, _ = action_outcomes(pos, vel, EnvConfig())
    assert not np.allclose(paper, own)


def test_the_recording_draws_each_world_s_own_circles(tmp_path: Path) -> None:
    from flock.rollout import ExpertPolicy, rollout
    from flock.viz.recorder import record_rollout

    from support.recording import Recording

    r = rollout(ExpertPolicy(), [4, 9], VARIABLE)
    path = tmp_path / "radii.rrd"
    record_rollout(r, path, Config(env=VARIABLE), name="radii", label="radii")
    half = Recording(path).values("/world/agent", "Ellipses2D:half_sizes")
    t = VARIABLE.episode_steps
    want = np.concatenate([r.radii, r.radii[-1:]]).swapaxes(0, 1).reshape(-1, 2)  # (E * (T+1), 2)
    np.testing.assert_allclose(half.reshape(2 * (t + 1), 2, 2)[:, :, 0], want, rtol=1e-6)


def test_separation_violations_use_each_world_s_inner_radius() -> None:
    from flock.metrics import separation_violations
    from flock.rollout import ExpertPolicy, rollout

    r = rollout(ExpertPolicy(), 8, VARIABLE)
    d = np.linalg.norm(r.positions[1:, :, 1:] - r.positions[1:, :, :1], axis=-1).min(-1)
    assert separation_violations(r, VARIABLE) == float((d < r.radii[..., 0] / 3).mean())
    wide = dataclasses.replace(r, radii=np.full_like(r.radii, 30.0))
    assert separation_violations(wide, VARIABLE) > separation_violations(r, VARIABLE)


def test_the_radii_grid_normalizes_each_cell_by_its_own_random_and_expert(tmp_path: Path, monkeypatch) -> None:
    from flock.evaluate import evaluate, evaluate_radii_grid
    from flock.rollout import ContinuousExpertPolicy, ExpertPolicy, RandomContinuousPolicy

    cfg = Config()
    grid = evaluate_radii_grid(ExpertPolicy(), cfg, episodes=3)
    cells = {(c["inner"], c["outer"]): c for c in grid["cells"]}
    assert list(cells) == [(ri, ro) for ri in (2.0, 3.0, 4.0) for ro in (6.0, 10.0, 14.0)]
    assert all(c["normalized_score"] == 1.0 for c in cells.values()) and grid["grid_mean"] == 1.0
    # each cell's levels are its own: the expert's reward differs from cell to cell
    assert len({c["expert_reward"] for c in cells.values()}) == 9
    # the paper's cell is the plain evaluation
    plain, _ = evaluate(ContinuousExpertPolicy(), cfg, episodes=3)
    grid = evaluate_radii_grid(ContinuousExpertPolicy(), cfg, episodes=3)
    paper = next(c for c in grid["cells"] if (c["inner"], c["outer"]) == (3.0, 10.0))
    assert paper["mean_reward"] == plain["mean_reward"] and grid["paper_cell"] == plain["normalized_score"]
    grid = evaluate_radii_grid(RandomContinuousPolicy(5), cfg, episodes=3)
    assert grid["grid_worst"] == min(c["normalized_score"] for c in grid["cells"]) < grid["grid_mean"]

    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(
        app, ["evaluate", "--policy", "random", "--radii-grid", "--episodes", "2", "--json", "g/random.json"]
    )
    assert res.exit_code == 0, res.output
    import json

    saved = json.loads((tmp_path / "g" / "random.json").read_text())
    assert saved["policy"] == "random" and len(saved["cells"]) == 9 and "grid mean" in res.stdout
    assert (tmp_path / "g" / "random.png").read_bytes()[:4] == b"\x89PNG"
