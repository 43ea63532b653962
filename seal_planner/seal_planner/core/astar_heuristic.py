"""Closed forms of the kinodynamic A* front end for a double integrator: the heuristic (the optimal
cost to rest at the goal, with its time) and the analytic shot (the minimum-energy cubic to the goal).

``J(T) = 12 |dp|^2 / T^3 - 12 v.dp / T^2 + 4 |v|^2 / T + rho T`` (:mod:`seal_planner.core.kinodynamic_astar`,
"Cost and heuristic"); its stationary points are the roots of a depressed quartic
(:mod:`seal_planner.core.quartic`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .quartic import _quartic_real_roots


@njit(cache=True)
def _heuristic_cost(t, dd, vd, vv, rho):
    return 12.0 * dd / (t * t * t) - 12.0 * vd / (t * t) + 4.0 * vv / t + rho * t


@njit(cache=True)
def _heuristic(px, py, pz, vx, vy, vz, gx, gy, gz, rho, v_max, length=0.0):
    """(h, T*) of the module docstring: min over T of J(T) for the double integrator to rest at the goal.

    length [m]: a lower bound on the remaining path length (the guide's obstacle-aware distance);
    when it exceeds ``|dp|`` the goal offset is stretched to that length in its own direction
    (``dp <- dp * length / |dp|``) in ``J`` and in ``T_min``.
    """
    dx, dy, dz = gx - px, gy - py, gz - pz
    dd = dx * dx + dy * dy + dz * dz
    vd = vx * dx + vy * dy + vz * dz
    vv = vx * vx + vy * vy + vz * vz
    dist = math.sqrt(dd)
    if length > dist and dist > 0.0:
        # the path must be longer than the straight line: stretch dp to that length (same direction)
        sc = length / dist
        dd *= sc * sc
        vd *= sc
        dist = length
    t_min = dist / v_max
    if dd == 0.0 and vv == 0.0:
        return 0.0, 0.0
    n, r0, r1, r2, r3 = _quartic_real_roots(-4.0 * vv / rho, 24.0 * vd / rho, -36.0 * dd / rho)
    best = math.inf
    best_t = t_min
    if t_min > 0.0:
        best = _heuristic_cost(t_min, dd, vd, vv, rho)
    for i in range(n):
        t = r0 if i == 0 else (r1 if i == 1 else (r2 if i == 2 else r3))
        if t > 0.0 and t >= t_min:
            cost = _heuristic_cost(t, dd, vd, vv, rho)
            if cost < best:
                best = cost
                best_t = t
    if best == math.inf:  # only when t_min == 0 and no positive root: standing at the goal, moving
        best_t = 1e-3
        best = 12.0 * dd / best_t**3 - 12.0 * vd / best_t**2 + 4.0 * vv / best_t + rho * best_t
    return best, best_t


def heuristic(p, v, goal, rho: float, v_max: float, length: float = 0.0):
    """Heuristic cost and its optimal time ``(h, T*)`` from state (p, v) to rest at ``goal``."""
    p, v, goal = (np.asarray(x, float) for x in (p, v, goal))
    return _heuristic(p[0], p[1], p[2], v[0], v[1], v[2], goal[0], goal[1], goal[2], float(rho), float(v_max),
                      float(length))


@njit(cache=True)
def _shot_coefficients(p0, v0, p1, T, out):
    """Ascending coefficients (4, 3) of the minimum-energy cubic from (p0, v0) to (p1, 0) in time T."""
    for a in range(3):
        dp = p1[a] - p0[a] - v0[a] * T
        dv = -v0[a]
        alpha = (-12.0 * dp + 6.0 * T * dv) / (T * T * T)  # third derivative
        beta = (6.0 * T * dp - 2.0 * T * T * dv) / (T * T * T)  # acceleration at 0
        out[0, a] = p0[a]
        out[1, a] = v0[a]
        out[2, a] = beta / 2.0
        out[3, a] = alpha / 6.0


def shot_coefficients(p0, v0, p1, T: float) -> np.ndarray:
    """The analytic shot: ascending coefficients (4, 3) from (p0, v0) to rest at p1 in T [s]."""
    out = np.zeros((4, 3))
    _shot_coefficients(np.asarray(p0, float), np.asarray(v0, float), np.asarray(p1, float), float(T), out)
    return out
