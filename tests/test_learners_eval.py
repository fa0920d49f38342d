"""Policies acting as a flock, the score of k learners, the flock metrics and the recording of k learners."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from flock.config import Config, EnvConfig
from flock.evaluate import evaluate, evaluate_boids, evaluate_learners
from flock.metrics import flock_metrics, flocking_metrics, largest_clusters
from flock.rollout import (
    ExpertPolicy,
    RandomPolicy,
    ReynoldsPolicy,
    builtin_policy,
    rollout,
    rollout_learners,
)
from flock.world import sim


def test_one_learner_scores_as_the_single_agent_evaluation() -> None:
    cfg = Config()
    for policy in (
        lambda: ExpertPolicy(),
        lambda: RandomPolicy(3),
        lambda: builtin_policy("random", "continuous", 4),
    ):
        one, r1 = evaluate(policy(), cfg, episodes=6)
        many, rk = evaluate_learners(policy(), cfg, 1, episodes=6)
        for key in (
            "mean_reward",
            "normalized_score",
            "expert_agreement",
            "alignment",
            "separation_violations",
        ):
            assert many[key] == one[key], key
        np.testing.assert_array_equal(rk.positions, r1.positions)
        assert many["flock_polarization"] == one["polarization"]


def test_k_random_learners_score_zero_and_k_a_star_learners_one() -> None:
    cfg = Config()
    seeds_first = cfg.evaluate.seed
    expert, _ = evaluate_learners(ExpertPolicy(), cfg, 10, episodes=5)
    random, _ = evaluate_learners(RandomPolicy(seeds_first), cfg, 10, episodes=5)
    other, _ = evaluate_learners(RandomPolicy(seeds_first + 1), cfg, 10, episodes=5)
    assert expert["normalized_score"] == 1.0 and expert["expert_agreement"] == 1.0
    assert random["normalized_score"] == 0.0
    assert abs(other["normalized_score"]) < 0.2 and other["normalized_score"] != 0.0
    assert expert["learners"] == 10 and expert["mean_reward"] > random["mean_reward"]


def test_the_policy_acts_for_each_learner_on_its_own_row() -> None:
    e, k = 4, 3
    r = rollout_learners(ExpertPolicy(), e, EnvConfig(), learners=k)
    assert r.actions.shape == (50, e, k) and r.obs.shape == (51, e, k, 11)
    np.testing.assert_array_equal(r.actions, r.expert_actions)
    cont = rollout_learners(builtin_policy("expert", "continuous"), e, EnvConfig(), learners=k)
    assert cont.actions.shape == (50, e, k, 2)
    assert np.isfinite(cont.expert_velocity).all()
    np.testing.assert_array_equal(cont.actions, cont.expert_velocity.astype(np.float32))


def test_a_recurrent_policy_keeps_one_state_per_learner() -> None:
    torch = pytest.importorskip("torch")
    from flock.learn.recurrent import RecurrentQNetwork, RecurrentQPolicy

    torch.manual_seed(0)
    net = RecurrentQNetwork()
    e, k = 3, 4
    r = rollout_learners(RecurrentQPolicy(net), e, EnvConfig(), learners=k)
    again = RecurrentQPolicy(net)  # the whole flock replayed from its observations gives the same actions
    again.reset(np.ones(e * k, bool))
    alone = RecurrentQPolicy(net)  # and one learner's row alone through time has the same memory
    alone.reset(np.ones(1, bool))
    for t in range(r.num_steps):
        q = again.q_values(r.obs[t].reshape(e * k, -1))
        np.testing.assert_array_equal(q.argmax(1), r.actions[t].reshape(-1))
        np.testing.assert_allclose(
            alone.q_values(r.obs[t, 1, 2][None])[0], q[1 * k + 2], rtol=1e-5, atol=1e-6
        )


def test_per_learner_puts_each_learner_first() -> None:
    e, k = 2, 3
    r = rollout_learners(RandomPolicy(0), e, EnvConfig(), learners=k)
    one = r.per_learner()
    assert one.obs.shape == (51, e * k, 11)
    for w, i in itertools.product(range(e), range(k)):
        got = sim.observe(one.positions[:, w * k + i], one.velocities[:, w * k + i], EnvConfig())
        np.testing.assert_allclose(got.astype(np.float32), r.obs[:, w, i], rtol=1e-6, atol=1e-5)
    single = flocking_metrics(one, EnvConfig())
    d = np.linalg.norm(r.positions[1:, :, :, None] - r.positions[1:, :, None, :], axis=-1)
    d[..., np.arange(10), np.arange(10)] = np.inf
    want = (d[:, :, :k].min(-1) < 1.0).mean()  # R_i / 3 = 1 for each learner, from the world itself
    assert single["separation_violations"] == pytest.approx(want)


def _brute_clusters(within: np.ndarray) -> int:
    n = len(within)
    seen, best = set(), 0
    for s in range(n):
        if s in seen:
            continue
        stack, comp = [s], {s}
        while stack:
            i = stack.pop()
            for j in np.flatnonzero(within[i]):
                if j not in comp:
                    comp.add(int(j))
                    stack.append(int(j))
        seen |= comp
        best = max(best, len(comp))
    return best


def test_largest_clusters_equal_a_graph_search() -> None:
    rng = np.random.default_rng(0)
    pos = rng.random((200, 10, 2)) * 30
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    within = (d <= 8.0) & ~np.eye(10, dtype=bool)
    got = largest_clusters(within)
    assert got.tolist() == [_brute_clusters(w) for w in within]
    assert len(set(got.tolist())) > 3


def test_flock_metrics_of_a_known_world() -> None:
    # two members 0.5 apart, a third 5.5 from the nearer, a fourth far off; R_i = 3, R_o = 10
    pos = np.array([[[[10.0, 10.0], [10.5, 10.0], [16.0, 10.0], [40.0, 40.0]]]])
    vel = np.array([[[[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]]])
    m = flock_metrics(pos, vel, np.array([[[3.0, 10.0]]]))
    assert m["largest_cluster_fraction"] == 0.75
    assert m["flock_isolated_fraction"] == 0.25
    assert m["flock_separation_violations"] == 0.5  # members 0 and 1: closer than R_i / 3 = 1
    assert m["flock_polarization"] == pytest.approx(np.linalg.norm([0.5, 0.0]))
    nearest = [0.5, 0.5, 5.5, np.hypot(24.0, 30.0)]
    assert m["nearest_neighbour_distance"] == pytest.approx(np.mean(nearest))


def test_the_boids_flock_is_every_member_following_the_rule(cfg: EnvConfig) -> None:
    result, r = evaluate_boids(Config(env=cfg), episodes=3)
    pos, vel = r.positions[0], r.velocities[0]
    for t in range(r.num_steps):
        rule = sim.reynolds_velocity(pos, vel, cfg)
        pos, vel = sim.step_worlds(pos, vel, rule, cfg)
        np.testing.assert_allclose(r.positions[t + 1], pos, rtol=0, atol=1e-12)
    assert set(result) >= {"flock_polarization", "largest_cluster_fraction", "nearest_neighbour_distance"}
    assert "normalized_score" not in result


def test_the_reynolds_policy_alone_is_not_every_learner_a_boid_in_sequential_order() -> None:
    cfg = EnvConfig(update="sequential")
    boids = rollout_learners(ReynoldsPolicy(), 2, cfg, learners=1, label_continuous=False)
    many = rollout_learners(ReynoldsPolicy(), 2, cfg, learners=3, label_continuous=False)
    assert not np.allclose(boids.positions[-1], many.positions[-1])  # later boids see updated velocities


def test_a_policy_of_another_observation_width_is_refused() -> None:
    from flock.errors import FlockError

    class Wide(ExpertPolicy):
        obs_dim = 13

    with pytest.raises(FlockError, match="takes 13 observation values, the env gives 11"):
        rollout_learners(Wide(), 2, EnvConfig(), learners=3)
    assert rollout(ExpertPolicy(), 2).obs.shape[-1] == 11


def test_a_learners_recording_draws_every_learner(tmp_path, monkeypatch) -> None:
    from flock.viz.recorder import learner_colors, record_learners_rollout

    from support.recording import Recording

    monkeypatch.setenv("RERUN", "on")
    cfg = EnvConfig(episode_steps=5)
    e, k = 2, 4
    r = rollout_learners(RandomPolicy(0), e, cfg, learners=k)
    path = record_learners_rollout(r, tmp_path / "l.rrd", cfg)
    assert not (tmp_path / "l.rrd.tmp").exists()
    rec = Recording(path)
    assert {"/world/agent", "/world/boids", "/world/learners", "/world/learners/radii"} <= rec.entities
    # every frame has the k learners, at their positions, each in its own colour
    assert (rec.lengths("/world/learners", "Points2D:positions") == k).all()
    want = np.swapaxes(r.positions[:, :, :k], 0, 1).reshape(-1, 2).astype(np.float32)
    np.testing.assert_array_equal(rec.values("/world/learners", "Points2D:positions"), want)
    colors = rec.static["/world/learners"]["Points2D:colors"].to_pylist()[0]
    assert len(set(colors)) == k
    for i in range(k):  # each learner's reward, a series of its own, on frames 1..T of each episode
        got = rec.values(f"/metrics/learners/learner_{i}", "Scalars:scalars")
        np.testing.assert_allclose(got, r.rewards[:, :, i].T.reshape(-1))
    assert len({tuple(c) for c in learner_colors(10)}) == 10
    # the layout: a plot of every learner's reward, and the learners' radii hidden until asked for
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    names, hidden = set(), []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            names.add(batch.column("ViewBlueprint:display_name").to_pylist()[0][0])
        if "EntityBehavior:visible" in batch.schema.names and "/world/learners/radii" in chunk.entity_path:
            hidden += batch.column("EntityBehavior:visible").to_pylist()
    assert "reward of each learner" in names and hidden == [[False]]


def test_a_flock_evaluation_labels_a_star_c_only_for_a_policy_that_reads_it() -> None:
    from flock.evaluate import evaluate_learners
    from flock.rollout import ContinuousExpertPolicy, RandomContinuousPolicy

    cfg = Config()
    _, learned = evaluate_learners(RandomContinuousPolicy(0), cfg, 3, episodes=2)
    _, expert = evaluate_learners(ContinuousExpertPolicy(), cfg, 3, episodes=2)
    assert np.isnan(learned.expert_velocity).all()
    assert np.isfinite(expert.expert_velocity).all()
