"""Replay: a ring buffer of transitions in preallocated numpy arrays."""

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


def transition_fields(action_kind: str = "discrete") -> dict[str, tuple[tuple[int, ...], Any]]:
    """The replay fields for an action kind: an int64 index, or a float32 velocity (2,)."""
    action = ((), np.int64) if action_kind == "discrete" else ((2,), np.float32)
    return {**TRANSITION_FIELDS, "actions": action}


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

    def add(self, *columns: np.ndarray) -> None:
        """Append transitions, one array per field in order: member k's rows are the k-th of S equal blocks.

        When full, the oldest rows are overwritten.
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
