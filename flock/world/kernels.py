"""Compiled (numba) versions of :mod:`flock.world.sim` for the hot paths.

Same maths as the numpy reference, one world at a time inside a loop over
worlds, so that a step of E worlds is one call. The config's shared numbers are
one float64 vector (:func:`pack_params`); each world's (inner, outer) radii come
from an ``(E, 2)`` array, so worlds of one call may differ in radii. The agent's
move is its velocity ``(E, 2)``, so discrete and continuous actions run through
the same compiled code. The position-only parts of the rule (neighbour lists,
cohesion, separation, border) are computed once per state and shared by every
candidate next world: the action world, the Reynolds world and, for the expert,
all nine actions. No ``fastmath``: results match the reference to rounding.

This module holds the step (:func:`transition_kernel`) and gathers the labelling
kernels: a* and a*_c of one learner (:mod:`flock.world.label_kernels`; its
:func:`continuous_label_kernel` scores the 1089 grid velocities of the continuous
expert without stepping 1089 worlds) and of k learners
(:mod:`flock.world.learner_kernels`), all built from the pieces of
:mod:`flock.world.kernel_parts`. This module imports numba; import it lazily.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flock.world.kernel_parts import (
    _advance,
    _candidates,
    _observe,
    _open_world,
    _reward,
    _scratch,
    pack_params,
)
from flock.world.label_kernels import continuous_label_kernel, label_kernel
from flock.world.learner_kernels import learners_continuous_label_kernel, learners_label_kernel
from flock.world.spaces import OBS_DIM

__all__ = [
    "continuous_label_kernel",
    "label_kernel",
    "learners_continuous_label_kernel",
    "learners_label_kernel",
    "pack_params",
    "transition_kernel",
]


@njit(cache=True, error_model="numpy")
def transition_kernel(pos, vel, learner_vel, radii, prm, out_pos, out_vel, out_obs, out_rew):
    """Step E worlds of k learners, learner m moving by learner_vel[e, m] (E, k, 2); world e has radii[e].

    Candidate 0 is the actual next world; candidate 1 + m the one where learner m alone
    takes its Reynolds velocity, learner m's reference (docs/many_learners.md). Writes
    out_obs (E, k, 11) and out_rew (E, k, 3) = reward, eps_f, eps_g. With k = 1 this is
    the single agent's step: the action world and the Reynolds world.
    """
    e_count, n = pos.shape[0], pos.shape[1]
    n_l = learner_vel.shape[1]
    n_cand = n_l + 1
    nbr, cnt, base = _scratch(n)
    rv = np.empty((n_l, 2))
    us = np.empty((n_l, n_cand, 2))
    cand_pos, cand_vel, acc = _candidates(n, n_cand)
    ref_obs = np.empty(OBS_DIM)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2, ro2 = _open_world(p, v, radii, e, prm, nbr, cnt, base, rv)
        for m in range(n_l):
            for k in range(n_cand):
                us[m, k, 0] = learner_vel[e, m, 0]
                us[m, k, 1] = learner_vel[e, m, 1]
            us[m, 1 + m, 0] = rv[m, 0]
            us[m, 1 + m, 1] = rv[m, 1]
        _advance(p, v, prm, nbr, cnt, base, us, cand_pos, cand_vel, acc)
        for i in range(n):
            for d in range(2):
                out_pos[e, i, d] = cand_pos[i, 0, d]
                out_vel[e, i, d] = cand_vel[i, 0, d]
        for m in range(n_l):
            _observe(cand_pos, cand_vel, 0, m, ri2, ro2, out_obs[e, m])
            _observe(cand_pos, cand_vel, 1 + m, m, ri2, ro2, ref_obs)
            _reward(out_obs[e, m], ref_obs, prm, out_rew[e], m)
