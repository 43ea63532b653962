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
from dataclasses import dataclass

import numpy as np
from seal_msgs_py.trajectory import Trajectory
from seal_msgs_py.types import Disturbance, State
from seal_msgs_py.vehicle import VehicleParams, load_vehicle

from . import lbfgs, moving_obstacle
from .backend import Backend
from .config import PlannerConfig, load_planner_config
from .esdf import Esdf
from .kinodynamic_astar import KinodynamicAstar
from .objective import Objective, ObjectiveProblem
from .reachable_set import ReachableSet, TrackingModel, load_tracking_model
from .replan import goal_accepted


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
    unreachable: bool = False
    frs_clearance: float = math.nan
    clearance_cap: float = math.inf
    degraded: bool = False
    disturbance_clipped: bool = False


@dataclass
class _Request:
    """A validated :meth:`Planner.plan` request: start (3, 3) p, v, a and yaw, goal (3,), t0 [s], the map,
    the packed moving obstacles at t0, the (clipped) disturbance estimate, and the FRS's initial error."""

    head: np.ndarray
    yaw: float
    goal: np.ndarray
    t0: float
    esdf: Esdf
    obstacles: tuple
    dist: Disturbance
    clipped: bool
    initial_error: float
    error_lead: float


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
            rq = self._request(start, goal, t0, esdf, obstacles, disturbance, yaw, initial_error, error_lead)
        except (ValueError, TypeError) as e:
            return PlanResult(None, "invalid_input", False, message=str(e),
                              total_ms=1e3 * (time.perf_counter() - t_start))
        note = (f"disturbance estimate clipped to the plausibility limits ({cfg.max_disturbance_force} N force, "
                f"{cfg.max_disturbance_bound} N bound); ") if rq.clipped else ""
        t = time.perf_counter()
        r_ego = self.vehicle.radius
        c_base = r_ego + cfg.d_s
        c_frs = c_base
        if cfg.frs and np.any(rq.dist.bound > 0):
            c_frs = max(self._hover_radius(rq.dist, rq.yaw) + cfg.d_s, c_base)
        frs_ms = 1e3 * (time.perf_counter() - t)

        def failed(status, message, **kw):
            return PlanResult(None, status, False, message=note + message, frs_ms=frs_ms, frs_clearance=c_frs,
                              disturbance_clipped=rq.clipped, total_ms=1e3 * (time.perf_counter() - t_start), **kw)

        if not bool(esdf.is_inside_map(rq.goal[None])[0]):
            return failed("goal_outside_map", f"goal {np.round(rq.goal, 2).tolist()} is outside the map")
        d_goal = float(esdf.distance(rq.goal[None])[0])
        if not goal_accepted(d_goal, r_ego, cfg.d_s):
            return failed("goal_in_collision", f"goal is {d_goal:.3f} m from obstacles (< r_ego + d_s = {c_base:.3f} m)")
        t = time.perf_counter()
        try:
            ar, c = self._front_end(rq, min(c_frs, d_goal), c_base)
        except ValueError as e:  # the front end rejects malformed input up front
            return failed("invalid_input", f"front end: {e}")
        astar_ms = 1e3 * (time.perf_counter() - t)
        if not ar.success or ar.positions.shape[0] < 1:
            return failed(ar.status, f"front end: {ar.message}", astar_ms=astar_ms,
                          unreachable=bool(ar.unreachable and ar.status == "no_path"))
        res = self._back_end(rq, ar, c, c_frs, c_base, d_goal)
        res.message = note + res.message
        res.frs_clearance = c_frs
        res.disturbance_clipped = rq.clipped
        res.reached_goal = bool(ar.reached_goal)
        res.astar_positions = ar.positions
        res.astar_ms = astar_ms
        res.frs_ms += frs_ms
        res.total_ms = 1e3 * (time.perf_counter() - t_start)
        return res

    def _request(self, start, goal, t0, esdf, obstacles, disturbance, yaw, initial_error, error_lead) -> _Request:
        """The validated request of :meth:`plan` (ValueError / TypeError on bad input)."""
        cfg = self.config
        initial_error = float(initial_error)
        if not (math.isfinite(initial_error) and initial_error >= 0.0):
            raise ValueError(f"initial_error must be finite and >= 0, got {initial_error}")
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
        return _Request(head, yaw_val, goal, float(t0), esdf, self._obstacle_arrays(obstacles, float(t0)), dist,
                        clipped, min(initial_error, cfg.max_initial_error), error_lead)

    def _front_end(self, rq: _Request, c1: float, c_base: float):
        """Kinodynamic A* with clearance c1 (with the movers), then the baseline clearance, then without the
        movers (module docstring, step 1); (result, clearance of the last attempt)."""
        cfg = self.config
        movers = rq.obstacles if cfg.dynamic_front_end and rq.obstacles[0].shape[0] else None
        attempts = [(c1, movers)]
        if c1 > c_base + 1e-9:
            attempts.append((c_base, movers))
        if movers is not None:
            attempts.append((c_base, None))
        for c, o in attempts:
            ar = self.astar.search(rq.head[0], rq.head[1], rq.head[2], rq.goal, rq.esdf, c, o, c - cfg.d_s + cfg.d_c)
            if ar.success or ar.status not in ("no_path", "budget_exhausted"):
                break
            if ar.unreachable and c <= c_base + 1e-9:
                break  # proven at the smallest clearance; the movers do not change a static proof
        return ar, c

    def _back_end(self, rq: _Request, ar, c: float, c_frs: float, c_base: float, d_goal: float) -> PlanResult:
        """The back end on the front-end path, degraded when the FRS clearance does not fit (module docstring)."""
        cfg, esdf = self.config, rq.esdf
        cap = math.inf
        why = ""
        local = None  # degraded: the FRS radius is capped where the path is narrow, not along the whole plan
        if c < c_frs - 1e-9:
            cap = self._fitting_clearance(ar.positions, esdf, c_base, c_frs)
            local = self._path_clearance(ar.positions, esdf, c_base)
            why = (f"the goal is {d_goal:.2f} m from obstacles" if min(c_frs, d_goal) < c_frs - 1e-9
                   and c >= min(c_frs, d_goal) - 1e-9 else "no path with it")
        args = (rq.head, ar.positions, ar.times, rq.t0, esdf, rq.obstacles, rq.dist, rq.yaw)
        res = self.optimize_path(*args, radius_cap=math.inf if local else cap - cfg.d_s, radius_cap_path=local,
                                 initial_error=rq.initial_error, error_lead=rq.error_lead)
        if (not res.success and res.status == "clearance_violated" and cfg.frs and not math.isfinite(cap)
                and res.frs_radii is not None):
            # the radius at speed does not fit where the seed passes: degrade to what the seed has
            c_top = float(np.max(res.frs_radii)) + cfg.d_s
            cap = self._fitting_clearance(ar.positions, esdf, c_base, c_top)
            if cap < c_top - 1e-9:
                why = "the optimised trajectory's FRS clearance does not fit along the path"
                res = self.optimize_path(*args, radius_cap_path=self._path_clearance(ar.positions, esdf, c_base),
                                         initial_error=rq.initial_error, error_lead=rq.error_lead)
        if math.isfinite(cap):
            res.degraded = True
            res.clearance_cap = cap
            res.message = (f"FRS clearance {c_frs:.2f} m does not fit ({why}): degraded to the largest clearance that "
                           f"fits, {cap:.2f} m; ") + res.message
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

    def optimize_path(self, head, path, path_times, t0: float, esdf: Esdf | None, obstacles=(),
                      disturbance: Disturbance | None = None, yaw: float = 0.0, radius_cap: float = math.inf,
                      initial_error: float = 0.0, error_lead: float = 0.0, radius_cap_path=None) -> PlanResult:
        """The back end alone: seed from a path (N, 3) [m] with times (N,) [s from the start].

        head (3, 3) start p, v, a; obstacles: list of ``Obstacle`` or the packed arrays of
        :meth:`_obstacle_arrays`; the trajectory ends at rest at ``path[-1]``. radius_cap [m]:
        the FRS radii are capped at this (never below ``r_ego``; a degraded plan); initial_error
        [m, m/s], error_lead [s]: the FRS's initial error ball and how long before ``t0`` it was
        measured (see :meth:`plan`). radius_cap_path: (points (N, 3), clearance (N,)) [m] of the front-end
        path: cap each sample's radius at the clearance of the path near it (:func:`backend.local_radius_cap`)
        instead of one cap for the whole plan.
        """
        t_start = time.perf_counter()
        head = np.asarray(head, float).reshape(3, 3)
        disturbance = self._parse_disturbance(disturbance)
        if not isinstance(obstacles, tuple) or len(obstacles) != 2 or not isinstance(obstacles[0], np.ndarray):
            obstacles = self._obstacle_arrays(obstacles, t0)
        be = Backend(self, head, path, path_times, t0, esdf, obstacles, disturbance, yaw, radius_cap, radius_cap_path,
                     initial_error, error_lead)
        out = be.run()
        rep, r, times = out.report, out.lbfgs, be.times
        return PlanResult(out.trajectory, out.status, out.success, message=out.message, iterations=be.iterations,
                          evaluations=be.evaluations, rounds=be.rounds, lbfgs_status="" if r is None else r.status_name,
                          optimize_ms=1e3 * times.optimize, frs_ms=1e3 * times.frs, check_ms=1e3 * times.check,
                          total_ms=1e3 * (time.perf_counter() - t_start), frs_radii=out.frs_radii,
                          min_clearance=math.nan if rep is None else rep.min_clearance,
                          min_margin=math.nan if rep is None else rep.min_margin,
                          min_dynamic_clearance=math.inf if rep is None else rep.min_dynamic_clearance,
                          max_speed=math.nan if rep is None else rep.max_speed,
                          max_acceleration=math.nan if rep is None else rep.max_acceleration,
                          candidate=out.candidate)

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
