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
:func:`continuous_label_kernel` scores the 1089 grid velocities of the
continuous expert without stepping 1089 worlds (see its docstring).
This module imports numba; import it lazily.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from flock.config import EnvConfig
from flock.world.sim import TIE_TOL
from flock.world.spaces import ACTIONS, GRID_SIDE, GRID_VELOCITIES, N_ACTIONS, OBS_DIM

_ACTIONS = np.ascontiguousarray(ACTIONS)
_GRID_X = np.ascontiguousarray(GRID_VELOCITIES[:, 0])
_GRID_Y = np.ascontiguousarray(GRID_VELOCITIES[:, 1])
#: Grid index of each of the nine actions: ACTIONS[k] == GRID_VELOCITIES[_ACTION_CELLS[k]].
_ACTION_CELLS = np.array(
    [GRID_SIDE * (GRID_SIDE // 2) * (k // 3) + (GRID_SIDE // 2) * (k % 3) for k in range(N_ACTIONS)],
    dtype=np.int64,
)

# Slots of the parameter vector (numba reads module globals as constants).
_SIZE = 0
_BORDER_DISTANCE = 1
_ALIGNMENT = 2
_COHESION = 3
_SEPARATION = 4
_BORDER = 5
_W_F = 6
_W_G = 7
_GROUPING_OFFSET = 8
_SEQUENTIAL = 9


def pack_params(cfg: EnvConfig) -> np.ndarray:
    """The config's numbers shared by every world, as the float64 vector the kernels read.

    The radii are not in it: the kernels take each world's from an ``(E, 2)`` array.
    """
    return np.array(
        [
            cfg.size,
            cfg.border_distance,
            cfg.alignment_strength,
            cfg.cohesion_strength,
            cfg.separation_strength,
            cfg.border_strength,
            cfg.w_f,
            cfg.w_g,
            cfg.grouping_offset,
            1.0 if cfg.update == "sequential" else 0.0,
        ],
        dtype=np.float64,
    )


@njit(cache=True, error_model="numpy")
def _prepare(pos, prm, ri2, ro2, nbr, cnt, base):
    """Neighbour lists within R_o and the position-only rule terms of every member.

    ``ri2``, ``ro2``: this world's squared radii. Each pair is visited once;
    neighbour lists still come out in ascending index order, so sums run in the
    same order as in a plain double loop.
    """
    n = pos.shape[0]
    size, bd = prm[_SIZE], prm[_BORDER_DISTANCE]
    coh, sep, bs = prm[_COHESION], prm[_SEPARATION], prm[_BORDER]
    for i in range(n):
        cnt[i] = 0
        base[i, 0] = 0.0  # centre-of-mass sums, then cohesion + separation
        base[i, 1] = 0.0
        base[i, 2] = 0.0  # separation sums, then border
        base[i, 3] = 0.0
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        for j in range(i + 1, n):
            xj = pos[j, 0]
            yj = pos[j, 1]
            dx = xj - xi
            dy = yj - yi
            d2 = dx * dx + dy * dy
            if d2 <= ro2:
                nbr[i, cnt[i]] = j
                cnt[i] += 1
                nbr[j, cnt[j]] = i
                cnt[j] += 1
                base[i, 0] += xj
                base[i, 1] += yj
                base[j, 0] += xi
                base[j, 1] += yi
                if d2 <= ri2:
                    base[i, 2] += xi - xj
                    base[i, 3] += yi - yj
                    base[j, 2] += xj - xi
                    base[j, 3] += yj - yi
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        c = cnt[i]
        if c > 0:
            hx = coh * (base[i, 0] / c - xi)
            hy = coh * (base[i, 1] / c - yi)
        else:
            hx = 0.0
            hy = 0.0
        base[i, 0] = hx + sep * base[i, 2]
        base[i, 1] = hy + sep * base[i, 3]
        base[i, 2] = bs if xi < bd else (-bs if xi > size - bd else 0.0)
        base[i, 3] = bs if yi < bd else (-bs if yi > size - bd else 0.0)


@njit(cache=True, error_model="numpy")
def _rule_velocity(i, vel, seen, prm, nbr, cnt, base, out, k):
    """Boid rule for member i, alignment over ``seen``; writes the unit velocity into out[k]."""
    al = prm[_ALIGNMENT]
    c = cnt[i]
    ax = 0.0
    ay = 0.0
    if c > 0:
        mx = 0.0
        my = 0.0
        for q in range(c):
            j = nbr[i, q]
            mx += seen[j, 0]
            my += seen[j, 1]
        ax = al * (mx / c - vel[i, 0])
        ay = al * (my / c - vel[i, 1])
    vx = vel[i, 0] + (base[i, 0] + ax + base[i, 2])
    vy = vel[i, 1] + (base[i, 1] + ay + base[i, 3])
    norm = math.sqrt(vx * vx + vy * vy)
    if norm > 0.0:
        vx /= norm
        vy /= norm
    out[k, 0] = vx
    out[k, 1] = vy


@njit(cache=True, error_model="numpy")
def _advance(pos, vel, prm, nbr, cnt, base, us, cand_pos, cand_vel, acc):
    """The K next worlds in which learner m moves with us[m, k], computed side by side.

    ``us`` is (L, K, 2): the velocities of the L learners (members 0..L-1) in each
    candidate; the boids L..N-1 then follow the rule (docs/many_learners.md). The
    candidates share the pre-step state, so one pass over members and their
    neighbours serves all K (the inner loops over k vectorise). ``cand_pos`` and
    ``cand_vel`` are (N, K, 2); ``acc`` is (K, 2) scratch.
    """
    n = pos.shape[0]
    n_learners = us.shape[0]
    n_cand = us.shape[1]
    size = prm[_SIZE]
    al = prm[_ALIGNMENT]
    sequential = prm[_SEQUENTIAL] > 0.5
    for m in range(n_learners):
        for k in range(n_cand):
            cand_vel[m, k, 0] = us[m, k, 0]
            cand_vel[m, k, 1] = us[m, k, 1]
    for i in range(n_learners, n):
        vx0 = vel[i, 0]
        vy0 = vel[i, 1]
        c = cnt[i]
        for k in range(n_cand):
            acc[k, 0] = 0.0
            acc[k, 1] = 0.0
        if c > 0:
            for q in range(c):
                j = nbr[i, q]
                if sequential and j < i:  # updated earlier in this step
                    for k in range(n_cand):
                        acc[k, 0] += cand_vel[j, k, 0]
                        acc[k, 1] += cand_vel[j, k, 1]
                else:
                    wx = vel[j, 0]
                    wy = vel[j, 1]
                    for k in range(n_cand):
                        acc[k, 0] += wx
                        acc[k, 1] += wy
            for k in range(n_cand):
                acc[k, 0] = al * (acc[k, 0] / c - vx0)
                acc[k, 1] = al * (acc[k, 1] / c - vy0)
        for k in range(n_cand):
            # v + (cohesion + separation + alignment + border), AgentPy's order of terms
            vx = vx0 + (base[i, 0] + acc[k, 0] + base[i, 2])
            vy = vy0 + (base[i, 1] + acc[k, 1] + base[i, 3])
            norm = math.sqrt(vx * vx + vy * vy)
            if norm > 0.0:
                vx /= norm
                vy /= norm
            cand_vel[i, k, 0] = vx
            cand_vel[i, k, 1] = vy
    for i in range(n):
        for k in range(n_cand):
            for d in range(2):
                cand_pos[i, k, d] = min(max(pos[i, d] + cand_vel[i, k, d], 0.0), size)


@njit(cache=True, error_model="numpy")
def _observe(cand_pos, cand_vel, k, m, ri2, ro2, obs):
    """Member m's 11 observation values (float64) in candidate world k into ``obs``; ri2, ro2 squared radii.

    Every other member is a neighbour candidate, in index order.
    """
    n = cand_pos.shape[0]
    px = cand_pos[m, k, 0]
    py = cand_pos[m, k, 1]
    no = 0
    ni = 0
    ax = 0.0
    ay = 0.0
    cx = 0.0
    cy = 0.0
    sx = 0.0
    sy = 0.0
    for j in range(n):
        if j == m:
            continue
        xj = cand_pos[j, k, 0]
        yj = cand_pos[j, k, 1]
        dx = xj - px
        dy = yj - py
        d2 = dx * dx + dy * dy
        if d2 <= ro2:
            no += 1
            ax += cand_vel[j, k, 0]
            ay += cand_vel[j, k, 1]
            cx += xj
            cy += yj
            if d2 <= ri2:
                ni += 1
                sx += xj
                sy += yj
    obs[0] = px
    obs[1] = py
    obs[2] = cand_vel[m, k, 0]
    obs[3] = cand_vel[m, k, 1]
    if no > 0:
        obs[4] = ax / no
        obs[5] = ay / no
        obs[6] = cx / no - px
        obs[7] = cy / no - py
    else:
        obs[4] = 0.0
        obs[5] = 0.0
        obs[6] = 0.0
        obs[7] = 0.0
    if ni > 0:
        obs[8] = px - sx / ni
        obs[9] = py - sy / ni
    else:
        obs[8] = 0.0
        obs[9] = 0.0
    obs[10] = no


@njit(cache=True, error_model="numpy")
def _reward(obs, ref, prm, out, k):
    """Equations 1-3 into out[k, 0:3] = (reward, eps_f, eps_g)."""
    s = 0.0
    for t in (4, 5, 8, 9, 6, 7):
        d = obs[t] - ref[t]
        s += d * d
    eps_f = -s / 6.0
    eps_g = 0.0
    if obs[10] == 0:
        half = prm[_SIZE] / 2.0
        dx = obs[0] - half
        dy = obs[1] - half
        eps_g = -(prm[_GROUPING_OFFSET] + math.sqrt(dx * dx + dy * dy))
    out[k, 0] = prm[_W_F] * eps_f + prm[_W_G] * eps_g
    out[k, 1] = eps_f
    out[k, 2] = eps_g


@njit(cache=True, error_model="numpy")
def _greedy(rew, vx, vy, rvx, rvy, dist):
    """Index of the best of ``rew`` (C,); ties within TIE_TOL go to the velocity (vx[c], vy[c]) nearest
    the Reynolds velocity (rvx, rvy), then to the lowest index (a* and a*_c). ``dist`` is (C,) scratch."""
    n_c = rew.shape[0]
    best = -np.inf
    for c in range(n_c):
        best = max(best, rew[c])
    best_dist = np.inf
    for c in range(n_c):
        dist[c] = np.inf
        if rew[c] >= best - TIE_TOL:
            dx = vx[c] - rvx
            dy = vy[c] - rvy
            dist[c] = math.sqrt(dx * dx + dy * dy)
            best_dist = min(best_dist, dist[c])
    for c in range(n_c):
        if dist[c] <= best_dist + TIE_TOL:
            return c
    return 0


@njit(cache=True, error_model="numpy")
def _reynolds_all(p, v, prm, nbr, cnt, base, rv):
    """The Reynolds velocity of every learner m < len(rv) from the pre-step state into rv[m]."""
    for m in range(rv.shape[0]):
        _rule_velocity(m, v, v, prm, nbr, cnt, base, rv, m)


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
    nbr = np.empty((n, n), np.int64)
    cnt = np.empty(n, np.int64)
    base = np.empty((n, 4))
    rv = np.empty((n_l, 2))
    us = np.empty((n_l, n_cand, 2))
    cand_pos = np.empty((n, n_cand, 2))
    cand_vel = np.empty((n, n_cand, 2))
    acc = np.empty((n_cand, 2))
    ref_obs = np.empty(OBS_DIM)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2 = radii[e, 0] * radii[e, 0]
        ro2 = radii[e, 1] * radii[e, 1]
        _prepare(p, prm, ri2, ro2, nbr, cnt, base)
        _reynolds_all(p, v, prm, nbr, cnt, base, rv)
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


@njit(cache=True, error_model="numpy")
def label_kernel(pos, vel, radii, prm, cand_pos, cand_vel, cand_obs, cand_rew, rv, astar):
    """All nine candidate next worlds of E states, their rewards (E, 9, 3), the Reynolds velocity and a*.

    World e has radii[e] = (inner, outer).
    """
    e_count, n = pos.shape[0], pos.shape[1]
    nbr = np.empty((n, n), np.int64)
    cnt = np.empty(n, np.int64)
    base = np.empty((n, 4))
    n_cand = N_ACTIONS + 1  # the nine actions, then the Reynolds velocity
    us = np.empty((1, n_cand, 2))
    us[0, :N_ACTIONS] = _ACTIONS
    work_pos = np.empty((n, n_cand, 2))
    work_vel = np.empty((n, n_cand, 2))
    acc = np.empty((n_cand, 2))
    ref_obs = np.empty(OBS_DIM)
    dist = np.empty(N_ACTIONS)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2 = radii[e, 0] * radii[e, 0]
        ro2 = radii[e, 1] * radii[e, 1]
        _prepare(p, prm, ri2, ro2, nbr, cnt, base)
        _rule_velocity(0, v, v, prm, nbr, cnt, base, rv, e)
        us[0, N_ACTIONS, 0] = rv[e, 0]
        us[0, N_ACTIONS, 1] = rv[e, 1]
        _advance(p, v, prm, nbr, cnt, base, us, work_pos, work_vel, acc)
        _observe(work_pos, work_vel, N_ACTIONS, 0, ri2, ro2, ref_obs)
        for k in range(N_ACTIONS):
            for i in range(n):
                for d in range(2):
                    cand_pos[e, k, i, d] = work_pos[i, k, d]
                    cand_vel[e, k, i, d] = work_vel[i, k, d]
            _observe(work_pos, work_vel, k, 0, ri2, ro2, cand_obs[e, k])
            _reward(cand_obs[e, k], ref_obs, prm, cand_rew[e], k)
        astar[e] = _greedy(cand_rew[e, :, 0], _ACTIONS[:, 0], _ACTIONS[:, 1], rv[e, 0], rv[e, 1], dist)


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
    nbr = np.empty((n, n), np.int64)
    cnt = np.empty(n, np.int64)
    base = np.empty((n, 4))
    us = np.empty((n_l, n_cand, 2))
    work_pos = np.empty((n, n_cand, 2))
    work_vel = np.empty((n, n_cand, 2))
    acc = np.empty((n_cand, 2))
    ref_obs = np.empty(OBS_DIM)
    dist = np.empty(N_ACTIONS)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2 = radii[e, 0] * radii[e, 0]
        ro2 = radii[e, 1] * radii[e, 1]
        _prepare(p, prm, ri2, ro2, nbr, cnt, base)
        _reynolds_all(p, v, prm, nbr, cnt, base, rv[e])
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
    :func:`_advance` and scored against the all-Reynolds world; a*_m comes from the same
    rewards at the nine actions' grid cells. :func:`continuous_label_kernel` is the
    single learner's faster pass. Writes out_vel (E, k, 2), out_index, out_reward,
    astar (E, k) and rv (E, k, 2).
    """
    e_count, n = pos.shape[0], pos.shape[1]
    n_l = rv.shape[1]
    g = _GRID_X.shape[0]
    nbr = np.empty((n, n), np.int64)
    cnt = np.empty(n, np.int64)
    base = np.empty((n, 4))
    us = np.empty((n_l, g, 2))
    ref_us = np.empty((n_l, 1, 2))
    work_pos = np.empty((n, g, 2))
    work_vel = np.empty((n, g, 2))
    acc = np.empty((g, 2))
    ref_pos = np.empty((n, 1, 2))
    ref_vel = np.empty((n, 1, 2))
    ref_acc = np.empty((1, 2))
    ref_obs = np.empty(OBS_DIM)
    obs = np.empty(OBS_DIM)
    rew = np.empty((g, 3))
    dist = np.empty(g)
    act_rew = np.empty(N_ACTIONS)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2 = radii[e, 0] * radii[e, 0]
        ro2 = radii[e, 1] * radii[e, 1]
        _prepare(p, prm, ri2, ro2, nbr, cnt, base)
        _reynolds_all(p, v, prm, nbr, cnt, base, rv[e])
        for m in range(n_l):
            ref_us[m, 0, 0] = rv[e, m, 0]
            ref_us[m, 0, 1] = rv[e, m, 1]
        _advance(p, v, prm, nbr, cnt, base, ref_us, ref_pos, ref_vel, ref_acc)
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


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c rounded once (``llvm.fma``: one instruction where the CPU has FMA; vectorises)."""
    if not all(isinstance(t, types.Float) and t.bitwidth == 64 for t in (a, b, c)):
        return None
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fnty = llvm_ir.FunctionType(llvm_ir.DoubleType(), [llvm_ir.DoubleType()] * 3)
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True, error_model="numpy")
def _div_count(a, b, y):
    """``a / b`` bit for bit, for b a whole number in [1, 2**40] and y = 1.0 / b, without dividing.

    q = a * y is within 2 ulp of a / b, so r = a - q * b is exact (a few multiples of
    ulp(q)) and q + r * y lies within about 4 * 2**-53 ulp of a / b. A quotient by a
    whole number b is at least ulp / (2 b) away from every midpoint between two floats
    (b times a midpoint needs more than 53 bits), so rounding q + r * y once gives a / b
    rounded. A division is about ten times the cost of a multiply or an FMA here.
    """
    q = a * y
    return _fma(_fma(-q, b, a), y, q)


@njit(cache=True, error_model="numpy")
def _dependents(prm, nbr, cnt, dep, dlist):
    """Mark the members whose new velocity depends on the agent's; their indices, ascending, into dlist.

    ``sequential``: boid i's alignment sees the new velocities of its neighbours j < i,
    so i depends on the agent if one of those does (the agent itself included).
    ``synchronous``: no boid does. Returns how many there are.
    """
    n = cnt.shape[0]
    sequential = prm[_SEQUENTIAL] > 0.5
    dep[0] = True
    nd = 0
    for i in range(1, n):
        d = False
        if sequential:
            for q in range(cnt[i]):
                j = nbr[i, q]
                if j < i and dep[j]:
                    d = True
                    break
        dep[i] = d
        if d:
            dlist[nd] = i
            nd += 1
    return nd


@njit(cache=True, error_model="numpy")
def continuous_label_kernel(pos, vel, radii, prm, out_vel, out_index, out_reward, astar, rv):
    """a*_c over the 33 x 33 velocity grid, a* and the Reynolds velocity of E states, in one pass.

    World e has radii[e] = (inner, outer). Writes a*_c's velocity (E, 2), grid index
    (E,) and one-step reward (E,), a* (E,) and the Reynolds velocity (E, 2).

    One world step costs far more than one candidate: the position-only terms are
    shared (:func:`_prepare`), and only the members of :func:`_dependents` see the
    agent's new velocity. Every other member moves as in the Reynolds world, which
    is stepped once. For each candidate the kernel recomputes the agent and those of
    its dependents the reward needs (vectorised over the 1089 candidates): the ones
    that can end within R_o of the agent, and the ones those see. A dependent whose
    only dependent neighbour is the agent has an unnormalised velocity whose x depends
    on the agent's x alone (and y on y), so it is summed over the 33 values of each
    axis. Then the agent's observation over only the members that can lie within R_o
    of its new position. Every sum runs in :func:`_advance`'s and :func:`_observe`'s
    order and every division by a neighbour count is exact (:func:`_div_count`), so
    the rewards equal :func:`label_kernel`'s at the nine actions and a* is the same.
    """
    e_count, n = pos.shape[0], pos.shape[1]
    g = _GRID_X.shape[0]
    side = GRID_SIDE
    size = prm[_SIZE]
    al = prm[_ALIGNMENT]
    half = size / 2.0
    offset = prm[_GROUPING_OFFSET]
    w_f = prm[_W_F]
    w_g = prm[_W_G]
    nbr = np.empty((n, n), np.int64)
    cnt = np.empty(n, np.int64)
    base = np.empty((n, 4))
    us = np.empty((1, 1, 2))
    ref_pos = np.empty((n, 1, 2))
    ref_vel = np.empty((n, 1, 2))
    acc = np.empty((1, 2))
    ref = np.empty(OBS_DIM)
    dep = np.empty(n, np.bool_)
    reach = np.empty(n, np.bool_)  # a dependent that can end within R_o of the agent
    need = np.empty(n, np.bool_)  # a dependent the reward needs: it can, or a needed one sees it
    dlist = np.empty(n, np.int64)
    olist = np.empty(n, np.int64)
    cvx = np.empty((n, g))  # candidate k's new velocities and positions of the agent and its dependents
    cvy = np.empty((n, g))
    cpx = np.empty((n, g))
    cpy = np.empty((n, g))
    tx = np.empty(g)
    ty = np.empty(g)
    hx = np.empty(side)  # unnormalised velocity along each axis, for a dependent that sees only the agent
    hy = np.empty(side)
    no = np.empty(g)  # the agent's neighbour counts and sums after the step, per candidate
    ni = np.empty(g)
    sax = np.empty(g)
    say = np.empty(g)
    scx = np.empty(g)
    scy = np.empty(g)
    ssx = np.empty(g)
    ssy = np.empty(g)
    rew = np.empty(g)
    dist = np.empty(g)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2 = radii[e, 0] * radii[e, 0]
        ro2 = radii[e, 1] * radii[e, 1]
        _prepare(p, prm, ri2, ro2, nbr, cnt, base)
        _rule_velocity(0, v, v, prm, nbr, cnt, base, rv, e)
        us[0, 0, 0] = rv[e, 0]
        us[0, 0, 1] = rv[e, 1]
        _advance(p, v, prm, nbr, cnt, base, us, ref_pos, ref_vel, acc)
        _observe(ref_pos, ref_vel, 0, 0, ri2, ro2, ref)
        nd = _dependents(prm, nbr, cnt, dep, dlist)

        # Every member moves by at most 1 per axis (a unit velocity, then clipping into the
        # world), so the agent ends in the box lo..hi and a dependent i near p[i].
        p0x = p[0, 0]
        p0y = p[0, 1]
        lox = min(max(p0x - 1.0, 0.0), size)
        hix = min(max(p0x + 1.0, 0.0), size)
        loy = min(max(p0y - 1.0, 0.0), size)
        hiy = min(max(p0y + 1.0, 0.0), size)
        slack = 1e-9 * (1.0 + ro2)  # far above rounding: a member on the boundary is never dropped
        need[0] = True
        for t in range(nd):
            i = dlist[t]
            xi = p[i, 0]
            yi = p[i, 1]
            gx = max(lox - min(max(xi + 1.0, 0.0), size), 0.0, min(max(xi - 1.0, 0.0), size) - hix)
            gy = max(loy - min(max(yi + 1.0, 0.0), size), 0.0, min(max(yi - 1.0, 0.0), size) - hiy)
            reach[i] = gx * gx + gy * gy <= ro2 + slack
            need[i] = reach[i]
        for t in range(nd - 1, -1, -1):
            i = dlist[t]
            if need[i]:
                for q in range(cnt[i]):
                    j = nbr[i, q]
                    if j < i and dep[j]:
                        need[j] = True

        # The members that may be within R_o of the agent after the step: its dependents
        # that can reach it, and the others near the box the agent can reach.
        n_obs = 0
        for j in range(1, n):
            if dep[j]:
                keep = reach[j]
            else:
                gx = max(lox - ref_pos[j, 0, 0], 0.0, ref_pos[j, 0, 0] - hix)
                gy = max(loy - ref_pos[j, 0, 1], 0.0, ref_pos[j, 0, 1] - hiy)
                keep = gx * gx + gy * gy <= ro2 + slack
            if keep:
                olist[n_obs] = j
                n_obs += 1

        for k in range(g):
            ux = _GRID_X[k]
            uy = _GRID_Y[k]
            cvx[0, k] = ux
            cvy[0, k] = uy
            cpx[0, k] = min(max(p0x + ux, 0.0), size)
            cpy[0, k] = min(max(p0y + uy, 0.0), size)
        for t in range(nd):  # dependents only exist in the sequential order: j < i sees new velocities
            i = dlist[t]
            if not need[i]:
                continue
            vx0 = v[i, 0]
            vy0 = v[i, 1]
            c = cnt[i]
            cf = float(c)
            yc = 1.0 / cf
            b0 = base[i, 0]
            b1 = base[i, 1]
            b2 = base[i, 2]
            b3 = base[i, 3]
            xi = p[i, 0]
            yi = p[i, 1]
            only_agent = True
            for q in range(c):
                j = nbr[i, q]
                if 0 < j < i and dep[j]:
                    only_agent = False
                    break
            if only_agent:
                # The agent is nbr[i, 0] (lists ascend); the rest are the same in every candidate.
                for a in range(side):
                    sx = 0.0
                    sy = 0.0
                    sx += _GRID_X[side * a]
                    sy += _GRID_Y[a]
                    for q in range(1, c):
                        j = nbr[i, q]
                        sx += ref_vel[j, 0, 0] if j < i else v[j, 0]
                        sy += ref_vel[j, 0, 1] if j < i else v[j, 1]
                    hx[a] = vx0 + (b0 + al * (_div_count(sx, cf, yc) - vx0) + b2)
                    hy[a] = vy0 + (b1 + al * (_div_count(sy, cf, yc) - vy0) + b3)
                for a in range(side):
                    vx = hx[a]
                    row = side * a
                    for b in range(side):
                        vy = hy[b]
                        norm = math.sqrt(vx * vx + vy * vy)
                        d = norm if norm > 0.0 else 1.0  # a zero vector stays zero
                        nx = vx / d
                        ny = vy / d
                        k = row + b
                        cvx[i, k] = nx
                        cvy[i, k] = ny
                        cpx[i, k] = min(max(xi + nx, 0.0), size)
                        cpy[i, k] = min(max(yi + ny, 0.0), size)
                continue
            # Sum in neighbour order; the constant terms before the first dependent one fold into one.
            started = False
            prex = 0.0
            prey = 0.0
            for q in range(c):
                j = nbr[i, q]
                if j < i and dep[j]:
                    if started:
                        for k in range(g):
                            tx[k] += cvx[j, k]
                            ty[k] += cvy[j, k]
                    else:
                        for k in range(g):
                            tx[k] = prex + cvx[j, k]
                            ty[k] = prey + cvy[j, k]
                        started = True
                else:
                    wx = ref_vel[j, 0, 0] if j < i else v[j, 0]
                    wy = ref_vel[j, 0, 1] if j < i else v[j, 1]
                    if started:
                        for k in range(g):
                            tx[k] += wx
                            ty[k] += wy
                    else:
                        prex += wx
                        prey += wy
            for k in range(g):
                vx = vx0 + (b0 + al * (_div_count(tx[k], cf, yc) - vx0) + b2)
                vy = vy0 + (b1 + al * (_div_count(ty[k], cf, yc) - vy0) + b3)
                norm = math.sqrt(vx * vx + vy * vy)
                d = norm if norm > 0.0 else 1.0  # a zero vector stays zero
                vx = vx / d
                vy = vy / d
                cvx[i, k] = vx
                cvy[i, k] = vy
                cpx[i, k] = min(max(xi + vx, 0.0), size)
                cpy[i, k] = min(max(yi + vy, 0.0), size)

        for k in range(g):
            no[k] = 0.0
            ni[k] = 0.0
            sax[k] = 0.0
            say[k] = 0.0
            scx[k] = 0.0
            scy[k] = 0.0
            ssx[k] = 0.0
            ssy[k] = 0.0
        for t in range(n_obs):  # ascending, as _observe: adding 0.0 for a non-neighbour changes no sum
            j = olist[t]
            if dep[j]:
                for k in range(g):
                    xj = cpx[j, k]
                    yj = cpy[j, k]
                    dx = xj - cpx[0, k]
                    dy = yj - cpy[0, k]
                    d2 = dx * dx + dy * dy
                    o = 1.0 if d2 <= ro2 else 0.0
                    inn = o if d2 <= ri2 else 0.0
                    no[k] += o
                    sax[k] += o * cvx[j, k]
                    say[k] += o * cvy[j, k]
                    scx[k] += o * xj
                    scy[k] += o * yj
                    ni[k] += inn
                    ssx[k] += inn * xj
                    ssy[k] += inn * yj
            else:
                xj = ref_pos[j, 0, 0]
                yj = ref_pos[j, 0, 1]
                wx = ref_vel[j, 0, 0]
                wy = ref_vel[j, 0, 1]
                for k in range(g):
                    dx = xj - cpx[0, k]
                    dy = yj - cpy[0, k]
                    d2 = dx * dx + dy * dy
                    o = 1.0 if d2 <= ro2 else 0.0
                    inn = o if d2 <= ri2 else 0.0
                    no[k] += o
                    sax[k] += o * wx
                    say[k] += o * wy
                    scx[k] += o * xj
                    scy[k] += o * yj
                    ni[k] += inn
                    ssx[k] += inn * xj
                    ssy[k] += inn * yj

        r4 = ref[4]
        r5 = ref[5]
        r6 = ref[6]
        r7 = ref[7]
        r8 = ref[8]
        r9 = ref[9]
        for k in range(g):  # _observe's values, then _reward's sum in the order (a, s, c)
            px = cpx[0, k]
            py = cpy[0, k]
            c_no = no[k]
            c_ni = ni[k]
            some = c_no > 0.0
            d_no = c_no if some else 1.0
            d_ni = c_ni if c_ni > 0.0 else 1.0
            y_no = 1.0 / d_no
            y_ni = 1.0 / d_ni
            a_x = _div_count(sax[k], d_no, y_no)
            a_y = _div_count(say[k], d_no, y_no)
            c_x = _div_count(scx[k], d_no, y_no) - px if some else 0.0
            c_y = _div_count(scy[k], d_no, y_no) - py if some else 0.0
            s_x = px - _div_count(ssx[k], d_ni, y_ni) if c_ni > 0.0 else 0.0
            s_y = py - _div_count(ssy[k], d_ni, y_ni) if c_ni > 0.0 else 0.0
            s = 0.0
            dd = a_x - r4
            s += dd * dd
            dd = a_y - r5
            s += dd * dd
            dd = s_x - r8
            s += dd * dd
            dd = s_y - r9
            s += dd * dd
            dd = c_x - r6
            s += dd * dd
            dd = c_y - r7
            s += dd * dd
            gx = px - half
            gy = py - half
            eps_g = 0.0 if some else -(offset + math.sqrt(gx * gx + gy * gy))
            rew[k] = w_f * _div_count(-s, 6.0, 1.0 / 6.0) + w_g * eps_g
        best = -np.inf
        for k in range(g):
            best = max(best, rew[k])
        best_dist = np.inf
        for k in range(g):
            dist[k] = np.inf
            if rew[k] >= best - TIE_TOL:
                dx = _GRID_X[k] - rv[e, 0]
                dy = _GRID_Y[k] - rv[e, 1]
                dist[k] = math.sqrt(dx * dx + dy * dy)
                best_dist = min(best_dist, dist[k])
        for k in range(g):
            if dist[k] <= best_dist + TIE_TOL:
                out_index[e] = k
                out_vel[e, 0] = _GRID_X[k]
                out_vel[e, 1] = _GRID_Y[k]
                out_reward[e] = rew[k]
                break

        # a* from the same rewards at the nine actions, as label_kernel picks it
        best = -np.inf
        for a in range(N_ACTIONS):
            best = max(best, rew[_ACTION_CELLS[a]])
        best_dist = np.inf
        for a in range(N_ACTIONS):
            dist[a] = np.inf
            if rew[_ACTION_CELLS[a]] >= best - TIE_TOL:
                dx = _ACTIONS[a, 0] - rv[e, 0]
                dy = _ACTIONS[a, 1] - rv[e, 1]
                dist[a] = math.sqrt(dx * dx + dy * dy)
                best_dist = min(best_dist, dist[a])
        for a in range(N_ACTIONS):
            if dist[a] <= best_dist + TIE_TOL:
                astar[e] = a
                break
