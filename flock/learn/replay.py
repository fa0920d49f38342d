"""Replay: ring buffers of transitions, or of whole episodes (recurrent learners), in preallocated numpy arrays."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from flock.errors import FlockError
from flock.world.sim import OBS_DIM

#: The fields of a one-action transition (``_dqn_update``'s batch), with per-row shapes.
TRANSITION_FIELDS: dict[str, tuple[tuple[int, ...], Any]] = {
    "obs": ((OBS_DIM,), np.float32),
    "actions": ((), np.int64),
    "rewards": ((), np.float32),
    "next_obs": ((OBS_DIM,), np.float32),
    "terminated": ((), np.bool_),
}


def transition_fields(action_kind: str = "discrete", obs_dim: int = OBS_DIM) -> dict[str, tuple[tuple[int, ...], Any]]:
    """The replay fields for an action kind (an int64 index, or a float32 velocity (2,)) and observation width."""
    action = ((), np.int64) if action_kind == "discrete" else ((2,), np.float32)
    obs = ((obs_dim,), np.float32)
    return {**TRANSITION_FIELDS, "obs": obs, "actions": action, "next_obs": obs}


class ReplayBuffer:
    """Ring buffers of transitions in preallocated numpy arrays, one per field and ensemble member.

    ``fields`` maps each field to its per-row shape and dtype; :meth:`sample` returns
    them as tensors in that order, with a leading member axis (S, rows, ...). Every
    member receives the same number of rows at each :meth:`add` (its own worlds'
    transitions, member-major), so all members share one size and write position.
    """

    def __init__(
        self, capacity: int, fields: dict[str, tuple[tuple[int, ...], Any]] | None = None, members: int = 1
    ) -> None:
        self.capacity = capacity
        self.members = members
        self.fields = dict(fields or TRANSITION_FIELDS)
        self.arrays = {k: np.zeros((members, capacity, *shape), dt) for k, (shape, dt) in self.fields.items()}
        self.size = 0
        self.pos = 0

    def add(self, *columns: np.ndarray, ended: np.ndarray | None = None) -> None:
        """Append transitions, one array per field in order: member k's rows are the k-th of S equal blocks.

        When full, the oldest rows are overwritten. ``ended`` (where episodes ended) is
        :class:`EpisodeReplay`'s; transitions need no episode boundaries.
        """
        if len(columns) != len(self.arrays):
            raise ValueError(f"ReplayBuffer.add: expected {len(self.arrays)} fields, got {len(columns)}")
        k = len(columns[0]) // self.members
        idx = (self.pos + np.arange(k)) % self.capacity
        for array, column in zip(self.arrays.values(), columns):
            array[:, idx] = np.asarray(column).reshape(self.members, k, *array.shape[2:])
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def add_shared(self, *columns: np.ndarray) -> None:
        """Append the same rows to every member (a dataset seeding the replay)."""
        self.add(*(np.concatenate([np.asarray(c)] * self.members) for c in columns))

    def sample(
        self, rngs: np.random.Generator | list[np.random.Generator], batch: int, count: int = 1
    ) -> tuple[torch.Tensor, ...]:
        """``count`` minibatches of ``batch`` uniform draws per member, each from its own generator.

        Stacked: member k's minibatch j is ``[k, j*batch:(j+1)*batch]``.
        """
        gens = [rngs] if isinstance(rngs, np.random.Generator) else list(rngs)
        if len(gens) != self.members:
            raise ValueError(f"ReplayBuffer.sample: {len(gens)} generators for {self.members} members")
        idx = np.stack([g.integers(0, self.size, batch * count) for g in gens])
        rows = np.arange(self.members)[:, None]
        return tuple(torch.from_numpy(a[rows, idx]) for a in self.arrays.values())

    def state(self) -> dict[str, Any]:
        n = self.size
        return {**{k: torch.from_numpy(a[:, :n].copy()) for k, a in self.arrays.items()}, "pos": self.pos}

    def load(self, state: dict[str, Any]) -> None:
        if set(state) - {"pos"} != set(self.arrays):
            raise FlockError("checkpoint: its replay buffer holds other fields than this run's")
        first = state["obs"]
        if first.dim() < 2 or first.shape[0] != self.members:
            raise FlockError("checkpoint: its replay buffer holds another number of seeds than this run's")
        n = first.shape[1]
        for k, a in self.arrays.items():
            a[:, :n] = state[k].numpy()
        self.size, self.pos = n, int(state["pos"])


class EpisodeReplay:
    """A ring buffer of whole episodes, for learners that unroll a recurrent network from step 0 (docs/spec.md, section 9).

    Vector steps arrive as :meth:`add` calls of one transition per world, the same columns as
    :class:`ReplayBuffer`'s, plus the mask of the worlds whose episode ended there. Each world's
    steps gather in a staging row until its episode ends; the episode is then stored whole:
    ``obs`` (T + 1, D), the final observation last, and ``actions``, ``rewards``, ``terminated``
    (T,). Flock's episodes all last ``steps`` (they end by truncation), and every member's
    worlds start together, so all members end the same number of episodes at once and share one
    size and write position. :meth:`sample` draws whole episodes per member: (S, rows, T + 1, D)
    and (S, rows, T).
    """

    def __init__(
        self, capacity: int, fields: dict[str, tuple[tuple[int, ...], Any]], steps: int, worlds: int,
        members: int = 1,
    ) -> None:  # fmt: skip
        if worlds % members:
            raise ValueError(f"EpisodeReplay: {worlds} worlds do not split into {members} members")
        self.capacity, self.steps, self.members, self.worlds = capacity, steps, members, worlds
        self.fields = dict(fields)
        obs_shape, obs_dt = self.fields["obs"]
        step_fields = {k: v for k, v in self.fields.items() if k not in ("obs", "next_obs")}
        self.arrays = {"obs": np.zeros((members, capacity, steps + 1, *obs_shape), obs_dt)}
        self.arrays.update(
            {k: np.zeros((members, capacity, steps, *shape), dt) for k, (shape, dt) in step_fields.items()}
        )
        self.staging = {k: np.zeros((worlds, steps + 1, *a.shape[3:]), a.dtype) for k, a in self.arrays.items()}
        self.t = np.zeros(worlds, np.int64)
        self.size = 0
        self.pos = 0

    def add(
        self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
        terminated: np.ndarray, ended: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        """One step of every world; worlds where ``ended`` is true store their episode."""
        w = np.arange(self.worlds)
        t = self.t
        if (t >= self.steps).any():
            raise FlockError(f"EpisodeReplay: an episode ran past {self.steps} steps without ending")
        st = self.staging
        st["obs"][w, t] = obs
        st["obs"][w, t + 1] = next_obs
        for name, column in (("actions", actions), ("rewards", rewards), ("terminated", terminated)):
            st[name][w, t] = column
        self.t = t + 1
        if ended is not None and np.any(ended):
            self._commit(np.asarray(ended, bool))

    def _commit(self, ended: np.ndarray) -> None:
        if (self.t[ended] != self.steps).any():
            raise FlockError(
                f"EpisodeReplay: an episode ended after {int(self.t[ended].min())} of {self.steps} steps; "
                "whole-episode replay needs episodes of one length"
            )
        per = ended.reshape(self.members, -1)
        k = int(per[0].sum())
        if (per.sum(1) != k).any():
            raise FlockError("EpisodeReplay: members ended different numbers of episodes at one step")
        idx = (self.pos + np.arange(k)) % self.capacity
        for name, array in self.arrays.items():
            rows = self.staging[name].reshape(self.members, -1, *self.staging[name].shape[1:])[per]
            array[:, idx] = rows.reshape(self.members, k, *rows.shape[1:])[:, :, : array.shape[2]]
        self.t[ended] = 0
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def add_shared(
        self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
        terminated: np.ndarray,
    ) -> None:  # fmt: skip
        """Store a dataset's episodes in every member: its transitions in stored order, ``steps`` per episode."""
        n, t = len(obs), self.steps
        if n % t:
            raise FlockError(f"replay: {n} dataset transitions are not whole episodes of {t} steps")
        e = n // t
        o, nx = obs.reshape(e, t, -1), next_obs.reshape(e, t, -1)
        if not np.array_equal(o[:, 1:], nx[:, :-1]):
            raise FlockError(f"replay: the dataset's transitions are not whole episodes of {t} steps in order")
        columns = {
            "obs": np.concatenate([o, nx[:, -1:]], 1),
            "actions": actions.reshape(e, t, *actions.shape[1:]),
            "rewards": rewards.reshape(e, t),
            "terminated": terminated.reshape(e, t),
        }
        keep = slice(max(0, e - self.capacity), e)
        k = keep.stop - keep.start
        idx = (self.pos + np.arange(k)) % self.capacity
        for name, array in self.arrays.items():
            array[:, idx] = columns[name][keep]
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample(
        self, rngs: np.random.Generator | list[np.random.Generator], batch: int, count: int = 1
    ) -> tuple[torch.Tensor, ...]:
        """``count`` minibatches of ``batch`` uniformly drawn episodes per member: (obs, actions, rewards, terminated)."""
        gens = [rngs] if isinstance(rngs, np.random.Generator) else list(rngs)
        if len(gens) != self.members:
            raise ValueError(f"EpisodeReplay.sample: {len(gens)} generators for {self.members} members")
        idx = np.stack([g.integers(0, self.size, batch * count) for g in gens])
        rows = np.arange(self.members)[:, None]
        return tuple(torch.from_numpy(a[rows, idx]) for a in self.arrays.values())

    def state(self) -> dict[str, Any]:
        n = self.size
        return {
            **{k: torch.from_numpy(a[:, :n].copy()) for k, a in self.arrays.items()},
            **{f"staging_{k}": torch.from_numpy(a.copy()) for k, a in self.staging.items()},
            "t": torch.from_numpy(self.t.copy()),
            "pos": self.pos,
        }

    def load(self, state: dict[str, Any]) -> None:
        if set(self.arrays) - set(state) or "t" not in state:
            raise FlockError("checkpoint: its replay holds other fields than this run's episode replay")
        n = state["obs"].shape[1]
        for k, a in self.arrays.items():
            a[:, :n] = state[k].numpy()
            self.staging[k][:] = state[f"staging_{k}"].numpy()
        self.t = state["t"].numpy().copy()
        self.size, self.pos = n, int(state["pos"])
