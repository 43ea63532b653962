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
from seal_msgs_py.params import param
from seal_msgs_py.trajectory import Trajectory

from .astar_guide import _guide_length, build_guide, guide_goal_cell
from .astar_heap import heap_push
from .astar_heuristic import heuristic
from .astar_search import (
    _C_EXP,
    _C_HEAP,
    _C_NODES,
    _C_RESULT,
    _C_STAMP,
    _CONTINUE,
    _EMPTY,
    _FULL,
    _GOAL,
    _HORIZON,
    _N_COLS,
    _N_DFLOOR,
    _N_F,
    _N_FLOOR,
    _N_P,
    _N_TAU,
    _N_V,
    _P_AMAX,
    _P_BMAX,
    _P_BMIN,
    _P_CLEAR,
    _P_DYN,
    _P_GOAL,
    _P_HOR,
    _P_LAM,
    _P_N,
    _P_RES,
    _P_RHO,
    _P_SHOT,
    _P_START,
    _P_STEP,
    _P_VMAX,
    _P_VOBS,
    _cell_key,
    _rekey_open_set,
    _search_chunk,
)
from .astar_table import table_find
from .esdf import Esdf
from .moving_obstacle import OBS_COLUMNS, min_surface_distance

__all__ = ["AstarConfig", "AstarResult", "KinodynamicAstar", "acceleration_grid"]


@dataclass(kw_only=True)
class AstarConfig:
    """Kinodynamic A* parameters (``astar`` section of the planner YAML)."""

    MOVED_KEYS: ClassVar[dict[str, str]] = {
        "time_budget_ms": "the budget is 'time_budget' in seconds like every duration (100 ms: time_budget: 0.1)"}

    v_max: float = param(2.5, unit="m/s", gt=0.0, hi=30.0, doc="speed limit |v| (below the optimiser's: the seed leaves it room)")
    a_max: float = param(3.0, unit="m/s^2", gt=0.0, hi=50.0, doc="acceleration limit |a| (inputs and shot)")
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
    time_budget: float = param(0.1, unit="s", gt=0.0, allow_inf=True, hi=10.0, doc="wall-clock budget of one search")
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


def acceleration_grid(a_max: float, samples: int) -> np.ndarray:
    """Accelerations (A, 3) [m/s^2]: ``samples`` levels per axis in [-a_max, a_max], |a| <= a_max."""
    lv = np.linspace(-a_max, a_max, samples)
    g = np.stack(np.meshgrid(lv, lv, lv, indexing="ij"), -1).reshape(-1, 3)
    g = g[np.linalg.norm(g, axis=1) <= a_max * (1 + 1e-9)]
    return np.ascontiguousarray(g)


_NO_GUIDE = (np.zeros((1, 1, 1)), np.zeros(5))  # the guide arguments of a search without the guide


class _Search:
    """One search's inputs (validated) and its outputs' buffers: start p0, v0, a0c (the start acceleration
    clipped to a_max), goal, clearance and the start's ESDF distance, the packed moving obstacles and
    their clearance, the kernel's parameter vector ``prm`` and the analytic shot's coefficients and time."""

    def __init__(self, t_start, esdf, p0, v0, a0c, goal, clearance, d_start):
        self.t_start, self.esdf = t_start, esdf
        self.p0, self.v0, self.a0c, self.goal = p0, v0, a0c, goal
        self.clearance, self.d_start = clearance, d_start
        self.shot_coef = np.zeros((4, 3))
        self.shot_T = np.zeros(1)

    @staticmethod
    def failure(t_start, status, msg) -> AstarResult:
        return AstarResult(status=status, message=msg, elapsed_ms=1e3 * (time.perf_counter() - t_start))

    def set_obstacles(self, obstacles, dyn_clearance, cfg: AstarConfig):
        """Validate the moving obstacles (None or packed arrays) and build the kernel's parameter vector."""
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
        p0, esdf = self.p0, self.esdf
        self.obs, self.otmax, self.dyn_clearance = obs, otmax, dyn_clearance
        self.d_start_dyn = float(min_surface_distance(obs, otmax, p0[0], p0[1], p0[2], 0.0)) if obs.shape[0] else math.inf
        prm = np.zeros(_P_N)
        prm[_P_VMAX], prm[_P_AMAX], prm[_P_RHO], prm[_P_LAM] = cfg.v_max, cfg.a_max, cfg.time_weight, cfg.lambda_heuristic
        prm[_P_RES], prm[_P_SHOT], prm[_P_HOR], prm[_P_STEP] = cfg.resolution, cfg.shot_distance, cfg.horizon, cfg.check_step
        prm[_P_CLEAR] = self.clearance
        prm[_P_GOAL:_P_GOAL + 3] = self.goal
        prm[_P_START:_P_START + 3] = p0
        prm[_P_BMIN:_P_BMIN + 3] = esdf.bounds_min
        prm[_P_BMAX:_P_BMAX + 3] = esdf.bounds_max
        prm[_P_DYN] = dyn_clearance
        prm[_P_VOBS] = float(np.max(np.linalg.norm(obs[:, 3:6], axis=1))) if obs.shape[0] else 0.0
        self.prm = prm

    def cut_off(self, guide) -> bool:
        """The guide proves the goal unreachable: its breadth-first search from the goal never reaches
        the start's cell (only claimed for a start that has the full clearance itself)."""
        p0 = self.p0
        return self.d_start >= self.clearance and _guide_length(guide[0], guide[1], p0[0], p0[1], p0[2]) >= 1e9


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
        sr = self._request(start_p, start_v, start_a, goal_p, esdf, clearance, t_start)
        if isinstance(sr, AstarResult):
            return sr  # a failure found before searching, or already at the goal
        sr.set_obstacles(obstacles, dyn_clearance, self.config)
        code, unreachable = self._expand(sr)
        return self._outcome(sr, code, unreachable)

    def _request(self, start_p, start_v, start_a, goal_p, esdf, clearance, t_start):
        """The validated search (``_Search``), or the ``AstarResult`` of a failure found before searching
        (goal or start outside the map or in collision) or of a start already at rest at the goal."""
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
        fail = _Search.failure
        if not esdf.is_inside_map(goal[None])[0]:
            return fail(t_start, "goal_outside_map", f"goal {goal.tolist()} is outside the map "
                        f"{esdf.bounds_min.tolist()}..{esdf.bounds_max.tolist()}")
        d_goal = float(esdf.distance(goal[None])[0])
        if d_goal < clearance:
            return fail(t_start, "goal_in_collision",
                        f"goal is {d_goal:.3f} m from obstacles (< clearance {clearance:.3f} m)")
        if not esdf.is_inside_map(p0[None])[0]:
            return fail(t_start, "start_in_collision", f"start {p0.tolist()} is outside the map")
        d_start = float(esdf.distance(p0[None])[0])
        if d_start < cfg.min_start_distance:
            return fail(t_start, "start_in_collision", f"start is {d_start:.3f} m from obstacles "
                        f"(< min_start_distance {cfg.min_start_distance:.3f} m)")
        if np.linalg.norm(goal - p0) < 1e-9 and np.linalg.norm(v0) < 1e-9:
            res = AstarResult(status="success", reached_goal=True, positions=p0[None].copy(), velocities=np.zeros((1, 3)),
                              accelerations=np.zeros((1, 3)), times=np.zeros(1), message="already at the goal")
            res.elapsed_ms = 1e3 * (time.perf_counter() - t_start)
            return res
        an = np.linalg.norm(a0)
        a0c = a0 * (cfg.a_max / an) if an > cfg.a_max else a0
        return _Search(t_start, esdf, p0, v0, a0c, goal, clearance, d_start)

    def _expand(self, sr: _Search):
        """Both searches (the position hash at ``resolution``, then at half of it with the rest of the budget),
        switching to the guide when the straight-line heuristic is stuck; returns (chunk code, unreachable)."""
        cfg = self.config
        resolution = cfg.resolution
        done_before = 0
        unreachable = False
        for attempt in range(2):
            dims = (np.ceil((sr.esdf.bounds_max - sr.esdf.bounds_min) / resolution).astype(np.int64) + 1)
            sr.prm[_P_RES] = resolution
            # the first search keeps part of the expansion budget back for the half-resolution retry
            budget_total = cfg.max_expansions if attempt == 1 else max(int(cfg.max_expansions * cfg.first_search_share), 1)
            code, unreachable = self._expand_one(sr, dims, resolution, budget_total, done_before)
            done_before += int(self._cnt[_C_EXP])
            if unreachable:
                break
            # the open set ran dry or the first search's share of the budget is spent: the position
            # hash may have merged away the way through a tight gap; search once more with cells of
            # half the size with the rest of the budget
            if (code not in (_EMPTY, _CONTINUE) or attempt == 1 or done_before >= cfg.max_expansions
                    or time.perf_counter() - sr.t_start > cfg.time_budget):
                break
            resolution *= 0.5
        self._cnt[_C_EXP] = done_before
        return code, unreachable

    def _expand_one(self, sr: _Search, dims, resolution: float, budget_total: int, done_before: int):
        """One search at one hash resolution; (chunk code, unreachable)."""
        cfg = self.config
        guided = cfg.guide_after_expansions <= 0
        phase_limit = budget_total - done_before
        phase_limit = phase_limit if guided else min(phase_limit, cfg.guide_after_expansions)
        guide = self._guide(sr.esdf, sr.goal, sr.clearance) if guided else _NO_GUIDE
        if guided and sr.cut_off(guide):
            self._cnt[_C_EXP] = 0  # proven before this search expanded anything
            return _EMPTY, True
        self._start(sr.p0, sr.v0, sr.goal, sr.d_start, sr.clearance, sr.esdf, dims, guide, resolution, sr.d_start_dyn,
                    sr.dyn_clearance)
        while True:
            code, total = self._run(sr.esdf, sr.prm, dims, sr.a0c, sr.shot_coef, sr.shot_T, phase_limit, guide,
                                    sr.t_start, cfg.time_budget, sr.obs, sr.otmax)
            if (code != _CONTINUE or guided or total + done_before >= budget_total
                    or time.perf_counter() - sr.t_start > cfg.time_budget):
                return code, False
            # the straight-line heuristic is stuck in front of an obstacle: re-rank the open set with the guide
            guided = True
            phase_limit = budget_total - done_before
            guide = self._guide(sr.esdf, sr.goal, sr.clearance)
            if sr.cut_off(guide):
                return _EMPTY, True
            _rekey_open_set(self._nf, self._hf, self._hi, self._cnt, guide[0], guide[1], sr.goal, cfg.time_weight,
                            cfg.v_max, cfg.lambda_heuristic)

    def _outcome(self, sr: _Search, code: int, unreachable: bool) -> AstarResult:
        """The result of a search that ended with chunk ``code``."""
        cfg = self.config
        cnt = self._cnt
        expanded = int(cnt[_C_EXP])
        if code == _GOAL:
            return self._result(int(cnt[_C_RESULT]), sr.shot_coef, float(sr.shot_T[0]), True, expanded, sr.t_start,
                                "reached the goal with an analytic shot")
        if code == _HORIZON:
            return self._result(int(cnt[_C_RESULT]), None, 0.0, False, expanded, sr.t_start,
                                f"stopped at the local horizon ({cfg.horizon} m)")
        res = _Search.failure(sr.t_start, "no_path" if code == _EMPTY else "budget_exhausted", "")
        res.expanded = expanded
        res.unreachable = unreachable
        if unreachable:
            res.message = (f"goal unreachable: no free way from the start to the goal with clearance {sr.clearance:.2f} m "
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
        slot = table_find(self._keys, self._vals, self._stamps, self._stamp, key0)
        s = -slot - 1
        self._keys[s], self._vals[s], self._stamps[s] = key0, 0, self._stamp
        cnt[_C_NODES] = 1
        cnt[_C_HEAP] = heap_push(self._hf, self._hi, cnt[_C_HEAP], nf[0, _N_F], 0)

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
        """The guide field (:func:`astar_guide.build_guide`), cached per map, goal cell and clearance."""
        c = self.config.guide_resolution
        key = (c, float(clearance), tuple(int(i) for i in guide_goal_cell(esdf, goal, c)))
        cached = self._guide_cache
        if cached is not None and cached[0] is esdf and cached[1] == key:
            return cached[2]
        guide = build_guide(esdf, goal, clearance, c)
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
