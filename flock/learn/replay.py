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
    """A ring buffer of transitions in preallocated numpy arrays, one per field.

    ``fields`` maps each field to its per-row shape and dtype; :meth:`sample` returns
    them as tensors in that order.
    """

    def __init__(self, capacity: int, fields: dict[str, tuple[tuple[int, ...], Any]] | None = None) -> None:
        self.capacity = capacity
        self.fields = dict(fields or TRANSITION_FIELDS)
        self.arrays = {k: np.zeros((capacity, *shape), dt) for k, (shape, dt) in self.fields.items()}
        self.size = 0
        self.pos = 0

    def add(self, *columns: np.ndarray) -> None:
        """Append a batch of transitions, one array per field in order (overwriting the oldest when full)."""
        if len(columns) != len(self.arrays):
            raise ValueError(f"ReplayBuffer.add: expected {len(self.arrays)} fields, got {len(columns)}")
        k = len(columns[0])
        idx = (self.pos + np.arange(k)) % self.capacity
        for array, column in zip(self.arrays.values(), columns):
            array[idx] = column
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int, count: int = 1) -> tuple[torch.Tensor, ...]:
        """``count`` minibatches of ``batch`` uniform draws, stacked: rows ``[k*batch, (k+1)*batch)``."""
        idx = rng.integers(0, self.size, batch * count)
        return tuple(torch.from_numpy(a[idx]) for a in self.arrays.values())

    def state(self) -> dict[str, Any]:
        n = self.size
        return {**{k: torch.from_numpy(a[:n].copy()) for k, a in self.arrays.items()}, "pos": self.pos}

    def load(self, state: dict[str, Any]) -> None:
        if set(state) - {"pos"} != set(self.arrays):
            raise FlockError("checkpoint: its replay buffer holds other fields than this run's")
        n = len(state["obs"])
        for k, a in self.arrays.items():
            a[:n] = state[k].numpy()
        self.size, self.pos = n, int(state["pos"])
