"""The SEAL planner back end: A* seed -> FRS radii -> MINCO/L-BFGS -> FRS update -> check.

``Planner(config, vehicle).plan(start, goal, t0, esdf, obstacles, disturbance) -> PlanResult``

1. **Front end**: kinodynamic A* from the start (p, v, a) to the goal with clearance
   ``c = min(d_q,hover + d_s, d_goal)`` (the FRS radius of hovering under the current
   disturbance estimate, so the seed already leaves room for the tube, but never more than the
   goal's own ESDF distance ``d_goal``), keeping ``c - d_s + d_c`` from the moving obstacles at the
   times the seed passes them (``dynamic_front_end``). If that finds no path it is retried with the
   baseline clearance ``r_ego + d_s`` (still with the movers), then without the movers.
   A* failures are returned with A*'s status; ``no_path`` with ``unreachable = True`` means the
   front end's breadth-first guide proved the goal cut off at the baseline clearance.

   **Goal rule** (shared with the replanner, :func:`replan.goal_accepted`): a goal is accepted when its
   ESDF distance is at least ``r_ego + d_s``; A* never asks for more at the goal than it has.

   **When the FRS clearance does not fit** (the goal is closer to obstacles than
   ``d_q,hover + d_s``, only the baseline clearance finds a path, e.g. a narrow slot in strong
   wind, or the optimised trajectory fails its static check because the radius at speed does not
   fit): the plan is **degraded**, not refused: the FRS radii are capped so that
   ``d_q + d_s <= C`` with ``C`` the largest clearance that fits along the front-end path
   (the smallest ESDF distance of the A* path, clipped to ``[r_ego + d_s, max d_q + d_s]``).
   ``PlanResult.clearance_cap`` reports ``C`` (inf when not degraded), ``degraded`` is True and
   the message says why. The cap applies to the whole plan (static and dynamic terms); the
   next plan starts again from the full FRS clearance.
2. **Seed**: the A* path is cut into ``M = round(L / segment_length)`` pieces of equal arc
   length (at most ``max_pieces``); the cut points are the initial waypoints and the A*
   timing at them gives the initial durations (>= ``min_piece_duration``). The trajectory
   starts at the start state and ends at rest at the path's end (the goal, or the local
   horizon's end point when A* stopped short).
3. **FRS radii** ``d_q^k`` (``frs: true``) are computed along the seed trajectory at
   ``t_k = k delta`` (velocity, acceleration, jerk, constant yaw, disturbance estimate); with
   ``frs: false`` they are ``r_ego`` (the fixed-clearance baseline). They are constants of the
   optimisation (objective module).
4. **Optimise** with L-BFGS (relative-decrease stop test over ``past`` iterations, iteration
   and wall-clock budgets — only the iteration and expansion budgets with ``deterministic``,
   which lockstep runs use so that results do not depend on the machine — durations bounded to ``[time_lower_ratio, time_upper_ratio]`` times
   the seed's with the ``bounded`` time map).
5. **FRS update**: the radii are recomputed once on the optimised trajectory; if any changed by
   more than ``frs_tolerance`` the problem is re-optimised, warm-started, with the new radii.
   The radii reported (``PlanResult.frs_radii``) and checked are those of the last round.
6. **Check** on a fine time grid (``check_dt``): ESDF distance ``>= d_q(t) + d_s - tol``,
   moving-obstacle clearance ``>= d_q(t) + d_c - tol`` (the capsule geometry of
   :mod:`moving_obstacle`, the same prediction horizon as the cost),
   ``|v| <= (1 + limit_tolerance) v_max``, same for ``a`` (or the start's
   own speed/acceleration if that is larger); ``d_q(t)`` is interpolated between samples. A start that already violates a clearance relaxes that
   requirement to "never closer than at the start" (the vehicle centre never closer than
   ``r_ego`` in any case). On failure the problem is re-optimised up to ``max_retries`` times,
   warm-started, with the weight of the violated penalty (static, dynamic or feasibility)
   multiplied by ``retry_weight_gain``; a trajectory that still fails
   is **not** returned as the plan (``trajectory = None``, ``candidate`` holds it for
   diagnostics) and ``status`` names the violated check.

Disturbance plausibility: an estimate with a force component beyond ``max_disturbance_force``
or a bound beyond ``max_disturbance_bound`` (a diverged observer) is clipped to those limits
and the plan says so (``disturbance_clipped``, message); :meth:`Planner.plan` never raises:
anything unexpected inside is returned as ``status = "planner_error"``.

Yaw: the trajectory carries a constant yaw, the start state's yaw when ``start`` is a
``State`` (or the ``yaw`` argument), else 0; the FRS linearisation uses the same yaw.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from seal_msgs_py.trajectory import Trajectory
from seal_msgs_py.types import Disturbance, State
from seal_msgs_py.vehicle import VehicleParams, load_vehicle

from . import lbfgs, moving_obstacle
from .config import PlannerConfig, load_planner_config
from .esdf import Esdf
from .kinodynamic_astar import KinodynamicAstar
from .minco import solve_coeffs
from .objective import RETRY_WEIGHTS, Objective, ObjectiveProblem
from .reachable_set import ReachableSet, TrackingModel, load_tracking_model
from .replan import goal_accepted

#: [m] a degraded plan's radius cap at a sample looks at the front-end path this far beyond its nearest point
LOCAL_CAP_WINDOW = 1.0


@dataclass
class PlanResult:
    """Outcome of :meth:`Planner.plan`.

    trajectory: the plan (``t0`` = the requested start time), None unless ``success``.
    status: "success", an A* status ("start_in_collision", "goal_in_collision",
    "goal_outside_map", "no_path", "budget_exhausted"), "invalid_input", "optimizer_failed",
    "clearance_violated", "dynamic_clearance_violated", "limits_violated" or "planner_error".
    unreachable: with ``no_path``, the front end proved that no path exists (not just none found).
    frs_clearance [m]: ``d_q,hover + d_s`` asked of the front end (``r_ego + d_s`` without FRS);
    clearance_cap [m]: the cap ``C`` on ``d_q + d_s`` of a degraded plan (inf: not degraded);
    degraded: the FRS clearance did not fit and the plan flies with ``C``;
    disturbance_clipped: the estimate was beyond the plausibility limits and was clipped.
    reached_goal: the trajectory ends at the goal (False: at the front end's local horizon).
    iterations, evaluations: L-BFGS totals over all rounds; rounds: optimisation rounds.
    astar_ms, optimize_ms, frs_ms, check_ms, total_ms: wall time per stage [ms].
    frs_radii (K,) [m]: d_q^k (incl. vehicle radius) at t0 + k delta, as used by the last round.
    min_clearance [m]: smallest ESDF distance of the vehicle centre along the trajectory
    (fine sampling); min_margin [m]: smallest (distance - d_q(t) - d_s); min_dynamic_clearance
    [m]: smallest distance to a moving obstacle's surface (inf without obstacles);
    max_speed [m/s], max_acceleration [m/s^2]. astar_positions (N, 3): the seed path.
    candidate: the rejected trajectory when the check failed.
    """

    trajectory: Trajectory | None
    status: str
    success: bool
    message: str = ""
    reached_goal: bool = False
    iterations: int = 0
    evaluations: int = 0
    rounds: int = 0
    lbfgs_status: str = ""
    astar_ms: float = 0.0
    optimize_ms: float = 0.0
    frs_ms: float = 0.0
    check_ms: float = 0.0
    total_ms: float = 0.0
    frs_radii: np.ndarray | None = None
    min_clearance: float = math.nan
    min_margin: float = math.nan
    min_dynamic_clearance: float = math.inf
    max_speed: float = math.nan
    max_acceleration: float = math.nan
    astar_positions: np.ndarray | None = None
    candidate: Trajectory | None = None
    timings: dict = field(default_factory=dict)
    unreachable: bool = False
    frs_clearance: float = math.nan
    clearance_cap: float = math.inf
    degraded: bool = False
    disturbance_clipped: bool = False


@dataclass
class CheckReport:
    ok: bool
    status: str
    message: str
    min_clearance: float
    min_margin: float
    min_dynamic_clearance: float
    max_speed: float
    max_acceleration: float


class Planner:
    """The SEAL trajectory planner (module docstring). One instance is not thread-safe."""

    def __init__(self, config: PlannerConfig | None = None, vehicle: VehicleParams | None = None,
                 tracking: TrackingModel | None = None):
        """config: default the shipped ``planner.yaml``; vehicle: default the shipped vehicle file;
        tracking: the controller's weights and flatness iterations the FRS models the tracking loop
        with, default read from ``config.controller_config``."""
        self.config = config or load_planner_config()
        self.vehicle = vehicle or load_vehicle()
        tracking = tracking or load_tracking_model(self.config.controller_config or None)
        acfg = self.config.astar
        if self.config.deterministic:
            acfg = dataclasses.replace(acfg, time_budget=math.inf)
        self.astar = KinodynamicAstar(acfg)
        self.frs = ReachableSet(self.config.frs_config(), self.vehicle, tracking)
        self._hover_cache: dict = {}
        self._warm_up()

    def _warm_up(self):
        """Run the compiled kernels once on a tiny problem, so that loading numba's on-disk cache
        (or compiling on a fresh install) happens here and not inside the first plan's budget."""
        head = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        tail = head.copy()
        tail[0, 0] = 1.0
        for tmap in ("rational", "bounded"):
            pb = ObjectiveProblem(head=head, tail=tail, num_pieces=2, delta=0.1, dq=np.array([0.3]), time_map=tmap,
                                  **self._problem_settings(), t_lo=np.full(2, 0.1), t_hi=np.full(2, 3.0), grid=np.ones((2, 2, 2)),
                                  obstacles=np.array([[0.5, 1.0, 1.0, 0.0, 0.0, 0.0, 0.2, 0.5]]), obstacle_tmax=np.ones(1))
            lbfgs.minimize(Objective(pb), pb.pack(np.array([[0.5, 0.0, 1.0]]), np.ones(2)),
                           lbfgs.LbfgsParams(max_iterations=2))
        z = np.zeros((3, 3))
        self.frs.radii(z, z, z, np.zeros(3), Disturbance(bound=np.full(3, 0.1)))
        free = Esdf.from_occupancy(np.zeros((20, 20, 20), bool), [0.05, 0.05, 0.05], 0.1, ground_z=None)
        mover = (np.array([[1.0, 0.2, 1.0, 0.0, 0.3, 0.0, 0.1, 0.5]]), np.ones(1))
        self.astar.search(np.array([0.5, 0.5, 1.0]), np.zeros(3), np.zeros(3), np.array([1.5, 1.5, 1.0]), free, 0.2,
                          mover, 0.2)
        self.astar.warm_up()  # the guide and its reachability test (called from Python) as well

    # ------------------------------------------------------------------ public API
    def plan(self, start, goal, t0: float, esdf: Esdf, obstacles=(), disturbance: Disturbance | None = None,
             yaw: float | None = None, initial_error: float = 0.0, error_lead: float | None = None) -> PlanResult:
        """Plan from ``start`` to ``goal`` starting at absolute time ``t0`` [s].

        Front end (kinodynamic A*), FRS radii, MINCO optimisation with L-BFGS, then the check on a
        fine grid (module docstring).

        Parameters
        ----------
        start : State or array_like, shape (3, 3)
            Start state, world ENU: a ``State`` (acceleration taken as 0) or rows p [m],
            v [m/s], a [m/s^2].
        goal : array_like, shape (3,)
            Goal position [m], world ENU.
        t0 : float
            Absolute start time of the trajectory [s] (node clock).
        esdf : Esdf
            The static map.
        obstacles : iterable of Obstacle, optional
            Moving cylinders, predicted with constant velocity from their own stamps for
            ``prediction_horizon``.
        disturbance : Disturbance or None, optional
            The observer's estimate (force and per-axis bound); None = no disturbance.
        yaw : float or None, optional
            Constant yaw of the trajectory [rad]; None = the start's yaw (0 for an array start).
        initial_error : float, optional
            Tracking error the vehicle already has at the start, ``max(|p - p_ref| [m],
            |v - v_ref| [m/s])``: the FRS starts from a ball of this radius instead of from zero
            (the error does not reset when a new trajectory starts); capped at
            ``max_initial_error``.
        error_lead : float or None, optional
            The error was measured this long [s] before ``t0``; the FRS propagates it over that
            time first (``ReachableSet.radii(lead=...)``). None = ``replan.latency``, the time
            from the replanner's request to the start of its trajectory.

        Returns
        -------
        PlanResult
            The trajectory (None unless ``success``), the status, timings per stage, the FRS
            radii and clearances. Bad input (a wrong shape, NaN, a negative ``initial_error``)
            gives status ``invalid_input`` and anything unexpected ``planner_error``: this
            method never raises, so a node keeps its current trajectory.
        """
        t_start = time.perf_counter()
        try:
            return self._plan(start, goal, t0, esdf, obstacles, disturbance, yaw, t_start, initial_error, error_lead)
        except Exception as e:  # noqa: BLE001 - plan never raises; the node keeps its current trajectory
            return PlanResult(None, "planner_error", False, message=f"{type(e).__name__}: {e}",
                              total_ms=1e3 * (time.perf_counter() - t_start))

    def _plan(self, start, goal, t0, esdf, obstacles, disturbance, yaw, t_start, initial_error=0.0,
              error_lead=None) -> PlanResult:
        cfg = self.config
        try:
            initial_error = float(initial_error)
            if not (math.isfinite(initial_error) and initial_error >= 0.0):
                raise ValueError(f"initial_error must be finite and >= 0, got {initial_error}")
            initial_error = min(initial_error, cfg.max_initial_error)
            error_lead = float(cfg.replan.latency if error_lead is None else error_lead)
            if not (math.isfinite(error_lead) and 0.0 <= error_lead <= 10.0):
                raise ValueError(f"error_lead must be in [0, 10] s, got {error_lead}")
            head, yaw_val = self._parse_start(start, yaw)
            goal = np.asarray(goal, float).reshape(-1)
            if goal.shape != (3,) or not np.all(np.isfinite(goal)):
                raise ValueError(f"goal must be 3 finite numbers, got {goal}")
            if not math.isfinite(float(t0)):
                raise ValueError("t0 must be finite")
            if not isinstance(esdf, Esdf):
                raise ValueError(f"esdf must be an Esdf, got {type(esdf).__name__}")
            dist, clipped = self._plausible_disturbance(self._parse_disturbance(disturbance))
            obs = self._obstacle_arrays(obstacles, float(t0))
        except (ValueError, TypeError) as e:
            return PlanResult(None, "invalid_input", False, message=str(e),
                              total_ms=1e3 * (time.perf_counter() - t_start))
        note = (f"disturbance estimate clipped to the plausibility limits ({cfg.max_disturbance_force} N force, "
                f"{cfg.max_disturbance_bound} N bound); ") if clipped else ""
        # ---- front end
        t = time.perf_counter()
        frs_ms = 0.0
        r_ego = self.vehicle.radius
        c_base = r_ego + cfg.d_s
        c_frs = c_base
        if cfg.frs and np.any(dist.bound > 0):
            tf = time.perf_counter()
            c_frs = max(self._hover_radius(dist, yaw_val) + cfg.d_s, c_base)
            frs_ms += 1e3 * (time.perf_counter() - tf)

        def failed(status, message, **kw):
            return PlanResult(None, status, False, message=note + message, frs_ms=frs_ms, frs_clearance=c_frs,
                              disturbance_clipped=clipped, total_ms=1e3 * (time.perf_counter() - t_start), **kw)

        if not bool(esdf.is_inside_map(goal[None])[0]):
            return failed("goal_outside_map", f"goal {np.round(goal, 2).tolist()} is outside the map")
        d_goal = float(esdf.distance(goal[None])[0])
        if not goal_accepted(d_goal, r_ego, cfg.d_s):
            return failed("goal_in_collision", f"goal is {d_goal:.3f} m from obstacles (< r_ego + d_s = {c_base:.3f} m)")
        c1 = min(c_frs, d_goal)
        movers = obs if cfg.dynamic_front_end and obs[0].shape[0] else None
        attempts = [(c1, movers)]
        if c1 > c_base + 1e-9:
            attempts.append((c_base, movers))
        if movers is not None:
            attempts.append((c_base, None))
        try:
            for c, o in attempts:
                ar = self.astar.search(head[0], head[1], head[2], goal, esdf, c, o, c - cfg.d_s + cfg.d_c)
                if ar.success or ar.status not in ("no_path", "budget_exhausted"):
                    break
                if ar.unreachable and c <= c_base + 1e-9:
                    break  # proven at the smallest clearance; the movers do not change a static proof
        except ValueError as e:  # the front end rejects malformed input up front
            return failed("invalid_input", f"front end: {e}")
        astar_ms = 1e3 * (time.perf_counter() - t)
        if not ar.success or ar.positions.shape[0] < 1:
            return failed(ar.status, f"front end: {ar.message}", astar_ms=astar_ms,
                          unreachable=bool(ar.unreachable and ar.status == "no_path"))
        cap = math.inf
        why = ""
        local = None  # degraded: the FRS radius is capped where the path is narrow, not along the whole plan
        if c < c_frs - 1e-9:
            cap = self._fitting_clearance(ar.positions, esdf, c_base, c_frs)
            local = self._path_clearance(ar.positions, esdf, c_base)
            why = (f"the goal is {d_goal:.2f} m from obstacles" if c1 < c_frs - 1e-9 and c >= c1 - 1e-9
                   else "no path with it")
        res = self.optimize_path(head, ar.positions, ar.times, float(t0), esdf, obs, dist, yaw_val,
                                 radius_cap=math.inf if local else cap - cfg.d_s, radius_cap_path=local,
                                 initial_error=initial_error, error_lead=error_lead)
        if (not res.success and res.status == "clearance_violated" and cfg.frs and not math.isfinite(cap)
                and res.frs_radii is not None):
            # the radius at speed does not fit where the seed passes: degrade to what the seed has
            c_top = float(np.max(res.frs_radii)) + cfg.d_s
            cap = self._fitting_clearance(ar.positions, esdf, c_base, c_top)
            if cap < c_top - 1e-9:
                why = "the optimised trajectory's FRS clearance does not fit along the path"
                res = self.optimize_path(head, ar.positions, ar.times, float(t0), esdf, obs, dist, yaw_val,
                                         radius_cap_path=self._path_clearance(ar.positions, esdf, c_base),
                                         initial_error=initial_error, error_lead=error_lead)
        if math.isfinite(cap):
            res.degraded = True
            res.clearance_cap = cap
            note += (f"FRS clearance {c_frs:.2f} m does not fit ({why}): degraded to the largest clearance that fits, "
                     f"{cap:.2f} m; ")
        res.message = note + res.message
        res.frs_clearance = c_frs
        res.disturbance_clipped = clipped
        res.reached_goal = bool(ar.reached_goal)
        res.astar_positions = ar.positions
        res.astar_ms = astar_ms
        res.frs_ms += frs_ms
        res.total_ms = 1e3 * (time.perf_counter() - t_start)
        res.timings = dict(astar_ms=res.astar_ms, optimize_ms=res.optimize_ms, frs_ms=res.frs_ms,
                           check_ms=res.check_ms, total_ms=res.total_ms)
        return res

    @staticmethod
    def _fitting_clearance(path, esdf, c_lo: float, c_hi: float) -> float:
        """Largest clearance [m] that fits along a front-end path: its smallest ESDF distance, in [c_lo, c_hi]."""
        return float(np.clip(np.min(esdf.distance(np.asarray(path, float).reshape(-1, 3))), c_lo, c_hi))

    @staticmethod
    def _path_clearance(path, esdf, c_lo: float) -> tuple[np.ndarray, np.ndarray]:
        """(points (N, 3) [m], clearance (N,) [m]) of a front-end path: its ESDF distance per point, at least c_lo."""
        P = np.asarray(path, float).reshape(-1, 3)
        return P, np.maximum(esdf.distance(P), c_lo)

    @staticmethod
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

    def optimize_path(self, head, path, path_times, t0: float, esdf: Esdf | None, obstacles=(),
                      disturbance: Disturbance | None = None, yaw: float = 0.0, radius_cap: float = math.inf,
                      initial_error: float = 0.0, error_lead: float = 0.0, radius_cap_path=None) -> PlanResult:
        """The back end alone: seed from a path (N, 3) [m] with times (N,) [s from the start].

        head (3, 3) start p, v, a; obstacles: list of ``Obstacle`` or the packed arrays of
        :meth:`_obstacle_arrays`; the trajectory ends at rest at ``path[-1]``. radius_cap [m]:
        the FRS radii are capped at this (never below ``r_ego``; a degraded plan); initial_error
        [m, m/s], error_lead [s]: the FRS's initial error ball and how long before ``t0`` it was
        measured (see :meth:`plan`). radius_cap_path: (points (N, 3), clearance (N,)) [m] of the front-end
        path: cap each sample's radius at the clearance of the path near it (:meth:`local_radius_cap`)
        instead of one cap for the whole plan.
        """
        t_start = time.perf_counter()
        cfg = self.config
        head = np.asarray(head, float).reshape(3, 3)
        disturbance = self._parse_disturbance(disturbance)
        if not isinstance(obstacles, tuple) or len(obstacles) != 2 or not isinstance(obstacles[0], np.ndarray):
            obstacles = self._obstacle_arrays(obstacles, t0)
        q0, T0 = self._seed(head, np.asarray(path, float).reshape(-1, 3), np.asarray(path_times, float).reshape(-1))
        tail = np.array([np.asarray(path, float).reshape(-1, 3)[-1], np.zeros(3), np.zeros(3)])
        M = T0.shape[0]
        lo = np.maximum(cfg.time_lower_ratio * T0, cfg.min_piece_duration)
        hi = np.maximum(cfg.time_upper_ratio * T0, lo * 1.5)
        T0 = np.clip(T0, lo * 1.01, hi * 0.99)
        timing = dict(optimize=0.0, frs=0.0)

        def frs_of(q, T, n_extra=2):
            tf = time.perf_counter()
            traj = self._trajectory(head, tail, q, T, t0, yaw)
            K = int(math.ceil(traj.duration / cfg.delta)) + n_extra
            tk = t0 + cfg.delta * np.arange(K)
            if cfg.frs:
                (p, v, a, j), _ = traj.sample(tk, orders=(0, 1, 2, 3), yaw_orders=())
                cap = max(radius_cap, self.vehicle.radius)
                if radius_cap_path is not None:
                    cap = np.maximum(np.minimum(self.local_radius_cap(p, radius_cap_path, cfg.d_s), cap), self.vehicle.radius)
                dq = np.minimum(self.frs.radii(v, a, j, np.full(K, yaw), disturbance, q0=initial_error, lead=error_lead,
                                               window=self.frs.config.sample_window), cap)
            else:
                dq = np.full(K, self.vehicle.radius)
            timing["frs"] += time.perf_counter() - tf
            return dq

        weights = dict(lambda_s=cfg.lambda_s, lambda_d=cfg.lambda_d, lambda_f=cfg.lambda_f)
        totals = dict(iterations=0, evaluations=0, rounds=0)

        def budget_left():  # the budget covers the L-BFGS rounds only (not the FRS or the check)
            return math.inf if cfg.deterministic else cfg.time_budget - timing["optimize"]

        def solve(x0, dq, w):
            to = time.perf_counter()
            pb = ObjectiveProblem(head=head, tail=tail, num_pieces=M, delta=cfg.delta, dq=dq,
                                  **{**self._problem_settings(), **w}, time_map=cfg.time_map, t_lo=lo, t_hi=hi,
                                  grid=None if esdf is None else esdf.grid,
                                  origin=np.zeros(3) if esdf is None else esdf.origin,
                                  resolution=1.0 if esdf is None else esdf.resolution,
                                  obstacles=obstacles[0], obstacle_tmax=obstacles[1])
            if x0 is None:
                x0 = pb.pack(q0, T0)
            obj = Objective(pb)
            prm = lbfgs.LbfgsParams(mem_size=cfg.mem_size, g_epsilon=cfg.g_epsilon, past=cfg.past,
                                    delta=cfg.rel_decrease, max_iterations=cfg.max_iterations,
                                    time_budget=math.inf if cfg.deterministic else max(budget_left(), 1e-4))
            r = lbfgs.minimize(obj, x0, prm)
            totals["iterations"] += r.iterations
            totals["evaluations"] += r.evaluations
            totals["rounds"] += 1
            timing["optimize"] += time.perf_counter() - to
            return pb, r

        def finish(status, success, message, traj=None, dq=None, rep=None, r=None, candidate=None):
            return PlanResult(traj if success else None, status, success, message=message,
                              iterations=totals["iterations"], evaluations=totals["evaluations"], rounds=totals["rounds"],
                              lbfgs_status="" if r is None else r.status_name,
                              optimize_ms=1e3 * timing["optimize"], frs_ms=1e3 * timing["frs"],
                              check_ms=1e3 * timing.get("check", 0.0),
                              total_ms=1e3 * (time.perf_counter() - t_start), frs_radii=dq,
                              min_clearance=math.nan if rep is None else rep.min_clearance,
                              min_margin=math.nan if rep is None else rep.min_margin,
                              min_dynamic_clearance=math.inf if rep is None else rep.min_dynamic_clearance,
                              max_speed=math.nan if rep is None else rep.max_speed,
                              max_acceleration=math.nan if rep is None else rep.max_acceleration,
                              candidate=candidate)

        try:
            dq = frs_of(q0, T0)
            pb, r = solve(None, dq, weights)
            if r.status == lbfgs.LBFGSERR_INVALID_FUNCVAL:
                return finish("optimizer_failed", False, "the cost is not finite at the seed", r=r, dq=dq)
            q, T = pb.unpack(r.x)
            if cfg.frs:
                dq_new = frs_of(q, T)
                n = min(dq.shape[0], dq_new.shape[0])
                if np.max(np.abs(dq_new[:n] - dq[:n])) > cfg.frs_tolerance and budget_left() > 0:
                    pb, r = solve(r.x, dq_new, weights)
                    q, T = pb.unpack(r.x)
                dq = dq_new
            traj = self._trajectory(head, tail, q, T, t0, yaw)
            rep = self._check(traj, dq, esdf, obstacles, t0, timing)
            retries = 0
            w = dict(weights)
            while not rep.ok and retries < cfg.max_retries and budget_left() > 0:
                retries += 1
                key = RETRY_WEIGHTS[rep.status]
                w[key] *= cfg.retry_weight_gain
                pb, r = solve(r.x, dq, w)
                q, T = pb.unpack(r.x)
                traj = self._trajectory(head, tail, q, T, t0, yaw)
                rep = self._check(traj, dq, esdf, obstacles, t0, timing)
        except ValueError as e:  # singular MINCO system, non-finite FRS, ...
            return finish("optimizer_failed", False, str(e))
        if not rep.ok:
            return finish(rep.status, False, rep.message, dq=dq, rep=rep, r=r, candidate=traj)
        return finish("success", True, f"L-BFGS {r.status_name} after {totals['iterations']} iterations", traj, dq, rep, r)

    # ------------------------------------------------------------------ pieces
    def _problem_settings(self) -> dict:
        """The cost's clearances, limits and weights (:class:`ObjectiveProblem` fields) from the config."""
        c = self.config
        return dict(d_s=c.d_s, d_c=c.d_c, v_max=c.v_max, a_max=c.a_max, rho=c.rho, lambda_s=c.lambda_s,
                    lambda_d=c.lambda_d, lambda_f=c.lambda_f)

    def _hover_radius(self, dist: Disturbance, yaw: float) -> float:
        """Largest FRS radius [m] of hovering for 2.5 s under ``dist`` (the front end's clearance).

        Only a heuristic for the seed, so it is cached on the disturbance rounded to 0.02 N
        and the yaw to 0.05 rad (the observer's estimate drifts slowly; a new key costs one
        25-sample FRS evaluation).
        """
        key = (tuple(np.round(dist.force / 0.02).astype(int)), tuple(np.round(dist.bound / 0.02).astype(int)),
               int(round(yaw / 0.05)))
        cache = self._hover_cache
        if key not in cache:
            if len(cache) > 256:
                cache.clear()
            K = 25
            z = np.zeros((K, 3))
            d = Disturbance(force=np.array(key[0]) * 0.02, bound=np.array(key[1]) * 0.02)
            cache[key] = float(np.max(self.frs.radii(z, z, z, np.full(K, key[2] * 0.05), d)))
        return cache[key]

    @staticmethod
    def _parse_start(start, yaw):
        if isinstance(start, State):
            start.check_finite()
            head = np.array([start.p, start.v, np.zeros(3)])
            y = float(start.euler[2]) if yaw is None else float(yaw)
        else:
            head = np.asarray(start, float)
            if head.shape != (3, 3):
                raise ValueError(f"start must be a State or an array (3, 3) of p, v, a; got shape {head.shape}")
            y = 0.0 if yaw is None else float(yaw)
        if not np.all(np.isfinite(head)) or not math.isfinite(y):
            raise ValueError("start state is not finite")
        return head.copy(), y

    def _plausible_disturbance(self, d: Disturbance) -> tuple[Disturbance, bool]:
        """The estimate clipped to the plausibility limits (module docstring); (estimate, clipped)."""
        cfg = self.config
        f = np.clip(d.force, -cfg.max_disturbance_force, cfg.max_disturbance_force)
        b = np.clip(d.bound, 0.0, cfg.max_disturbance_bound)
        if np.array_equal(f, d.force) and np.array_equal(b, d.bound):
            return d, False
        return dataclasses.replace(d, force=f, bound=b), True

    @staticmethod
    def _parse_disturbance(d):
        if d is None:
            return Disturbance()
        if not isinstance(d, Disturbance):
            raise ValueError(f"disturbance must be a Disturbance, got {type(d).__name__}")
        d.check_finite()
        return d

    def _obstacle_arrays(self, obstacles, t0: float):
        """Packed obstacles at t0 (:func:`moving_obstacle.pack`, covered for ``prediction_horizon``)."""
        return moving_obstacle.pack(obstacles, t0, self.config.prediction_horizon)

    def _seed(self, head, path, times):
        """Initial waypoints (M-1, 3) and durations (M,) from the front-end path."""
        cfg = self.config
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

    @staticmethod
    def _trajectory(head, tail, q, T, t0, yaw) -> Trajectory:
        c = solve_coeffs(q, T, head, tail)
        return Trajectory(durations=T, coeffs=c.reshape(-1, 6, 3), t0=t0, yaw=yaw)

    def _check(self, traj: Trajectory, dq, esdf, obstacles, t0: float, timing) -> CheckReport:
        """The post-optimisation check of the module docstring."""
        tc = time.perf_counter()
        cfg = self.config
        r_ego = self.vehicle.radius
        tol = cfg.clearance_tolerance
        rel = np.append(np.arange(0.0, traj.duration, cfg.check_dt), traj.duration)
        t = t0 + rel
        p, v, a = traj.position(t), traj.velocity(t), traj.acceleration(t)
        dqt = np.interp(rel, cfg.delta * np.arange(dq.shape[0]), dq)
        status, msg = "success", ""
        min_clear = min_margin = math.inf
        if esdf is not None:
            d = esdf.distance(p)
            min_clear = float(d.min())
            req = dqt + cfg.d_s - tol
            if d[0] < req[0]:  # the start is already too close: never closer than at the start
                req = np.minimum(req, d[0] - 1e-6)
            req = np.maximum(req, r_ego)
            min_margin = float(np.min(d - dqt - cfg.d_s))
            bad = np.flatnonzero(d < req)
            if bad.size:
                i = bad[0]
                status = "clearance_violated"
                msg = (f"static clearance {d[i]:.3f} m < required {req[i]:.3f} m at t0 + {rel[i]:.2f} s "
                       f"(p = {np.round(p[i], 2).tolist()})")
        min_dyn = math.inf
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
            req = dqt[inside] + cfg.d_c - tol
            if dist[0] < req[0] and rel[inside][0] == 0.0:
                req = np.minimum(req, dist[0] - 1e-6)
            req = np.maximum(req, r_ego)
            bad = np.flatnonzero(dist < req)
            if bad.size and status == "success":
                i = bad[0]
                status = "dynamic_clearance_violated"
                msg = (f"moving obstacle {mu}: clearance {dist[i]:.3f} m < required {req[i]:.3f} m "
                       f"at t0 + {rel[inside][i]:.2f} s")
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
        timing["check"] = timing.get("check", 0.0) + time.perf_counter() - tc
        return CheckReport(status == "success", status, msg, min_clear, min_margin, min_dyn, vmax, amax)
