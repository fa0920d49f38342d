"""One interface to the world's maths, numba-compiled or plain numpy.

:class:`Dynamics` binds a config to a backend: ``"numba"`` (default, the
kernels of :mod:`flock.world.kernels`, compiled on first use and cached on disk) or
``"numpy"`` (the reference in :mod:`flock.world.sim`). Both return the same
:class:`~flock.world.sim.Transition`, :class:`~flock.world.sim.Labels` and
:class:`~flock.world.sim.ContinuousLabels`.
Worlds of one call may have different (inner, outer) radii (``radii=``, (E, 2));
actions are discrete indices or continuous velocities (``kind=``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from flock.config import EnvConfig
from flock.world import learners, sim
from flock.world.spaces import ActionKind, agent_velocities

Backend = Literal["numba", "numpy"]
BACKENDS = ("numba", "numpy")


class Dynamics:
    """Batched transition and expert labelling for worlds of one config.

    Every method takes ``radii``: each world's (inner, outer) radii, an array that
    broadcasts to ``(E, 2)``; ``None`` (the default) gives every world the config's.
    The numba backend checks only their shape (the envs validate radii when they are
    set; :func:`flock.world.sim.check_radii` does it for other callers), the numpy
    reference validates them.
    """

    def __init__(self, cfg: EnvConfig, backend: Backend = "numba") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend: must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self.cfg = cfg
        self.backend = backend
        self._default_radii = np.array([[cfg.inner_radius, cfg.outer_radius]], dtype=np.float64)
        self._default_cache: dict[int, np.ndarray] = {}
        if backend == "numba":
            from flock.world import kernels

            self._k = kernels
            self._prm = kernels.pack_params(cfg)

    def _radii(self, num_worlds: int, radii: np.ndarray | None) -> np.ndarray:
        """(E, 2) C-contiguous float64 radii for the kernels; shapes are checked, values are the caller's.

        The envs validate radii when they are set (:func:`flock.world.sim.check_radii`);
        here, on the hot path, only what the kernels need to read memory safely is checked.
        """
        if radii is None:
            cached = self._default_cache.get(num_worlds)
            if cached is None:
                if len(self._default_cache) > 16:
                    self._default_cache.clear()
                cached = self._default_cache[num_worlds] = np.repeat(self._default_radii, num_worlds, axis=0)
            return cached
        if (
            type(radii) is np.ndarray
            and radii.shape == (num_worlds, 2)
            and radii.dtype == np.float64
            and radii.flags.c_contiguous
            and radii.flags.writeable  # a read-only array is another type to numba: another compile
        ):
            return radii
        arr = np.asarray(radii, dtype=np.float64)
        try:
            return np.array(np.broadcast_to(arr, (num_worlds, 2)), dtype=np.float64, order="C")
        except ValueError:
            raise ValueError(
                f"radii: expected (inner, outer) of shape ({num_worlds}, 2), got shape {arr.shape}"
            ) from None

    def transition(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        actions: np.ndarray,
        radii: np.ndarray | None = None,
        kind: ActionKind = "discrete",
    ) -> sim.Transition:
        """Step (E, N, 2) worlds with ``actions`` of ``kind``: indices (E,) or velocities (E, 2).

        See :func:`flock.world.spaces.agent_velocities` (which validates them) and
        :func:`flock.world.sim.transition`.
        """
        return self.transition_velocities(pos, vel, agent_velocities(actions, kind, pos.shape[0]), radii)

    def transition_velocities(
        self, pos: np.ndarray, vel: np.ndarray, agent_vel: np.ndarray, radii: np.ndarray | None = None
    ) -> sim.Transition:
        """Step (E, N, 2) worlds with the agent moving by ``agent_vel`` (E, 2), taken as given (not clipped)."""
        e, n = pos.shape[:2]
        radii = self._radii(e, radii)
        agent_vel = np.ascontiguousarray(agent_vel, np.float64)
        if not agent_vel.flags.writeable:  # e.g. a view of the read-only ACTIONS table
            agent_vel = agent_vel.copy()
        if agent_vel.shape != (e, 2):
            raise ValueError(f"agent velocities: expected shape ({e}, 2), got {agent_vel.shape}")
        if self.backend == "numpy":
            return sim.transition_velocities(pos, vel, agent_vel, self.cfg, radii)
        tr = self._transition_kernel(pos, vel, agent_vel.reshape(e, 1, 2), radii)
        return sim.Transition(
            tr.positions, tr.velocities, tr.obs[:, 0], tr.reward[:, 0], tr.eps_f[:, 0], tr.eps_g[:, 0]
        )

    def _transition_kernel(
        self, pos: np.ndarray, vel: np.ndarray, learner_vel: np.ndarray, radii: np.ndarray
    ) -> learners.LearnersTransition:
        e, n = pos.shape[:2]
        k = learner_vel.shape[1]
        out_pos = np.empty((e, n, 2))
        out_vel = np.empty((e, n, 2))
        obs = np.empty((e, k, sim.OBS_DIM))
        rew = np.empty((e, k, 3))
        self._k.transition_kernel(
            np.ascontiguousarray(pos, np.float64),
            np.ascontiguousarray(vel, np.float64),
            learner_vel,
            radii,
            self._prm,
            out_pos,
            out_vel,
            obs,
            rew,
        )
        return learners.LearnersTransition(out_pos, out_vel, obs, rew[..., 0], rew[..., 1], rew[..., 2])

    def transition_learners(
        self, pos: np.ndarray, vel: np.ndarray, learner_vel: np.ndarray, radii: np.ndarray | None = None
    ) -> learners.LearnersTransition:
        """Step (E, N, 2) worlds whose k learners move by ``learner_vel`` (E, k, 2), taken as given.

        Every learner's observation and reward (docs/many_learners.md); see
        :func:`flock.world.learners.transition`. ``k = 1`` is :meth:`transition_velocities`.
        """
        e, n = pos.shape[:2]
        radii = self._radii(e, radii)
        learner_vel = np.array(learner_vel, dtype=np.float64, order="C")
        if (
            learner_vel.ndim != 3
            or learner_vel.shape[0] != e
            or learner_vel.shape[2] != 2
            or not (1 <= learner_vel.shape[1] <= n)
        ):
            raise ValueError(
                f"learner velocities: expected shape ({e}, k, 2) with 1 <= k <= {n}, got {learner_vel.shape}"
            )
        if self.backend == "numpy":
            return learners.transition(pos, vel, learner_vel, self.cfg, radii)
        return self._transition_kernel(pos, vel, learner_vel, radii)

    def label(self, pos: np.ndarray, vel: np.ndarray, radii: np.ndarray | None = None) -> sim.Labels:
        """Every action's next world and reward, and a*; see :func:`flock.world.sim.label`."""
        e, n = pos.shape[:2]
        radii = self._radii(e, radii)
        if self.backend == "numpy":
            return sim.label(pos, vel, self.cfg, radii)
        k = sim.N_ACTIONS
        cand_pos = np.empty((e, k, n, 2))
        cand_vel = np.empty((e, k, n, 2))
        cand_obs = np.empty((e, k, sim.OBS_DIM))
        cand_rew = np.empty((e, k, 3))
        rv = np.empty((e, 2))
        astar = np.empty(e, np.int64)
        self._k.label_kernel(
            np.ascontiguousarray(pos, np.float64),
            np.ascontiguousarray(vel, np.float64),
            radii,
            self._prm,
            cand_pos,
            cand_vel,
            cand_obs,
            cand_rew,
            rv,
            astar,
        )
        return sim.Labels(
            expert_action=astar,
            reynolds_velocity=rv,
            rewards=cand_rew[..., 0],
            eps_f=cand_rew[..., 1],
            eps_g=cand_rew[..., 2],
            positions=cand_pos,
            velocities=cand_vel,
            obs=cand_obs,
        )

    def label_continuous(
        self, pos: np.ndarray, vel: np.ndarray, radii: np.ndarray | None = None
    ) -> sim.ContinuousLabels:
        """The continuous expert a*_c (docs/spec.md, section 7), with a* and the Reynolds velocity, of (E, N, 2) worlds.

        See :func:`flock.world.sim.label_continuous`; the numba backend scores the 1089
        grid velocities without stepping 1089 worlds, and labels a* in the same pass.
        """
        e = pos.shape[0]
        radii = self._radii(e, radii)
        if self.backend == "numpy":
            return sim.label_continuous(pos, vel, self.cfg, radii)
        velocity = np.empty((e, 2))
        index = np.empty(e, np.int64)
        reward = np.empty(e)
        astar = np.empty(e, np.int64)
        rv = np.empty((e, 2))
        self._k.continuous_label_kernel(
            np.ascontiguousarray(pos, np.float64),
            np.ascontiguousarray(vel, np.float64),
            radii,
            self._prm,
            velocity,
            index,
            reward,
            astar,
            rv,
        )
        return sim.ContinuousLabels(
            velocity=velocity, index=index, reward=reward, expert_action=astar, reynolds_velocity=rv
        )

    def label_learners(
        self, pos: np.ndarray, vel: np.ndarray, n_learners: int, radii: np.ndarray | None = None
    ) -> learners.LearnersLabels:
        """a*_i, the Reynolds velocity and the nine actions' rewards of each of the first ``n_learners`` members.

        Nine one-step worlds per learner, every other learner at its Reynolds velocity
        (docs/many_learners.md); see :func:`flock.world.learners.label`.
        """
        e, n = pos.shape[:2]
        _check_learners(n_learners, n)
        radii = self._radii(e, radii)
        if self.backend == "numpy":
            return learners.label(pos, vel, self.cfg, n_learners, radii)
        rv = np.empty((e, n_learners, 2))
        rew = np.empty((e, n_learners, sim.N_ACTIONS, 3))
        astar = np.empty((e, n_learners), np.int64)
        obs = np.empty((e, n_learners, sim.N_ACTIONS, sim.OBS_DIM))
        self._k.learners_label_kernel(
            np.ascontiguousarray(pos, np.float64), np.ascontiguousarray(vel, np.float64), radii, self._prm,
            rv, rew, obs, astar,
        )  # fmt: skip
        return learners.LearnersLabels(astar, rv, rew[..., 0], rew[..., 1], rew[..., 2], obs)

    def label_learners_continuous(
        self, pos: np.ndarray, vel: np.ndarray, n_learners: int, radii: np.ndarray | None = None
    ) -> learners.LearnersContinuousLabels:
        """a*_c,i (with a*_i and the Reynolds velocity) of each of the first ``n_learners`` members.

        One learner is :meth:`label_continuous`'s fast pass; more step each learner's
        1089 grid worlds (see :func:`flock.world.learners.label_continuous`).
        """
        e, n = pos.shape[:2]
        _check_learners(n_learners, n)
        radii = self._radii(e, radii)
        if self.backend == "numpy":
            return learners.label_continuous(pos, vel, self.cfg, n_learners, radii)
        if n_learners == 1:
            one = self.label_continuous(pos, vel, radii)
            return learners.LearnersContinuousLabels(
                one.velocity[:, None], one.index[:, None], one.reward[:, None], one.expert_action[:, None],
                one.reynolds_velocity[:, None],
            )  # fmt: skip
        velocity = np.empty((e, n_learners, 2))
        index = np.empty((e, n_learners), np.int64)
        reward = np.empty((e, n_learners))
        astar = np.empty((e, n_learners), np.int64)
        rv = np.empty((e, n_learners, 2))
        self._k.learners_continuous_label_kernel(
            np.ascontiguousarray(pos, np.float64), np.ascontiguousarray(vel, np.float64), radii, self._prm,
            velocity, index, reward, astar, rv,
        )  # fmt: skip
        return learners.LearnersContinuousLabels(velocity, index, reward, astar, rv)


def _check_learners(n_learners: int, population: int) -> None:
    if not 1 <= n_learners <= population:
        raise ValueError(f"learners: must lie in [1, {population}], got {n_learners}")
