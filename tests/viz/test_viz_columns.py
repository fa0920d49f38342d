"""The recorder's column helpers: rows on the timelines, trails and world selections, against plain loops."""

from __future__ import annotations

import numpy as np
import pytest

from flock.viz.columns import Frames, extra_times, selection, trail_strips


def _sequence(columns, name):
    (col,) = [c for c in columns if c.timeline_name() == name]
    return col.as_arrow_array().to_numpy()


@pytest.fixture
def grid() -> Frames:
    return Frames.of(100, np.array([7, 8, 9], np.int64), 4, {"train_step": 5})


def test_frames_number_every_row(grid):
    rows = grid.every()
    assert [c.timeline_name() for c in rows] == ["episode", "episode_step", "step", "train_step"]
    expected = [(e, t, 100 + 4 * k + t) for k, e in enumerate((7, 8, 9)) for t in range(4)]
    got = list(zip(*(_sequence(rows, n).tolist() for n in ("episode", "episode_step", "step"))))
    assert got == expected
    assert (_sequence(rows, "train_step") == 5).all()


def test_frames_after_first_last_and_bounds(grid):
    after = grid.after_first()
    assert _sequence(after, "episode_step").tolist() == [1, 2, 3] * 3
    assert _sequence(grid.last(), "step").tolist() == [103, 107, 111]
    bounds = grid.bounds()
    assert _sequence(bounds, "step").tolist() == [100, 103, 104, 107, 108, 111]
    assert _sequence(bounds, "episode").tolist() == [7, 7, 8, 8, 9, 9]
    assert _sequence(bounds, "episode_step").tolist() == [0, 3] * 3


@pytest.mark.parametrize("trail", [None, 2, 3, 10])
def test_trail_strips_are_the_last_positions(trail):
    rng = np.random.default_rng(0)
    agent = rng.random((2, 6, 2)).astype(np.float32)
    strips = trail_strips(agent, trail).as_arrow_array()
    got = [np.asarray(s, np.float32).reshape(-1, 2) for s in strips.to_pylist()]
    expected = []
    for e in range(2):
        for t in range(6):
            if trail is None:
                expected.append(agent[e, : t + 1])
            else:  # padded at the start with the first position
                index = np.clip(np.arange(t - trail + 1, t + 1), 0, None)
                expected.append(agent[e, index])
    assert len(got) == len(expected)
    for g, x in zip(got, expected):
        np.testing.assert_array_equal(g, x)


def test_selection_and_extra_times():
    assert selection(None, 3) == slice(None)
    assert selection([0, 1, 2], 3) == slice(None)
    assert selection([2, 0], 3).tolist() == [2, 0]
    assert extra_times({"train_step": np.int64(4)}) == {"train_step": 4}
    for bad in ({"step": 1}, {"a b": 1}, {"aaa": 1}, {"train_step": 1.5}, {"train_step": True}):
        with pytest.raises(ValueError, match="times: "):
            extra_times(bad)
