"""What ``planner_node`` does between a message and :meth:`Replanner.update`, without ROS.

:class:`PlannerLoop` is the planner's counterpart of the controller's ``Supervisor``: the node
converts messages and hands the values to it; the headless lockstep runner
(``scripts/closed_loop.py``) hands it the same values; both call :meth:`PlannerLoop.tick` on the
planner's timer (``update_rate``). All times are on the caller's clock [s] (simulated time under
the simulator); inputs are judged by their *stamps* against ``now``.

Inputs and their rules:

* **map** (:meth:`on_map`: occupied voxel centres (N, 3) [m, world]): the ESDF is rebuilt over the
  configured map box (``map_min``/``map_max``, ``map_resolution``). Without a map no goal is taken
  (it waits in the inbox) and nothing is planned.
* **odometry** (:meth:`on_odometry`: a ``State``): a state stamped more than ``odom_timeout`` before
  ``now`` stops planning (the controller holds the trajectory in force); one warning when it goes
  stale, one note when it is fresh again.
* **moving obstacles** (:meth:`on_obstacles`): planned against through
  :func:`~seal_planner.core.replan.conservative_obstacles` (constant-velocity prediction for at most
  ``obstacle_timeout`` after the stamp, then frozen with a radius growing by ``speed * age``).
* **disturbance estimate** (:meth:`on_disturbance`: a *complete* ``Disturbance``, force, rate and
  bound of one stamp, as ``seal_msgs_py.convert.DisturbanceJoiner`` hands them out): the newest
  stamp is kept; an older one changes nothing, except after a clock jump back by more than 1 s (a
  simulator episode restart), which starts over from it. An estimate stamped more than
  ``disturbance_timeout`` before ``now`` is not used (the planner then plans without one, as
  without the observer; one warning per stale spell).
* **goals** (:meth:`on_goal`: a position (3,) [m, world]): see below.

Goal handling and the goal-rate limit. A goal is put into a one-slot *inbox* (the newest
replaces one waiting there; the replaced ones are counted, ``goals_superseded``); receiving costs
no map work. :meth:`tick` takes the inbox's goal into the state machine when there is a map and
at least ``goal_min_interval`` seconds have passed since it last took one (the first goal at
once). Taking a goal validates it (:meth:`Replanner.set_goal`): not finite or outside the map ->
rejected with the reason; inside an obstacle -> moved to the nearest free point within
``replan.goal_search_radius``, else rejected; the reason is logged and is the status message.
A goal equal to the one being flown (within 1 mm) while the planner is planning or executing it
changes nothing (no replan): re-sending the current goal is not a new request. So a flood of
goals (1,000 per second) costs one conversion and one assignment per message, makes the state
machine take at most ``1 / goal_min_interval`` goals per second, and the flood's last goal is the
one flown; the planner keeps its own cadence (periodic replans and collision checks) meanwhile.

Outputs: :meth:`tick` returns a :class:`PlannerTick` (the new trajectory to publish or None, the
inputs the state machine saw, log lines); :meth:`status` is the JSON-able state the node
publishes on ``/seal/planner/state``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from seal_msgs_py.types import Disturbance, Obstacle, State, Trajectory
from seal_msgs_py.vehicle import VehicleParams

from .config import PlannerConfig
from .esdf import Esdf
from .optimizer import Planner
from .replan import Mode, Replanner, conservative_obstacles

#: a goal within this distance [m] of the goal being flown is the same goal
SAME_GOAL_M = 1e-3
#: an estimate stamped this much [s] before the one in hand means the clock went back (episode restart)
CLOCK_BACK_S = 1.0


@dataclass
class PlannerTick:
    """Outcome of one :meth:`PlannerLoop.tick`.

    trajectory: the new trajectory to publish (None: nothing new); ran: the state machine was
    called (inputs fresh, a map and a goal); planned: the planner ran (a new ``last_result``);
    disturbance / obstacles: what the state machine was given; logs: ``(level, text)`` pairs
    (level ``"info"``, ``"warning"`` or ``"error"``) for the node's logger; goal_taken: a goal was
    taken into the state machine this tick (the status changed).
    """

    trajectory: Trajectory | None = None
    ran: bool = False
    planned: bool = False
    disturbance: Disturbance | None = None
    obstacles: list[Obstacle] = field(default_factory=list)
    logs: list[tuple[str, str]] = field(default_factory=list)
    goal_taken: bool = False


class PlannerLoop:
    """Input freshness, goal inbox and rate limit around :class:`Replanner` (module docstring).

    cfg: the planner node's config (timeouts, map box, ``goal_min_interval``); vehicle: the nominal
    vehicle parameters (radius, limits); planner: a ready :class:`Planner` (default: built from
    ``cfg`` and ``vehicle``).
    """

    def __init__(self, cfg: PlannerConfig, vehicle: VehicleParams, planner: Planner | None = None):
        self.cfg = cfg
        self.vehicle = vehicle
        self.planner = planner if planner is not None else Planner(cfg, vehicle)
        self.rp = Replanner(cfg.replan, self.planner, r_ego=vehicle.radius, d_s=cfg.d_s)
        self.esdf: Esdf | None = None
        self.state: State | None = None
        self.obstacles: list[Obstacle] = []
        self.disturbance: Disturbance | None = None
        self._inbox: np.ndarray | None = None
        self._goal_taken_t = -math.inf
        self._goal_flown: np.ndarray | None = None  # the goal as received (before a move out of an obstacle)
        self.goals_received = 0
        self.goals_superseded = 0
        self.goals_rejected = 0
        self.plans = 0  #: planner runs
        self.plans_zero_bound = 0  #: planner runs given no estimate or one whose bound b_bar is zero on every axis
        self.plan_bound: list[float] | None = None  #: b_bar [N] (3,) of the last planner run (None: no estimate)
        self._stale: set[str] = set()
        self._logs: list[tuple[str, str]] = []

    # ------------------------------------------------------------------ inputs
    def on_map(self, points) -> str:
        """Rebuild the ESDF from occupied voxel centres (N, 3) [m] over the configured map box; returns a log line."""
        c = self.cfg
        self.esdf = Esdf.from_points(np.asarray(points, float).reshape(-1, 3), c.map_min, c.map_max, c.map_resolution)
        return f"map: {len(points)} occupied voxels, ESDF {self.esdf.shape.tolist()} at {c.map_resolution} m"

    def on_odometry(self, state: State) -> None:
        """The newest measured state (its stamp ``state.t`` is what staleness is judged by)."""
        self.state = state

    def on_obstacles(self, obstacles: list[Obstacle]) -> None:
        """The newest moving-obstacle measurement (each with its own stamp ``o.t``)."""
        self.obstacles = list(obstacles)

    def on_disturbance(self, d: Disturbance | None) -> bool:
        """Keep ``d`` if it is the newest complete estimate by stamp (module docstring); returns whether it was kept."""
        if d is None:
            return False
        held = self.disturbance
        if held is not None and d.t <= held.t and d.t >= held.t - CLOCK_BACK_S:
            return False
        self.disturbance = d
        return True

    def on_goal(self, goal) -> None:
        """Put a goal (3,) [m, world] into the inbox (module docstring: goal handling and the rate limit)."""
        self.goals_received += 1
        if self._inbox is not None:
            self.goals_superseded += 1
        self._inbox = np.array(goal, dtype=float).reshape(3)
        if self.esdf is None:
            self._note("no_map", "info", "goal received, waiting for the map")

    # ------------------------------------------------------------------ the step
    def current_disturbance(self, now: float) -> Disturbance | None:
        """The estimate to plan with at ``now``: the newest complete one unless older than ``disturbance_timeout``."""
        d = self.disturbance
        if d is None:
            return None
        if now - d.t > self.cfg.disturbance_timeout:
            self._note("disturbance", "warning", f"disturbance estimate is {now - d.t:.2f} s old "
                                                 f"(> {self.cfg.disturbance_timeout} s): planning without it")
            return None
        self._fresh("disturbance", "disturbance estimate fresh again")
        return d

    def tick(self, now: float) -> PlannerTick:
        """One step of the planner's timer at ``now`` [s]: take a goal (rate-limited), check the
        inputs, run :meth:`Replanner.update`. Never raises on bad estimates or states (they are
        logged and the tick publishes nothing)."""
        out = PlannerTick()
        out.goal_taken = self._take_goal(now)
        if self.esdf is None or self.state is None or self.rp.goal is None:
            return self._done(out)
        age = now - self.state.t
        if age > self.cfg.odom_timeout:
            self._note("odometry", "warning", f"odometry is {age:.2f} s old (> {self.cfg.odom_timeout} s): not planning")
            return self._done(out)
        self._fresh("odometry", "odometry fresh again: planning")
        out.obstacles = conservative_obstacles(self.obstacles, now, self.cfg.obstacle_timeout)
        out.disturbance = self.current_disturbance(now)
        last = self.rp.last_result
        out.ran = True
        try:
            out.trajectory = self.rp.update(now, self.state, self.esdf, out.obstacles, out.disturbance)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as e:  # bad input reached the planner: skip this tick
            self._logs.append(("error", f"planner step failed at t = {now:.3f} s: {e}"))
            out.trajectory = None
        out.planned = self.rp.last_result is not last
        if out.planned:
            d = out.disturbance
            self.plans += 1
            self.plans_zero_bound += d is None or not bool(np.any(d.bound > 0))
            self.plan_bound = None if d is None else [float(b) for b in d.bound]
        if out.trajectory is not None:
            res = self.rp.last_result
            self._logs.append(("info", f"{self.rp.message}; {res.status if res else ''} "
                                       f"{'' if res is None else f'{res.total_ms:.1f} ms'}".rstrip()))
        return self._done(out)

    def _take_goal(self, now: float) -> bool:
        g = self._inbox
        if g is None or self.esdf is None or now - self._goal_taken_t < self.cfg.goal_min_interval:
            return False
        self._inbox = None
        self._goal_taken_t = now
        self._stale.discard("no_map")
        flying = self.rp.mode in (Mode.PLAN, Mode.EXECUTE, Mode.REPLAN)
        if flying and self._goal_flown is not None and float(np.linalg.norm(g - self._goal_flown)) <= SAME_GOAL_M:
            return False  # the goal being flown again: nothing to do
        ok, why = self.rp.set_goal(g, self.esdf)
        if ok:
            self._goal_flown = g
        else:
            self.goals_rejected += 1
        self._logs.append(("info" if ok else "error", why))
        return True

    # ------------------------------------------------------------------ output
    def status(self, plan: Trajectory | None = None) -> dict:
        """The ``/seal/planner/state`` JSON: the state machine's status, the last plan's status and
        time, the goal counters (``goals_received``, ``goals_superseded``, ``goals_rejected``), the
        planner runs (``plans``), those given no estimate or an all-zero bound (``plans_zero_bound``),
        the bound b_bar [N] the last run was given (``plan_bound``, null without an estimate) and,
        after a new trajectory ``plan``, that plan's clearance terms (``"plan"``: its start ``t0``
        [s], the FRS radii d_q^k [m] every ``delta`` from t0, null for a braking trajectory,
        ``d_s``/``d_c``/``r_ego`` [m], ``v_max`` [m/s]) for the flight report."""
        st = self.rp.status()
        res = self.rp.last_result
        if res is not None:
            st.update({"status": res.status, "plan_ms": round(res.total_ms, 3)})
        st.update({"goals_received": self.goals_received, "goals_superseded": self.goals_superseded,
                   "goals_rejected": self.goals_rejected, "plans": self.plans, "plans_zero_bound": self.plans_zero_bound,
                   "plan_bound": None if self.plan_bound is None else [round(b, 4) for b in self.plan_bound]})
        if plan is not None:
            c = self.cfg
            radii = None if self.rp.radii is None else [round(float(r), 4) for r in self.rp.radii]
            st["plan"] = {"t0": plan.t0, "delta": c.delta, "frs_radii": radii, "frs": c.frs,
                          "d_s": c.d_s, "d_c": c.d_c, "r_ego": self.vehicle.radius, "v_max": c.v_max}
        return st

    # ------------------------------------------------------------------ log lines
    def _note(self, key: str, level: str, text: str):
        """Log ``text`` once when the condition ``key`` begins."""
        if key not in self._stale:
            self._stale.add(key)
            self._logs.append((level, text))

    def _fresh(self, key: str, text: str):
        if key in self._stale:
            self._stale.discard(key)
            self._logs.append(("info", text))

    def _done(self, out: PlannerTick) -> PlannerTick:
        out.logs, self._logs = self._logs, []
        return out

    def take_logs(self) -> list[tuple[str, str]]:
        """Log lines produced outside :meth:`tick` (e.g. by :meth:`on_goal`), oldest first."""
        logs, self._logs = self._logs, []
        return logs
