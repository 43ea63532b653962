"""The planner's back end: one front-end path -> seed -> FRS radii -> MINCO/L-BFGS rounds -> check.

:class:`Backend` is one run of steps 2-6 of :mod:`seal_planner.core.optimizer` (the planner's
module docstring describes them); :meth:`Planner.optimize_path` builds one per call. It
keeps the run's state (seed, bounds, FRS radii, the L-BFGS totals, :class:`StageTimes`) so
the steps are small methods instead of closures over shared dictionaries.
:func:`check_trajectory` is the post-optimisation check (step 6).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from seal_msgs_py.trajectory import Trajectory
from seal_msgs_py.types import Disturbance

from . import lbfgs, moving_obstacle
from .minco import solve_coeffs
from .objective import RETRY_WEIGHTS, Objective, ObjectiveProblem

#: [m] a degraded plan's radius cap at a sample looks at the front-end path this far beyond its nearest point
LOCAL_CAP_WINDOW = 1.0


@dataclass
class StageTimes:
    """Wall time [s] of the back end's stages in one run (summed over its rounds)."""

    optimize: float = 0.0  #: L-BFGS rounds (the only part the wall-clock budget covers)
    frs: float = 0.0  #: reachable-set radii
    check: float = 0.0  #: post-optimisation checks


@dataclass
class Outcome:
    """What one back-end run ended with: status and message as in ``PlanResult``; the trajectory
    (only when ``success``), the radii, the check report and the last L-BFGS result when they exist,
    and the rejected trajectory (``candidate``) when the check failed."""

    status: str
    success: bool
    message: str
    trajectory: Trajectory | None = None
    frs_radii: np.ndarray | None = None
    report: CheckReport | None = None
    lbfgs: lbfgs.LbfgsResult | None = None
    candidate: Trajectory | None = None


@dataclass
class CheckReport:
    """Outcome of :func:`check_trajectory` (fields as in ``PlanResult``)."""

    ok: bool
    status: str
    message: str
    min_clearance: float
    min_margin: float
    min_dynamic_clearance: float
    max_speed: float
    max_acceleration: float


def seed_from_path(cfg, head, path, times):
    """Initial waypoints (M-1, 3) [m] and durations (M,) [s] from a front-end path (N, 3) with times (N,)
    (equal arc-length pieces of ``cfg.segment_length``, at most ``cfg.max_pieces``)."""
    if path.shape[0] != times.shape[0] or path.shape[0] < 1:
        raise ValueError("path and times must have the same length >= 1")
    P = np.vstack([head[0], path]) if np.linalg.norm(path[0] - head[0]) > 1e-6 else path
    tt = np.concatenate([[0.0], times]) if P.shape[0] > path.shape[0] else times
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    L = float(s[-1])
    tt = np.maximum.accumulate(tt - tt[0])
    if L < 1e-3:
        return np.zeros((0, 3)), np.array([max(float(tt[-1]), 0.5)])
    M = int(np.clip(round(L / cfg.segment_length), 1, cfg.max_pieces))
    sw = np.linspace(0.0, L, M + 1)
    Q = np.stack([np.interp(sw, s, P[:, d]) for d in range(3)], axis=1)
    tw = np.interp(sw, s, tt)
    T = np.maximum(np.diff(tw), cfg.min_piece_duration)
    return Q[1:-1], T


def minco_trajectory(head, tail, q, T, t0, yaw) -> Trajectory:
    """The MINCO trajectory through waypoints q (M-1, 3) with durations T (M,) from ``head`` to ``tail`` (3, 3)."""
    c = solve_coeffs(q, T, head, tail)
    return Trajectory(durations=T, coeffs=c.reshape(-1, 6, 3), t0=t0, yaw=yaw)


def local_radius_cap(samples, path_clearance, d_s: float, window: float = LOCAL_CAP_WINDOW) -> np.ndarray:
    """Cap (K,) [m] of the FRS radius at sample positions (K, 3) [m] of a degraded plan.

    The cap at a sample is the smallest clearance of the path points within ``window`` [m] beyond
    the nearest one, minus d_s: where the path is narrow the radius shrinks to what fits there,
    elsewhere the full FRS radius stays (a cap that bound along the whole plan left the true
    tracking error outside the radius far from the narrow place).
    """
    P, c = path_clearance
    X = np.asarray(samples, float).reshape(-1, 3)
    D = np.linalg.norm(X[:, None, :] - P[None, :, :], axis=2)
    near = D <= D.min(axis=1, keepdims=True) + window
    return np.min(np.where(near, c[None, :], np.inf), axis=1) - d_s


class Backend:
    """One back-end run for a :class:`~seal_planner.core.optimizer.Planner` (arguments as
    :meth:`Planner.optimize_path`; ``obstacles`` packed by :func:`moving_obstacle.pack`)."""

    def __init__(self, planner, head, path, path_times, t0: float, esdf, obstacles, disturbance: Disturbance,
                 yaw: float, radius_cap: float, radius_cap_path, initial_error: float, error_lead: float):
        self.planner, self.cfg, self.r_ego = planner, planner.config, planner.vehicle.radius
        self.head, self.t0, self.esdf, self.obstacles, self.yaw = head, t0, esdf, obstacles, yaw
        self.disturbance, self.initial_error, self.error_lead = disturbance, initial_error, error_lead
        self.radius_cap, self.radius_cap_path = radius_cap, radius_cap_path
        path = np.asarray(path, float).reshape(-1, 3)
        self.q0, T0 = seed_from_path(self.cfg, head, path, np.asarray(path_times, float).reshape(-1))
        self.tail = np.array([path[-1], np.zeros(3), np.zeros(3)])
        self.lo = np.maximum(self.cfg.time_lower_ratio * T0, self.cfg.min_piece_duration)
        self.hi = np.maximum(self.cfg.time_upper_ratio * T0, self.lo * 1.5)
        self.T0 = np.clip(T0, self.lo * 1.01, self.hi * 0.99)
        self.times = StageTimes()
        self.iterations = self.evaluations = self.rounds = 0

    # ------------------------------------------------------------------ steps
    def trajectory(self, q, T) -> Trajectory:
        return minco_trajectory(self.head, self.tail, q, T, self.t0, self.yaw)

    def frs_radii(self, q, T, n_extra: int = 2) -> np.ndarray:
        """FRS radii d_q^k (K,) [m] along the trajectory (q, T), capped for a degraded plan; r_ego without FRS."""
        tf = time.perf_counter()
        cfg, r_ego = self.cfg, self.r_ego
        traj = self.trajectory(q, T)
        K = int(math.ceil(traj.duration / cfg.delta)) + n_extra
        if cfg.frs:
            (p, v, a, j), _ = traj.sample(self.t0 + cfg.delta * np.arange(K), orders=(0, 1, 2, 3), yaw_orders=())
            cap = max(self.radius_cap, r_ego)
            if self.radius_cap_path is not None:
                local = local_radius_cap(p, self.radius_cap_path, cfg.d_s)
                cap = np.maximum(np.minimum(local, cap), r_ego)
            frs = self.planner.frs
            dq = np.minimum(frs.radii(v, a, j, np.full(K, self.yaw), self.disturbance, q0=self.initial_error,
                                      lead=self.error_lead, window=frs.config.sample_window), cap)
        else:
            dq = np.full(K, r_ego)
        self.times.frs += time.perf_counter() - tf
        return dq

    def budget_left(self) -> float:
        """Seconds left of the L-BFGS rounds' wall-clock budget (inf with ``deterministic``)."""
        return math.inf if self.cfg.deterministic else self.cfg.time_budget - self.times.optimize

    def solve(self, x0, dq, weights: dict):
        """One L-BFGS round from x0 (None: the seed) with radii dq and penalty weights; (problem, result)."""
        to = time.perf_counter()
        cfg, esdf = self.cfg, self.esdf
        pb = ObjectiveProblem(head=self.head, tail=self.tail, num_pieces=self.T0.shape[0], delta=cfg.delta, dq=dq,
                              **{**self.planner._problem_settings(), **weights}, time_map=cfg.time_map,
                              t_lo=self.lo, t_hi=self.hi, grid=None if esdf is None else esdf.grid,
                              origin=np.zeros(3) if esdf is None else esdf.origin,
                              resolution=1.0 if esdf is None else esdf.resolution,
                              obstacles=self.obstacles[0], obstacle_tmax=self.obstacles[1])
        if x0 is None:
            x0 = pb.pack(self.q0, self.T0)
        prm = lbfgs.LbfgsParams(mem_size=cfg.mem_size, g_epsilon=cfg.g_epsilon, past=cfg.past,
                                delta=cfg.rel_decrease, max_iterations=cfg.max_iterations,
                                time_budget=math.inf if cfg.deterministic else max(self.budget_left(), 1e-4))
        r = lbfgs.minimize(Objective(pb), x0, prm)
        self.iterations += r.iterations
        self.evaluations += r.evaluations
        self.rounds += 1
        self.times.optimize += time.perf_counter() - to
        return pb, r

    def check(self, traj, dq) -> CheckReport:
        tc = time.perf_counter()
        rep = check_trajectory(self.cfg, self.r_ego, traj, dq, self.esdf, self.obstacles, self.t0)
        self.times.check += time.perf_counter() - tc
        return rep

    # ------------------------------------------------------------------ the run
    def run(self) -> Outcome:
        """Steps 3-6 of the planner's module docstring (FRS radii, rounds, FRS update, check, retries)."""
        cfg = self.cfg
        weights = dict(lambda_s=cfg.lambda_s, lambda_d=cfg.lambda_d, lambda_f=cfg.lambda_f)
        try:
            dq = self.frs_radii(self.q0, self.T0)
            pb, r = self.solve(None, dq, weights)
            if r.status == lbfgs.LBFGSERR_INVALID_FUNCVAL:
                return Outcome("optimizer_failed", False, "the cost is not finite at the seed", frs_radii=dq, lbfgs=r)
            pb, r, dq = self._frs_update(pb, r, dq, weights)
            traj = self.trajectory(*pb.unpack(r.x))
            rep = self.check(traj, dq)
            retries = 0
            w = dict(weights)
            while not rep.ok and retries < cfg.max_retries and self.budget_left() > 0:
                retries += 1
                w[RETRY_WEIGHTS[rep.status]] *= cfg.retry_weight_gain
                pb, r = self.solve(r.x, dq, w)
                traj = self.trajectory(*pb.unpack(r.x))
                rep = self.check(traj, dq)
        except ValueError as e:  # singular MINCO system, non-finite FRS, ...
            return Outcome("optimizer_failed", False, str(e))
        if not rep.ok:
            return Outcome(rep.status, False, rep.message, frs_radii=dq, report=rep, lbfgs=r, candidate=traj)
        return Outcome("success", True, f"L-BFGS {r.status_name} after {self.iterations} iterations", traj, dq, rep, r)

    def _frs_update(self, pb, r, dq, weights):
        """Step 5: radii on the optimised trajectory; re-optimise once, warm-started, if they moved by more
        than ``frs_tolerance``. Returns (problem, result, radii) of the last round."""
        if not self.cfg.frs:
            return pb, r, dq
        dq_new = self.frs_radii(*pb.unpack(r.x))
        n = min(dq.shape[0], dq_new.shape[0])
        if np.max(np.abs(dq_new[:n] - dq[:n])) > self.cfg.frs_tolerance and self.budget_left() > 0:
            pb, r = self.solve(r.x, dq_new, weights)
        return pb, r, dq_new


# --------------------------------------------------------------------------- the check (step 6)
def check_trajectory(cfg, r_ego: float, traj: Trajectory, dq, esdf, obstacles, t0: float) -> CheckReport:
    """The post-optimisation check of the planner's module docstring on a ``check_dt`` grid.

    cfg: the ``PlannerConfig``; dq (K,) [m] the FRS radii at ``k delta``; obstacles packed
    (:func:`moving_obstacle.pack` at t0); esdf None: no static check.
    """
    rel = np.append(np.arange(0.0, traj.duration, cfg.check_dt), traj.duration)
    t = t0 + rel
    p, v, a = traj.position(t), traj.velocity(t), traj.acceleration(t)
    dqt = np.interp(rel, cfg.delta * np.arange(dq.shape[0]), dq)
    status, msg, min_clear, min_margin = _static_check(cfg, r_ego, esdf, p, rel, dqt)
    min_dyn, dyn_status, dyn_msg = _dynamic_check(cfg, r_ego, obstacles, p, rel, dqt)
    if status == "success":
        status, msg = dyn_status, dyn_msg
    vn = np.linalg.norm(v, axis=1)
    an = np.linalg.norm(a, axis=1)
    vmax, amax = float(vn.max()), float(an.max())
    # a start beyond a limit (a gust, a measured state) may keep its own value, never more
    v_lim = max(cfg.v_max * (1 + cfg.limit_tolerance), vn[0] * (1 + 1e-6))
    a_lim = max(cfg.a_max * (1 + cfg.limit_tolerance), an[0] * (1 + 1e-6))
    if status == "success":
        if vmax > v_lim:
            status, msg = "limits_violated", f"speed {vmax:.2f} m/s > {v_lim:.2f} m/s"
        elif amax > a_lim:
            status, msg = "limits_violated", f"acceleration {amax:.2f} m/s^2 > {a_lim:.2f} m/s^2"
    return CheckReport(status == "success", status, msg, min_clear, min_margin, min_dyn, vmax, amax)


def _static_check(cfg, r_ego, esdf, p, rel, dqt):
    """(status, message, min clearance, min margin) of the ESDF distance against ``d_q(t) + d_s - tol``."""
    if esdf is None:
        return "success", "", math.inf, math.inf
    d = esdf.distance(p)
    req = dqt + cfg.d_s - cfg.clearance_tolerance
    if d[0] < req[0]:  # the start is already too close: never closer than at the start
        req = np.minimum(req, d[0] - 1e-6)
    req = np.maximum(req, r_ego)
    bad = np.flatnonzero(d < req)
    status, msg = "success", ""
    if bad.size:
        i = bad[0]
        status = "clearance_violated"
        msg = (f"static clearance {d[i]:.3f} m < required {req[i]:.3f} m at t0 + {rel[i]:.2f} s "
               f"(p = {np.round(p[i], 2).tolist()})")
    return status, msg, float(d.min()), float(np.min(d - dqt - cfg.d_s))


def _dynamic_check(cfg, r_ego, obstacles, p, rel, dqt):
    """(min surface distance, status, message) against ``d_q(t) + d_c - tol`` within each prediction horizon."""
    min_dyn, status, msg = math.inf, "success", ""
    arr, tmax = obstacles
    for mu in range(arr.shape[0]):
        o = arr[mu]
        inside = rel <= tmax[mu]
        if not np.any(inside):
            continue
        centres = o[None, moving_obstacle.OBS_CENTRE] + rel[inside, None] * o[None, moving_obstacle.OBS_VELOCITY]
        dist = moving_obstacle.surface_distances(p[inside], centres, o[moving_obstacle.OBS_RADIUS],
                                                 o[moving_obstacle.OBS_HALF_HEIGHT])
        min_dyn = min(min_dyn, float(dist.min()))
        req = dqt[inside] + cfg.d_c - cfg.clearance_tolerance
        if dist[0] < req[0] and rel[inside][0] == 0.0:
            req = np.minimum(req, dist[0] - 1e-6)
        req = np.maximum(req, r_ego)
        bad = np.flatnonzero(dist < req)
        if bad.size and status == "success":
            i = bad[0]
            status = "dynamic_clearance_violated"
            msg = (f"moving obstacle {mu}: clearance {dist[i]:.3f} m < required {req[i]:.3f} m "
                   f"at t0 + {rel[inside][i]:.2f} s")
    return min_dyn, status, msg
