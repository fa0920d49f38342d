"""The one field table of the records (:mod:`flock.records`): every per-step field, and the two action kinds.

:data:`FIELDS` is the table of every per-step field: its name, its shape per step
(or per state), its dtype and what it holds, in which units; which fields are
world state (every member's, stored apart by datasets) and which only stored
records carry. :mod:`flock.records` re-exports every name here.

**Actions** are of one of two kinds (:data:`ACTION_KINDS`): ``"discrete"``, an
index int64 with shape ``()`` per step, or ``"continuous"``, the agent's velocity
float32 with shape ``(2,)`` per step (:data:`ACTION_FIELDS`). A record's
``action_kind`` is read off the shape of its ``actions`` (:func:`action_kind_of`), so
it cannot disagree with them. ``expert_actions`` is the discrete a* and ``expert_velocity`` the
continuous a*_c (docs/spec.md, section 7) in both kinds, so discrete and continuous datasets carry the same labels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flock.world.spaces import (
    ACTION_KINDS,
    ACTIONS,
    OBS_DIM,
    OBS_NAMES,
    ActionKind,
    check_action_kind,
)

__all__ = [
    "ACTION_FIELDS",
    "ACTION_KINDS",
    "FIELDS",
    "FIELDS_BY_NAME",
    "ActionKind",
    "Field",
    "action_kind_of",
    "action_velocities",
    "fields_for",
    "nearest_discrete",
]


@dataclass(frozen=True)
class Field:
    """One per-step field of the records."""

    name: str  #: attribute name in Rollout, Episode and Transitions
    shape: tuple[int | str, ...]  #: shape of one step's (or state's) value; ``"N"`` = members
    dtype: str  #: numpy dtype name
    doc: str  #: one line: what it holds, in which units
    world: bool = False  #: world state of every member (datasets store it apart; Transitions lack it)
    states: bool = False  #: one row per state, T+1 of them (row t before step t), not per step (T)
    stored: bool = False  #: added by datasets (Episode, Transitions); a Rollout does not carry it
    #: its columns in a table (``flock data export``), one per component; ``{i}`` = the member
    columns: tuple[str, ...] = ()

    def step_shape(self, members: int) -> tuple[int, ...]:
        """The per-step shape with ``"N"`` replaced by ``members``."""
        return tuple(members if d == "N" else int(d) for d in self.shape)

    def rows(self, num_steps: int) -> int:
        """Rows of one episode of ``num_steps`` steps: T, or T+1 for states."""
        return num_steps + 1 if self.states else num_steps


#: The action taken, by kind: a discrete index or a continuous velocity.
ACTION_FIELDS: dict[str, Field] = {
    "discrete": Field(
        "actions",
        (),
        "int64",
        "action index taken at step t, 0..8: k = 3*(vx+1) + (vy+1) sets the agent's velocity to "
        "(vx, vy) in {-1,0,1}^2 world units/step",
        columns=("action",),
    ),
    "continuous": Field(
        "actions",
        (2,),
        "float32",
        "agent velocity taken at step t (vx, vy), each in [-1, 1], world units/step",
        columns=("action_vx", "action_vy"),
    ),
}

#: Every per-step field, in record order (the actions as of a discrete rollout: see :func:`fields_for`).
FIELDS: tuple[Field, ...] = (
    Field(
        "obs",
        (OBS_DIM,),
        "float32",
        "observation before step t (docs/spec.md, section 2): p, v, a, c, s (world units, world units/step), n (a count); "
        "a rollout with env.observe_radii has the world's inner, outer radii appended (13 values, docs/spec.md, section 8), "
        "datasets store the 11",
        states=True,
        columns=tuple(f"obs_{name}" for name in OBS_NAMES),
    ),
    ACTION_FIELDS["discrete"],
    Field(
        "expert_actions",
        (),
        "int64",
        "Reynolds expert a* of obs[t] (docs/spec.md, section 4), 0..8, whatever action was taken",
        columns=("expert_action",),
    ),
    Field(
        "reynolds_velocity",
        (2,),
        "float64",
        "continuous Reynolds (boid-rule) velocity of the agent at step t, world units/step",
        columns=("reynolds_vx", "reynolds_vy"),
    ),
    Field(
        "expert_velocity",
        (2,),
        "float64",
        "continuous Reynolds expert a*_c of obs[t] (docs/spec.md, section 7): the velocity of the 33 x 33 grid on "
        "[-1, 1]^2 with the best one-step reward, world units/step, whatever action was taken "
        "(datasets label every state; a discrete policy's rollout and schema versions 1-2 hold NaN)",
        columns=("expert_vx", "expert_vy"),
    ),
    Field(
        "radii",
        (2,),
        "float64",
        "the world's (inner, outer) radii R_i, R_o at step t (docs/spec.md, section 8: per episode or the config's), "
        "world units",
        columns=("inner_radius", "outer_radius"),
    ),
    Field("rewards", (), "float64", "reward w_f*eps_f + w_g*eps_g of step t", columns=("reward",)),
    Field("eps_f", (), "float64", "flocking error eps_f of step t, squared world units", columns=("eps_f",)),
    Field("eps_g", (), "float64", "grouping error eps_g of step t, world units", columns=("eps_g",)),
    Field(
        "terminated",
        (),
        "bool",
        "the episode ended by termination after step t (never: docs/spec.md, section 2)",
        stored=True,
        columns=("terminated",),
    ),
    Field(
        "truncated",
        (),
        "bool",
        "the episode ended by truncation (time limit) after step t",
        stored=True,
        columns=("truncated",),
    ),
    Field("step", (), "int64", "step index t within the episode, 0..T-1", stored=True, columns=("step",)),
    Field(
        "positions",
        ("N", 2),
        "float64",
        "positions of all members before step t (member 0 the agent), world units in [0, size]",
        world=True,
        states=True,
        columns=("x_{i}", "y_{i}"),
    ),
    Field(
        "velocities",
        ("N", 2),
        "float64",
        "velocities of all members before step t, world units/step",
        world=True,
        states=True,
        columns=("vx_{i}", "vy_{i}"),
    ),
)
FIELDS_BY_NAME: dict[str, Field] = {f.name: f for f in FIELDS}


def fields_for(action_kind: ActionKind) -> tuple[Field, ...]:
    """:data:`FIELDS` with the ``actions`` field of ``action_kind``."""
    check_action_kind(action_kind)
    return tuple(ACTION_FIELDS[action_kind] if f.name == "actions" else f for f in FIELDS)


def action_kind_of(actions: np.ndarray, lead: int) -> ActionKind:
    """``"discrete"`` or ``"continuous"``, from the shape of ``actions`` with ``lead`` leading axes."""
    extra = np.ndim(actions) - lead
    if extra == 0:
        return "discrete"
    if extra == 1 and np.shape(actions)[-1] == 2:
        return "continuous"
    raise ValueError(
        f"actions: shape {np.shape(actions)} is neither {lead} axes (discrete) nor {lead} + (2,)"
    )


def action_velocities(actions: np.ndarray, lead: int) -> np.ndarray:
    """The agent's velocity ``(..., 2)`` float64 of either kind of action (``lead`` leading axes)."""
    if action_kind_of(actions, lead) == "discrete":
        return ACTIONS[np.asarray(actions)]
    return np.asarray(actions, dtype=np.float64)


def nearest_discrete(velocity: np.ndarray) -> np.ndarray:
    """The index (int64) of the discrete action nearest to each velocity ``(..., 2)``.

    Each coordinate rounds to -1, 0 or 1 (halves to even: 0.5 -> 0), so every velocity
    in the unit box lands on one of the nine points; a discrete velocity maps to its index.
    """
    v = np.clip(np.rint(np.asarray(velocity, dtype=np.float64)), -1, 1).astype(np.int64)
    return 3 * (v[..., 0] + 1) + (v[..., 1] + 1)
