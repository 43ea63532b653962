"""The compiled search of the kinodynamic A* front end (:mod:`seal_planner.core.kinodynamic_astar`
describes the algorithm): node expansion in chunks (:func:`_search_chunk`), the collision check of a
primitive and of the analytic shot (sphere tracing on the ESDF and against the moving obstacles), the
node-cell key, and the guide's re-ranking of the open set.

Storage (preallocated by ``KinodynamicAstar``): node floats ``nf (max_nodes, _N_COLS)`` and ints
``ni (max_nodes, 3)`` [parent, closed, cell key], the open-set heap (:mod:`astar_heap`), the cell hash
table (:mod:`astar_table`), counters ``cnt`` (``_C_*``) and the parameter vector ``prm`` (``_P_*``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .astar_guide import _guide_length
from .astar_heap import heap_pop, heap_push, sift_down
from .astar_heuristic import _heuristic, _shot_coefficients
from .astar_table import table_find
from .esdf import trilinear_distance
from .moving_obstacle import min_surface_distance

# params layout (float64): see _pack_params
_P_VMAX, _P_AMAX, _P_RHO, _P_LAM, _P_RES, _P_SHOT, _P_HOR, _P_STEP, _P_CLEAR = range(9)
_P_GOAL, _P_START, _P_BMIN, _P_BMAX = 9, 12, 15, 18
_P_DYN, _P_VOBS = 21, 22
_P_N = 23
# node float columns (time: of the node's arrival, from the search start; dynamic floor: smallest moving-obstacle distance of the path)
_N_P, _N_V, _N_A, _N_TAU, _N_G, _N_F, _N_FLOOR, _N_T, _N_DFLOOR = 0, 3, 6, 9, 10, 11, 12, 13, 14
_N_COLS = 15
# counters
_C_NODES, _C_HEAP, _C_EXP, _C_STAMP, _C_RESULT = range(5)
# chunk return codes
_CONTINUE, _GOAL, _HORIZON, _EMPTY, _FULL = range(5)


@njit(cache=True)
def _inside(px, py, pz, prm):
    return (prm[_P_BMIN] <= px <= prm[_P_BMAX] and prm[_P_BMIN + 1] <= py <= prm[_P_BMAX + 1]
            and prm[_P_BMIN + 2] <= pz <= prm[_P_BMAX + 2])


_LIPSCHITZ = math.sqrt(3.0)  # bound on |grad d| of the trilinear ESDF (each axis slope <= 1)


@njit(cache=True)
def _primitive_min_distance(grid, origin, res, p, v, a, tau, speed_max, floor, prm, obs, otmax, t_node, dfloor):
    """Smallest ESDF and moving-obstacle distances met along a primitive (sphere tracing).

    Returns ``(d_static, d_moving)``; ``d_static = -inf`` as soon as a sample is out of the map,
    below ``floor`` (ESDF) or below ``dfloor`` (moving obstacles at the sample's time
    ``t_node + t``). Samples start at t = 0 and advance by the path length
    ``max(check_step, (d - floor) / L)`` (``L = sqrt(3)`` bounds the slope of the trilinear field)
    and, with moving obstacles, by at most ``max(check_step, d_moving - dfloor)`` of relative
    motion (speed bound plus the fastest obstacle's speed), so between samples both distances stay
    above their floors except within ``check_step`` of a sample; the end point is always checked.
    """
    dmin = math.inf
    ddmin = math.inf
    step = prm[_P_STEP]
    vobs = prm[_P_VOBS]
    nobs = obs.shape[0]
    if nobs > 0:
        # every mover farther than the relative motion within tau can cover: no sample can come
        # below the full dynamic clearance, skip the per-sample checks (the floor stays exact)
        dd0 = min_surface_distance(obs, otmax, p[0], p[1], p[2], t_node)
        if dd0 - (speed_max + vobs) * tau > max(prm[_P_DYN], dfloor):
            nobs = 0
            ddmin = prm[_P_DYN]
    t = 0.0
    while True:
        x = p[0] + v[0] * t + 0.5 * a[0] * t * t
        y = p[1] + v[1] * t + 0.5 * a[1] * t * t
        z = p[2] + v[2] * t + 0.5 * a[2] * t * t
        if not _inside(x, y, z, prm):
            return -math.inf, ddmin
        d = trilinear_distance(grid, origin, res, x, y, z)
        if d < floor:
            return -math.inf, ddmin
        if d < dmin:
            dmin = d
        dd = math.inf
        if nobs > 0:
            dd = min_surface_distance(obs, otmax, x, y, z, t_node + t)
            if dd < dfloor:
                return -math.inf, dd
            if dd < ddmin:
                ddmin = dd
        if t >= tau:
            return dmin, ddmin
        dt = tau if speed_max <= 0.0 else max(step, (d - floor) / _LIPSCHITZ) / speed_max
        if dd < math.inf and speed_max + vobs > 0.0:
            dt = min(dt, max(step, dd - dfloor) / (speed_max + vobs))
        t = min(tau, t + dt)


@njit(cache=True)
def _try_shot(grid, origin, res, p, v, prm, floor, T0, coef, obs, otmax, t_node, dfloor):
    """Check the analytic shot (cubic) from (p, v) for T0, 1.3 T0, 1.7 T0; returns the T that passes or -1.

    With moving obstacles the samples are also checked against them at ``t_node + t`` (``dfloor``)."""
    goal = prm[_P_GOAL:_P_GOAL + 3]
    v_max = prm[_P_VMAX]
    a_max = prm[_P_AMAX]
    v_lim = max(v_max, math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
    for factor in (1.0, 1.3, 1.7):
        T = T0 * factor
        if T <= 0.0:
            continue
        _shot_coefficients(p, v, goal, T, coef)
        a0 = 0.0
        a1 = 0.0
        for ax in range(3):
            acc0 = 2.0 * coef[2, ax]
            acc1 = 2.0 * coef[2, ax] + 6.0 * coef[3, ax] * T
            a0 += acc0 * acc0
            a1 += acc1 * acc1
        if max(a0, a1) > a_max * a_max * (1.0 + 1e-9):
            continue
        # bound on the speed along the cubic (for the step in time)
        vb = 0.0
        jb = 0.0
        ab = 0.0
        for ax in range(3):
            vb += v[ax] * v[ax]
            ab += (2.0 * coef[2, ax]) ** 2
            jb += (6.0 * coef[3, ax]) ** 2
        smax = max(math.sqrt(vb) + math.sqrt(ab) * T + 0.5 * math.sqrt(jb) * T * T, 1e-9)
        dt_check = prm[_P_STEP] / smax  # speed-limit samples: at most check_step apart
        ok = True
        t = 0.0
        t_speed = 0.0
        while True:
            x = coef[0, 0] + t * (coef[1, 0] + t * (coef[2, 0] + t * coef[3, 0]))
            y = coef[0, 1] + t * (coef[1, 1] + t * (coef[2, 1] + t * coef[3, 1]))
            z = coef[0, 2] + t * (coef[1, 2] + t * (coef[2, 2] + t * coef[3, 2]))
            if not _inside(x, y, z, prm):
                ok = False
                break
            d = trilinear_distance(grid, origin, res, x, y, z)
            if d < floor:
                ok = False
                break
            dt = max(prm[_P_STEP], (d - floor) / _LIPSCHITZ) / smax
            if obs.shape[0] > 0:
                dd = min_surface_distance(obs, otmax, x, y, z, t_node + t)
                if dd < dfloor:
                    ok = False
                    break
                if dd < math.inf:
                    dt = min(dt, max(prm[_P_STEP], dd - dfloor) / (smax + prm[_P_VOBS]))
            if t >= T:
                break
            t = min(T, t + dt)
        while ok and t_speed <= T:
            vx = coef[1, 0] + t_speed * (2.0 * coef[2, 0] + 3.0 * t_speed * coef[3, 0])
            vy = coef[1, 1] + t_speed * (2.0 * coef[2, 1] + 3.0 * t_speed * coef[3, 1])
            vz = coef[1, 2] + t_speed * (2.0 * coef[2, 2] + 3.0 * t_speed * coef[3, 2])
            if vx * vx + vy * vy + vz * vz > v_lim * v_lim * (1.0 + 1e-9):
                ok = False
            t_speed += dt_check
        if ok:
            return T
    return -1.0


@njit(cache=True)
def _cell_key(x, y, z, prm, dims):
    res = prm[_P_RES]
    ix = int(math.floor((x - prm[_P_BMIN]) / res))
    iy = int(math.floor((y - prm[_P_BMIN + 1]) / res))
    iz = int(math.floor((z - prm[_P_BMIN + 2]) / res))
    return (ix * dims[1] + iy) * dims[2] + iz


@njit(cache=True)
def _search_chunk(grid, origin, res, prm, dims, inputs, taus, start_acc, nf, ni, hf, hi, keys, vals, stamps, cnt,
                  shot_coef, shot_T, limit, guide, gprm, obs, otmax):
    """Expand up to ``limit`` nodes; returns a chunk code (_CONTINUE, _GOAL, _HORIZON, _EMPTY, _FULL)."""
    stamp = cnt[_C_STAMP]
    goal = prm[_P_GOAL:_P_GOAL + 3]
    start = prm[_P_START:_P_START + 3]
    v_max = prm[_P_VMAX]
    rho = prm[_P_RHO]
    lam = prm[_P_LAM]
    clearance = prm[_P_CLEAR]
    cap = nf.shape[0]
    p1 = np.empty(3)
    v1 = np.empty(3)
    a = np.empty(3)
    done = 0
    n_inputs = inputs.shape[0]
    while done < limit:
        if cnt[_C_HEAP] == 0:
            return _EMPTY
        f, n = heap_pop(hf, hi, cnt[_C_HEAP])
        cnt[_C_HEAP] -= 1
        if ni[n, 1] == 1 or f != nf[n, _N_F]:
            continue  # closed already, or a stale heap entry
        ni[n, 1] = 1
        cnt[_C_EXP] += 1
        done += 1
        p = nf[n, _N_P:_N_P + 3]
        v = nf[n, _N_V:_N_V + 3]
        floor = nf[n, _N_FLOOR]
        dfloor = nf[n, _N_DFLOOR]
        t_node = nf[n, _N_T]
        dgx, dgy, dgz = goal[0] - p[0], goal[1] - p[1], goal[2] - p[2]
        if math.sqrt(dgx * dgx + dgy * dgy + dgz * dgz) <= prm[_P_SHOT]:
            h, T0 = _heuristic(p[0], p[1], p[2], v[0], v[1], v[2], goal[0], goal[1], goal[2], rho, v_max)
            T = _try_shot(grid, origin, res, p, v, prm, floor, T0, shot_coef, obs, otmax, t_node, dfloor)
            if T > 0.0:
                shot_T[0] = T
                cnt[_C_RESULT] = n
                return _GOAL
        dsx, dsy, dsz = p[0] - start[0], p[1] - start[1], p[2] - start[2]
        if math.sqrt(dsx * dsx + dsy * dsy + dsz * dsz) >= prm[_P_HOR]:
            cnt[_C_RESULT] = n
            return _HORIZON
        speed0 = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        parent_key = ni[n, 2]
        extra = 1 if n == 0 else 0  # the start acceleration on the first expansion
        for ii in range(n_inputs + extra):
            if ii < n_inputs:
                a[0], a[1], a[2] = inputs[ii, 0], inputs[ii, 1], inputs[ii, 2]
            else:
                a[0], a[1], a[2] = start_acc[0], start_acc[1], start_acc[2]
            aa = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
            for ti in range(taus.shape[0]):
                tau = taus[ti]
                for ax in range(3):
                    v1[ax] = v[ax] + a[ax] * tau
                    p1[ax] = p[ax] + v[ax] * tau + 0.5 * a[ax] * tau * tau
                speed1 = math.sqrt(v1[0] * v1[0] + v1[1] * v1[1] + v1[2] * v1[2])
                if speed1 > v_max * (1.0 + 1e-9) and not speed1 < speed0:
                    continue
                if not _inside(p1[0], p1[1], p1[2], prm):
                    continue
                key = _cell_key(p1[0], p1[1], p1[2], prm, dims)
                if key == parent_key:
                    continue
                slot = table_find(keys, vals, stamps, stamp, key)
                existing = vals[slot] if slot >= 0 else -1
                if existing >= 0 and ni[existing, 1] == 1:
                    continue
                g1 = nf[n, _N_G] + (aa + rho) * tau
                if existing >= 0 and g1 >= nf[existing, _N_G]:
                    continue
                dmin, ddmin = _primitive_min_distance(grid, origin, res, p, v, a, tau, max(speed0, speed1), floor, prm,
                                                      obs, otmax, t_node, dfloor)
                if dmin == -math.inf:
                    continue
                glen = _guide_length(guide, gprm, p1[0], p1[1], p1[2])
                h1, _ = _heuristic(p1[0], p1[1], p1[2], v1[0], v1[1], v1[2], goal[0], goal[1], goal[2], rho, v_max, glen)
                f1 = g1 + lam * h1
                if existing >= 0:
                    m = existing
                else:
                    m = cnt[_C_NODES]
                    if m >= cap:
                        return _FULL
                    cnt[_C_NODES] = m + 1
                    s = -slot - 1
                    keys[s] = key
                    vals[s] = m
                    stamps[s] = stamp
                for ax in range(3):
                    nf[m, _N_P + ax] = p1[ax]
                    nf[m, _N_V + ax] = v1[ax]
                    nf[m, _N_A + ax] = a[ax]
                nf[m, _N_TAU] = tau
                nf[m, _N_G] = g1
                nf[m, _N_F] = f1
                nf[m, _N_FLOOR] = min(clearance, dmin)
                nf[m, _N_T] = t_node + tau
                nf[m, _N_DFLOOR] = min(prm[_P_DYN], ddmin)
                ni[m, 0] = n
                ni[m, 1] = 0
                ni[m, 2] = key
                size = heap_push(hf, hi, cnt[_C_HEAP], f1, m)
                if size < 0:
                    return _FULL
                cnt[_C_HEAP] = size
    return _CONTINUE


@njit(cache=True)
def _rekey_open_set(nf, hf, hi, cnt, guide, gprm, goal, rho, v_max, lam):
    """Recompute f = g + lambda h with the guide for every live open entry and rebuild the heap."""
    size = cnt[_C_HEAP]
    m = 0
    for e in range(size):
        n = hi[e]
        if hf[e] != nf[n, _N_F]:
            continue  # stale entry
        glen = _guide_length(guide, gprm, nf[n, 0], nf[n, 1], nf[n, 2])
        h, _ = _heuristic(nf[n, 0], nf[n, 1], nf[n, 2], nf[n, 3], nf[n, 4], nf[n, 5], goal[0], goal[1], goal[2],
                          rho, v_max, glen)
        f = nf[n, _N_G] + lam * h
        nf[n, _N_F] = f
        hf[m] = f
        hi[m] = n
        m += 1
    cnt[_C_HEAP] = m
    for start in range(m // 2 - 1, -1, -1):  # heapify
        sift_down(hf, hi, start, m)
