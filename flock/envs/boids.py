"""Gymnasium environments: one agent among Reynolds boids (docs/spec.md, sections 1-3).

:class:`FlockEnv` is one world; :class:`FlockVectorEnv` steps E worlds in one
compiled call. Both are registered as ``flock/Flock-v0`` when :mod:`flock` is
imported::

    env = gymnasium.make("flock/Flock-v0")
    venv = gymnasium.make_vec("flock/Flock-v0", num_envs=1024)

Both take ``continuous=True`` (gymnasium's ``LunarLanderContinuous`` convention):
the action is then the agent's velocity, ``Box(-1, 1, (2,), float32)``, clipped
per coordinate (docs/spec.md, section 7). Both take ``radii=``: the worlds' (inner, outer) radii,
by default the config's; the worlds of one vector env may differ.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from flock.config import EnvConfig, RewardConfig
from flock.envs.common import (
    AutoresetMode,
    _action_kind,
    _config,
    _observed,
    _one_learner,
    _possible_radii,
    _widened,
    _world_from_options,
    action_space,
    observation_dim,
    observation_space,
    trained_reward,
)
from flock.world import sim
from flock.world.dynamics import Backend, Dynamics
from flock.world.reward import training_reward
from flock.world.spaces import ActionKind, agent_velocities

__all__ = ["FlockEnv", "FlockVectorEnv", "action_space", "observation_dim", "observation_space"]

# One (1, 2) velocity a discrete action, writable (the kernels' argument type), for FlockEnv.step.
_ACTION_ROWS = tuple(sim.ACTIONS[[k]] for k in range(sim.N_ACTIONS))


class FlockEnv(gym.Env):
    """One learning agent (member 0) among ``population - 1`` Reynolds boids.

    **World**: the square ``[0, size]^2``; boids follow AgentPy's flocking rule
    (cohesion, separation, alignment, border) in the ``update`` order of the config.

    **Action space**: ``Discrete(9)``; action ``k = 3*(vx+1) + (vy+1)`` sets the
    agent's velocity to ``(vx, vy)`` in ``{-1, 0, 1}^2`` (not normalised). With
    ``continuous=True``: ``Box(-1, 1, (2,), float32)``, the agent's velocity itself,
    clipped to ``[-1, 1]`` per coordinate; a non-finite action is a ValueError. The
    nine discrete velocities give exactly the discrete actions' results.

    **Observation space**: ``Box(11,)`` float32 of the agent: position ``p``,
    velocity ``v``, mean velocity ``a`` of the neighbours within ``R_o``, their
    centre of mass minus ``p`` (``c``), ``p`` minus the centre of mass of the
    neighbours within ``R_i`` (``s``), and their count ``n`` (zeros when empty).
    With ``env.observe_radii``: ``Box(13,)``, the world's ``(inner, outer)`` radii
    appended (docs/spec.md, section 8).

    **Reward**: ``w_f * eps_f + w_g * eps_g`` (paper equations 1-3): ``eps_f`` is
    minus the mean squared difference of (a, s, c) between the next observation and
    the one the Reynolds velocity would have given; ``eps_g = -(10 + distance to
    the centre)`` when the agent has no neighbour. ``info`` holds both terms.
    ``reward=`` (a :class:`~flock.config.RewardConfig`, docs/rewards.md) returns another
    reward instead, computed from the same step: the paper's with its own ``w_f`` and
    ``w_g``, or ``flocking``, the sum of four terms of the next observation alone, each
    with its weight: ``alignment * (cos(v', a') - 1)`` and ``cohesion * -|c'| / R_o``
    with a neighbour, ``separation * -(1 - |s'| / R_i)`` with one inside ``R_i``, and
    ``isolation * eps_g``. ``info["world_reward"]`` then holds the world's reward, the
    one scores are measured on.

    **Starting state**: positions uniform on ``[0, size)^2``, velocities
    ``normalize(u)``, ``u`` uniform on ``[-0.5, 0.5)^2``; or the world given by
    ``reset(options={"positions": (N, 2), "velocities": (N, 2)})``.

    **Episode end**: truncation after ``episode_steps`` (50) steps, never termination.

    **Radii**: ``radii`` is the world's ``(inner, outer)``: the config's, or the
    ``radii=`` given (the same world as ``EnvConfig(inner_radius=, outer_radius=)``).
    With ``env.radii: per_episode`` every reset draws them (docs/spec.md, section 8: uniform in
    ``env.inner_radius_range`` and ``env.outer_radius_range``, after the world, from
    the same generator); ``reset(options={"radii": (inner, outer)})`` pins them, and
    ``info["radii"]`` reports them. They are part of the observation only with
    ``env.observe_radii``, as its last two values. (``radii=``
    given a string is that config setting: ``FlockEnv(radii="per_episode")``.)

    The current world is ``positions`` and ``velocities`` (float64, ``(N, 2)``).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        config: EnvConfig | None = None,
        backend: Backend = "numba",
        max_episode_steps: int | None = None,
        *,
        continuous: bool = False,
        radii: tuple[float, float] | np.ndarray | None = None,
        reward: RewardConfig | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(radii, str):  # env.radii, the mode ("fixed", "per_episode"), as a config keyword
            overrides, radii = {**overrides, "radii": radii}, None
        cfg = _config(config, max_episode_steps, overrides)
        _one_learner(cfg, type(self).__name__)
        self.config = cfg
        self.reward = trained_reward(reward, cfg)
        self.dynamics = Dynamics(cfg, backend)
        self.action_kind: ActionKind = _action_kind(continuous)
        self.continuous = self.action_kind == "continuous"
        self._radii = sim.world_radii(cfg, 1, radii)
        self.observation_space = observation_space(cfg, _possible_radii(cfg, self._radii))
        self.action_space = action_space(self.continuous)
        self.positions = np.zeros((cfg.population, 2))
        self.velocities = np.zeros((cfg.population, 2))
        self.steps = 0

    @property
    def radii(self) -> tuple[float, float]:
        """This world's ``(inner, outer)`` radii."""
        return float(self._radii[0, 0]), float(self._radii[0, 1])

    def set_radii(self, radii: tuple[float, float] | np.ndarray) -> np.ndarray:
        """Give the world other ``(inner, outer)`` radii from the next step on; returns its observation under them.

        The observation space widens if the new radii need it. Raises ValueError on
        radii the config would refuse (non-finite, ``inner > outer``, ``outer <= 0``).
        """
        self._radii = sim.check_radii(radii, 1).copy()
        self.observation_space = _widened(self.observation_space, self.config, self._radii)
        return self._obs()

    def _obs(self) -> np.ndarray:
        obs = sim.observe(self.positions[None], self.velocities[None], self.config, self._radii)
        return _observed(self.config, obs, self._radii)[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        given = _world_from_options(options, self.config, ())
        if given is None:
            self.positions, self.velocities = sim.initial_state(self.np_random, self.config)
            drawn = sim.draw_radii(self.np_random, self.config)
            if drawn is not None:
                self._radii = drawn[None]
        else:
            self.positions, self.velocities = given
        if options and "radii" in options:
            self.set_radii(options["radii"])
        self.steps = 0
        return self._obs(), {"radii": self._radii[0].copy()}

    def step(self, action: int | np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.continuous:
            arr = np.asarray(action)
            if arr.shape != (2,):
                raise ValueError(f"action: expected a velocity of shape (2,), got {action!r}")
            agent_vel = agent_velocities(arr[None], "continuous", 1)
        else:
            if not self.action_space.contains(action):
                raise ValueError(f"action: must be an integer in [0, {sim.N_ACTIONS}), got {action!r}")
            agent_vel = _ACTION_ROWS[int(action)]
        tr = self.dynamics.transition_velocities(
            self.positions[None], self.velocities[None], agent_vel, self._radii
        )
        self.positions, self.velocities = tr.positions[0], tr.velocities[0]
        self.steps += 1
        info = {"eps_f": float(tr.eps_f[0]), "eps_g": float(tr.eps_g[0]), "radii": self._radii[0].copy()}
        reward = tr.reward
        if self.reward is not None:
            info["world_reward"] = float(tr.reward[0])
            reward = training_reward(self.reward, self.config, tr.reward, tr.eps_f, tr.eps_g, tr.obs)
        truncated = self.steps >= self.config.episode_steps
        return _observed(self.config, tr.obs, self._radii)[0], float(reward[0]), False, truncated, info


class FlockVectorEnv(VectorEnv):
    """E independent :class:`FlockEnv` worlds stepped together, arrays ``(E, N, 2)``.

    Seeding: ``reset(seed=s)`` seeds world ``e`` with ``s + e`` (a list seeds each
    world with its own entry), so world ``e`` follows exactly the trajectory of
    ``FlockEnv().reset(seed=s + e)`` under the same actions, later autoresets included.

    Autoreset: ``NEXT_STEP`` (Gymnasium's default): the step after a world's
    episode ends resets it and returns its first observation with reward 0, and
    no transition; mask it out of replay. ``SAME_STEP``: the ending step resets at
    once and puts the last observation in ``info["final_obs"]``.

    With ``label_expert=True``, ``info`` also carries, for the returned
    observations, the Reynolds expert's ``expert_action`` (a*) and
    ``reynolds_velocity``, the continuous expert's ``expert_velocity`` (a*_c,
    docs/spec.md, section 7: the best of the 33 x 33 grid velocities, (E, 2)) when
    ``label_continuous`` (default: for continuous actions), and every action's one-step reward ``action_rewards``
    (E, 9) and next observation ``action_obs`` (E, 9, 11; 13 with ``env.observe_radii``); the step then reuses the
    nine candidate worlds computed for the label, so labelling costs one expert
    evaluation a step.
    ``info`` always carries ``eps_f`` and ``eps_g`` (E,). ``reward=`` returns another reward,
    as in :class:`FlockEnv`, with the world's in ``info["world_reward"]`` (E,).

    Actions: ``Discrete(9)`` per world (an int array (E,)), or with
    ``continuous=True`` the agent's velocity ``Box(-1, 1, (2,), float32)`` per world
    (an array (E, 2), clipped; non-finite is a ValueError). Either kind can carry
    both expert labels, a* and a*_c.

    Radii: ``radii`` (E, 2) holds each world's (inner, outer), used by every step,
    observation and label of that world: the config's for every world, or the
    constructor's ``radii=`` (anything that broadcasts to (E, 2)), or set later with
    :meth:`set_radii`; with ``env.radii: per_episode`` each world draws its own at
    every reset, autoresets included (docs/spec.md, section 8); ``reset(options={"radii": ...})`` pins
    them and ``info["radii"]`` (E, 2) reports those of the returned observations.
    They are part of :meth:`get_state`, and with ``env.observe_radii`` the last two
    values of every observation returned (``info["final_obs"]`` holds the ending
    episode's).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}
    _several_learners = False  # True in LearnersVectorEnv, which steps worlds of k learners

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        backend: Backend = "numba",
        label_expert: bool = False,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        *,
        continuous: bool = False,
        radii: np.ndarray | None = None,
        label_continuous: bool | None = None,
        reward: RewardConfig | None = None,
        **overrides: Any,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs: must be a positive integer, got {num_envs!r}")
        if isinstance(radii, str):  # env.radii, the mode ("fixed", "per_episode"), as a config keyword
            overrides, radii = {**overrides, "radii": radii}, None
        cfg = _config(config, max_episode_steps, overrides)
        if not self._several_learners:
            _one_learner(cfg, type(self).__name__)
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode: NEXT_STEP or SAME_STEP, got {mode}")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.config = cfg
        self.reward = trained_reward(reward, cfg)
        self.num_envs = num_envs
        self.dynamics = Dynamics(cfg, backend)
        self.label_expert = label_expert
        self.action_kind: ActionKind = _action_kind(continuous)
        self.continuous = self.action_kind == "continuous"
        self.label_continuous = self.continuous if label_continuous is None else bool(label_continuous)
        self._radii = sim.world_radii(cfg, num_envs, radii)
        self.single_observation_space = observation_space(cfg, _possible_radii(cfg, self._radii))
        self.single_action_space = action_space(self.continuous)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        n = cfg.population
        self.positions = np.zeros((num_envs, n, 2))
        self.velocities = np.zeros((num_envs, n, 2))
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self._rngs: list[np.random.Generator] = []
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._labels: sim.Labels | None = None

    @property
    def radii(self) -> np.ndarray:
        """Each world's (inner, outer) radii, (E, 2) float64 (a read-only view; change them with :meth:`set_radii`)."""
        view = self._radii.view()
        view.flags.writeable = False
        return view

    def set_radii(self, radii: np.ndarray) -> tuple[np.ndarray, dict]:
        """Give the worlds new (inner, outer) radii (anything that broadcasts to (E, 2)), from the next step on.

        Returns the current worlds' observations (E, 11 or 13) float32 and info under the
        new radii (the expert labels when ``label_expert``), as ``reset`` would. The
        observation spaces widen if the new radii need it. Raises ValueError on
        radii the config would refuse (non-finite, ``inner > outer``, ``outer <= 0``).
        """
        self._set_radii(radii)
        return self._observe()

    def _set_radii(self, radii: np.ndarray) -> None:
        self._radii = sim.check_radii(radii, self.num_envs).copy()
        widened = _widened(self.single_observation_space, self.config, self._radii)
        if widened is not self.single_observation_space:
            self.single_observation_space = widened
            self.observation_space = batch_space(widened, self.num_envs)

    # -- state helpers -------------------------------------------------------
    def _draw(self, worlds: np.ndarray) -> None:
        """New random worlds for ``worlds``, each from its own generator.

        Same draws as :func:`flock.world.sim.initial_state` (4N doubles: positions, then
        velocities); only the draw is per world, the arithmetic is batched.
        """
        n = self.config.population
        u = np.empty((len(worlds), 2, n, 2))
        for k, e in enumerate(worlds):  # one generator a world: only at episode starts
            self._rngs[e].random(out=u[k])
            drawn = sim.draw_radii(self._rngs[e], self.config)  # per_episode radii, after the world
            if drawn is not None:
                self._radii[e] = drawn
        self.positions[worlds] = u[:, 0] * self.config.size
        self.velocities[worlds] = sim.normalize(u[:, 1] - 0.5)
        self.steps[worlds] = 0

    def _observe(self) -> tuple[np.ndarray, dict]:
        obs = self._raw_obs(slice(None))
        return _observed(self.config, obs, self._radii), {**self._label_info(), "radii": self._radii.copy()}

    def _label_info(self) -> dict:
        if not self.label_expert:
            return {}
        self._labels = self.dynamics.label(self.positions, self.velocities, self._radii)
        info = {
            "expert_action": self._labels.expert_action,
            "reynolds_velocity": self._labels.reynolds_velocity,
            "action_rewards": self._labels.rewards,
            "action_obs": _observed(self.config, self._labels.obs, self._radii),
        }
        if self.label_continuous:
            info["expert_velocity"] = self.dynamics.label_continuous(
                self.positions, self.velocities, self._radii
            ).velocity
        return info

    def get_state(self) -> dict[str, Any]:
        """Copies of the worlds' positions, velocities, radii, step counts and generator states (checkpoints)."""
        return {
            "positions": self.positions.copy(),
            "velocities": self.velocities.copy(),
            "radii": self._radii.copy(),
            "steps": self.steps.copy(),
            "needs_reset": self._needs_reset.copy(),
            "rngs": [g.bit_generator.state for g in self._rngs],
        }

    def set_state(self, state: dict[str, Any]) -> dict:
        """Continue from a :meth:`get_state` result (after a seeded reset); returns the worlds' info.

        The info is what ``reset`` or ``step`` would have returned with it (the expert
        labels when ``label_expert``), so a resumed run sees the same labels. A state
        without ``radii`` (saved before worlds had their own) keeps the current radii.
        """
        if "radii" in state:
            self._set_radii(state["radii"])
        self.positions = np.array(state["positions"], dtype=np.float64)
        self.velocities = np.array(state["velocities"], dtype=np.float64)
        self.steps = np.array(state["steps"], dtype=np.int64)
        self._needs_reset = np.array(state.get("needs_reset", np.zeros(self.num_envs)), dtype=bool)
        for g, s in zip(self._rngs, state["rngs"]):
            g.bit_generator.state = s
        return self._label_info()

    # -- gymnasium API -------------------------------------------------------
    def reset(
        self, *, seed: int | list[int] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + e for e in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        if seed is not None or not self._rngs:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        given = _world_from_options(options, self.config, (self.num_envs,))
        if given is None:
            self._draw(np.arange(self.num_envs))
        else:
            self.positions, self.velocities = given
            self.steps[:] = 0
        if options and "radii" in options:
            self._set_radii(options["radii"])
        self._needs_reset[:] = False
        return self._observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        actions = np.asarray(actions)
        agent_vel = agent_velocities(actions, self.action_kind, self.num_envs)  # validates
        if self._labels is not None and not self.continuous:
            idx = np.arange(self.num_envs)
            lab = self._labels
            self.positions = lab.positions[idx, actions]
            self.velocities = lab.velocities[idx, actions]
            obs = lab.obs[idx, actions]
            reward, eps_f, eps_g = lab.rewards[idx, actions], lab.eps_f[idx, actions], lab.eps_g[idx, actions]
        else:
            tr = self.dynamics.transition_velocities(self.positions, self.velocities, agent_vel, self._radii)
            self.positions, self.velocities, obs = tr.positions, tr.velocities, tr.obs
            reward, eps_f, eps_g = tr.reward, tr.eps_f, tr.eps_g
        return self._end_step(obs, reward, eps_f, eps_g)

    def _raw_obs(self, worlds: slice | np.ndarray) -> np.ndarray:
        """The float64 observations of ``worlds`` (their rows of positions, velocities and radii)."""
        return sim.observe(self.positions[worlds], self.velocities[worlds], self.config, self._radii[worlds])

    def _end_step(
        self, obs: np.ndarray, reward: np.ndarray, eps_f: np.ndarray, eps_g: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Count the step, truncate, autoreset and label: what every step does after moving the worlds.

        ``obs``, ``reward`` and the reward terms have the worlds as their first axis; any
        further axes (the learners of :class:`~flock.envs.learners.LearnersVectorEnv`) share
        their world's reset.
        """
        info: dict[str, Any] = {}
        if self.reward is not None:
            info["world_reward"] = reward
            reward = training_reward(self.reward, self.config, reward, eps_f, eps_g, obs)
        self.steps += 1
        truncated = self.steps >= self.config.episode_steps
        terminated = np.zeros(self.num_envs, dtype=bool)

        restart = (
            self._needs_reset if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP else truncated
        )
        if restart.any():
            worlds = np.flatnonzero(restart)
            if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
                # These worlds ended last step: this step only resets them.
                held = restart.reshape(-1, *(1,) * (np.ndim(reward) - 1))
                reward = np.where(held, 0.0, reward)
                if "world_reward" in info:
                    info["world_reward"] = np.where(held, 0.0, info["world_reward"])
                eps_f = np.where(held, 0.0, eps_f)
                eps_g = np.where(held, 0.0, eps_g)
                truncated = truncated & ~restart
            else:
                info["final_obs"] = _observed(self.config, obs, self._radii)  # the ending episodes' radii
                info["_final_obs"] = restart.copy()
            self._draw(worlds)
            obs = obs.copy()
            obs[worlds] = self._raw_obs(worlds)
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            self._needs_reset = truncated.copy()
        info.update(self._label_info())
        info["eps_f"] = eps_f
        info["eps_g"] = eps_g
        info["radii"] = self._radii.copy()
        return _observed(self.config, obs, self._radii), reward, terminated, truncated, info
