"""Compiled (numba) labels of worlds of k learners: a*_m and a*_c,m (docs/many_learners.md).

Re-exported by :mod:`flock.world.kernels`; built from :mod:`flock.world.kernel_parts`.
This module imports numba; import it lazily.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flock.world.kernel_parts import (
    _ACTION_CELLS,
    _ACTIONS,
    _GRID_X,
    _GRID_Y,
    _advance,
    _candidates,
    _greedy,
    _observe,
    _open_world,
    _reward,
    _reynolds_world,
    _scratch,
)
from flock.world.spaces import N_ACTIONS, OBS_DIM


@njit(cache=True, error_model="numpy")
def learners_label_kernel(pos, vel, radii, prm, rv, rew, cand_obs, astar):
    """a*_m of the k learners of E states, with the nine actions' rewards (E, k, 9, 3), learner m's next
    observations (E, k, 9, 11) and the Reynolds velocities.

    Candidate 0: every learner at its Reynolds velocity, every label's reference;
    candidate 1 + 9 m + a: learner m takes action a, every other learner its Reynolds
    velocity (docs/many_learners.md). k = rv.shape[1]; world e has radii[e].
    """
    e_count, n = pos.shape[0], pos.shape[1]
    n_l = rv.shape[1]
    n_cand = 1 + N_ACTIONS * n_l
    nbr, cnt, base = _scratch(n)
    us = np.empty((n_l, n_cand, 2))
    work_pos, work_vel, acc = _candidates(n, n_cand)
    ref_obs = np.empty(OBS_DIM)
    dist = np.empty(N_ACTIONS)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2, ro2 = _open_world(p, v, radii, e, prm, nbr, cnt, base, rv[e])
        for m in range(n_l):
            for k in range(n_cand):
                us[m, k, 0] = rv[e, m, 0]
                us[m, k, 1] = rv[e, m, 1]
            for a in range(N_ACTIONS):
                us[m, 1 + N_ACTIONS * m + a, 0] = _ACTIONS[a, 0]
                us[m, 1 + N_ACTIONS * m + a, 1] = _ACTIONS[a, 1]
        _advance(p, v, prm, nbr, cnt, base, us, work_pos, work_vel, acc)
        for m in range(n_l):
            _observe(work_pos, work_vel, 0, m, ri2, ro2, ref_obs)
            for a in range(N_ACTIONS):
                _observe(work_pos, work_vel, 1 + N_ACTIONS * m + a, m, ri2, ro2, cand_obs[e, m, a])
                _reward(cand_obs[e, m, a], ref_obs, prm, rew[e, m], a)
            astar[e, m] = _greedy(
                rew[e, m, :, 0], _ACTIONS[:, 0], _ACTIONS[:, 1], rv[e, m, 0], rv[e, m, 1], dist
            )


@njit(cache=True, error_model="numpy")
def learners_continuous_label_kernel(pos, vel, radii, prm, out_vel, out_index, out_reward, astar, rv):
    """a*_c,m over the 33 x 33 grid and a*_m of each of the k learners of E states (k = rv.shape[1]).

    The plain way: for each learner the 1089 grid worlds (learner m at a grid velocity,
    every other learner at its Reynolds velocity) are stepped side by side with
    :func:`~flock.world.kernel_parts._advance` and scored against the all-Reynolds world;
    a*_m comes from the same rewards at the nine actions' grid cells.
    :func:`~flock.world.label_kernels.continuous_label_kernel` is the single learner's
    faster pass. Writes out_vel (E, k, 2), out_index, out_reward, astar (E, k) and rv (E, k, 2).
    """
    e_count, n = pos.shape[0], pos.shape[1]
    n_l = rv.shape[1]
    g = _GRID_X.shape[0]
    nbr, cnt, base = _scratch(n)
    us = np.empty((n_l, g, 2))
    ref_us = np.empty((n_l, 1, 2))
    work_pos, work_vel, acc = _candidates(n, g)
    ref_pos, ref_vel, ref_acc = _candidates(n, 1)
    ref_obs = np.empty(OBS_DIM)
    obs = np.empty(OBS_DIM)
    rew = np.empty((g, 3))
    dist = np.empty(g)
    act_rew = np.empty(N_ACTIONS)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2, ro2 = _open_world(p, v, radii, e, prm, nbr, cnt, base, rv[e])
        _reynolds_world(p, v, prm, nbr, cnt, base, rv[e], ref_us, ref_pos, ref_vel, ref_acc)
        for m in range(n_l):
            for q in range(n_l):
                for k in range(g):
                    us[q, k, 0] = _GRID_X[k] if q == m else rv[e, q, 0]
                    us[q, k, 1] = _GRID_Y[k] if q == m else rv[e, q, 1]
            _advance(p, v, prm, nbr, cnt, base, us, work_pos, work_vel, acc)
            _observe(ref_pos, ref_vel, 0, m, ri2, ro2, ref_obs)
            for k in range(g):
                _observe(work_pos, work_vel, k, m, ri2, ro2, obs)
                _reward(obs, ref_obs, prm, rew, k)
            best = _greedy(rew[:, 0], _GRID_X, _GRID_Y, rv[e, m, 0], rv[e, m, 1], dist)
            out_index[e, m] = best
            out_vel[e, m, 0] = _GRID_X[best]
            out_vel[e, m, 1] = _GRID_Y[best]
            out_reward[e, m] = rew[best, 0]
            for a in range(N_ACTIONS):
                act_rew[a] = rew[_ACTION_CELLS[a], 0]
            astar[e, m] = _greedy(act_rew, _ACTIONS[:, 0], _ACTIONS[:, 1], rv[e, m, 0], rv[e, m, 1], dist)
