"""The pieces every numba kernel of :mod:`flock.world.kernels` is built from.

The config's numbers as one float64 vector (:func:`pack_params`), the opening of
every world (:func:`_open_world`: squared radii, neighbour lists, the
position-only rule terms, the Reynolds velocities), the side-by-side step of K
candidate worlds (:func:`_advance`), one member's observation (:func:`_observe`),
the reward (:func:`_reward`), the greedy choice with its tie-break
(:func:`_greedy`) and an exact division by a neighbour count without dividing
(:func:`_div_count`). No ``fastmath``: results match the numpy reference to rounding.

numba's on-disk cache checks only the file of a cached kernel, so
:mod:`flock.world.kernel_cache` drops every kernel's cache when this module (or another
file the kernels are built from) changes.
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
from flock.world.kernel_cache import drop_stale_cache
from flock.world.sim import TIE_TOL
from flock.world.spaces import ACTIONS, GRID_SIDE, GRID_VELOCITIES, N_ACTIONS

drop_stale_cache()  # before any kernel below loads its compiled code from the cache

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
def _scratch(n):
    """:func:`_open_world`'s scratch for worlds of n members: neighbour lists (N, N), their counts (N,), terms (N, 4)."""
    return np.empty((n, n), np.int64), np.empty(n, np.int64), np.empty((n, 4))


@njit(cache=True, error_model="numpy")
def _candidates(n, k):
    """Scratch for :func:`_advance` over K candidates: positions and velocities (N, K, 2), sums (K, 2)."""
    return np.empty((n, k, 2)), np.empty((n, k, 2)), np.empty((k, 2))


@njit(cache=True, error_model="numpy")
def _open_world(p, v, radii, e, prm, nbr, cnt, base, rv):
    """What every kernel does first in world e (positions p, velocities v, radii[e]); returns (ri2, ro2).

    Fills the neighbour lists within R_o and the position-only rule terms of every
    member, then the Reynolds velocity of members 0..len(rv)-1 into rv (L, 2), from the
    pre-step state. Each pair is visited once; neighbour lists still come out in
    ascending index order, so sums run in the same order as in a plain double loop.
    One function, not a wrapper: a call more per world costs a few percent here.
    """
    ri2 = radii[e, 0] * radii[e, 0]
    ro2 = radii[e, 1] * radii[e, 1]
    n = p.shape[0]
    size, bd = prm[_SIZE], prm[_BORDER_DISTANCE]
    coh, sep, bs = prm[_COHESION], prm[_SEPARATION], prm[_BORDER]
    for i in range(n):
        cnt[i] = 0
        base[i, 0] = 0.0  # centre-of-mass sums, then cohesion + separation
        base[i, 1] = 0.0
        base[i, 2] = 0.0  # separation sums, then border
        base[i, 3] = 0.0
    for i in range(n):
        xi = p[i, 0]
        yi = p[i, 1]
        for j in range(i + 1, n):
            xj = p[j, 0]
            yj = p[j, 1]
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
        xi = p[i, 0]
        yi = p[i, 1]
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
    for m in range(rv.shape[0]):
        _rule_velocity(m, v, v, prm, nbr, cnt, base, rv, m)
    return ri2, ro2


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
def _reynolds_world(p, v, prm, nbr, cnt, base, rv, us, ref_pos, ref_vel, acc):
    """The next world with every learner m < len(rv) at its Reynolds velocity rv[m], into ref_pos and ref_vel
    (N, 1, 2): the reference of every label. ``us`` (L, 1, 2) and ``acc`` (1, 2) are scratch."""
    for m in range(rv.shape[0]):
        us[m, 0, 0] = rv[m, 0]
        us[m, 0, 1] = rv[m, 1]
    _advance(p, v, prm, nbr, cnt, base, us, ref_pos, ref_vel, acc)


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


@njit(inline="always", error_model="numpy")
def _greedy(rew, vx, vy, rvx, rvy, dist):
    """Index of the best of ``rew`` (C,); ties within TIE_TOL go to the velocity (vx[c], vy[c]) nearest
    the Reynolds velocity (rvx, rvy), then to the lowest index (a* and a*_c). ``dist`` is (C,) scratch.

    Inlined into each kernel, where the grid's velocities are constants: as a call, a*_c ran slower.
    """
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
