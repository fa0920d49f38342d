"""The agent's action and observation layout (docs/spec.md, sections 2 and 7), and actions as velocities.

Two kinds of action set the agent's velocity for a step:

- ``"discrete"``: an index ``k = 3*(vx+1) + (vy+1)`` into :data:`ACTIONS`, the
  velocity ``(vx, vy)`` in ``{-1, 0, 1}^2`` (not normalised);
- ``"continuous"``: the velocity itself, clipped to ``[-1, 1]`` per coordinate.

The nine table velocities are points of the continuous box and are exact in
float32 and float64, so a continuous action equal to a table velocity gives
exactly the discrete action's result. :func:`agent_velocities` turns a batch of
either kind into the ``(E, 2)`` float64 velocities the world steps with.
:data:`GRID_VELOCITIES` is the 33 x 33 grid of continuous velocities that the
continuous expert a*_c searches (docs/spec.md, section 7); it holds the nine table velocities.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

ActionKind = Literal["discrete", "continuous"]
ACTION_KINDS: tuple[str, ...] = ("discrete", "continuous")

#: Action k = 3*(vx+1) + (vy+1) moves the agent by (vx, vy).
ACTIONS = np.array([(vx, vy) for vx in (-1, 0, 1) for vy in (-1, 0, 1)], dtype=np.float64)
ACTIONS.flags.writeable = False
N_ACTIONS = len(ACTIONS)
#: Bounds of a continuous action, per coordinate.
ACTION_LOW, ACTION_HIGH = -1.0, 1.0

#: Spacing h of the continuous expert's velocity grid {-1, -1+h, ..., 1}^2 (docs/spec.md, section 7).
GRID_STEP = 1.0 / 16.0
#: Grid points per coordinate: 2/h + 1.
GRID_SIDE = 33
#: Row ``33*ix + iy`` is the velocity ``(-1 + ix*h, -1 + iy*h)``; exact in float64. Action k of
#: :data:`ACTIONS` is row ``33*16*(k // 3) + 16*(k % 3)``.
GRID_VELOCITIES = np.array(
    [(-1.0 + ix * GRID_STEP, -1.0 + iy * GRID_STEP) for ix in range(GRID_SIDE) for iy in range(GRID_SIDE)],
    dtype=np.float64,
)
GRID_VELOCITIES.flags.writeable = False

OBS_DIM = 11
#: Observation layout: name -> slice into the 11 values.
OBS_FIELDS = {
    "p": slice(0, 2),
    "v": slice(2, 4),
    "a": slice(4, 6),
    "c": slice(6, 8),
    "s": slice(8, 10),
    "n": slice(10, 11),
}
#: The name of each of the 11 observation values, in order.
OBS_NAMES = ("p_x", "p_y", "v_x", "v_y", "a_x", "a_y", "c_x", "c_y", "s_x", "s_y", "n")
#: Indices of (a_x, a_y, s_x, s_y, c_x, c_y) in the observation, for eps_f.
FLOCKING_TERMS = np.array([4, 5, 8, 9, 6, 7])
#: Values ``env.observe_radii`` appends to the observation (docs/spec.md, section 8): the world's (inner, outer) radii.
RADII_NAMES = ("inner_radius", "outer_radius")
#: Width of an observation with the radii appended: 13.
OBS_DIM_WITH_RADII = OBS_DIM + len(RADII_NAMES)


def append_radii(obs: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """``obs`` (..., 11) with each row's (inner, outer) radii appended as the last two columns (..., 13).

    ``radii`` has shape ``(*lead, 2)`` where ``lead`` are the first axes of ``obs``;
    any further axes of ``obs`` (say the nine actions' next observations (M, 9, 11)
    of the M rows of ``radii`` (M, 2)) share their row's radii. The result has the
    dtype of ``obs``. This is the observation of ``env.observe_radii: true`` (docs/spec.md, section 8),
    for the env and for training data alike. Raises ValueError on mismatched shapes.
    """
    obs = np.asarray(obs)
    r = np.asarray(radii)
    extra = obs.ndim - r.ndim
    lead_ok = extra >= 0 and r.shape[:-1] == obs.shape[: r.ndim - 1]
    if obs.shape[-1:] != (OBS_DIM,) or r.shape[-1:] != (2,) or not lead_ok:
        raise ValueError(
            f"append_radii: expected obs (..., {OBS_DIM}) and radii (lead, 2) over its first axes, got "
            f"{obs.shape} and {r.shape}"
        )
    r = np.broadcast_to(r.reshape(*r.shape[:-1], *(1,) * extra, 2), (*obs.shape[:-1], 2))
    return np.concatenate([obs, r.astype(obs.dtype, copy=False)], axis=-1)


def check_action_kind(kind: str) -> None:
    """Raise a ValueError unless ``kind`` is ``"discrete"`` or ``"continuous"``."""
    if kind not in ACTION_KINDS:
        raise ValueError(f"action kind: must be one of {', '.join(ACTION_KINDS)}, got {kind!r}")


def agent_velocities(
    actions: np.ndarray, kind: ActionKind = "discrete", num_worlds: int | None = None
) -> np.ndarray:
    """The agent's velocity ``(E, 2)`` float64 for a batch of actions.

    ``"discrete"``: integer indices ``(E,)`` in ``[0, 9)``, looked up in :data:`ACTIONS`.
    ``"continuous"``: velocities ``(E, 2)``, clipped to ``[-1, 1]`` per coordinate; a
    non-finite value is an error, not a silent clip (docs/spec.md, section 7). With ``num_worlds``
    the batch must hold exactly that many actions. Raises ValueError on a bad batch.
    """
    arr = np.asarray(actions)
    if kind == "discrete":
        if arr.ndim != 1 or arr.dtype.kind not in "iu" or (num_worlds is not None and len(arr) != num_worlds):
            want = "a 1-d batch of" if num_worlds is None else f"{num_worlds}"
            raise ValueError(f"actions: expected {want} integers, got shape {arr.shape} {arr.dtype}")
        try:
            if len(arr) and arr.min() < 0:
                raise IndexError
            return ACTIONS[arr]  # raises IndexError for an index >= N_ACTIONS
        except IndexError:
            bad = arr[(arr < 0) | (arr >= N_ACTIONS)]
            raise ValueError(f"actions: must lie in [0, {N_ACTIONS}), got {bad[:5].tolist()}") from None
    check_action_kind(kind)
    if (
        arr.ndim != 2
        or arr.shape[1] != 2
        or arr.dtype.kind not in "fiu"
        or (num_worlds is not None and len(arr) != num_worlds)
    ):
        want = "(E, 2)" if num_worlds is None else f"({num_worlds}, 2)"
        raise ValueError(f"actions: expected velocities of shape {want}, got shape {arr.shape} {arr.dtype}")
    vel = arr.astype(np.float64)
    if not np.isfinite(vel).all():
        bad = np.flatnonzero(~np.isfinite(vel).all(-1))
        raise ValueError(
            f"actions: continuous velocities must be finite, got {vel[bad[0]].tolist()} in world {bad[0]}"
            f" ({len(bad)} world(s) non-finite)"
        )
    return np.clip(vel, ACTION_LOW, ACTION_HIGH, out=vel)
