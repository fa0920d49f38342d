"""One interface to the world's maths, numba-compiled or plain numpy.

:class:`Dynamics` binds a config to a backend: ``"numba"`` (default, the
kernels of :mod:`flock.world.kernels`, compiled on first use and cached on disk) or
``"numpy"`` (the reference in :mod:`flock.world.sim`). Both return the same
:class:`~flock.world.sim.Transition` and :class:`~flock.world.sim.Labels`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from flock.config import EnvConfig
from flock.world import sim

Backend = Literal["numba", "numpy"]
BACKENDS = ("numba", "numpy")


class Dynamics:
    """Batched transition and expert labelling for worlds of one config."""

    def __init__(self, cfg: EnvConfig, backend: Backend = "numba") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend: must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self.cfg = cfg
        self.backend = backend
        if backend == "numba":
            from flock.world import kernels

            self._k = kernels
            self._prm = kernels.pack_params(cfg)

    def transition(self, pos: np.ndarray, vel: np.ndarray, actions: np.ndarray) -> sim.Transition:
        """Step (E, N, 2) worlds with discrete actions (E,); see :func:`flock.world.sim.transition`."""
        if self.backend == "numpy":
            return sim.transition(pos, vel, actions, self.cfg)
        e, n = pos.shape[:2]
        out_pos = np.empty((e, n, 2))
        out_vel = np.empty((e, n, 2))
        obs = np.empty((e, sim.OBS_DIM))
        rew = np.empty((e, 3))
        self._k.transition_kernel(
            np.ascontiguousarray(pos, np.float64),
            np.ascontiguousarray(vel, np.float64),
            np.ascontiguousarray(actions, np.int64),
            self._prm,
            out_pos,
            out_vel,
            obs,
            rew,
        )
        return sim.Transition(out_pos, out_vel, obs, rew[:, 0], rew[:, 1], rew[:, 2])

    def label(self, pos: np.ndarray, vel: np.ndarray) -> sim.Labels:
        """Every action's next world and reward, and a*; see :func:`flock.world.sim.label`."""
        if self.backend == "numpy":
            return sim.label(pos, vel, self.cfg)
        e, n = pos.shape[:2]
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
