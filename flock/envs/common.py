"""What the environments of :mod:`flock.envs` share: their spaces, their construction and reset checks.

:func:`observation_space` and :func:`action_space` are the spaces of one world
(docs/spec.md, sections 2 and 7); the rest builds an env's config, refuses
what an env cannot take in one clear line, and turns the worlds' float64
observations into the float32 the agent gets. ``AutoresetMode`` is gymnasium's
(or, on gymnasium 1.0, a shim with the same names and values).
"""

from __future__ import annotations

from dataclasses import replace
from enum import Enum
from typing import Any

import numpy as np
from gymnasium import spaces

from flock.config import ConfigError, EnvConfig, RewardConfig
from flock.world import sim
from flock.world.reward import describe, is_world_reward
from flock.world.spaces import ACTION_HIGH, ACTION_LOW, OBS_DIM, OBS_DIM_WITH_RADII, ActionKind, append_radii

# gymnasium 1.0 (which d3rlpy 2.8 pins) has no AutoresetMode: its vector envs always reset on the next step.
try:
    from gymnasium.vector import AutoresetMode
except ImportError:

    class AutoresetMode(Enum):  # type: ignore[no-redef]
        """gymnasium >= 1.1's ``gymnasium.vector.AutoresetMode``, same names and values."""

        NEXT_STEP = "NextStep"
        SAME_STEP = "SameStep"
        DISABLED = "Disabled"


def observation_dim(cfg: EnvConfig) -> int:
    """Values per observation: 11, or 13 with ``env.observe_radii`` (the world's inner, outer radii last)."""
    return OBS_DIM_WITH_RADII if cfg.observe_radii else OBS_DIM


def observation_space(cfg: EnvConfig, radii: np.ndarray | None = None) -> spaces.Box:
    """The 11-value Box of docs/spec.md, section 2, with finite bounds; 13 values with ``env.observe_radii``.

    ``radii``: the (inner, outer) radii the observations may come from (any array
    of rows (inner, outer)); the bounds of ``c`` and ``s`` cover the largest, and
    those of the two observed radii (``env.observe_radii``, docs/spec.md, section 8) span them all.
    Default: the config's (for the two radii, with ``per_episode`` radii, their ranges).
    """
    if radii is None:
        ro, ri = cfg.outer_radius, cfg.inner_radius
        r = _possible_radii(cfg, sim.world_radii(cfg, 1))
    else:
        r = np.asarray(radii, dtype=np.float64).reshape(-1, 2)
        ri, ro = float(r[:, 0].max()), float(r[:, 1].max())
    low = [0, 0, -1, -1, -1, -1, -ro, -ro, -ri, -ri, 0]
    high = [cfg.size, cfg.size, 1, 1, 1, 1, ro, ro, ri, ri, cfg.population - 1]
    if cfg.observe_radii:
        low += [r[:, 0].min(), r[:, 1].min()]
        high += [r[:, 0].max(), r[:, 1].max()]
    return spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)


def _possible_radii(cfg: EnvConfig, radii: np.ndarray) -> np.ndarray:
    """The radii a world may take: these, and under ``per_episode`` the ends of the ranges too."""
    if cfg.radii == "fixed":
        return radii
    lowest = [[cfg.inner_radius_range[0], cfg.outer_radius_range[0]]]
    return np.vstack([radii, sim.radii_bounds(cfg), lowest])


def _observed(cfg: EnvConfig, obs: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """The observations the agent gets: ``obs`` (E, ...) as they are, or with ``env.observe_radii`` each
    world's radii (E, 2) appended (float32 either way)."""
    obs = obs.astype(np.float32)
    return append_radii(obs, radii) if cfg.observe_radii else obs


def action_space(continuous: bool = False) -> spaces.Space:
    """``Discrete(9)``, or with ``continuous`` the agent's velocity ``Box(-1, 1, (2,), float32)``."""
    if continuous:
        return spaces.Box(ACTION_LOW, ACTION_HIGH, (2,), dtype=np.float32)
    return spaces.Discrete(sim.N_ACTIONS)


def _action_kind(continuous: bool) -> ActionKind:
    if not isinstance(continuous, (bool, np.bool_)):
        raise ValueError(f"continuous: must be True or False, got {continuous!r}")
    return "continuous" if continuous else "discrete"


def _check_world(name: str, x: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"options[{name!r}]: expected shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"options[{name!r}]: values must be finite")
    return arr.copy()


def _world_from_options(
    options: dict | None, cfg: EnvConfig, lead: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray] | None:
    if not options or ("positions" not in options and "velocities" not in options):
        return None
    if "positions" not in options or "velocities" not in options:
        raise ValueError("options: give both 'positions' and 'velocities'")
    shape = (*lead, cfg.population, 2)
    pos = _check_world("positions", options["positions"], shape)
    if (pos < 0).any() or (pos > cfg.size).any():
        raise ValueError(f"options['positions']: must lie in [0, {cfg.size}]")
    return pos, _check_world("velocities", options["velocities"], shape)


def _one_learner(cfg: EnvConfig, env: str) -> None:
    """Refuse ``env.learners > 1`` in a single-learner env, in one line that says where several can go."""
    if cfg.learners != 1:
        raise ConfigError(
            f"env.learners: {env} takes one learner, got {cfg.learners}; several learners: "
            "flock.envs.LearnersVectorEnv, FoldedLearnersEnv and FlockParallelEnv, or flock generate, train "
            "and evaluate with env.learners (docs/many_learners.md)"
        )


def trained_reward(reward: RewardConfig | None, cfg: EnvConfig) -> RewardConfig | None:
    """The reward an env returns instead of the world's, or None for the world's own (docs/rewards.md).

    Other rewards are built for one learner: with ``env.learners > 1`` they are refused in one line.
    """
    if reward is None or is_world_reward(reward, cfg):
        return None
    if cfg.learners != 1:
        raise ConfigError(
            f"reward.kind: {describe(reward)} is built for one learner, got env.learners {cfg.learners}; "
            "several learners train on the world's reward (reward.kind paper with env.w_f and env.w_g)"
        )
    return reward


def _config(config: EnvConfig | None, max_episode_steps: int | None, overrides: dict[str, Any]) -> EnvConfig:
    """The env's config: ``config`` (default Table 1) with keyword overrides; TimeLimit's steps are episode_steps."""
    cfg = config or EnvConfig()
    if max_episode_steps is not None:
        overrides = {**overrides, "episode_steps": max_episode_steps}
    return replace(cfg, **overrides) if overrides else cfg


def _widened(space: spaces.Box, cfg: EnvConfig, radii: np.ndarray) -> spaces.Box:
    """``space``, or a wider observation Box if ``radii`` need larger ``c`` and ``s`` bounds."""
    need = observation_space(cfg, radii)
    if (need.low >= space.low).all() and (need.high <= space.high).all():
        return space
    return spaces.Box(np.minimum(space.low, need.low), np.maximum(space.high, need.high), dtype=np.float32)
