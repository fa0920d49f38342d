"""One world of k learners among the boids as a PettingZoo ``ParallelEnv`` (docs/many_learners.md)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from flock.config import EnvConfig
from flock.envs.common import AutoresetMode, _possible_radii, action_space, observation_space
from flock.envs.learners import LearnersVectorEnv
from flock.world.dynamics import Backend


class FlockParallelEnv(ParallelEnv):
    """One world of k learners as a PettingZoo ``ParallelEnv``: agents ``learner_0 .. learner_{k-1}``.

    Agent ``learner_i`` is member i. Each has the single learner's spaces: observation
    ``Box(11,)`` (13 with ``env.observe_radii``), action ``Discrete(9)`` or, with
    ``continuous=True``, ``Box(-1, 1, (2,))``. ``step`` takes one action per live agent
    and returns per-agent dicts; an episode ends by truncation after ``episode_steps``
    for every agent at once, and ``agents`` is then empty until the next ``reset``.

    ``reset(seed=..., options={"positions": (N, 2), "velocities": (N, 2), "radii":
    (inner, outer)})`` as the single-learner env; the world is ``positions`` and
    ``velocities`` (float64 ``(N, 2)``, members ``0..k-1`` the learners). ``infos[agent]``
    holds ``eps_f``, ``eps_g``, ``radii`` and, with ``label_expert=True``, that learner's
    ``expert_action`` and ``reynolds_velocity`` (and ``expert_velocity`` when labelled continuous).
    """

    metadata = {"name": "flock_learners_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        config: EnvConfig | None = None,
        backend: Backend = "numba",
        max_episode_steps: int | None = None,
        *,
        learners: int | None = None,
        continuous: bool = False,
        radii: tuple[float, float] | np.ndarray | None = None,
        label_expert: bool = False,
        label_continuous: bool | None = None,
        **overrides: Any,
    ) -> None:
        self._venv = LearnersVectorEnv(
            1, config, backend, label_expert, AutoresetMode.NEXT_STEP, max_episode_steps,
            learners=learners, continuous=continuous, radii=radii, label_continuous=label_continuous, **overrides,
        )  # fmt: skip
        self.config = self._venv.config
        self.continuous = self._venv.continuous
        self.possible_agents = [f"learner_{i}" for i in range(self._venv.learners)]
        self.agents: list[str] = []
        self.render_mode = None
        self._obs_space = observation_space(self.config, _possible_radii(self.config, self._venv.radii))
        self._act_space = {a: action_space(self.continuous) for a in self.possible_agents}

    def observation_space(self, agent: str) -> spaces.Space:
        """This agent's observation space (the same object on every call)."""
        self._check_agent(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        """This agent's action space (the same object on every call, so that seeding it sticks)."""
        self._check_agent(agent)
        return self._act_space[agent]

    def _check_agent(self, agent: str) -> None:
        if agent not in self._act_space:
            raise ValueError(f"agent: must be one of learner_0 .. {self.possible_agents[-1]}, got {agent!r}")

    @property
    def positions(self) -> np.ndarray:
        """The world's positions (N, 2) float64, members 0..k-1 the learners."""
        return self._venv.positions[0]

    @property
    def velocities(self) -> np.ndarray:
        """The world's velocities (N, 2) float64, members 0..k-1 the learners."""
        return self._venv.velocities[0]

    @property
    def radii(self) -> tuple[float, float]:
        """The world's (inner, outer) radii."""
        return float(self._venv.radii[0, 0]), float(self._venv.radii[0, 1])

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        opts = None
        if options:
            opts = dict(options)
            for name in ("positions", "velocities"):
                if name in opts:
                    opts[name] = np.asarray(opts[name], dtype=np.float64)[None]
        obs, info = self._venv.reset(seed=seed, options=opts)
        wide = self._venv.single_observation_space
        if not (
            np.array_equal(wide.low[0], self._obs_space.low)
            and np.array_equal(wide.high[0], self._obs_space.high)
        ):
            self._obs_space = spaces.Box(
                wide.low[0], wide.high[0], dtype=wide.dtype
            )  # radii given wider bounds
        self.agents = list(self.possible_agents)
        return self._split(obs), self._infos(info)

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise ValueError("step: the episode has ended; call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: every live agent acts in a parallel step; missing {missing}")
        rows = [np.asarray(actions[a]) for a in self.agents]
        batch = np.stack(rows)[None].astype(np.float64 if self.continuous else np.int64)
        obs, reward, terminated, truncated, info = self._venv.step(batch)
        agents = self.agents
        rewards = {a: float(reward[0, i]) for i, a in enumerate(agents)}
        terms = dict.fromkeys(agents, bool(terminated[0]))
        truncs = dict.fromkeys(agents, bool(truncated[0]))
        out_obs, infos = self._split(obs), self._infos(info)
        if truncated[0] or terminated[0]:
            self.agents = []
        return out_obs, rewards, terms, truncs, infos

    def _split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {a: obs[0, i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, info: dict) -> dict[str, dict]:
        out = {}
        for i, a in enumerate(self.possible_agents):
            row: dict[str, Any] = {"radii": info["radii"][0].copy()}
            for key in ("eps_f", "eps_g"):
                if key in info:
                    row[key] = float(info[key][0, i])
            for key in ("expert_action", "reynolds_velocity", "expert_velocity"):
                if key in info:
                    row[key] = info[key][0, i]
            out[a] = row
        return out

    def state(self) -> np.ndarray:
        """The whole world: positions then velocities, (2N, 2) float64."""
        return np.concatenate([self.positions, self.velocities])

    def render(self) -> None:
        """No render modes: record a rollout to Rerun instead (flock evaluate --rrd)."""

    def close(self) -> None:
        """Nothing to release."""
