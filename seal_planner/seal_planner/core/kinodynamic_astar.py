"""Kinodynamic A* front end (Fast-Planner style) on the ESDF: the seed path of the MINCO optimiser.

Search space
    States are position and velocity ``(p, v)`` (world ENU, m and m/s) of a double integrator.
    A node is expanded with every constant acceleration ``a`` of a grid (``acceleration_samples``
    levels per axis in ``[-a_max, a_max]``, only those with ``|a| <= a_max``) applied for each of
    ``primitive_durations`` [s]: ``p(t) = p + v t + a t^2 / 2``, ``v(t) = v + a t``. The first
    expansion also tries the start acceleration (clipped to ``a_max``) so the path can continue
    the current motion. A primitive is kept if its end speed is ``<= v_max`` (the speed along a
    primitive is convex in time, so the end points bound it; from a start faster than ``v_max``
    any slower end speed is accepted) and it stays in the map with ESDF distance ``>= clearance``.
    The collision check sphere-traces the primitive: from a sample with distance ``d`` it advances
    by the path length ``max(check_step, (d - clearance) / sqrt(3))`` (``sqrt(3)`` bounds the slope
    of the trilinear field), so the distance is guaranteed above the clearance between samples
    far from obstacles, and near them the samples are at most ``check_step`` apart (the field may
    dip by at most ``sqrt(3) check_step / 2`` between two such samples); end points are checked.
    Nodes are merged by position cell (``resolution`` m, a coarse hash of the state): a cell
    keeps the cheapest arrival; children in the parent's cell are dropped (as in Fast-Planner).
    Merging makes the search incomplete in tight gaps, so when the open set runs dry, or the first
    search has used its share ``first_search_share`` of ``max_expansions``, it is repeated once
    with cells of half the size (with the rest of the budget) before ``no_path`` /
    ``budget_exhausted``.

Moving obstacles
    With ``obstacles`` (vertical cylinders predicted with constant velocity, as the optimiser
    sees them) every node carries its arrival time, and every sample of a primitive or of the
    shot at time ``t`` must stay ``dyn_clearance`` from each cylinder's surface (the capsule distance
    of :mod:`moving_obstacle`) while ``t`` is within that obstacle's prediction.
    So the seed already passes a mover on one side (a head-on encounter gets its symmetry broken
    by the search, not by the optimiser's gradient, which points along the axis). As with the
    static floor, a start already closer than ``dyn_clearance`` only requires the path never to
    get closer than at the start. Node merging ignores time (a later arrival in a cell may be
    lost), so with movers the search is a heuristic, like the merging itself.

Cost and heuristic
    ``g = sum (|a|^2 + rho) tau`` (control energy plus ``rho`` times duration, ``rho = time_weight``).
    The heuristic is the closed-form optimum of the same cost for an unconstrained double
    integrator from ``(p, v)`` to rest at the goal: with ``dp = goal - p``,
    ``J(T) = 12 |dp|^2 / T^3 - 12 v.dp / T^2 + 4 |v|^2 / T + rho T``; ``dJ/dT = 0`` is the
    depressed quartic ``rho T^4 - 4 |v|^2 T^2 + 24 (v.dp) T - 36 |dp|^2 = 0``, solved in closed
    form (Ferrari: resolvent cubic + two quadratics, Newton-polished, :func:`quartic_real_roots`);
    ``h = min J(T)`` over its positive roots not below ``T_min = |dp| / v_max`` (and ``T_min``
    itself). Nodes are ordered by ``f = g + lambda_heuristic * h`` (``lambda > 1`` trades
    optimality for speed, as Fast-Planner's ``lambda_heu``).

Obstacle-aware guide (local minima, long walls, U-traps)
    The straight-line heuristic makes A* flood the basin in front of a wall. If the search has
    not finished after ``guide_after_expansions`` expansions, the open set is re-ranked (and the
    search goes on) with a guide: a 26-connected breadth-first distance-to-goal on a coarse grid
    (``guide_resolution``; a cell is free when the ESDF at its centre is ``>= clearance - half its
    diagonal``, so no admissible point is cut off), cached per map, goal cell and clearance.
    Where the guide's length (minus one cell diagonal) exceeds the straight line, the heuristic is
    evaluated as if the goal lay that far away in the same direction (``dp`` stretched to
    ``L_guide``); unreachable cells get a huge length. The guide costs a few ms on a
    40 x 20 x 4 m map at 0.5 m; it matters for walls and U-traps (a U-trap test: 1022 -> 413
    expansions), hardly in open forests.

Analytic shot
    When a popped node lies within ``shot_distance`` of the goal, the minimum-energy cubic to
    rest at the goal in the heuristic's optimal time ``T*`` (then ``1.3 T*``, ``1.7 T*`` if limits
    fail) is checked: ESDF distance ``>= clearance`` and speed ``<= v_max`` at samples spaced
    ``<= check_step``, and ``|a| <= a_max`` at both ends (``a`` is affine in time, so its norm
    peaks at an end). A successful shot ends the search with ``reached_goal = True``.

Local horizon
    ``horizon`` [m] (``inf`` = the whole map): the first popped node at least that far from the
    start ends the search with ``status = "success"``, ``reached_goal = False`` and the path to
    that node (the best-ranked node at the horizon). With ``inf`` the search covers the whole
    known map, which the replanner needs to get around long walls and U-traps.

Start inside the clearance
    A start closer than ``clearance`` to an obstacle (a gust pushed the vehicle) is not a
    failure: each node carries a floor, the smallest distance its path came to obstacles
    (capped at ``clearance``), and a child must stay at or above its parent's floor. So the path
    never gets closer to obstacles than the start was and regains full clearance once it has it.
    A start with distance ``< min_start_distance`` (default 0: the centre inside an obstacle)
    or outside the map is ``start_in_collision``.

Unreachable goals
    When the guide is built (after ``guide_after_expansions``, or at once) and its breadth-first
    search from the goal does not reach the start's cell, no path can exist (every admissible point
    lies in a free guide cell, and a continuous path crosses 26-connected cells): the search stops
    at once with ``no_path`` and ``unreachable = True``. Only claimed when the start itself has the
    full clearance.

Failures are results, not exceptions: ``start_in_collision``, ``goal_in_collision``,
``goal_outside_map``, ``no_path`` (the reachable region is exhausted), ``budget_exhausted``
(``max_expansions``, ``time_budget`` or ``max_nodes`` hit). Non-finite or malformed inputs raise
``ValueError`` up front. The search kernel is ``@njit`` and runs in chunks of expansions so the
wall-clock budget is checked between chunks. One instance reuses its node storage: do not run
two searches on one instance at the same time.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numba import njit
from seal_msgs_py.params import param
from seal_msgs_py.trajectory import Trajectory

from .esdf import Esdf, trilinear_distance
from .moving_obstacle import OBS_COLUMNS, min_surface_distance

__all__ = ["AstarConfig", "AstarResult", "KinodynamicAstar", "heuristic", "quartic_real_roots", "shot_coefficients"]


@dataclass(kw_only=True)
class AstarConfig:
    """Kinodynamic A* parameters (``astar`` section of the planner YAML)."""

    MOVED_KEYS: ClassVar[dict[str, str]] = {
        "time_budget_ms": "the budget is 'time_budget' in seconds like every duration (100 ms: time_budget: 0.1)"}

    v_max: float = param(3.0, unit="m/s", gt=0.0, hi=30.0, doc="speed limit |v|")
    a_max: float = param(6.0, unit="m/s^2", gt=0.0, hi=50.0, doc="acceleration limit |a| (inputs and shot)")
    primitive_durations: list[float] = param([1.0, 0.5], unit="s", gt=0.0, hi=10.0, doc="durations of the motion primitives")
    acceleration_samples: int = param(5, lo=2, hi=11, doc="acceleration levels per axis in [-a_max, a_max]")
    resolution: float = param(0.35, unit="m", gt=0.0, hi=10.0, doc="position cell of the node hash")
    time_weight: float = param(10.0, unit="m^2/s^4", gt=0.0, hi=1e4, doc="rho: weight of time against |a|^2 in g and h")
    lambda_heuristic: float = param(5.0, unit="", gt=0.0, hi=1000.0, doc="heuristic weight (> 1: greedier, faster)")
    shot_distance: float = param(8.0, unit="m", lo=0.0, allow_inf=True,
                                 hi=1000.0, doc="try the analytic shot from popped nodes this close to the goal")
    horizon: float = param(math.inf, unit="m", gt=0.0, allow_inf=True,
                           hi=1000.0, doc="local horizon: stop at the first node this far from the start (inf = whole map)")
    check_step: float = param(0.1, unit="m", gt=0.0, hi=10.0, doc="largest spacing of the collision samples along a path")
    max_expansions: int = param(20000, lo=1, hi=10_000_000, doc="expansion budget (both searches together)")
    first_search_share: float = param(0.5, gt=0.0, hi=1.0, doc="share of max_expansions the first search may use; "
                                      "the rest is for the half-resolution retry")
    time_budget: float = param(0.05, unit="s", gt=0.0, allow_inf=True, hi=10.0, doc="wall-clock budget of one search")
    max_nodes: int = param(100000, lo=16, hi=10_000_000, doc="node storage (allocated once per instance)")
    min_start_distance: float = param(0.0, unit="m", lo=0.0, hi=10.0, doc="start closer than this to obstacles -> start_in_collision")
    output_dt: float = param(0.1, unit="s", gt=0.0, hi=10.0, doc="time step of the sampled path in the result")
    guide_after_expansions: int = param(150, lo=0, hi=10_000_000, doc="switch to the obstacle-aware guide after this many "
                                        "expansions (0: always guide; >= max_expansions: never)")
    guide_resolution: float = param(0.5, unit="m", gt=0.0, hi=10.0, doc="cell of the guide's coarse search grid")


@dataclass
class AstarResult:
    """Outcome of :meth:`KinodynamicAstar.search`.

    status: "success" | "start_in_collision" | "goal_in_collision" | "goal_outside_map" | "no_path" |
    "budget_exhausted"; reached_goal: the path ends at the goal at rest (False when the horizon
    stopped it short, and on failure). positions, velocities, accelerations (N, 3) [m, m/s, m/s^2]
    world and times (N,) [s from the start], sampled every ``output_dt`` (end point included;
    N = 0 on failure). durations (M,) [s] and coeffs (M, 4, 3) are the exact path: quadratic
    primitives and the cubic shot, ascending powers. expanded: nodes expanded; elapsed_ms: wall time.
    """

    status: str
    reached_goal: bool = False
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    accelerations: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    durations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    coeffs: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 3)))
    expanded: int = 0
    elapsed_ms: float = 0.0
    message: str = ""
    unreachable: bool = False

    @property
    def success(self) -> bool:
        return self.status == "success"

    @property
    def duration(self) -> float:
        """Total duration [s] of the path."""
        return float(np.sum(self.durations))

    def trajectory(self, t0: float = 0.0, yaw: float = 0.0) -> Trajectory:
        """The path as a :class:`seal_msgs_py.trajectory.Trajectory` starting at absolute time ``t0``."""
        if self.durations.size == 0:
            raise ValueError(f"no path ({self.status}: {self.message})")
        return Trajectory(durations=self.durations, coeffs=self.coeffs, t0=t0, yaw=yaw)


# --------------------------------------------------------------------------- closed-form pieces
@njit(cache=True)
def _cubic_largest_real_root(b, c, d):
    """Largest real root of x^3 + b x^2 + c x + d (Cardano / trigonometric form)."""
    p = c - b * b / 3.0
    q = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d
    shift = -b / 3.0
    disc = q * q / 4.0 + p * p * p / 27.0
    if disc > 0.0:
        s = math.sqrt(disc)
        u = -q / 2.0 + s
        w = -q / 2.0 - s
        return math.copysign(abs(u) ** (1.0 / 3.0), u) + math.copysign(abs(w) ** (1.0 / 3.0), w) + shift
    if p == 0.0:
        return shift
    r = 2.0 * math.sqrt(-p / 3.0)
    arg = min(1.0, max(-1.0, 3.0 * q / (p * r)))
    return r * math.cos(math.acos(arg) / 3.0) + shift  # k = 0 is the largest of the three


@njit(cache=True)
def _newton_quartic(x, p, q, r):
    for _ in range(4):
        f = ((x * x + p) * x + q) * x + r
        df = (4.0 * x * x + 2.0 * p) * x + q
        if df == 0.0:
            break
        x -= f / df
    return x


@njit(cache=True)
def _quadratic_pair(b, c):
    """Real roots of x^2 + b x + c: (ok, x1, x2)."""
    disc = b * b - 4.0 * c
    if disc < 0.0:
        return False, math.nan, math.nan
    sd = math.sqrt(disc)
    return True, (-b + sd) / 2.0, (-b - sd) / 2.0


@njit(cache=True)
def _quartic_real_roots(p, q, r):
    """Real roots of the depressed quartic x^4 + p x^2 + q x + r (Ferrari), Newton-polished.

    Returns ``(n, x0, x1, x2, x3)``: the count and the roots, the first ``n`` valid (the rest NaN).
    """
    x0 = x1 = x2 = x3 = math.nan
    n = 0
    scale = max(1.0, abs(p), math.sqrt(abs(r)))
    if abs(q) <= 1e-14 * scale * math.sqrt(scale):
        # biquadratic: y^2 + p y + r = 0, x = +-sqrt(y)
        ok, y1, y2 = _quadratic_pair(p, r)
        if ok:
            if y1 >= 0.0:
                x0, x1 = math.sqrt(y1), -math.sqrt(y1)
                n = 2
            if y2 >= 0.0:
                if n == 0:
                    x0, x1 = math.sqrt(y2), -math.sqrt(y2)
                else:
                    x2, x3 = math.sqrt(y2), -math.sqrt(y2)
                n += 2
    else:
        # the resolvent cubic m^3 + p m^2 + (p^2/4 - r) m - q^2/8 = 0 has a root m > 0 (q != 0)
        c1 = p * p / 4.0 - r
        c0 = -q * q / 8.0
        m = _cubic_largest_real_root(p, c1, c0)
        for _ in range(3):  # polish m
            fm = ((m + p) * m + c1) * m + c0
            dfm = (3.0 * m + 2.0 * p) * m + c1
            if dfm != 0.0:
                m -= fm / dfm
        if m > 0.0:
            s2m = math.sqrt(2.0 * m)
            # x^2 +- s2m x + (p/2 + m -+ q / (2 s2m)) = 0
            ok1, a1, a2 = _quadratic_pair(s2m, p / 2.0 + m - q / (2.0 * s2m))
            ok2, b1, b2 = _quadratic_pair(-s2m, p / 2.0 + m + q / (2.0 * s2m))
            if ok1:
                x0, x1 = a1, a2
                n = 2
            if ok2:
                if n == 0:
                    x0, x1 = b1, b2
                else:
                    x2, x3 = b1, b2
                n += 2
    if n >= 2:
        x0 = _newton_quartic(x0, p, q, r)
        x1 = _newton_quartic(x1, p, q, r)
    if n >= 4:
        x2 = _newton_quartic(x2, p, q, r)
        x3 = _newton_quartic(x3, p, q, r)
    return n, x0, x1, x2, x3


@njit(cache=True)
def _heuristic_cost(t, dd, vd, vv, rho):
    return 12.0 * dd / (t * t * t) - 12.0 * vd / (t * t) + 4.0 * vv / t + rho * t


def quartic_real_roots(p: float, q: float, r: float) -> np.ndarray:
    """Real roots (sorted) of ``x^4 + p x^2 + q x + r`` by the closed form used in the heuristic."""
    res = _quartic_real_roots(float(p), float(q), float(r))
    return np.sort(np.array(res[1:1 + res[0]], dtype=float))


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


# --------------------------------------------------------------------------- obstacle-aware guide
@njit(cache=True)
def guide_distance(free, goal_idx, cell):
    """Breadth-first 26-connected distance [m] (steps x ``cell``) from every cell of ``free`` to ``goal_idx``.

    Every move (face, edge or corner neighbour) costs one cell, so the value is a Chebyshev
    geodesic: never more than the Euclidean length of the shortest free path, and longer than
    the straight line where walls force a detour. Blocked or unreachable cells get ``inf``.
    A FIFO queue, no heap: O(cells).
    """
    nx, ny, nz = free.shape
    dist = np.full((nx, ny, nz), np.inf)
    queue = np.empty(nx * ny * nz, dtype=np.int64)
    gi, gj, gk = goal_idx[0], goal_idx[1], goal_idx[2]
    dist[gi, gj, gk] = 0.0
    queue[0] = (gi * ny + gj) * nz + gk
    head = 0
    tail = 1
    while head < tail:
        idx = queue[head]
        head += 1
        i = idx // (ny * nz)
        j = (idx // nz) % ny
        k0 = idx % nz
        nd = dist[i, j, k0] + cell
        for a in range(-1, 2):
            ia = i + a
            if ia < 0 or ia >= nx:
                continue
            for b in range(-1, 2):
                jb = j + b
                if jb < 0 or jb >= ny:
                    continue
                for c in range(-1, 2):
                    kc = k0 + c
                    if kc < 0 or kc >= nz or not free[ia, jb, kc]:
                        continue
                    if dist[ia, jb, kc] == np.inf:
                        dist[ia, jb, kc] = nd
                        queue[tail] = (ia * ny + jb) * nz + kc
                        tail += 1
    return dist


@njit(cache=True)
def _sift_down(hf, hi, k, m):
    """Move heap entry k (keys hf, node ids hi, first m entries) down to restore the min-heap order."""
    while True:
        left = 2 * k + 1
        if left >= m:
            break
        c = left
        if left + 1 < m and hf[left + 1] < hf[left]:
            c = left + 1
        if hf[k] <= hf[c]:
            break
        hf[k], hf[c] = hf[c], hf[k]
        hi[k], hi[c] = hi[c], hi[k]
        k = c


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
        _sift_down(hf, hi, start, m)


@njit(cache=True)
def _guide_length(guide, gprm, x, y, z):
    """Lower bound [m] on the remaining path length from the guide (0 without a guide, 1e9 if unreachable)."""
    if gprm[0] <= 0.0:
        return 0.0
    cell = gprm[0]
    i = int(math.floor((x - gprm[1]) / cell))
    j = int(math.floor((y - gprm[2]) / cell))
    k = int(math.floor((z - gprm[3]) / cell))
    nx, ny, nz = guide.shape
    i = min(max(i, 0), nx - 1)
    j = min(max(j, 0), ny - 1)
    k = min(max(k, 0), nz - 1)
    d = guide[i, j, k]
    if d == math.inf:
        return 1e9
    return max(d - gprm[4], 0.0)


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


# --------------------------------------------------------------------------- compiled search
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
def _heap_push(hf, hi, cnt, f, node):
    k = cnt[_C_HEAP]
    if k >= hf.shape[0]:
        return False
    hf[k] = f
    hi[k] = node
    cnt[_C_HEAP] = k + 1
    while k > 0:
        parent = (k - 1) >> 1
        if hf[parent] <= hf[k]:
            break
        hf[parent], hf[k] = hf[k], hf[parent]
        hi[parent], hi[k] = hi[k], hi[parent]
        k = parent
    return True


@njit(cache=True)
def _heap_pop(hf, hi, cnt):
    size = cnt[_C_HEAP]
    f = hf[0]
    node = hi[0]
    size -= 1
    cnt[_C_HEAP] = size
    if size > 0:
        hf[0] = hf[size]
        hi[0] = hi[size]
        _sift_down(hf, hi, 0, size)
    return f, node


@njit(cache=True)
def _table_find(keys, vals, stamps, stamp, key):
    """Slot of key (value >= 0) or the empty slot where it would go (returned as -(slot) - 1)."""
    mask = keys.shape[0] - 1
    h = (key * 0x9E3779B1) & mask
    while True:
        if stamps[h] != stamp:
            return -h - 1
        if keys[h] == key:
            return h
        h = (h + 1) & mask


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
        f, n = _heap_pop(hf, hi, cnt)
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
                slot = _table_find(keys, vals, stamps, stamp, key)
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
                if not _heap_push(hf, hi, cnt, f1, m):
                    return _FULL
    return _CONTINUE


def acceleration_grid(a_max: float, samples: int) -> np.ndarray:
    """Accelerations (A, 3) [m/s^2]: ``samples`` levels per axis in [-a_max, a_max], |a| <= a_max."""
    lv = np.linspace(-a_max, a_max, samples)
    g = np.stack(np.meshgrid(lv, lv, lv, indexing="ij"), -1).reshape(-1, 3)
    g = g[np.linalg.norm(g, axis=1) <= a_max * (1 + 1e-9)]
    return np.ascontiguousarray(g)


class KinodynamicAstar:
    """Kinodynamic A* search; see the module docstring. Reuses its node storage between searches."""

    def __init__(self, config: AstarConfig):
        self.config = config
        cfg = self.config
        self.inputs = acceleration_grid(cfg.a_max, cfg.acceleration_samples)
        self.taus = np.ascontiguousarray(sorted(cfg.primitive_durations, reverse=True), dtype=float)
        cap = int(cfg.max_nodes)
        self._nf = np.zeros((cap, _N_COLS))
        self._ni = np.zeros((cap, 3), dtype=np.int64)
        hcap = cap * 4
        self._hf = np.zeros(hcap)
        self._hi = np.zeros(hcap, dtype=np.int64)
        tcap = 1 << int(math.ceil(math.log2(2 * cap)))
        self._keys = np.zeros(tcap, dtype=np.int64)
        self._vals = np.zeros(tcap, dtype=np.int64)
        self._stamps = np.zeros(tcap, dtype=np.int64)
        self._cnt = np.zeros(5, dtype=np.int64)
        self._stamp = 0
        self._guide_cache = None

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _vec(x, name):
        a = np.asarray(x, dtype=float).reshape(-1)
        if a.shape != (3,):
            raise ValueError(f"{name} must have 3 elements, got shape {np.shape(x)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} is not finite: {a}")
        return a

    def search(self, start_p, start_v, start_a, goal_p, esdf: Esdf, clearance: float, obstacles=None,
               dyn_clearance: float = 0.0) -> AstarResult:
        """Search from (start_p, start_v, start_a) to rest at goal_p keeping ``clearance`` [m] from obstacles.

        clearance is the required ESDF distance of the vehicle centre (e.g. r_ego + d_s).
        obstacles: None or ``(arr (n, 8), tmax (n,))``, the moving cylinders at the search start
        (centre, velocity, radius, half height) and the last time [s from the start] each one's
        prediction covers; every sample of the path at time t is then kept ``dyn_clearance`` [m]
        from their surfaces (module docstring, "Moving obstacles").
        """
        t_start = time.perf_counter()
        cfg = self.config
        p0 = self._vec(start_p, "start_p")
        v0 = self._vec(start_v, "start_v")
        a0 = self._vec(start_a, "start_a")
        goal = self._vec(goal_p, "goal_p")
        clearance = float(clearance)
        if not (math.isfinite(clearance) and clearance >= 0.0):
            raise ValueError(f"clearance must be finite and >= 0, got {clearance}")
        if not isinstance(esdf, Esdf):
            raise ValueError(f"esdf must be an Esdf, got {type(esdf).__name__}")

        def fail(status, msg):
            return AstarResult(status=status, message=msg, elapsed_ms=1e3 * (time.perf_counter() - t_start))

        if not esdf.is_inside_map(goal[None])[0]:
            return fail("goal_outside_map", f"goal {goal.tolist()} is outside the map {esdf.bounds_min.tolist()}.."
                        f"{esdf.bounds_max.tolist()}")
        d_goal = float(esdf.distance(goal[None])[0])
        if d_goal < clearance:
            return fail("goal_in_collision", f"goal is {d_goal:.3f} m from obstacles (< clearance {clearance:.3f} m)")
        if not esdf.is_inside_map(p0[None])[0]:
            return fail("start_in_collision", f"start {p0.tolist()} is outside the map")
        d_start = float(esdf.distance(p0[None])[0])
        if d_start < cfg.min_start_distance:
            return fail("start_in_collision", f"start is {d_start:.3f} m from obstacles "
                        f"(< min_start_distance {cfg.min_start_distance:.3f} m)")
        if np.linalg.norm(goal - p0) < 1e-9 and np.linalg.norm(v0) < 1e-9:
            res = AstarResult(status="success", reached_goal=True, positions=p0[None].copy(), velocities=np.zeros((1, 3)),
                              accelerations=np.zeros((1, 3)), times=np.zeros(1), message="already at the goal")
            res.elapsed_ms = 1e3 * (time.perf_counter() - t_start)
            return res
        an = np.linalg.norm(a0)
        a0c = a0 * (cfg.a_max / an) if an > cfg.a_max else a0
        if obstacles is None:
            obs, otmax = np.zeros((0, OBS_COLUMNS)), np.zeros(0)
        else:
            obs = np.ascontiguousarray(np.asarray(obstacles[0], float).reshape(-1, OBS_COLUMNS))
            otmax = np.ascontiguousarray(np.asarray(obstacles[1], float).reshape(-1))
            if otmax.shape[0] != obs.shape[0] or not (np.all(np.isfinite(obs)) and np.all(np.isfinite(otmax))):
                raise ValueError("obstacles must be finite arrays (n, 8) and (n,)")
        dyn_clearance = float(dyn_clearance)
        if not (math.isfinite(dyn_clearance) and dyn_clearance >= 0.0):
            raise ValueError(f"dyn_clearance must be finite and >= 0, got {dyn_clearance}")
        d_start_dyn = math.inf
        if obs.shape[0]:
            d_start_dyn = float(min_surface_distance(obs, otmax, p0[0], p0[1], p0[2], 0.0))

        prm = np.zeros(_P_N)
        prm[_P_VMAX], prm[_P_AMAX], prm[_P_RHO], prm[_P_LAM] = cfg.v_max, cfg.a_max, cfg.time_weight, cfg.lambda_heuristic
        prm[_P_RES], prm[_P_SHOT], prm[_P_HOR], prm[_P_STEP] = cfg.resolution, cfg.shot_distance, cfg.horizon, cfg.check_step
        prm[_P_CLEAR] = clearance
        prm[_P_GOAL:_P_GOAL + 3] = goal
        prm[_P_START:_P_START + 3] = p0
        prm[_P_BMIN:_P_BMIN + 3] = esdf.bounds_min
        prm[_P_BMAX:_P_BMAX + 3] = esdf.bounds_max
        prm[_P_DYN] = dyn_clearance
        prm[_P_VOBS] = float(np.max(np.linalg.norm(obs[:, 3:6], axis=1))) if obs.shape[0] else 0.0

        shot_coef = np.zeros((4, 3))
        shot_T = np.zeros(1)
        budget_s = cfg.time_budget
        no_guide = (np.zeros((1, 1, 1)), np.zeros(5))
        resolution = cfg.resolution
        done_before = 0
        unreachable = False

        def cut_off(guide):
            """The guide proves the goal unreachable: its breadth-first search from the goal never reaches
            the start's cell (only claimed for a start that has the full clearance itself)."""
            return d_start >= clearance and _guide_length(guide[0], guide[1], p0[0], p0[1], p0[2]) >= 1e9

        for attempt in range(2):
            prm[_P_RES] = resolution
            dims = (np.ceil((esdf.bounds_max - esdf.bounds_min) / resolution).astype(np.int64) + 1)
            guided = cfg.guide_after_expansions <= 0
            # the first search keeps part of the expansion budget back for the half-resolution retry
            budget_total = cfg.max_expansions if attempt == 1 else max(int(cfg.max_expansions * cfg.first_search_share), 1)
            phase_limit = budget_total - done_before
            phase_limit = phase_limit if guided else min(phase_limit, cfg.guide_after_expansions)
            guide = self._guide(esdf, goal, clearance) if guided else no_guide
            if guided and cut_off(guide):
                code, unreachable = _EMPTY, True
                break
            self._start(p0, v0, goal, d_start, clearance, esdf, dims, guide, resolution, d_start_dyn, dyn_clearance)
            while True:
                code, total = self._run(esdf, prm, dims, a0c, shot_coef, shot_T, phase_limit, guide, t_start, budget_s,
                                        obs, otmax)
                if (code != _CONTINUE or guided or total + done_before >= budget_total
                        or time.perf_counter() - t_start > budget_s):
                    break
                # the straight-line heuristic is stuck in front of an obstacle: re-rank the open set with the guide
                guided = True
                phase_limit = budget_total - done_before
                guide = self._guide(esdf, goal, clearance)
                if cut_off(guide):
                    code, unreachable = _EMPTY, True
                    break
                _rekey_open_set(self._nf, self._hf, self._hi, self._cnt, guide[0], guide[1], goal, cfg.time_weight,
                                cfg.v_max, cfg.lambda_heuristic)
            done_before += int(self._cnt[_C_EXP])
            if unreachable:
                break
            # the open set ran dry or the first search's share of the budget is spent: the position
            # hash may have merged away the way through a tight gap; search once more with cells of
            # half the size with the rest of the budget
            if (code not in (_EMPTY, _CONTINUE) or attempt == 1 or done_before >= cfg.max_expansions
                    or time.perf_counter() - t_start > budget_s):
                break
            resolution *= 0.5
        self._cnt[_C_EXP] = done_before
        cnt = self._cnt
        expanded = int(cnt[_C_EXP])
        if code == _GOAL:
            return self._result(int(cnt[_C_RESULT]), shot_coef, float(shot_T[0]), True, expanded, t_start,
                                "reached the goal with an analytic shot")
        if code == _HORIZON:
            return self._result(int(cnt[_C_RESULT]), None, 0.0, False, expanded, t_start,
                                f"stopped at the local horizon ({cfg.horizon} m)")
        res = fail("no_path" if code == _EMPTY else "budget_exhausted", "")
        res.expanded = expanded
        res.unreachable = unreachable
        if unreachable:
            res.message = (f"goal unreachable: no free way from the start to the goal with clearance {clearance:.2f} m "
                           f"(breadth-first search on the {cfg.guide_resolution} m guide grid)")
        elif code == _EMPTY:
            res.message = f"no collision-free path within the limits (expanded {expanded} nodes)"
        elif code == _FULL:
            res.message = f"node storage full (max_nodes = {cfg.max_nodes})"
        elif expanded >= cfg.max_expansions:
            res.message = f"expansion budget exhausted ({cfg.max_expansions})"
        else:
            res.message = f"time budget exhausted ({cfg.time_budget} s, {expanded} expansions)"
        return res

    def warm_up(self):
        """Compile (or load from the numba cache) every search kernel, the guide's included: ~ms once cached."""
        saved = self.config
        occ = np.zeros((30, 20, 10), bool)
        occ[14:16, 0:16, :] = True
        esdf = Esdf.from_occupancy(occ, [0.05, 0.05, 0.05], 0.1, ground_z=None)
        try:
            self.config = AstarConfig(**{**saved.__dict__, "guide_after_expansions": 0, "time_budget": math.inf,
                                         "max_expansions": 2000, "max_nodes": saved.max_nodes})
            self.search([0.5, 0.5, 0.5], [0, 0, 0], [0, 0, 0], [2.5, 0.5, 0.5], esdf, 0.2)
        finally:
            self.config = saved
            self._guide_cache = None

    def _start(self, p0, v0, goal, d_start, clearance, esdf, dims, guide, resolution, d_start_dyn=math.inf,
               dyn_clearance=0.0):
        """Reset the storage and put the start node in the open set."""
        cfg = self.config
        self._stamp += 1
        cnt = self._cnt
        cnt[:] = 0
        cnt[_C_STAMP] = self._stamp
        nf, ni = self._nf, self._ni
        nf[0, :] = 0.0
        nf[0, _N_P:_N_P + 3] = p0
        nf[0, _N_V:_N_V + 3] = v0
        glen = _guide_length(guide[0], guide[1], p0[0], p0[1], p0[2])
        h0, _ = heuristic(p0, v0, goal, cfg.time_weight, cfg.v_max, glen)
        nf[0, _N_F] = cfg.lambda_heuristic * h0
        nf[0, _N_FLOOR] = min(clearance, d_start)
        nf[0, _N_DFLOOR] = min(dyn_clearance, d_start_dyn)
        prm = np.zeros(_P_N)
        prm[_P_RES] = resolution
        prm[_P_BMIN:_P_BMIN + 3] = esdf.bounds_min
        key0 = _cell_key(p0[0], p0[1], p0[2], prm, dims)
        ni[0] = (-1, 0, key0)
        slot = _table_find(self._keys, self._vals, self._stamps, self._stamp, key0)
        s = -slot - 1
        self._keys[s], self._vals[s], self._stamps[s] = key0, 0, self._stamp
        cnt[_C_NODES] = 1
        _heap_push(self._hf, self._hi, cnt, nf[0, _N_F], 0)

    def _run(self, esdf, prm, dims, a0c, shot_coef, shot_T, limit, guide, t_start, budget_s, obs, otmax):
        """Expand in growing chunks until a result, ``limit`` expansions or the time budget; (code, expanded)."""
        cnt = self._cnt
        code = _CONTINUE
        chunk = 32
        while True:
            remaining = limit - int(cnt[_C_EXP])
            if remaining <= 0:
                break
            code = _search_chunk(esdf.grid, esdf.origin, esdf.resolution, prm, dims, self.inputs, self.taus, a0c,
                                 self._nf, self._ni, self._hf, self._hi, self._keys, self._vals, self._stamps, cnt,
                                 shot_coef, shot_T, min(chunk, remaining), guide[0], guide[1], obs, otmax)
            if code != _CONTINUE or time.perf_counter() - t_start > budget_s:
                break
            chunk = min(chunk * 2, 2048)
        return code, int(cnt[_C_EXP])

    def _guide(self, esdf: Esdf, goal, clearance: float):
        """Obstacle-aware distance-to-goal field on a coarse grid (cached per map, goal cell and clearance).

        Cells of ``guide_resolution`` whose centre has ESDF distance ``>= clearance - c sqrt(3)/2``
        (the half diagonal: a cell with any admissible point in it stays free) are free; a 26-connected
        breadth-first search from the goal's cell gives the remaining length (:func:`guide_distance`),
        minus one cell diagonal when used as a bound. Returns ``(field, params [cell, x0, y0, z0, slack])``.
        """
        cfg = self.config
        c = cfg.guide_resolution
        bmin = esdf.bounds_min
        shape = np.maximum(np.ceil((esdf.bounds_max - bmin) / c - 1e-9).astype(np.int64), 1)
        gidx = np.minimum(np.floor((goal - bmin) / c).astype(np.int64), shape - 1)
        key = (c, float(clearance), tuple(int(i) for i in gidx))
        cached = self._guide_cache
        if cached is not None and cached[0] is esdf and cached[1] == key:
            return cached[2]
        idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
        centres = np.minimum(bmin + (idx + 0.5) * c, esdf.bounds_max)
        free = (esdf.distance(centres) >= clearance - c * math.sqrt(3) / 2).reshape(tuple(shape))
        free[tuple(gidx)] = True
        field_ = guide_distance(free, gidx, c)
        guide = (field_, np.array([c, bmin[0], bmin[1], bmin[2], c * math.sqrt(3)]))
        self._guide_cache = (esdf, key, guide)
        return guide

    def _result(self, node, shot_coef, shot_T, reached, expanded, t_start, message) -> AstarResult:
        nf, ni = self._nf, self._ni
        chain = []
        while node > 0:
            chain.append(node)
            node = int(ni[node, 0])
        chain.reverse()
        coeffs, durations = [], []
        for m in chain:
            parent = int(ni[m, 0])
            p, v, a, tau = nf[parent, 0:3], nf[parent, 3:6], nf[m, 6:9], nf[m, _N_TAU]
            coeffs.append(np.stack([p, v, 0.5 * a, np.zeros(3)]))
            durations.append(tau)
        if shot_coef is not None and shot_T > 0.0:
            coeffs.append(shot_coef.copy())
            durations.append(shot_T)
        if not durations:  # already at the goal (or at the horizon) at rest: a zero-length path
            p0 = nf[0, 0:3].copy()
            return AstarResult(status="success", reached_goal=reached, positions=p0[None], velocities=nf[0:1, 3:6].copy(),
                               accelerations=np.zeros((1, 3)), times=np.zeros(1), expanded=expanded,
                               elapsed_ms=1e3 * (time.perf_counter() - t_start), message=message)
        coeffs = np.array(coeffs)
        durations = np.array(durations)
        knots = np.concatenate([[0.0], np.cumsum(durations)])
        total = knots[-1]
        n = int(np.floor(total / self.config.output_dt + 1e-9))
        times = np.arange(n + 1) * self.config.output_dt
        if total - times[-1] > 1e-9:
            times = np.append(times, total)
        idx = np.clip(np.searchsorted(knots, times, side="right") - 1, 0, len(durations) - 1)
        tau = (times - knots[idx])[:, None]
        c = coeffs[idx]
        pos = c[:, 0] + tau * (c[:, 1] + tau * (c[:, 2] + tau * c[:, 3]))
        vel = c[:, 1] + tau * (2 * c[:, 2] + 3 * tau * c[:, 3])
        acc = 2 * c[:, 2] + 6 * tau * c[:, 3]
        return AstarResult(status="success", reached_goal=reached, positions=pos, velocities=vel, accelerations=acc,
                           times=times, durations=durations, coeffs=coeffs, expanded=expanded,
                           elapsed_ms=1e3 * (time.perf_counter() - t_start), message=message)
