"""The Rerun recorder: every .rrd is read back and checked against the rollout it records."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from flock import metrics
from flock.config import Config, EnvConfig
from flock.errors import FlockError
from flock.records import Rollout
from flock.rollout import ExpertPolicy, RandomPolicy, rollout
from flock.viz import recorder as viz
from flock.world import sim

from support.recording import Recording

CFG = EnvConfig()
T, N = CFG.episode_steps, CFG.population
FRAMES = T + 1


@pytest.fixture(scope="module")
def expert() -> Rollout:
    return rollout(ExpertPolicy(), seeds=[3, 7, 11])


@pytest.fixture(scope="module")
def wanderer() -> Rollout:
    """A random agent: it loses its neighbours, so alignment is sometimes undefined."""
    return rollout(RandomPolicy(0), seeds=[5, 6])


def record(path: Path, *rollouts: Rollout, **kwargs) -> Recording:
    with viz.Recorder(path, CFG, name=path.stem, **kwargs) as rec:
        for r in rollouts:
            rec.add_rollout(r, label="test")
    return Recording(path)


def episode_major(a: np.ndarray) -> np.ndarray:
    """(T', E, ...) -> rows in recording order, (E * T', ...)."""
    a = np.swapaxes(np.asarray(a), 0, 1)
    return a.reshape(a.shape[0] * a.shape[1], *a.shape[2:])


def test_entities_static_style_and_colours(tmp_path, expert):
    rec = record(tmp_path / "run.rrd", expert)
    assert {
        "/world/border",
        "/world/boids",
        "/world/agent",
        "/metrics",
        "/metrics/alignment",
        "/metrics/return",
        "/episodes",
    } <= rec.entities
    # The border: a static red rectangle around [0, 50]^2.
    assert "/world/border" not in rec.rows
    assert rec.static_value("/world/border", "Boxes2D:centers") == [[25.0, 25.0]]
    assert rec.static_value("/world/border", "Boxes2D:half_sizes") == [[25.0, 25.0]]
    rgba = lambda c: (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 255  # noqa: E731
    assert rec.static_value("/world/border", "Boxes2D:colors") == [rgba(viz.RED)]
    # Figure 1's colours: boids black, agent red, inner radius red, outer radius green.
    assert rec.static_value("/world/boids", "Points2D:colors") == [rgba(viz.BLACK)]
    assert rec.static_value("/world/agent", "Points2D:colors") == [rgba(viz.RED)]
    assert rec.static_value("/world/agent", "Ellipses2D:colors") == [rgba(viz.RED), rgba(viz.GREEN)]
    assert rec.static_value("/world/agent", "Ellipses2D:half_sizes") == [[3.0, 3.0], [10.0, 10.0]]
    assert rec.static_value("/world/agent", "Arrows2D:labels") == ["velocity", "action", "a*"]
    colours = rec.static_value("/world/agent", "Arrows2D:colors")
    assert len(set(colours)) == 3  # velocity, action and a* are told apart
    assert rec.static_value("/metrics", "SeriesLines:names") == list(viz.SERIES)


def test_points_per_frame_and_timelines(tmp_path, expert):
    rec = record(tmp_path / "run.rrd", expert)
    e = expert.num_worlds
    for entity in ("/world/boids", "/world/agent"):
        assert len(rec.rows[entity]) == e * FRAMES
        np.testing.assert_array_equal(rec.times(entity, "step"), np.arange(e * FRAMES))
        np.testing.assert_array_equal(rec.times(entity, "episode"), np.repeat(np.arange(e), FRAMES))
        np.testing.assert_array_equal(rec.times(entity, "episode_step"), np.tile(np.arange(FRAMES), e))
    assert len(np.unique(rec.times("/world/boids", "step"))) == e * FRAMES
    assert len(np.unique(rec.times("/world/boids", "episode"))) == e
    assert len(np.unique(rec.times("/world/boids", "episode_step"))) == FRAMES
    assert (rec.lengths("/world/boids", "Points2D:positions") == N - 1).all()
    assert (rec.lengths("/world/boids", "Arrows2D:vectors") == N - 1).all()
    assert (rec.lengths("/world/agent", "Points2D:positions") == 1).all()
    # One centre for both circles, one origin for the three arrows: Rerun repeats the last value.
    assert (rec.lengths("/world/agent", "Ellipses2D:centers") == 1).all()
    assert (rec.lengths("/world/agent", "Arrows2D:origins") == 1).all()
    arrows = rec.lengths("/world/agent", "Arrows2D:vectors").reshape(e, FRAMES)
    assert (arrows[:, :-1] == 3).all() and (arrows[:, -1] == 1).all()  # no action from the final state
    assert (rec.lengths("/world/agent", "LineStrips2D:strips") == 1).all()
    # The scalars describe the observation a step leads to: frames 1..T.
    assert len(rec.rows["/metrics"]) == e * T
    np.testing.assert_array_equal(rec.times("/metrics", "episode_step"), np.tile(np.arange(1, FRAMES), e))
    assert len(np.unique(rec.times("/metrics", "episode_step"))) == T
    np.testing.assert_array_equal(rec.times("/metrics/return", "episode_step"), np.full(e, T))
    # No wall clock anywhere: only flock's timelines.
    for table in rec.rows.values():
        assert set(table.column_names) - {"rerun.controls.RowId"} <= {
            "step",
            "episode",
            "episode_step",
        } | {c for c in table.column_names if ":" in c}


def test_world_matches_the_rollout(tmp_path, expert):
    rec = record(tmp_path / "run.rrd", expert)
    scale = viz.DEFAULT_ARROW_SCALE
    pos, vel = episode_major(expert.positions), episode_major(expert.velocities)  # (E*(T+1), N, 2)
    boids = rec.values("/world/boids", "Points2D:positions").reshape(-1, N - 1, 2)
    np.testing.assert_allclose(boids, pos[:, 1:], atol=1e-4)
    # The arrows start at the boids through the blueprint (their origins are not written twice).
    assert "Arrows2D:origins" not in rec.rows["/world/boids"].column_names
    np.testing.assert_allclose(
        rec.values("/world/boids", "Arrows2D:vectors").reshape(-1, N - 1, 2), scale * vel[:, 1:], atol=1e-4
    )
    agent = rec.values("/world/agent", "Points2D:positions")
    np.testing.assert_allclose(agent, pos[:, 0], atol=1e-4)
    np.testing.assert_allclose(rec.values("/world/agent", "Ellipses2D:centers"), pos[:, 0], atol=1e-4)
    np.testing.assert_allclose(rec.values("/world/agent", "Arrows2D:origins"), pos[:, 0], atol=1e-4)
    # Arrows: velocity, action, a* from every state but the last; the velocity alone there.
    vectors = rec.values("/world/agent", "Arrows2D:vectors")
    e = expert.num_worlds
    vectors = vectors.reshape(e, 3 * T + 1, 2)
    act = sim.ACTIONS[expert.actions.T]  # (E, T, 2)
    star = sim.ACTIONS[expert.expert_actions.T]
    agent_vel = np.swapaxes(expert.velocities[:, :, 0], 0, 1)  # (E, T+1, 2)
    np.testing.assert_allclose(vectors[:, 0 : 3 * T : 3], scale * agent_vel[:, :T], atol=1e-4)
    np.testing.assert_allclose(vectors[:, 1 : 3 * T : 3], scale * act, atol=1e-6)
    np.testing.assert_allclose(vectors[:, 2 : 3 * T : 3], scale * star, atol=1e-6)
    np.testing.assert_allclose(vectors[:, -1], scale * agent_vel[:, T], atol=1e-4)
    agent_pos = np.swapaxes(expert.positions[:, :, 0], 0, 1)
    # The trail: the agent's last positions, ending where it is.
    k = viz.DEFAULT_TRAIL
    strips = rec.values("/world/agent", "LineStrips2D:strips")
    col = rec.rows["/world/agent"].column("LineStrips2D:strips").combine_chunks().flatten()
    strip_len = col.value_lengths().to_numpy()
    assert (strip_len == k).all()
    strips = strips.reshape(e, FRAMES, k, 2)
    np.testing.assert_allclose(strips[:, :, -1], agent_pos, atol=1e-4)
    np.testing.assert_allclose(strips[:, 20], agent_pos[:, 20 - k + 1 : 21], atol=1e-4)
    np.testing.assert_allclose(strips[:, 0], np.repeat(agent_pos[:, :1], k, 1), atol=1e-4)


def test_whole_trail_grows_from_the_start(tmp_path, expert):
    rec = record(tmp_path / "run.rrd", expert, trail=None)
    col = rec.rows["/world/agent"].column("LineStrips2D:strips").combine_chunks().flatten()
    lengths = col.value_lengths().to_numpy().reshape(expert.num_worlds, FRAMES)
    np.testing.assert_array_equal(lengths, np.tile(np.arange(1, FRAMES + 1), (expert.num_worlds, 1)))
    points = col.flatten().flatten().to_numpy().reshape(-1, 2)
    last_frame_of_first_episode = points[lengths[0, :-1].sum() : lengths[0].sum()]
    np.testing.assert_allclose(last_frame_of_first_episode, expert.positions[:, 0, 0], atol=1e-4)


def test_scalars_match_the_rollout(tmp_path, expert, wanderer):
    rec = record(tmp_path / "run.rrd", expert, wanderer)
    values = rec.values("/metrics", "Scalars:scalars").reshape(-1, len(viz.SERIES))
    both = [expert, wanderer]
    for k, name in enumerate(("rewards", "eps_f", "eps_g")):
        expected = np.concatenate([episode_major(getattr(r, name)) for r in both])
        np.testing.assert_array_equal(values[:, k], expected)
    neighbours = np.concatenate([episode_major(r.obs[1:, :, 10]) for r in both])
    np.testing.assert_array_equal(values[:, 3], neighbours)
    # Alignment: a value where the agent has neighbours (and moves), none (an empty row) elsewhere.
    lengths = rec.lengths("/metrics/alignment", "Scalars:scalars")
    cosine = np.concatenate([episode_major(viz.alignment_of(r.obs[1:])) for r in both])
    defined = ~np.isnan(cosine)
    np.testing.assert_array_equal(lengths, defined)
    assert (~defined).any(), "the random agent should lose its neighbours at some step"
    assert not defined[neighbours == 0].any()
    np.testing.assert_array_equal(rec.times("/metrics/alignment", "step"), rec.times("/metrics", "step"))
    recorded = rec.values("/metrics/alignment", "Scalars:scalars")
    np.testing.assert_allclose(recorded, cosine[defined])
    assert np.isfinite(recorded).all() and np.isfinite(values).all()  # no NaN in the file
    expert_cos = viz.alignment_of(expert.obs[1:])
    assert expert_cos[~np.isnan(expert_cos)].mean() == pytest.approx(metrics.alignment(expert))
    returns = rec.values("/metrics/return", "Scalars:scalars")
    np.testing.assert_allclose(returns, np.concatenate([r.returns for r in both]))
    # Second rollout continues the timelines.
    e = expert.num_worlds + wanderer.num_worlds
    np.testing.assert_array_equal(np.unique(rec.times("/world/agent", "episode")), np.arange(e))
    assert rec.times("/world/agent", "step")[-1] == e * FRAMES - 1


def test_episode_boundaries_are_text_logs(tmp_path, expert):
    rec = record(tmp_path / "run.rrd", expert)
    text = rec.rows["/episodes"].column("TextLog:text").to_pylist()
    assert len(text) == 2 * expert.num_worlds
    for k, seed in enumerate(expert.seeds):
        assert text[2 * k] == [f"episode {k} begins: test, seed {seed}"]
        assert text[2 * k + 1][0].startswith(f"episode {k} ends: return {expert.returns[k]:.2f}")
    np.testing.assert_array_equal(
        rec.times("/episodes", "step"),
        np.stack([np.arange(3) * FRAMES, np.arange(3) * FRAMES + T], 1).ravel(),
    )


class RandomVelocity:
    """Uniform random velocities in [-1.3, 1.3]^2: the env clips them to the box."""

    name, action_kind = "random-velocity", "continuous"

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, mask: np.ndarray) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.rng.uniform(-1.3, 1.3, (len(obs), 2))


def test_continuous_actions_are_drawn_as_the_velocity_chosen(tmp_path, expert):
    r = rollout(RandomVelocity(2), seeds=[4, 9])
    assert r.actions.shape == (T, 2, 2) and r.actions.dtype == np.float32
    rec = record(tmp_path / "cont.rrd", r, expert)  # both kinds in one recording
    scale = viz.DEFAULT_ARROW_SCALE
    vectors = rec.values("/world/agent", "Arrows2D:vectors").reshape(-1, 3 * T + 1, 2)
    assert len(vectors) == 2 + expert.num_worlds
    chosen = np.swapaxes(r.actions, 0, 1)  # (E, T, 2), clipped to the box
    np.testing.assert_allclose(vectors[:2, 1 : 3 * T : 3], scale * chosen, rtol=1e-6)
    np.testing.assert_allclose(vectors[2:, 1 : 3 * T : 3], scale * sim.ACTIONS[expert.actions.T], atol=1e-6)
    # a continuous rollout's expert arrow is a*_c, off the nine discrete velocities
    a_c = np.swapaxes(r.expert_velocity, 0, 1)
    assert np.isfinite(a_c).all() and not np.allclose(a_c, sim.ACTIONS[r.expert_actions.T])
    np.testing.assert_allclose(vectors[:2, 2 : 3 * T : 3], scale * a_c, atol=1e-6)
    # the velocity the agent then has is the one it chose (the env takes it as it is)
    agent_vel = np.swapaxes(r.velocities[1:, :, 0], 0, 1)
    np.testing.assert_allclose(vectors[:2, 3 : 3 * T : 3], scale * agent_vel[:, : T - 1], atol=1e-5)
    np.testing.assert_allclose(np.abs(vectors[:2, 1::3]).max(), scale)  # some were clipped
    text = rec.rows["/episodes"].column("TextLog:text").to_pylist()
    assert text[0] == ["episode 0 begins: test, seed 4, continuous actions"]
    assert text[4] == [f"episode 2 begins: test, seed {expert.seeds[0]}"]
    nearest = (
        3 * (np.clip(np.rint(r.actions[:, 1]), -1, 1) + 1)[:, 0]
        + np.clip(np.rint(r.actions[:, 1]), -1, 1)[:, 1]
        + 1
    )
    agreement = (nearest == r.expert_actions[:, 1]).mean()
    assert text[3][0].endswith(f"a* agreement {agreement:.0%}")


def test_blueprint_is_stored(tmp_path, expert):
    path = tmp_path / "run.rrd"
    record(path, expert)
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    views = {}
    bounds = None
    mappings: list[dict] = []
    for chunk in reader.stream(store=bp):
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "ViewBlueprint:class_identifier" in names:
            views[batch.column("ViewBlueprint:display_name").to_pylist()[0][0]] = (
                batch.column("ViewBlueprint:class_identifier").to_pylist()[0][0],
                batch.column("ViewBlueprint:space_origin").to_pylist()[0][0],
            )
        if "VisualBounds2D:range" in names:
            bounds = batch.column("VisualBounds2D:range").to_pylist()[0][0]
        if "VisualizerInstruction:component_map" in names and "/overrides/world/boids/" in chunk.entity_path:
            mappings += batch.column("VisualizerInstruction:component_map").to_pylist()[0]
    assert views["flock"] == ("2D", "/world")
    assert {"reward, eps_f, eps_g", "neighbours", "alignment"} <= set(views)
    assert all(views[v][0] == "TimeSeries" for v in ("reward, eps_f, eps_g", "neighbours", "alignment"))
    assert views["episodes"][0] == "TextLog"
    assert mappings == [
        {
            "target": "Arrows2D:origins",
            "source_kind": 1,
            "source_component": "Points2D:positions",
            "selector": None,
        }
    ]
    assert bounds == {"x_range": [0.0, 50.0], "y_range": [0.0, 50.0]}


def test_rrd_verify_and_compare(tmp_path, expert, wanderer):
    a, b, c = tmp_path / "a.rrd", tmp_path / "b.rrd", tmp_path / "c.rrd"
    for path, rollouts in ((a, (expert, wanderer)), (b, (expert, wanderer)), (c, (expert,))):
        with viz.Recorder(path, CFG, name="same") as rec:
            for r in rollouts:
                rec.add_rollout(r, label="test")
    # The binary itself: `python -m rerun_cli` always exits 0 (its __main__ drops the code).
    rerun = [str(Path(importlib.util.find_spec("rerun_cli").origin).parent / "rerun")]
    verify = subprocess.run([*rerun, "rrd", "verify", str(a)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    assert "1 file verified without error" in verify.stdout + verify.stderr
    # Same data, same name: the recordings compare equal (no wall clock, fixed id, fixed order).
    assert subprocess.run([*rerun, "rrd", "compare", str(a), str(b)], capture_output=True).returncode == 0
    assert subprocess.run([*rerun, "rrd", "compare", str(a), str(c)], capture_output=True).returncode != 0
    assert RrdReader(a).recordings()[0].recording_id == viz.recording_id_for("same")


def test_rerun_off_does_not_silently_record_nothing(tmp_path, expert, monkeypatch):
    monkeypatch.setenv("RERUN", "off")
    path = tmp_path / "off.rrd"
    with viz.Recorder(path, CFG, name="off") as rec:
        rec.add_rollout(expert)
    assert rec.forced_on
    assert len(Recording(path).rows["/world/agent"]) == expert.num_worlds * FRAMES
    assert len(RrdReader(path).blueprints()) == 1  # the blueprint's own stream is enabled too
    import os

    assert os.environ["RERUN"] == "off"  # the environment is left as it was


def test_rerun_off_that_cannot_be_overridden_is_an_error(tmp_path, monkeypatch):
    import rerun as rr

    class Disabled:
        def __init__(self, *args, **kwargs) -> None:
            pass

        def is_enabled(self) -> bool:
            return False

    monkeypatch.setattr(rr, "RecordingStream", Disabled)
    with pytest.raises(FlockError, match="recording is disabled"):
        viz.Recorder(tmp_path / "x.rrd", CFG)
    assert not (tmp_path / "x.rrd").exists()


def test_written_atomically_and_discarded_on_error(tmp_path, expert):
    path = tmp_path / "run.rrd"
    rec = viz.Recorder(path, CFG)
    rec.add_rollout(expert)
    assert not path.exists() and rec.tmp_path.exists()
    assert rec.close() == path
    assert path.exists() and not rec.tmp_path.exists()
    before = path.read_bytes()
    with pytest.raises(RuntimeError):
        with viz.Recorder(path, CFG) as rec:
            rec.add_rollout(expert)
            raise RuntimeError("boom")
    assert path.read_bytes() == before and not rec.tmp_path.exists()
    with pytest.raises(FlockError, match="closed"):
        rec.add_rollout(expert)


def test_offsets_selected_worlds_and_streams(tmp_path, expert):
    path = tmp_path / "run.rrd"
    with viz.Recorder(path, Config(), name="sel") as rec:
        span = rec.add_rollout(expert, worlds=slice(None, None, 2), episode_ids=[10, 12], stream="gen")
        assert span == range(0, 2 * FRAMES)
        later = rec.add_rollout(
            expert, worlds=[1], step_offset=1000, stream="eval", times={"train_step": 500}
        )
        assert later == range(1000, 1000 + FRAMES)
        assert rec.next_step == 1000 + FRAMES and rec.next_episode == 14 and rec.episodes == 3
    out = Recording(path)
    assert {"/gen/world/agent", "/eval/world/agent", "/gen/metrics", "/eval/episodes"} <= out.entities
    assert "/world/agent" not in out.entities
    np.testing.assert_array_equal(np.unique(out.times("/gen/world/agent", "episode")), [10, 12])
    np.testing.assert_allclose(
        out.values("/gen/world/agent", "Points2D:positions")[FRAMES:],
        expert.positions[:, 2, 0],
        atol=1e-4,
    )
    np.testing.assert_array_equal(out.times("/eval/world/agent", "step"), 1000 + np.arange(FRAMES))
    np.testing.assert_array_equal(out.times("/eval/world/agent", "episode"), np.full(FRAMES, 13))
    np.testing.assert_array_equal(out.times("/eval/world/agent", "train_step"), np.full(FRAMES, 500))
    np.testing.assert_allclose(
        out.values("/eval/world/agent", "Points2D:positions"), expert.positions[:, 1, 0], atol=1e-4
    )


def test_training_curves(tmp_path, expert):
    path = tmp_path / "train.rrd"
    steps = np.arange(0, 1000, 100)
    with viz.Recorder(path, CFG, name="train") as rec:
        rec.add_scalars("train/loss", steps, np.linspace(1, 0, 10))
        rec.add_scalars("/train/epsilon", steps, np.linspace(0.9, 0.01, 10))
        rec.add_rollout(expert, label="eval @ 500", times={"train_step": 500})
        rec.add_scalars("train/eval_reward", [500], [expert.returns.mean()])
        rec.add_scalars("train/eval_reward", [1000], [expert.returns.mean() + 1])
    out = Recording(path)
    loss = out.rows["/train/loss"]
    np.testing.assert_array_equal(loss.column("train_step").to_numpy(), steps)
    np.testing.assert_allclose(out.values("/train/loss", "Scalars:scalars"), np.linspace(1, 0, 10))
    np.testing.assert_allclose(out.values("/train/epsilon", "Scalars:scalars"), np.linspace(0.9, 0.01, 10))
    reward = pa.concat_tables([out.rows["/train/eval_reward"]]).sort_by("train_step")
    np.testing.assert_array_equal(reward.column("train_step").to_numpy(), [500, 1000])
    # The blueprint opens on the training curves.
    reader = RrdReader(path)
    timeline = None
    names = set()
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "TimePanelBlueprint:timeline" in batch.schema.names:
            timeline = batch.column("TimePanelBlueprint:timeline").to_pylist()[0][0]
        if "ViewBlueprint:display_name" in batch.schema.names:
            names.add(batch.column("ViewBlueprint:display_name").to_pylist()[0][0])
    assert timeline == "train_step"
    assert {"train/loss", "train/epsilon", "train/eval_reward", "flock"} <= names


def test_agent_alone_when_the_world_state_is_missing(tmp_path, expert):
    from dataclasses import replace

    bare = replace(expert, positions=None, velocities=None)
    rec = record(tmp_path / "bare.rrd", bare)
    assert "/world/boids" not in rec.entities
    np.testing.assert_allclose(
        rec.values("/world/agent", "Points2D:positions"), episode_major(expert.obs[:, :, 0:2]), atol=1e-5
    )
    with viz.Recorder(tmp_path / "some.rrd", CFG, name="some") as r:  # some worlds only
        r.add_rollout(bare, label="test", worlds=[2, 0])
    np.testing.assert_allclose(
        Recording(tmp_path / "some.rrd").values("/world/agent", "Points2D:positions"),
        episode_major(expert.obs[:, [2, 0], 0:2]),
        atol=1e-5,
    )


def test_record_rollout_one_shot(tmp_path, expert):
    path = viz.record_rollout(expert, tmp_path / "one.rrd", CFG, label="expert")
    assert path == tmp_path / "one.rrd"
    rec = Recording(path)
    assert len(rec.rows["/world/boids"]) == expert.num_worlds * FRAMES
    assert RrdReader(path).recordings()[0].recording_id == viz.recording_id_for("one")


def test_bad_arguments(tmp_path, expert):
    with pytest.raises(ValueError, match="trail"):
        viz.Recorder(tmp_path / "a.rrd", trail=1)
    with pytest.raises(ValueError, match="arrow_scale"):
        viz.Recorder(tmp_path / "a.rrd", arrow_scale=0)
    with pytest.raises(FlockError, match="does not exist"):
        viz.Recorder(tmp_path / "missing" / "a.rrd")
    with viz.Recorder(tmp_path / "a.rrd") as rec:
        with pytest.raises(ValueError, match="stream"):
            rec.add_rollout(expert, stream="bad name")
        with pytest.raises(ValueError, match="episode_ids"):
            rec.add_rollout(expert, episode_ids=[1])
        with pytest.raises(ValueError, match="times"):
            rec.add_rollout(expert, times={"step": 3})
        with pytest.raises(ValueError, match="times"):
            rec.add_rollout(expert, times={"a_first": 3})
        with pytest.raises(ValueError, match="steps"):
            rec.add_scalars("train/loss", [1, 2], [1.0])
        with pytest.raises(ValueError, match="integers"):
            rec.add_scalars("train/loss", [1.5], [1.0])
        with pytest.raises(ValueError, match="entity path"):
            rec.add_scalars("", [1], [1.0])
