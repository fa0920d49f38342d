"""The modules of flock.data: the flock.data.dataset namespace over them, and the writer's refusals."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

from flock.data import dataset as fd
from flock.data import writer

from support.rollouts import continuous_meta, continuous_rollout

MODULES = ("schema", "codec", "writer", "reader", "loader", "check", "summary", "export")


def meta(**kw: object) -> dict[str, object]:
    return {**continuous_meta(episodes_total=3, shard_episodes=3, num_shards=1), "shard_index": 0, **kw}


def test_every_name_of_the_namespace_is_its_modules_object() -> None:
    homes = [importlib.import_module(f"flock.data.{m}") for m in MODULES]
    for name in fd.__all__:
        if name == "OBS_NAMES":  # from flock.world.spaces
            continue
        owners = [h for h in homes if getattr(h, name, None) is getattr(fd, name)]
        assert owners, f"{name} is in none of flock.data's modules"
        defined = getattr(fd, name)
        if callable(defined) and hasattr(defined, "__module__"):
            assert defined.__module__.startswith("flock.data."), name
            assert defined.__module__ != "flock.data.dataset", f"{name} is defined in the namespace itself"


def test_the_same_rollouts_give_the_same_bytes_and_read_back(tmp_path: Path) -> None:
    parts = [(0, continuous_rollout(2, seed=3, steps=5)), (2, continuous_rollout(1, seed=4, steps=5))]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = fd.write_shard(tmp_path / "a" / fd.shard_name(0), parts, meta())
    b = fd.write_shard(tmp_path / "b" / fd.shard_name(0), parts, meta())
    assert a.read_bytes() == b.read_bytes()
    info = fd.read_shard_info(a)
    assert (info.first_episode, info.num_episodes, info.metadata["num_steps"]) == (0, 3, "15")
    episodes = list(fd.iter_shard(a))
    assert [e.episode for e in episodes] == [0, 1, 2]
    np.testing.assert_array_equal(episodes[2].actions, parts[1][1].actions[:, 0])


def _unlabelled(r):
    r.expert_velocity[2, 0] = np.nan
    return r


def _zero_radius(r):
    r.radii[0, 1, 0] = 0.0
    return r


@pytest.mark.parametrize(
    ("rollouts", "metadata", "match"),
    [
        (lambda: [], {}, "no episodes"),
        (
            lambda: [(0, continuous_rollout(2, steps=5)), (3, continuous_rollout(1, steps=5))],
            {},
            "not contiguous",
        ),
        (lambda: [(0, _unlabelled(continuous_rollout(2, steps=5)))], {}, "not labelled"),
        (lambda: [(0, _zero_radius(continuous_rollout(2, steps=5)))], {}, "finite and positive"),
        (
            lambda: [(0, continuous_rollout(2, steps=5))],
            {"schema_version": 2},
            "writes schema version 4, not 2",
        ),
    ],
    ids=["empty", "gap", "unlabelled", "radius", "old-version"],
)
def test_write_shard_refuses_what_it_cannot_store_and_leaves_no_file(
    tmp_path: Path, rollouts, metadata: dict[str, object], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        fd.write_shard(tmp_path / fd.shard_name(0), rollouts(), meta(**metadata))
    assert list(tmp_path.iterdir()) == []


def test_an_error_while_writing_removes_the_temporary_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def fail(*args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(writer, "_add_messages", fail)
    with pytest.raises(KeyboardInterrupt):
        fd.write_shard(tmp_path / fd.shard_name(0), [(0, continuous_rollout(2, steps=5))], meta())
    assert list(tmp_path.iterdir()) == []
