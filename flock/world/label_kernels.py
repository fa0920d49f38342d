"""Compiled (numba) expert labels of one learner: a* over the nine actions, a*_c over the 33 x 33 grid.

:func:`label_kernel` steps the nine candidate worlds of each state side by side;
:func:`continuous_label_kernel` scores the 1089 grid velocities without stepping
1089 worlds (see its docstring). Re-exported by :mod:`flock.world.kernels`; built
from :mod:`flock.world.kernel_parts`. This module imports numba; import it lazily.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flock.world.kernel_parts import (
    _ACTION_CELLS,
    _ACTIONS,
    _ALIGNMENT,
    _GRID_X,
    _GRID_Y,
    _GROUPING_OFFSET,
    _SEQUENTIAL,
    _SIZE,
    _W_F,
    _W_G,
    _advance,
    _candidates,
    _div_count,
    _greedy,
    _observe,
    _open_world,
    _reward,
    _scratch,
)
from flock.world.spaces import GRID_SIDE, N_ACTIONS, OBS_DIM


@njit(cache=True, error_model="numpy")
def label_kernel(pos, vel, radii, prm, cand_pos, cand_vel, cand_obs, cand_rew, rv, astar):
    """All nine candidate next worlds of E states, their rewards (E, 9, 3), the Reynolds velocity and a*.

    World e has radii[e] = (inner, outer).
    """
    e_count, n = pos.shape[0], pos.shape[1]
    nbr, cnt, base = _scratch(n)
    n_cand = N_ACTIONS + 1  # the nine actions, then the Reynolds velocity
    us = np.empty((1, n_cand, 2))
    us[0, :N_ACTIONS] = _ACTIONS
    work_pos, work_vel, acc = _candidates(n, n_cand)
    ref_obs = np.empty(OBS_DIM)
    dist = np.empty(N_ACTIONS)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2, ro2 = _open_world(p, v, radii, e, prm, nbr, cnt, base, rv[e : e + 1])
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


# -- a*_c of one learner ------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _members_in_play(p, ref_pos, prm, ro2, nbr, cnt, dep, dlist, reach, need, olist):
    """Which members the agent's velocity can move and which its reward can see; returns (nd, n_obs).

    ``dep``, and ``dlist`` (nd of them, ascending): the dependents, whose new velocity
    depends on the agent's. ``sequential``: boid i's alignment sees the new velocities
    of its neighbours j < i, so i depends on the agent if one of those does (the agent
    itself included); ``synchronous``: no boid does. ``reach``: a dependent that can end
    within R_o of the agent; ``need``: a dependent the reward needs (it can, or a needed
    one sees it). ``olist`` (n_obs, ascending): the members that may be within R_o of the
    agent after the step, its dependents that can reach it and the others near the box
    the agent can reach.
    """
    n = cnt.shape[0]
    size = prm[_SIZE]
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

    # Every member moves by at most 1 per axis (a unit velocity, then clipping into the
    # world), so the agent ends in the box lo..hi and a dependent i near p[i].
    lox = min(max(p[0, 0] - 1.0, 0.0), size)
    hix = min(max(p[0, 0] + 1.0, 0.0), size)
    loy = min(max(p[0, 1] - 1.0, 0.0), size)
    hiy = min(max(p[0, 1] + 1.0, 0.0), size)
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
    return nd, n_obs


@njit(cache=True, error_model="numpy")
def continuous_label_kernel(pos, vel, radii, prm, out_vel, out_index, out_reward, astar, rv):
    """a*_c over the 33 x 33 velocity grid, a* and the Reynolds velocity of E states, in one pass.

    World e has radii[e] = (inner, outer). Writes a*_c's velocity (E, 2), grid index
    (E,) and one-step reward (E,), a* (E,) and the Reynolds velocity (E, 2).

    One world step costs far more than one candidate: the position-only terms are
    shared (:func:`~flock.world.kernel_parts._open_world`), and only the agent's
    dependents (:func:`_members_in_play`) see its new velocity. Every other member
    moves as in the Reynolds world, which is stepped once. For each candidate the
    kernel recomputes the agent and those of its dependents the reward needs
    (vectorised over the 1089 candidates): the ones that can end within R_o of the
    agent, and the ones those see. A dependent whose only dependent neighbour is the
    agent has an unnormalised velocity whose x depends on the agent's x alone (and y
    on y), so it is summed over the 33 values of each axis. Then the agent's
    observation over only the members that can lie within R_o of its new position.
    Every sum runs in ``_advance``'s and ``_observe``'s order and every division by a
    neighbour count is exact (:func:`~flock.world.kernel_parts._div_count`), so the
    rewards equal :func:`label_kernel`'s at the nine actions and a* is the same.
    """
    # One function: its length is its loop body over the 1089 candidates (as helpers, 3 to 7 % slower).
    e_count, n = pos.shape[0], pos.shape[1]
    g = _GRID_X.shape[0]
    side = GRID_SIDE
    size = prm[_SIZE]
    al = prm[_ALIGNMENT]
    half = size / 2.0
    offset = prm[_GROUPING_OFFSET]
    w_f = prm[_W_F]
    w_g = prm[_W_G]
    nbr, cnt, base = _scratch(n)
    us = np.empty((1, 1, 2))
    ref_pos = np.empty((n, 1, 2))
    ref_vel = np.empty((n, 1, 2))
    acc = np.empty((1, 2))
    ref = np.empty(OBS_DIM)
    # the dependents, those that can reach the agent, those the reward needs (see _members_in_play)
    dep, reach, need = np.empty(n, np.bool_), np.empty(n, np.bool_), np.empty(n, np.bool_)
    dlist, olist = np.empty(n, np.int64), np.empty(n, np.int64)
    # candidate k's new velocities and positions of the agent and its dependents
    cvx, cvy, cpx, cpy = np.empty((n, g)), np.empty((n, g)), np.empty((n, g)), np.empty((n, g))
    tx, ty = np.empty(g), np.empty(g)
    # the unnormalised velocity per axis value, of a dependent that sees only the agent
    hx, hy = np.empty(side), np.empty(side)
    # the agent's neighbour counts and sums after the step, per candidate
    no, ni, sax, say = np.empty(g), np.empty(g), np.empty(g), np.empty(g)
    scx, scy, ssx, ssy = np.empty(g), np.empty(g), np.empty(g), np.empty(g)
    rew, dist, act_rew = np.empty(g), np.empty(g), np.empty(N_ACTIONS)
    for e in range(e_count):
        p = pos[e]
        v = vel[e]
        ri2, ro2 = _open_world(p, v, radii, e, prm, nbr, cnt, base, rv[e : e + 1])
        us[0, 0, 0] = rv[e, 0]
        us[0, 0, 1] = rv[e, 1]
        _advance(p, v, prm, nbr, cnt, base, us, ref_pos, ref_vel, acc)
        _observe(ref_pos, ref_vel, 0, 0, ri2, ro2, ref)
        nd, n_obs = _members_in_play(p, ref_pos, prm, ro2, nbr, cnt, dep, dlist, reach, need, olist)

        p0x = p[0, 0]
        p0y = p[0, 1]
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

        r4, r5, r6, r7, r8, r9 = ref[4], ref[5], ref[6], ref[7], ref[8], ref[9]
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
            for dd in (a_x - r4, a_y - r5, s_x - r8, s_y - r9, c_x - r6, c_y - r7):
                s += dd * dd
            gx = px - half
            gy = py - half
            eps_g = 0.0 if some else -(offset + math.sqrt(gx * gx + gy * gy))
            rew[k] = w_f * _div_count(-s, 6.0, 1.0 / 6.0) + w_g * eps_g
        best = _greedy(rew, _GRID_X, _GRID_Y, rv[e, 0], rv[e, 1], dist)
        out_index[e] = best
        out_vel[e, 0] = _GRID_X[best]
        out_vel[e, 1] = _GRID_Y[best]
        out_reward[e] = rew[best]
        for a in range(N_ACTIONS):  # a* from the same rewards at the nine actions, as label_kernel picks it
            act_rew[a] = rew[_ACTION_CELLS[a]]
        astar[e] = _greedy(act_rew, _ACTIONS[:, 0], _ACTIONS[:, 1], rv[e, 0], rv[e, 1], dist)
