"""Replanning: the planner's state machine, the collision check, and the braking fallback.

States: ``WAIT_GOAL -> PLAN -> EXECUTE <-> REPLAN -> GOAL_REACHED``, plus ``EMERGENCY_STOP``
(braking to a halt after too many consecutive failed plans; a new goal leaves it).

When to (re)plan, checked by :meth:`Replanner.update` at every call (the node calls it on a
timer, the headless loop every control tick):

* a new goal arrived;
* ``period`` seconds since the last plan (the world moves, the disturbance estimate changes);
* the remaining time of the current trajectory is below ``short_horizon`` and its end is not
  the goal (the front end's local horizon stopped short);
* the **collision check** fails: the current trajectory, sampled every ``delta`` from now to
  ``check_horizon`` ahead, with the FRS radius the planner used at each sample, against
  the ESDF and against the constant-velocity prediction of every moving obstacle *at the same
  time stamps*: a clearance below the trigger (``trigger_static`` / ``trigger_dynamic``
  [m], beyond the FRS radius) fires a replan;
* the **disturbance bound grew**: the observer's ``b_bar`` on some axis is above
  ``(1 + bound_growth) b_plan + bound_growth_abs`` of the bound the trajectory in force was
  planned with. Its FRS holds only while ``|F - F_hat| <= b_plan``; entering a wind zone the
  observer raises ``b_bar`` within ~0.1 s, long before the next periodic replan, and the new
  plan's FRS starts from the error the vehicle already has (``frs_from_tracking_error``).

A new trajectory starts at ``t_now + latency`` from the **reference** state of the current
trajectory at that time (p, v, a), so the controller's reference stays continuous; with no
current trajectory it starts from the measured state (acceleration zero).

Failure handling: a failed plan keeps the current trajectory while its collision check still
passes; otherwise the vehicle switches to a braking trajectory (stop within ``a_brake``) and
keeps trying. ``max_failures`` consecutive failures end in ``EMERGENCY_STOP`` with the reason.
A plan that fails with ``no_path`` and ``unreachable`` (the front end proved the goal cut off)
ends in ``EMERGENCY_STOP`` at once, with ``stop_code = "no_path"`` (``"max_failures"`` for the
other way in); retries go on at the emergency cadence (the map may change) and a new goal
leaves the state.

Braking near moving obstacles (:func:`evasive_stop`): the stop point is not simply straight
ahead. If a moving obstacle's prediction comes close to it, stop points shifted sideways
(perpendicular to the obstacle's velocity, both sides, 1-3 m) are tried, and the one whose
stopping trajectory keeps the largest margin to the movers and the map wins (the straight
stop on ties). While braking or stopped, a failed collision check against a mover issues a
new evasive stop from the current reference, so the vehicle steps out of a mover's sweep
instead of waiting in it.

Goals: a goal outside the map is rejected with a reason; a goal inside an obstacle (closer
than the vehicle radius plus ``d_s``, the rule :func:`goal_accepted` the planner applies
too) is **moved to the nearest free point** within
``goal_search_radius`` (searched on the ESDF), else rejected — a goal given by a click in
RViz on an obstacle is usually meant "as close as safely possible". Both are reported in
the status message. No planning loop runs on a rejected goal.

Known failure modes of the anchors are designed out here: the front end is asked to search
over the whole known map (``Planner`` config), so a long wall or a U-shaped trap does not
deadlock a local horizon; alternating local optima are damped because a periodic replan only
replaces the current trajectory if the new one is clearly better or the current one fails its
check (``switch_gain``); and a goal in collision never causes an infinite replan loop.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from seal_msgs_py.params import param
from seal_msgs_py.types import Disturbance, Obstacle, State, Trajectory

from .moving_obstacle import obstacle_distance


def goal_accepted(d_goal: float, r_ego: float, d_s: float) -> bool:
    """The goal rule shared by the replanner and the planner: ESDF distance ``>= r_ego + d_s`` [m]."""
    return bool(d_goal >= r_ego + d_s)


class Mode(enum.StrEnum):
    WAIT_GOAL = "wait_goal"
    PLAN = "plan"
    EXECUTE = "execute"
    REPLAN = "replan"
    GOAL_REACHED = "goal_reached"
    EMERGENCY_STOP = "emergency_stop"


@dataclass(kw_only=True)
class ReplanConfig:
    """Replanning parameters."""

    period: float = param(1.0, unit="s", gt=0.0, hi=60.0, doc="periodic replan interval")
    latency: float = param(0.05, unit="s", lo=0.0, hi=1.0, doc="a new trajectory starts this much after the plan request")
    check_horizon: float = param(3.0, unit="s", gt=0.0, hi=60.0, doc="collision check looks this far ahead")
    check_dt: float = param(0.05, unit="s", gt=0.0, hi=1.0, doc="collision check sample period")
    trigger_static: float = param(0.0, unit="m", lo=-10.0, hi=10.0, doc="static clearance beyond the FRS radius that triggers a replan")
    trigger_dynamic: float = param(0.1, unit="m", lo=-10.0, hi=10.0, doc="dynamic clearance beyond the FRS radius that triggers a replan")
    short_horizon: float = param(1.0, unit="s", lo=0.0, hi=60.0, doc="replan when less remains and the end is not the goal")
    goal_tolerance: float = param(0.3, unit="m", gt=0.0, hi=10.0, doc="a trajectory ending this close to the goal reaches it")
    reached_tolerance: float = param(0.5, unit="m", gt=0.0, hi=10.0, doc="vehicle this close to the goal at the end: goal reached")
    max_failures: int = param(8, gt=0, hi=1000, doc="consecutive failed plans before the emergency stop")
    a_brake: float = param(4.0, unit="m/s^2", gt=0.0, hi=50.0, doc="deceleration of the braking fallback")
    goal_search_radius: float = param(2.0, unit="m", lo=0.0, hi=100.0, doc="how far a goal in an obstacle may be moved")
    switch_gain: float = param(0.95, unit="", gt=0.0, hi=1.0,
                               doc="a periodic replan replaces a valid trajectory only if its remaining time is below this fraction")
    bound_growth: float = param(0.5, unit="", lo=0.0, hi=100.0,
                                doc="replan when b_bar exceeds (1 + this) x the bound the trajectory in force was planned with ...")
    bound_growth_abs: float = param(0.1, unit="N", lo=0.0, hi=100.0, doc="... plus this (100 N: never)")
    frs_from_tracking_error: bool = param(True, doc="a new trajectory's FRS starts from the vehicle's current tracking error "
                                          "(max of |p - p_ref| [m] and |v - v_ref| [m/s]) instead of from zero")


@dataclass
class CheckResult:
    """Outcome of a collision check: ``ok``, smallest margin [m] beyond the FRS radius, when and why."""

    ok: bool
    margin: float
    t: float | None = None
    kind: str = ""


def braking_trajectory(p0, v0, a0, t0: float, a_brake: float, hold: float = 1.0, target=None) -> Trajectory:
    """Quintic from (p0, v0, a0) to rest whose peak acceleration is within ``a_brake`` [m/s^2].

    The stop point is ``p0 + v0 T / 2`` (constant-deceleration distance), or ``target`` + the
    same run-out when given (a sideways stop), and the duration T is grown until the sampled
    peak acceleration is within the limit.
    """
    p0, v0, a0 = (np.asarray(x, float) for x in (p0, v0, a0))
    speed = float(np.linalg.norm(v0))
    T = max(1.5 * speed / a_brake, 0.3)
    if target is not None:
        target = np.asarray(target, float)
        T = max(T, 2.0 * np.sqrt(float(np.linalg.norm(target - p0 - v0 * T / 2.0)) / a_brake) * 1.5)
    for _ in range(40):
        p1 = p0 + v0 * T / 2.0 if target is None else target
        tr = Trajectory.from_hermite([t0, t0 + T, t0 + T + hold], [p0, p1, p1], [v0, np.zeros(3), np.zeros(3)],
                                     [a0, np.zeros(3), np.zeros(3)])
        ts = np.linspace(t0, t0 + T, 60)
        if np.max(np.linalg.norm(tr.acceleration(ts), axis=1)) <= a_brake * 1.0001:
            return tr
        T *= 1.15
    return tr


def _stop_margin(traj: Trajectory, t0: float, horizon: float, esdf, obstacles, need_static: float,
                 need_dynamic: float) -> float:
    """Smallest margin [m] of a stopping trajectory over ``[t0, t0 + horizon]``: ESDF distance minus
    ``need_static`` and moving-obstacle surface distance minus ``need_dynamic`` (the held end point
    counts after the trajectory ends)."""
    ts = np.arange(t0, t0 + horizon + 1e-9, 0.05)
    P = traj.position(np.minimum(ts, traj.t_end))
    m = float(np.min(esdf.distance(P))) - need_static if esdf is not None else np.inf
    for o in obstacles:
        m = min(m, float(np.min(obstacle_distance(P, ts, o))) - need_dynamic)
    return m


def evasive_stop(p0, v0, a0, t0: float, a_brake: float, esdf, obstacles: list[Obstacle], need_static: float,
                 need_dynamic: float, horizon: float = 4.0) -> Trajectory:
    """A stopping trajectory that steps away from predicted moving obstacles (module docstring).

    Candidates: the straight stop of :func:`braking_trajectory` and, when a mover comes within
    ``need_dynamic`` [m] of it within ``horizon`` [s], stops shifted by 1, 2 and 3 m to either side
    of each such mover's velocity (horizontal). Each candidate reaches rest within ``a_brake``;
    the one with the largest :func:`_stop_margin` wins (the straight stop unless another is better).
    """
    p0, v0, a0 = (np.asarray(x, float) for x in (p0, v0, a0))
    best = braking_trajectory(p0, v0, a0, t0, a_brake)
    if not obstacles:
        return best
    best_m = _stop_margin(best, t0, horizon, esdf, obstacles, need_static, need_dynamic)
    if best_m >= 0.0:
        return best
    stop = best.position(best.t_end)
    for o in obstacles:
        vo = np.array([o.velocity[0], o.velocity[1], 0.0])
        sp = float(np.linalg.norm(vo))
        # sideways to the mover's motion; a standing obstacle: away from it
        side = np.array([-vo[1], vo[0], 0.0]) / sp if sp > 1e-6 else np.r_[stop[:2] - o.position[:2], 0.0]
        n = float(np.linalg.norm(side))
        if n < 1e-9:
            side = np.array([0.0, 1.0, 0.0])
        else:
            side = side / n
        for sign in (1.0, -1.0):
            for dist in (1.0, 2.0, 3.0):
                target = stop + sign * dist * side
                if esdf is not None and not bool(esdf.is_inside_map(target[None])[0]):
                    continue
                tr = braking_trajectory(p0, v0, a0, t0, a_brake, target=target)
                m = _stop_margin(tr, t0, horizon, esdf, obstacles, need_static, need_dynamic)
                if m > best_m + 1e-6:
                    best, best_m = tr, m
    return best


def collision_check(traj: Trajectory, radii: np.ndarray | None, delta: float, t_from: float, horizon: float, dt: float,
                    esdf, obstacles: list[Obstacle], trigger_static: float, trigger_dynamic: float,
                    r_default: float) -> CheckResult:
    """Check ``traj`` from ``t_from`` for ``horizon`` s (samples every ``dt``).

    radii: the FRS radii d_q^k the planner used, one per ``delta`` from ``traj.t0`` (the
    nearest sample is used; ``r_default`` where there is none). Static clearance = ESDF
    distance - d_q; dynamic = distance to the predicted obstacle's surface (the capsule of
    :mod:`moving_obstacle`, as the planner's cost and check) - d_q, both at the same absolute times.
    """
    t1 = min(t_from + horizon, traj.t_end)
    if t1 <= t_from:
        ts = np.array([t_from])
    else:
        ts = np.arange(t_from, t1 + 1e-9, dt)
    P = traj.position(ts)
    if radii is not None and len(radii):
        k = np.clip(np.round((ts - traj.t0) / delta).astype(int), 0, len(radii) - 1)
        r = np.asarray(radii, float)[k]
    else:
        r = np.full(len(ts), r_default)
    d_static = esdf.distance(P) - r
    i = int(np.argmin(d_static))
    # (margin - trigger, result): the most violated (or closest) check decides
    candidates = [(d_static[i] - trigger_static, CheckResult(True, float(d_static[i]), float(ts[i]), "static"))]
    for o in obstacles:
        d = obstacle_distance(P, ts, o) - r
        j = int(np.argmin(d))
        candidates.append((d[j] - trigger_dynamic, CheckResult(True, float(d[j]), float(ts[j]), f"obstacle {o.id}")))
    slack, worst = min(candidates, key=lambda c: c[0])
    worst.ok = bool(slack >= 0.0)
    return worst


class Replanner:
    """The replanning state machine around a ``Planner`` (see the module docstring).

    planner: an object with ``plan(start (3, 3), goal (3,), t0, esdf, obstacles, disturbance)
    -> PlanResult`` (``success``, ``status``, ``message``, ``trajectory``, ``frs_radii``) and a
    ``config`` with ``delta`` [s]; r_ego: vehicle radius [m]; d_s: static clearance [m].
    """

    def __init__(self, config: ReplanConfig, planner, r_ego: float, d_s: float):
        self.cfg = config
        self.planner = planner
        self.r_ego = r_ego
        self.d_s = d_s
        self.mode = Mode.WAIT_GOAL
        self.goal: np.ndarray | None = None
        self.trajectory: Trajectory | None = None
        self.radii: np.ndarray | None = None
        self.degraded = False  #: the trajectory in force is a degraded plan (its FRS radius capped where it did not fit)
        self.plan_bound = np.zeros(3)  #: b_bar [N] the trajectory in force was planned with
        self.braking = False
        self.failures = 0
        self.last_plan_t = -np.inf
        self.replans = 0
        self.plans_ok = 0
        self.message = "waiting for a goal"
        self.stop_reason = ""
        self.stop_code = ""
        self.last_result = None
        self.last_check: CheckResult | None = None
        self._new_goal = False

    # ------------------------------------------------------------------ goals
    def set_goal(self, goal, esdf) -> tuple[bool, str]:
        """Accept a goal (3,) [m, world]; returns (accepted, reason). See the module docstring.

        A rejected goal leaves the current goal and trajectory as they were; the reason is
        also the status message."""
        ok, reason, g = self._check_goal(goal, esdf)
        self.message = reason
        if not ok:
            return False, reason
        self.goal = g
        self.failures = 0
        self.stop_code = ""
        self._new_goal = True
        self.mode = Mode.PLAN
        return True, reason

    def _check_goal(self, goal, esdf):
        g = np.asarray(goal, float).reshape(3)
        if not np.all(np.isfinite(g)):
            return False, "goal rejected: not finite", None
        if not bool(esdf.is_inside_map(g[None])[0]):
            return False, f"goal {np.round(g, 2).tolist()} rejected: outside the map", None
        need = self.r_ego + self.d_s
        if goal_accepted(float(esdf.distance(g[None])[0]), self.r_ego, self.d_s):
            return True, f"goal {np.round(g, 2).tolist()} accepted", g
        moved = self._nearest_free(g, esdf, need)
        if moved is None:
            return False, (f"goal {np.round(g, 2).tolist()} rejected: inside an obstacle and no free point within "
                           f"{self.cfg.goal_search_radius} m"), None
        return True, f"goal {np.round(g, 2).tolist()} is in an obstacle: moved to nearest free point {np.round(moved, 2).tolist()}", moved

    def _nearest_free(self, g, esdf, need):
        R = self.cfg.goal_search_radius
        step = max(esdf.resolution, 0.05)
        ax = np.arange(-R, R + 1e-9, step)
        X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
        cand = g + np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
        cand = cand[np.linalg.norm(cand - g, axis=1) <= R]
        cand = cand[esdf.is_inside_map(cand)]
        if len(cand) == 0:
            return None
        ok = esdf.distance(cand) >= need + step
        if not np.any(ok):
            return None
        c = cand[ok]
        return c[np.argmin(np.linalg.norm(c - g, axis=1))]

    # ------------------------------------------------------------------ main step
    def start_state(self, t0: float, state: State) -> np.ndarray:
        """(3, 3) rows p, v, a the next trajectory starts from (reference if there is one)."""
        if self.trajectory is not None and self.trajectory.t0 <= t0 <= self.trajectory.t_end + 1e-9:
            tr = self.trajectory
            return np.stack([tr.position(t0), tr.velocity(t0), tr.acceleration(t0)])
        if self.trajectory is not None and t0 > self.trajectory.t_end:
            return np.stack([self.trajectory.position(self.trajectory.t_end), np.zeros(3), np.zeros(3)])
        return np.stack([state.p, state.v, np.zeros(3)])

    def tracking_error(self, t_now: float, state: State) -> float:
        """The vehicle's tracking error now, max(|p - p_ref| [m], |v - v_ref| [m/s]) against the trajectory in
        force (0 without one, or with ``frs_from_tracking_error`` off): the next trajectory starts from the
        reference, so this error is where its reachable set starts (the paper's Q_0^k = the previous error set)."""
        tr = self.trajectory
        if not self.cfg.frs_from_tracking_error or tr is None:
            return 0.0
        t = min(max(t_now, tr.t0), tr.t_end)
        e = max(float(np.linalg.norm(state.p - tr.position(t))), float(np.linalg.norm(state.v - tr.velocity(t))))
        return e if math.isfinite(e) else 0.0

    def check(self, t_now: float, esdf, obstacles) -> CheckResult:
        if self.trajectory is None:
            return CheckResult(True, np.inf)
        return collision_check(self.trajectory, self.radii, self.planner.config.delta, t_now, self.cfg.check_horizon,
                               self.cfg.check_dt, esdf, obstacles, self.cfg.trigger_static, self.cfg.trigger_dynamic,
                               self.r_ego)

    def update(self, t_now: float, state: State, esdf, obstacles: list[Obstacle],
               disturbance: Disturbance | None) -> Trajectory | None:
        """Advance the state machine by one planner tick; returns a new trajectory or None.

        Replans on a new goal, a failed collision check of the trajectory in force, a grown
        disturbance bound, the period, a short remaining trajectory, or a retry after a failure;
        a failed plan keeps the trajectory in force or brakes (module docstring).

        Parameters
        ----------
        t_now : float
            Current time [s], node clock (the clock the trajectories are stamped with).
        state : State
            The vehicle's measured state (world ENU).
        esdf : Esdf
            The static map.
        obstacles : list of Obstacle
            The moving obstacles as last measured (predicted with constant velocity).
        disturbance : Disturbance or None
            The observer's estimate (force and per-axis bound), None without one.

        Returns
        -------
        Trajectory or None
            A new trajectory to publish (a plan or a stopping trajectory), or None when the one
            in force stays (:attr:`mode`, :attr:`message` and :attr:`last_result` say why).
        """
        if self.goal is None or self.mode == Mode.WAIT_GOAL:
            return None
        if self.mode == Mode.GOAL_REACHED and not self._new_goal:
            return None
        dist_goal = float(np.linalg.norm(state.p - self.goal))
        if (self.trajectory is not None and not self.braking and t_now >= self.trajectory.t_end
                and np.linalg.norm(self.trajectory.position(self.trajectory.t_end) - self.goal) <= self.cfg.goal_tolerance
                and dist_goal <= self.cfg.reached_tolerance):
            self.mode = Mode.GOAL_REACHED
            self.message = "goal reached"
            return None
        self.last_check = chk = self.check(t_now, esdf, obstacles)
        why = None
        if self._new_goal:
            why = "new goal"
        elif not chk.ok:
            why = f"collision check ({chk.kind}, margin {chk.margin:.2f} m at t+{(chk.t or t_now) - t_now:.1f} s)"
        elif self._bound_grew(disturbance):
            why = "disturbance bound grew"
        elif self.braking or self.mode == Mode.EMERGENCY_STOP:
            why = "retry after failure" if t_now - self.last_plan_t >= min(self.cfg.period, 0.5) else None
        elif t_now - self.last_plan_t >= self.cfg.period:
            why = "period"
        elif self.trajectory is not None and self.trajectory.t_end - t_now < self.cfg.short_horizon and \
                np.linalg.norm(self.trajectory.position(self.trajectory.t_end) - self.goal) > self.cfg.goal_tolerance:
            why = "short remaining trajectory"
        if why is None:
            return None
        return self._plan(t_now, state, esdf, obstacles, disturbance, why, chk)

    def _bound_grew(self, disturbance: Disturbance | None) -> bool:
        """The estimate's bound is above what the FRS of the trajectory in force assumed (module docstring)."""
        if disturbance is None or self.radii is None or self.braking or not getattr(self.planner.config, "frs", True):
            return False  # without the FRS (the fixed-clearance baseline) the bound changes no radius
        b = np.asarray(disturbance.bound, float)
        return bool(np.any(b > (1.0 + self.cfg.bound_growth) * self.plan_bound + self.cfg.bound_growth_abs))

    def _plan(self, t_now, state, esdf, obstacles, disturbance, why, chk) -> Trajectory | None:
        t0 = t_now + self.cfg.latency
        start = self.start_state(t0, state)
        if self.mode not in (Mode.EMERGENCY_STOP,):
            self.mode = Mode.PLAN if self.trajectory is None else Mode.REPLAN
        self.last_plan_t = t_now
        res = self.planner.plan(start, self.goal, t0, esdf, obstacles, disturbance or Disturbance(t=t_now),
                                initial_error=self.tracking_error(t_now, state))
        self.last_result = res
        self._new_goal = False
        if res.success:
            periodic = why == "period" and chk.ok and not self.braking and self.trajectory is not None
            if periodic and res.trajectory.t_end - t0 > self.cfg.switch_gain ** -1 * (self.trajectory.t_end - t0) \
                    and np.linalg.norm(self.trajectory.position(self.trajectory.t_end) - self.goal) <= self.cfg.goal_tolerance:
                self.mode = Mode.EXECUTE
                self.message = "periodic replan kept the current trajectory (not better)"
                return None
            if periodic and getattr(res, "degraded", False) and not self.degraded \
                    and np.linalg.norm(self.trajectory.position(self.trajectory.t_end) - self.goal) <= self.cfg.goal_tolerance:
                self.mode = Mode.EXECUTE  # a shorter route whose FRS does not fit is not worth the margin
                self.message = "periodic replan kept the current trajectory (the new one is degraded)"
                return None
            self.trajectory = res.trajectory
            self.radii = None if res.frs_radii is None else np.asarray(res.frs_radii, float)
            self.degraded = bool(getattr(res, "degraded", False))
            self.plan_bound = np.zeros(3) if disturbance is None else np.asarray(disturbance.bound, float).copy()
            self.braking = False
            self.failures = 0
            self.replans += 1
            self.plans_ok += 1
            self.mode = Mode.EXECUTE
            self.message = f"planned ({why})"
            return self.trajectory
        self.failures += 1
        # a mover threatens the stop (or the current trajectory): step aside again instead of waiting
        dodge = not chk.ok and chk.kind.startswith("obstacle")
        if self.mode == Mode.EMERGENCY_STOP:
            self.message = f"{self.stop_reason}; retry {self.failures} failed: {res.status}"
            return self._brake(t0, start, esdf, obstacles) if dodge else None
        self.message = f"plan failed ({why}): {res.status} {res.message}".strip()
        unreachable = res.status == "no_path" and bool(getattr(res, "unreachable", False))
        if self.failures >= self.cfg.max_failures or unreachable:
            self.mode = Mode.EMERGENCY_STOP
            self.stop_code = "no_path" if unreachable else "max_failures"
            self.stop_reason = (f"no_path: {res.message}" if unreachable else
                                f"emergency stop after {self.failures} failed plans: {res.status} {res.message}".strip())
            self.message = self.stop_reason
            return self._brake(t0, start, esdf, obstacles) if not self.braking or dodge else None
        if self.trajectory is not None and chk.ok and not self.braking:
            self.mode = Mode.EXECUTE
            return None  # keep the current, still collision-free trajectory
        if not self.braking or dodge:
            return self._brake(t0, start, esdf, obstacles)
        return None

    def _brake(self, t0, start, esdf=None, obstacles=()) -> Trajectory:
        self.trajectory = evasive_stop(start[0], start[1], start[2], t0, self.cfg.a_brake, esdf, list(obstacles or ()),
                                       self.r_ego + self.d_s, self.r_ego + self.cfg.trigger_dynamic + 0.2)
        self.radii = None
        self.braking = True
        if self.mode != Mode.EMERGENCY_STOP:
            self.mode = Mode.REPLAN
        return self.trajectory

    def status(self) -> dict:
        """JSON-able state for ``/seal/planner/state``; with the last plan's degradation report
        (``degraded``, ``clearance_cap`` [m] or None, ``disturbance_clipped``)."""
        res = self.last_result
        cap = getattr(res, "clearance_cap", np.inf)
        return {"mode": self.mode.value, "message": self.message, "goal": None if self.goal is None else self.goal.tolist(),
                "stop_code": self.stop_code,
                "replans": self.replans, "failures": self.failures, "braking": self.braking,
                "check_margin": None if self.last_check is None or not np.isfinite(self.last_check.margin)
                else round(self.last_check.margin, 3),
                "degraded": bool(getattr(res, "degraded", False)),
                "clearance_cap": round(float(cap), 3) if np.isfinite(cap) else None,
                "disturbance_clipped": bool(getattr(res, "disturbance_clipped", False))}


def conservative_obstacles(obstacles: list[Obstacle], t: float, timeout: float) -> list[Obstacle]:
    """Moving obstacles to plan against at time ``t`` [s], given their last measurements.

    An obstacle measured at most ``timeout`` [s] ago is kept as measured (the planner predicts
    it with constant velocity). An older one is frozen at its prediction for ``o.t + timeout``
    and its radius grows by ``speed * (age - timeout)``: wherever it went since, it is inside.
    """
    out = []
    for o in obstacles:
        age = t - o.t
        if age <= timeout:
            out.append(o)
            continue
        grow = float(np.linalg.norm(o.velocity)) * (age - timeout)
        out.append(Obstacle(id=o.id, position=o.predict(o.t + timeout), velocity=np.zeros(3), radius=o.radius + grow,
                            height=o.height, t=t))
    return out
