"""The field table of flock.records and the records, schema and columns that follow it."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from flock import records
from flock.data import dataset as fd
from flock.rollout import ExpertPolicy, StatelessPolicy, rollout
from flock.world import sim

from support.rollouts import transitions_from_rollout


class RandomVelocity(StatelessPolicy):
    """Uniform velocities in [-1.2, 1.2]^2 (some outside the box, which the env clips)."""

    name = "random-velocity"
    action_kind = "continuous"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.rng.uniform(-1.2, 1.2, (len(obs), 2))


@pytest.fixture(scope="module")
def discrete() -> records.Rollout:
    return rollout(ExpertPolicy(), [3, 4, 5])


@pytest.fixture(scope="module")
def continuous() -> records.Rollout:
    return rollout(RandomVelocity(), [3, 4])


def names(cls: type) -> list[str]:
    return [f.name for f in fields(cls)]


# -- the records follow the table -------------------------------------------------------


def test_rollout_holds_every_field_but_the_stored_ones() -> None:
    assert names(records.Rollout) == ["seeds", *(f.name for f in records.FIELDS if not f.stored)]


def test_episode_holds_every_field() -> None:
    table = [f.name for f in records.FIELDS]
    assert names(records.Episode) == ["episode", "seed", *table, "episode_return", "path", "learner"]


def test_transitions_hold_every_field_but_the_world() -> None:
    expected = {f.name for f in records.FIELDS if not f.world} | {"next_obs", "episode", "learner"}
    assert set(names(records.Transitions)) == expected
    assert names(fd.Transitions) == names(records.Transitions)  # the loader's adds only to_torch


def test_the_schema_stores_every_field() -> None:
    stored = {f.record for f in (*fd._EPISODE_FIELDS, *fd._WORLD_FIELDS) if f.record}
    assert stored == {f.name for f in records.FIELDS}
    world = {f.record for f in fd._WORLD_FIELDS if f.record}
    assert world == {f.name for f in records.FIELDS if f.world}
    kinds = {f.action_kind: f.name for f in fd._EPISODE_FIELDS if f.record == "actions"}
    assert kinds == {"discrete": "action", "continuous": "action_velocity"}
    numbers = [f.number for f in fd._EPISODE_FIELDS]
    assert sorted(numbers) == list(range(1, len(numbers) + 1))
    # our encoder writes in this order: the fields that differ from message to message first
    assert [f.name for f in fd._EPISODE_FIELDS[:3]] == ["episode", "seed", "learner"]
    assert numbers[3:] == sorted(numbers[3:])


def test_every_field_has_columns_and_docs() -> None:
    for kind in records.ACTION_KINDS:
        for f in records.fields_for(kind):
            assert f.doc and f.columns and np.dtype(f.dtype)
            assert len(f.columns) == max(1, int(np.prod([d for d in f.shape if d != "N"])))
    cols = fd.dataframe_columns("continuous", members=2)
    assert "action" not in cols and {"action_vx", "action_vy", "x_1", "vy_1", "next_obs_n"} <= set(cols)
    assert len(cols) == len(set(cols))


# -- real rollouts have the table's shapes and dtypes -------------------------------------


@pytest.mark.parametrize("name", ["discrete", "continuous"])
def test_rollouts_match_the_table(name: str, request: pytest.FixtureRequest) -> None:
    r = request.getfixturevalue(name)
    assert r.action_kind == name
    records.check_rollout(r)
    t, e = r.num_steps, r.num_worlds
    for f in records.fields_for(name):
        if not f.stored:
            a = getattr(r, f.name)
            assert a.shape == (f.rows(t), e, *f.step_shape(10)) and a.dtype == f.dtype, f.name


def test_continuous_actions_are_clipped_velocities(continuous: records.Rollout) -> None:
    a = continuous.actions
    assert a.dtype == np.float32 and a.shape == (50, 2, 2)
    assert np.abs(a).max() == 1.0 and len(np.unique(a)) > 50


def test_check_rollout_names_the_bad_field(discrete: records.Rollout) -> None:
    import dataclasses

    bad = dataclasses.replace(discrete, actions=discrete.actions.astype(np.int32))
    with pytest.raises(ValueError, match=r"actions: expected \(50, 3\) int64"):
        records.check_rollout(bad)
    bad = dataclasses.replace(discrete, actions=discrete.actions[..., None].repeat(2, -1).astype(np.float64))
    with pytest.raises(ValueError, match=r"actions: expected \(50, 3, 2\) float32 \(continuous actions\)"):
        records.check_rollout(bad)
    with pytest.raises(ValueError, match="neither"):
        records.action_kind_of(np.zeros((50, 3, 3)), 2)


def test_continuous_epsilon_draws_uniform_velocities() -> None:
    from flock.rollout import ContinuousExpertPolicy

    plain = rollout(ContinuousExpertPolicy(), 20)
    noisy = rollout(ContinuousExpertPolicy(), 20, epsilon=0.3, seed=4)
    again = rollout(ContinuousExpertPolicy(), 20, epsilon=0.3, seed=4)
    np.testing.assert_array_equal(noisy.actions, again.actions)
    # the expert's actions are a*_c, the labels of the states they come from
    np.testing.assert_array_equal(plain.actions, plain.expert_velocity.astype(np.float32))
    explored = (noisy.actions != noisy.expert_velocity.astype(np.float32)).any(-1)
    assert 0.2 < explored.mean() < 0.4
    grid = np.abs(noisy.actions[explored] * 16 - np.rint(noisy.actions[explored] * 16)).max(-1) > 1e-4
    assert grid.mean() > 0.9 and np.abs(noisy.actions).max() <= 1  # uniform, off the a*_c grid


# -- conversions ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["discrete", "continuous"])
def test_rollout_episodes_rollout_is_exact(name: str, request: pytest.FixtureRequest) -> None:
    r = request.getfixturevalue(name)
    eps = records.rollout_to_episodes(r, first_episode=7)
    assert [e.episode for e in eps] == [7, 8, 9][: r.num_worlds]
    assert all(e.action_kind == name for e in eps)
    assert eps[1].episode_return == r.returns[1]
    np.testing.assert_array_equal(eps[1].truncated, np.arange(50) == 49)
    back = records.episodes_to_rollout(eps)
    for f in fields(r):
        a, b = getattr(back, f.name), getattr(r, f.name)
        assert a.dtype == b.dtype, f.name
        np.testing.assert_array_equal(a, b, err_msg=f.name)


def test_transitions_of_a_rollout(discrete: records.Rollout) -> None:
    ours = records.rollout_to_transitions(discrete)
    theirs = transitions_from_rollout(discrete)  # the tests' own helper agrees with the records'
    for f in fields(ours):
        np.testing.assert_array_equal(getattr(ours, f.name), getattr(theirs, f.name), err_msg=f.name)
    assert ours.action_kind == "discrete" and len(ours) == 150 and ours.num_episodes == 3
    both = records.Transitions.concatenate([ours, ours.select(ours.episode == 1)])
    assert len(both) == 200 and type(both) is records.Transitions
    assert type(fd.Transitions.concatenate([ours])) is fd.Transitions


def test_episodes_that_do_not_stack(discrete: records.Rollout, continuous: records.Rollout) -> None:
    mixed = records.rollout_to_episodes(discrete)[:1] + records.rollout_to_episodes(continuous)[:1]
    with pytest.raises(ValueError, match="cannot stack"):
        records.episodes_to_rollout(mixed)


def test_nearest_discrete_and_velocities() -> None:
    np.testing.assert_array_equal(records.nearest_discrete(sim.ACTIONS), np.arange(9))
    np.testing.assert_array_equal(records.nearest_discrete([[0.6, -0.4], [-0.5, 1.0]]), [7, 5])
    np.testing.assert_array_equal(records.action_velocities(np.array([[0, 8]]), 2), sim.ACTIONS[[[0, 8]]])
    v = np.float32([[[0.25, -1.0]]])
    assert records.action_velocities(v, 2).dtype == np.float64


def test_metrics_of_continuous_rollouts(continuous: records.Rollout) -> None:
    import dataclasses

    from flock import metrics
    from flock.config import EnvConfig

    m = metrics.flocking_metrics(continuous, EnvConfig())
    assert set(m) == set(metrics.METRIC_KEYS) and all(
        np.isfinite(v) for k, v in m.items() if k != "alignment"
    )
    as_expert = dataclasses.replace(
        continuous, actions=sim.ACTIONS[continuous.expert_actions].astype(np.float32)
    )
    assert metrics.expert_agreement(as_expert) == 1.0
    nearest = records.nearest_discrete(continuous.actions)
    assert metrics.expert_agreement(continuous) == (nearest == continuous.expert_actions).mean()
