"""The same rollouts fed to a recorder each way it can be fed; a child process imports this too, so no rerun here."""

from __future__ import annotations

from flock.config import EnvConfig
from flock.rollout import ExpertPolicy, rollout


class Wobble:
    """A continuous policy: a velocity that turns with the agent's position."""

    name, action_kind = "wobble", "continuous"

    def reset(self, mask) -> None:
        pass

    def act(self, obs, info):
        import numpy as np

        return np.stack([np.sin(obs[:, 0]), np.cos(obs[:, 1])], 1)


def add_rollouts(rec) -> None:
    """The same rollouts, each way the recorder is fed: whole, some worlds, no world state, continuous."""
    import dataclasses

    r = rollout(ExpertPolicy(), 6, EnvConfig(), epsilon=0.3, seed=1)
    rec.add_rollout(r, label="x")
    rec.add_rollout(r, label="some", episode_ids=[10, 12, 15], worlds=[0, 2, 5], stream="some")
    bare = dataclasses.replace(r, positions=None, velocities=None)
    rec.add_rollout(bare, label="bare", worlds=[1, 3], stream="bare")
    c = rollout(Wobble(), 3, EnvConfig())
    rec.add_rollout(c, label="continuous", worlds=[0, 2], stream="continuous")
