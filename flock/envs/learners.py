"""Environments of k learners among the boids (docs/many_learners.md).

:class:`LearnersVectorEnv` steps E worlds of k learners in one compiled call, natively
batched: observations ``(E, k, 11)``, actions ``(E, k)`` indices or ``(E, k, 2)``
velocities, rewards ``(E, k)``; seeding, radii and autoreset are those of
:class:`~flock.envs.boids.FlockVectorEnv`. :class:`FlockParallelEnv` is one such world
as a PettingZoo ``ParallelEnv`` with agents ``learner_0 .. learner_{k-1}``
(:mod:`flock.envs.parallel`)::

    from flock.envs import FlockParallelEnv, LearnersVectorEnv
    venv = LearnersVectorEnv(1024, learners=10)
    env = FlockParallelEnv(learners=10)

The number of learners is ``env.learners`` of the config (or the ``learners=`` keyword):
members ``0..k-1`` act, the others are Reynolds boids. ``k = 1`` is the single-learner
world bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from flock.config import EnvConfig, RewardConfig
from flock.envs.boids import FlockVectorEnv
from flock.envs.common import AutoresetMode, _observed, action_space
from flock.world import sim
from flock.world.dynamics import Backend
from flock.world.spaces import agent_velocities


def _per_learner(space: spaces.Box, k: int) -> spaces.Box:
    """The Box of k stacked observations ``(k, d)`` from the Box of one ``(d,)``."""
    return spaces.Box(np.tile(space.low, (k, 1)), np.tile(space.high, (k, 1)), dtype=space.dtype)


class LearnersVectorEnv(FlockVectorEnv):
    """E worlds of k learners (members ``0..k-1``) among ``population - k`` boids, stepped together.

    **Step**: the learners set their velocities first, each to its own action; then
    the boids follow the rule in the config's update order (``sequential``: in index
    order, seeing the learners' new velocities). **Observation** ``(E, k, 11)``: each
    learner's 11 values from its own position, every other member a neighbour (13
    with ``env.observe_radii``). **Reward** ``(E, k)``: learner i's next observation
    against the one it would have had had it alone taken its Reynolds velocity, every
    other learner keeping its action. ``info["eps_f"]``, ``info["eps_g"]``: ``(E, k)``.
    ``reward=`` other than the world's is built for one learner only (docs/rewards.md).

    **Actions**: ``(E, k)`` integer indices (``MultiDiscrete`` per world), or with
    ``continuous=True`` velocities ``(E, k, 2)`` clipped to ``[-1, 1]`` (non-finite is a
    ValueError).

    **Labels** (``label_expert=True``): for the returned observations, ``expert_action``
    a*_i ``(E, k)`` (the greedy action on learner i's reward with every other learner
    at its Reynolds velocity: nine one-step worlds per learner), ``reynolds_velocity``
    ``(E, k, 2)``, ``action_rewards`` ``(E, k, 9)``, ``action_obs`` ``(E, k, 9, 11)`` and,
    when ``label_continuous`` (default: for continuous actions), ``expert_velocity``
    a*_c,i ``(E, k, 2)``. A label depends on the world alone, never on the learners' policies.

    Seeding (world e gets ``seed + e``), ``radii``, ``set_radii``, ``get_state`` /
    ``set_state`` and autoreset (``NEXT_STEP``: the step after a world's episode ends
    resets it with reward 0 for all its learners; ``SAME_STEP``: ``info["final_obs"]``)
    are :class:`~flock.envs.boids.FlockVectorEnv`'s. Every learner of a world ends its
    episode together, so ``terminated`` and ``truncated`` are ``(E,)``.
    The worlds are ``positions`` and ``velocities`` ``(E, N, 2)``, members ``0..k-1`` the learners.
    """

    _several_learners = True

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        backend: Backend = "numba",
        label_expert: bool = False,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        *,
        learners: int | None = None,
        continuous: bool = False,
        radii: np.ndarray | None = None,
        label_continuous: bool | None = None,
        reward: RewardConfig | None = None,
        **overrides: Any,
    ) -> None:
        if learners is not None:
            overrides = {**overrides, "learners": learners}
        super().__init__(
            num_envs, config, backend, label_expert, autoreset_mode, max_episode_steps,
            continuous=continuous, radii=radii, label_continuous=label_continuous, reward=reward, **overrides,
        )  # fmt: skip
        k = self.learners = self.config.learners
        self.single_observation_space = _per_learner(self.single_observation_space, k)
        one = action_space(self.continuous)
        self.single_action_space = (
            spaces.Box(one.low[0], one.high[0], (k, 2), dtype=np.float32)
            if self.continuous
            else spaces.MultiDiscrete(np.full(k, sim.N_ACTIONS, dtype=np.int64))
        )
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def _raw_obs(self, worlds: slice | np.ndarray) -> np.ndarray:
        return sim.observe_learners(
            self.positions[worlds], self.velocities[worlds], self.config, self._radii[worlds], self.learners
        )

    def _label_info(self) -> dict:
        if not self.label_expert:
            return {}
        lab = self.dynamics.label_learners(self.positions, self.velocities, self.learners, self._radii)
        info = {
            "expert_action": lab.expert_action,
            "reynolds_velocity": lab.reynolds_velocity,
            "action_rewards": lab.rewards,
            "action_obs": _observed(self.config, lab.obs, self._radii),
        }
        if self.label_continuous:
            info["expert_velocity"] = self.dynamics.label_learners_continuous(
                self.positions, self.velocities, self.learners, self._radii
            ).velocity
        return info

    def learner_velocities(self, actions: np.ndarray) -> np.ndarray:
        """The learners' velocities ``(E, k, 2)`` for a batch of actions of this env's kind (validated)."""
        arr = np.asarray(actions)
        e, k = self.num_envs, self.learners
        want = (e, k, 2) if self.continuous else (e, k)
        if arr.shape != want:
            raise ValueError(
                f"actions: expected shape {want} (worlds, learners{', 2' * self.continuous}), got {arr.shape}"
            )
        flat = arr.reshape(e * k, *want[2:])
        return agent_velocities(flat, self.action_kind, e * k).reshape(e, k, 2)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        learner_vel = self.learner_velocities(actions)
        tr = self.dynamics.transition_learners(self.positions, self.velocities, learner_vel, self._radii)
        self.positions, self.velocities = tr.positions, tr.velocities
        return self._end_step(tr.obs, tr.reward, tr.eps_f, tr.eps_g)


class FoldedLearnersEnv:
    """E worlds of k learners as a vector env of E * k one-learner rows: a shared policy's view of a flock.

    Row ``e * k + i`` is world e's learner i: its observation ``(E * k, d)``, its action (an index,
    or a velocity ``(2,)``), its reward, and its world's ``terminated``, ``truncated`` and
    ``info["final_obs"]`` (``SAME_STEP`` autoreset), so every learner's transition is a row of one
    replay (docs/many_learners.md, "Learning as a flock"). ``reset`` takes one seed per world.
    ``get_state`` and ``set_state`` are the worlds' (:class:`LearnersVectorEnv`'s).
    """

    def __init__(
        self, worlds: int, config: EnvConfig, *, continuous: bool = False, reward: RewardConfig | None = None
    ) -> None:
        self.worlds = LearnersVectorEnv(
            worlds, config, autoreset_mode=AutoresetMode.SAME_STEP, continuous=continuous, reward=reward
        )
        self.learners = k = self.worlds.learners
        self.num_envs = worlds * k
        space = self.worlds.single_observation_space
        self.single_observation_space = spaces.Box(space.low[0], space.high[0], dtype=space.dtype)
        self.single_action_space = action_space(continuous)
        self.continuous = continuous

    def _fold(self, x: np.ndarray) -> np.ndarray:
        return x.reshape(self.num_envs, *x.shape[2:])

    def reset(self, *, seed: list[int]) -> tuple[np.ndarray, dict]:
        obs, _ = self.worlds.reset(seed=seed)
        return self._fold(obs), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        arr = np.asarray(actions)
        obs, reward, terminated, truncated, info = self.worlds.step(
            arr.reshape(self.worlds.num_envs, self.learners, *arr.shape[1:])
        )
        out = {"final_obs": self._fold(info["final_obs"])} if "final_obs" in info else {}
        k = self.learners
        return self._fold(obs), self._fold(reward), np.repeat(terminated, k), np.repeat(truncated, k), out

    def get_state(self) -> dict[str, Any]:
        return self.worlds.get_state()

    def set_state(self, state: dict[str, Any]) -> dict:
        return self.worlds.set_state(state)
