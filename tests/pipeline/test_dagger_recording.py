"""DAgger's Rerun recordings: each round's first episodes, the states where the learner is not a* marked."""

from __future__ import annotations

import numpy as np
import pytest

from flock.config import Config, apply_overrides
from flock.data.loader import load_rollout
from flock.learn.algos import load_policy
from flock.pipeline.dagger import first_episode, round_folder, run_dagger
from flock.records import nearest_discrete
from flock.viz.entities import MARK_ENTITY
from flock.viz.recorder import Recorder

from support.recording import Recording

TINY = ["dagger.rounds=3", "dagger.episodes=6", "dagger.eval_episodes=5", "bc.epochs=2", "evaluate.episodes=5",
        "dagger.record_episodes=3"]  # fmt: skip


@pytest.mark.parametrize("algo", ["bc", "cbc"])
def test_each_round_marks_where_the_last_policy_is_not_a_star(tmp_path, algo):
    cfg = apply_overrides(Config(), TINY)
    out = tmp_path / "run"
    run_dagger(cfg, out, algo=algo, progress=False)
    first = Recording(round_folder(out, 0) / "rollouts.rrd")
    assert MARK_ENTITY not in first.entities  # round 0 is a* alone: no learner yet
    assert len(first.rows["/world/agent"]) == 3 * (cfg.env.episode_steps + 1)
    for r in (1, 2):
        rec = Recording(round_folder(out, r) / "rollouts.rrd")
        episodes = range(first_episode(cfg, r), first_episode(cfg, r) + 3)
        rollout = load_rollout(round_folder(out, r) / "dataset", episodes=episodes)
        policy = load_policy(round_folder(out, r - 1) / "bc" / "model.pt")
        t, e = np.asarray(rollout.actions).shape[:2]
        own = np.asarray(policy.act(np.asarray(rollout.obs)[:-1].reshape(t * e, -1), {}))  # feed-forward: all at once
        own = (nearest_discrete(own) if own.ndim == 2 else own).reshape(t, e)
        differs = own != np.asarray(rollout.expert_actions)
        assert 0 < differs.sum() < differs.size
        lengths = rec.lengths(MARK_ENTITY, "Points2D:positions").reshape(e, t + 1)
        np.testing.assert_array_equal(lengths[:, :-1], differs.T)  # episode-major frames, the last never marked
        assert (lengths[:, -1] == 0).all()
        agent = np.asarray(rollout.positions)[:, :, 0].swapaxes(0, 1)  # (E, T+1, 2)
        np.testing.assert_allclose(rec.values(MARK_ENTITY, "Points2D:positions"), agent[:, :-1][differs.T], atol=1e-5)
        assert rec.static_value(MARK_ENTITY, "Points2D:labels") == ["learner's action is not a*"]


def test_no_recording_when_none_is_asked(tmp_path):
    cfg = apply_overrides(Config(), [*TINY, "dagger.rounds=2", "dagger.record_episodes=0"])
    run_dagger(cfg, tmp_path / "run", progress=False)
    assert not list((tmp_path / "run").rglob("*.rrd"))


def test_marks_must_match_the_rollout(tmp_path):
    cfg = apply_overrides(Config(), ["generate.episodes=2"])
    from flock.pipeline.generate import generate

    generate(cfg, tmp_path / "d", progress=False)
    rollout = load_rollout(tmp_path / "d")
    with Recorder(tmp_path / "r.rrd", cfg) as rec, pytest.raises(ValueError, match="marks: expected"):
        rec.add_rollout(rollout, marks=np.zeros((3, 2), dtype=bool))
