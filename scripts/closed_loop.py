"""Headless closed loop: the nodes' loop classes, in one process, in lockstep.

Every flight-stack core is driven through the class its node drives, with what the node would
receive (each value through its message converter in ``seal_msgs_py.convert``):

* plant + wind + obstacle events: ``seal_sim`` ``Simulator`` (RK4 at the plant rate >= 500 Hz,
  stepped in 10 ms control ticks; ``sim_node`` steps the same simulator);
* observer: ``Gpio`` as ``observer_node`` drives it: each odometry updates it with the thrust
  acting at its stamp (``seal_observer.core.applied_thrust``: the newest command, or with the
  vehicle's ``rate_delay`` the one stamped that much earlier; none before the first command: no
  update), and each update gives the two disturbance messages, joined by a ``DisturbanceJoiner``
  into complete estimates;
* controller: ``seal_controller.core.supervisor.Supervisor`` (what ``controller_node`` does each tick:
  odometry and disturbance staleness, hold, hover fallback, the NMPC or SE3 tracker), ticked at the
  odometry's stamp (``Supervisor.measurement_time``); commands go to the plant through
  ``command_to_msg`` / ``msg_to_command``;
* planner: ``seal_planner.core.planner_loop.PlannerLoop`` (what ``planner_node`` does: odometry,
  obstacle and disturbance staleness, the goal inbox and rate limit, goal validation, the
  ``Replanner`` state machine), ticked every ``planner_period`` (default ``1 / update_rate`` of the
  planner config, the node's timer); the map and the moving obstacles go through their point clouds
  (float32, as ``sim_node`` publishes them), obstacles once per planner tick; trajectories through
  ``trajectory_to_msg`` / ``msg_to_trajectory`` (the controller tracks what ``controller_node``
  would receive).

Order within a tick (the graph has no fixed order; this one is documented and fixed): odometry ->
observer -> disturbance to controller and planner -> goal (see below) -> planner tick -> trajectory
delivery -> controller tick -> plant step.

Start (as ``seal_launch.py``): the vehicle holds its start position (controller ``hold``) until the
observer reports its estimate settled (``Gpio.settled``; the launcher waits for the observer's
"settled" diagnostic, at most 10 s), then the first goal is sent; without the observer it is
sent at t = 0; if the observer has not settled after ``settle_timeout`` s of simulated time it
is sent anyway. Later goals are sent when the planner reports the previous one reached.

Planner latency: simulated time is frozen while the planner computes; a new trajectory
is delivered to the controller at its start ``t0 = t + latency`` (``replan.latency``, default
0.05 s, after the request), starting from the reference state at that time, and the controller
keeps tracking the previous trajectory until then. So a plan's effect is delayed by a fixed,
documented latency rather than by this machine's compute time (which would make results depend
on the machine); the measured plan times are reported (``plan_ms_p50``/``plan_ms_p99``) so the
assumption can be checked.

Without the observer (``use_observer=False``) neither the controller nor the planner gets a
disturbance estimate (the planner's FRS then only has its epsilon/initial-set terms).

Vehicle: the flight stack's nominal parameters come from the scenario's vehicle file
(``seal_sim.core.scenario.vehicle_file``, what the launcher gives every node as ``vehicle_config``),
or from ``vehicle`` (as ``seal_launch.py --vehicle``); the plant is the scenario's (its
``plant_overrides`` and per-seed variations are the plant's alone).

Metrics (returned dict), counted from the first goal on (the hover before it is not the flight):
``success`` (last goal reached, no collision), ``collision``, ``reached_goal``, ``time_s`` (simulated
time from the first goal to the end, as the launcher's summary), ``t_goal_s`` (when the first goal
was sent, scenario time), ``min_clearance_m`` (exact, from the simulator, whole episode),
``tracking_err_avg_m``/``max`` (true position vs the controller's reference in force, per control
tick), ``frs_coverage`` (fraction of ticks with an FRS radius at which the true tracking error is
within ``d_q - r_ego``, the error part of the radius the planner used), ``replans``,
``reason`` (why the episode ended: ``goal_reached``, ``collision``, ``no_path``, ``time_limit``, ...),
``path_length_m`` (true flown path), ``plans_after_settled`` / ``zero_bound_plans`` (planner runs
after the observer's ``settled``, and those of them given no estimate or one whose bound
``b_bar`` is zero on every axis: the FRS then shrinks to the fixed clearance; both None
without the observer).

Budgets: the planner runs with ``deterministic: true`` (A* expansions and L-BFGS iterations,
no wall-clock budgets), so a run gives the same result on any machine. An unreachable goal
(the planner's ``no_path`` proof) ends the episode at once with ``reason = "no_path"``.
"""
from __future__ import annotations

import time

import numpy as np

CONTROL_DT = 0.01
#: simulated seconds the start waits at most for the observer's "settled" (the launcher waits 10 s)
SETTLE_TIMEOUT = 10.0
#: per-tick series of ``keep_trace``: t [s]; p, p_ref [m] (true / reference position); radius [m] (FRS d_q in force,
#: NaN without); v [m/s] true velocity (world); thrust [N], rates [rad/s, FLU] the command; F_hat, bound [N] the
#: observer's estimate and b_bar (NaN before it is initialised); F_true [N] the simulator's disturbance force;
#: mode: the controller's mode (``Supervisor``: hold, track, ...).
TRACE_KEYS = ("t", "p", "p_ref", "radius", "v", "thrust", "rates", "F_hat", "bound", "F_true", "mode")


def _end_reason(events, rp, reached: bool) -> str:
    """Why the episode ended: "goal_reached", "collision", "no_path", "out_of_bounds", "time_limit"
    (with the planner's emergency-stop reason appended when it was in that state)."""
    kinds = [e["type"] for e in events]
    if "collision" in kinds:
        return "collision"
    if reached:
        return "goal_reached"
    if rp.stop_code == "no_path":
        return "no_path"
    end = next((k for k in ("out_of_bounds", "time_limit") if k in kinds), "stopped")
    return f"{end} ({rp.stop_reason})" if rp.stop_reason else end


def flight_stack(sc, planner: str = "seal", tracker: str = "nmpc", vehicle: str | None = None):
    """The loop classes the nodes build for scenario ``sc`` (a loaded ``Scenario``), configured as the
    launcher configures the nodes: ``(vehicle, planner config, PlannerLoop, Gpio, Supervisor)``.

    planner: ``seal`` (FRS clearance) or ``baseline`` (``frs: false``); the planner's map box is the
    scenario's bounds and its budgets are deterministic (lockstep); tracker: ``nmpc`` | ``se3``; vehicle: a
    shipped vehicle name or YAML for the flight stack (``seal_launch.py --vehicle``; None: the scenario's)."""
    from seal_controller.core.config import load_controller_config
    from seal_controller.core.se3 import make_tracker
    from seal_controller.core.supervisor import Supervisor
    from seal_msgs_py.params import config_from_dict, to_dict
    from seal_msgs_py.vehicle import load_vehicle
    from seal_msgs_py.vehicle import vehicle_file as named_vehicle_file
    from seal_observer.core.config import load_observer_config
    from seal_observer.core.gpio import Gpio
    from seal_planner.core.config import load_planner_config
    from seal_planner.core.planner_loop import PlannerLoop
    from seal_sim.core.scenario import vehicle_file

    if planner not in ("seal", "baseline"):
        raise ValueError(f"planner must be 'seal' or 'baseline', got {planner!r}")
    vfile = named_vehicle_file(vehicle) if vehicle else vehicle_file(sc)
    vp = load_vehicle(vfile or None)
    lo, hi = sc.bounds
    pcfg = load_planner_config()
    # lockstep: budgets count A* expansions and L-BFGS iterations, never wall time (same result on any machine)
    pcfg = config_from_dict(type(pcfg), {**to_dict(pcfg), "deterministic": True, "vehicle_config": vfile,
                                         "map_min": [float(x) for x in lo], "map_max": [float(x) for x in hi],
                                         **({"frs": False} if planner == "baseline" else {})})
    ccfg = load_controller_config(overrides={"tracker": tracker})
    return (vp, pcfg, PlannerLoop(pcfg, vp), Gpio(load_observer_config(), vp), Supervisor(ccfg, vp, nmpc=make_tracker(ccfg, vp)))


def fly(scenario, planner: str = "seal", use_observer: bool = True, seed: int | None = None, overrides: dict | None = None,
        planner_period: float | None = None, keep_trace: bool = False, progress=None, tracker: str = "nmpc",
        settle_timeout: float = SETTLE_TIMEOUT, max_ticks: int | None = None, vehicle: str | None = None) -> dict:
    """Fly one scenario (path or shipped name) headless; see the module docstring.

    tracker: ``nmpc`` (the disturbance-aware NMPC) or ``se3`` (the geometric SE(3) peer, which
    ignores the estimate); the plant is the scenario's (``plant_overrides``, e.g.
    ``{"plant_overrides": {"rate_loop": "px4_pid"}}``). planner_period [s]: the planner's timer
    (None: ``1 / update_rate`` of the planner config, as ``planner_node``). max_ticks: stop after
    this many control ticks (None: when the episode ends). vehicle: the flight stack's vehicle (a shipped
    name or YAML, as ``seal_launch.py --vehicle``; None: the scenario's). ``keep_trace`` also returns ``commands``:
    per tick ``(t, thrust, rates)`` exactly as sent to the plant."""
    from seal_sim.core.scenario import load_scenario

    sc = load_scenario(scenario, overrides=overrides)
    goals = [np.asarray(g, float) for g in sc.goals]
    if not goals:
        raise ValueError(f"{sc.source}: field 'goals': a closed-loop flight needs at least one goal")
    flight = _Flight(sc, goals, planner, tracker, vehicle, use_observer=use_observer, seed=seed,
                     planner_period=planner_period, settle_timeout=settle_timeout, keep_trace=keep_trace)
    ticks = 0
    wall0 = time.time()
    while not flight.sim.done and (max_ticks is None or ticks < max_ticks):
        if not flight.tick():
            break  # the goal is proven unreachable: the episode ends (reason "no_path")
        ticks += 1
        if progress is not None and ticks % 500 == 0:
            progress(flight.sim.t, sc.time_limit)
    return flight.result(wall0)


def _frs_radius(rp, delivered, t: float, delta: float) -> float | None:
    """The FRS radius d_q [m] in force at ``t``: the planner's radius for the knot of the trajectory the
    controller tracks (``delivered``), if that is the planner's current one; None otherwise."""
    if rp.radii is None or delivered is None or delivered is not rp.trajectory:
        return None
    k = int(round((t - delivered.t0) / delta))
    return float(rp.radii[k]) if 0 <= k < len(rp.radii) else None


class _Metrics:
    """The running sums behind the returned metrics (module docstring), counted from the first goal on."""

    def __init__(self):
        self.errs: list[float] = []  # per tick |p_true - p_ref| [m]
        self.covered = 0  # ticks with an FRS radius whose error is within d_q - r_ego
        self.with_radius = 0  # ticks with an FRS radius
        self.path_len = 0.0  # [m] true flown path
        self.p_prev = None
        self.plan_ms: list[float] = []  # wall time of each planner run [ms]
        self.settled_plans = 0  # planner runs after the observer settled
        self.zero_bound_plans = 0  # ... of them with no estimate or b_bar = 0 on every axis

    def add_plan(self, dist) -> None:
        """A planner run after the observer settled, on estimate ``dist`` (None: none)."""
        self.settled_plans += 1
        self.zero_bound_plans += dist is None or not np.any(np.asarray(dist.bound) > 0)

    def add_tick(self, p, p_ref, radius: float | None, r_ego: float) -> None:
        """One control tick: true position p (3,) [m], reference p_ref (3,) (None: no reference, error 0)."""
        e = float(np.linalg.norm(p - p_ref)) if p_ref is not None else 0.0
        self.errs.append(e)
        if self.p_prev is not None:
            self.path_len += float(np.linalg.norm(p - self.p_prev))
        self.p_prev = p.copy()
        if radius is not None:
            self.with_radius += 1
            self.covered += e <= radius - r_ego + 1e-9


class _Trace:
    """What ``keep_trace`` returns: the per-tick series (``TRACE_KEYS``), the commands as sent, the plans."""

    def __init__(self):
        self.series = {k: [] for k in TRACE_KEYS}
        self.commands: list = []  # per tick (t, thrust, rates)
        self.plans: list = []  # per new trajectory: when and why it was planned and its FRS radii

    def add_plan(self, t: float, new, rp) -> None:
        self.plans.append({"t": t, "t0": new.t0, "message": rp.message,
                           "frs_radii": None if rp.radii is None else np.array(rp.radii)})

    def add_tick(self, t: float, ts, p_ref, radius, cmd, dist, f_true, mode) -> None:
        """One tick: true state ts, reference position p_ref (None: none), FRS radius (None: none), the command
        sent, the joined estimate (None: none yet), the simulator's disturbance force, the controller's mode."""
        self.commands.append((t, cmd.thrust, np.array(cmd.rates)))
        s = self.series
        s["t"].append(t)
        s["p"].append(ts.p.copy())
        s["p_ref"].append(p_ref if p_ref is not None else ts.p.copy())
        s["radius"].append(np.nan if radius is None else radius)
        s["v"].append(ts.v.copy())
        s["thrust"].append(cmd.thrust)
        s["rates"].append(np.array(cmd.rates))
        s["F_hat"].append(dist.force.copy() if dist is not None else np.full(3, np.nan))
        s["bound"].append(dist.bound.copy() if dist is not None else np.full(3, np.nan))
        s["F_true"].append(f_true)
        s["mode"].append(mode)

    def result(self) -> dict:
        return {"trace": {k: np.asarray(v) for k, v in self.series.items()}, "commands": self.commands}


class _Flight:
    """One lockstep episode: the simulator and the nodes' loop classes, stepped one control tick at a time
    in the documented order (module docstring)."""

    def __init__(self, sc, goals, planner: str, tracker: str, vehicle, *, use_observer: bool, seed, planner_period,
                 settle_timeout: float, keep_trace: bool):
        from seal_msgs_py.types import Command
        from seal_observer.core.applied_thrust import AppliedThrust
        from seal_sim.core.simulator import Simulator

        from seal_msgs_py import convert

        self.sc, self.goals, self.planner, self.use_observer = sc, goals, planner, use_observer
        self.settle_timeout = settle_timeout
        self.vehicle, self.pcfg, self.loop, self.obs, self.sup = flight_stack(sc, planner, tracker, vehicle)
        self.rp = self.loop.rp
        self.period = 1.0 / self.pcfg.update_rate if planner_period is None else float(planner_period)
        self.sim = Simulator(sc, seed=seed)
        self.s = self.sim.reset()
        self.loop.on_map(convert.cloud_to_points(convert.points_to_cloud(
            self.sim.occupied_points(self.pcfg.map_resolution), 0.0)))
        self.joiner = convert.DisturbanceJoiner()
        self.thrusts = AppliedThrust(self.vehicle.rate_delay)  # the commands the observer received
        self.cmd = Command(thrust=self.vehicle.hover_thrust, t=0.0)
        self.pending: list = []  # (t0, message, planner trajectory) published, not yet delivered
        self.delivered = None  # the planner trajectory whose message the controller tracks
        self.goal_i, self.t_goal = -1, None
        self.next_plan = 0.0
        self.trajectories: list = []
        self.metrics = _Metrics()
        self.trace = _Trace() if keep_trace else None

    def tick(self) -> bool:
        """One control tick; False when the episode ends before the plant step (the goal proven unreachable)."""
        from seal_msgs_py import convert

        t = self.sim.t
        state = convert.odometry_to_state(convert.state_to_odometry(self.s))  # what every node receives
        dist = self._observe(state)
        self._node_inputs(state, dist, t)
        self._send_goal(t)
        if t >= self.next_plan - 1e-9 and not self._plan(t):
            return False
        out = self._control(state, t)
        ref = self.sup.trajectory if self.sup.trajectory is not None else self.sup.hold
        ts = self.sim.true_state
        radius = None
        if self.t_goal is not None:
            radius = _frs_radius(self.rp, self.delivered, t, self.pcfg.delta)
            self.metrics.add_tick(ts.p, ref.position(t) if ref is not None else None, radius, self.vehicle.radius)
        if self.trace is not None:
            self.trace.add_tick(t, ts, ref.position(t) if ref is not None else None, radius, self.cmd, dist,
                                self.sim.disturbance_force, out.mode)
        self.s = self.sim.step(self.cmd, CONTROL_DT)
        return True

    def _observe(self, state):
        """observer_node: update the observer with the thrust acting at the odometry's stamp and join its two
        disturbance messages; returns the latest complete estimate (None: none yet)."""
        from seal_msgs_py import convert

        if self.use_observer and len(self.thrusts) and self.obs.update_state(state, self.thrusts.at(state.t)) >= 0:
            for m, half in zip(convert.disturbance_to_msgs(self.obs.disturbance()),
                               (self.joiner.force, self.joiner.rate_bound)):
                half(m)
        return self.joiner.latest()

    def _node_inputs(self, state, dist, t: float) -> None:
        """The controller_node's and planner_node's odometry and disturbance subscriptions."""
        self.sup.on_odometry(state, t)
        self.loop.on_odometry(state)
        if dist is not None:
            self.sup.on_disturbance(dist, t)
            self.loop.on_disturbance(dist)

    def _send_goal(self, t: float) -> None:
        """The launcher: the first goal once the observer settled (or at once / after the settle timeout),
        the next one when the planner reached the previous."""
        from seal_planner.core.replan import Mode

        from seal_msgs_py import convert

        if self.goal_i < 0 and (not self.use_observer or self.obs.settled or t >= self.settle_timeout - 1e-9):
            self.goal_i, self.t_goal = 0, t
        elif (0 <= self.goal_i < len(self.goals) - 1 and self.rp.mode == Mode.GOAL_REACHED
              and self.sim.goal_index > self.goal_i):
            self.goal_i += 1
        else:
            return
        self.loop.on_goal(convert.pose_stamped_to_goal(convert.pose_stamped(self.goals[self.goal_i], t))[0])

    def _plan(self, t: float) -> bool:
        """The planner_node timer: the moving obstacles, one planner tick, its new trajectory published;
        False when the goal is proven unreachable."""
        from seal_planner.core.replan import Mode

        from seal_msgs_py import convert

        self.next_plan = t + self.period
        self.loop.on_obstacles(convert.cloud_to_obstacles(convert.obstacles_to_cloud(self.sim.moving_obstacles(t), t)))
        t_p = time.perf_counter()
        res = self.loop.tick(t)
        if res.ran:
            self.metrics.plan_ms.append((time.perf_counter() - t_p) * 1e3)
        rejected = [text for level, text in res.logs if level == "error" and "rejected" in text]
        if rejected:
            raise ValueError(f"{self.sc.source}: {rejected[0]}")
        if self.use_observer and res.planned and self.obs.settled:  # the planner ran on this estimate
            self.metrics.add_plan(res.disturbance)
        if self.rp.mode == Mode.EMERGENCY_STOP and self.rp.stop_code == "no_path":
            return False
        new = res.trajectory
        if new is not None:
            self.pending.append((new.t0, convert.trajectory_to_msg(new), new))
            self.trajectories.append(new)
            if self.trace is not None:
                self.trace.add_plan(t, new, self.rp)
        return True

    def _control(self, state, t: float):
        """Trajectory delivery (the latency model), then the controller_node tick; returns the Supervisor's output."""
        from seal_msgs_py import convert

        while self.pending and t >= self.pending[0][0] - 1e-9:
            _, msg, self.delivered = self.pending.pop(0)
            self.sup.on_trajectory(convert.msg_to_trajectory(msg), msg.header.frame_id)
        out = self.sup.tick(self.sup.measurement_time(state.t, t))
        if out.command is not None and out.command.is_finite():  # the node publishes nothing else
            self.cmd = convert.msg_to_command(convert.command_to_msg(out.command))
            self.thrusts.add(self.cmd.t, self.cmd.thrust)
        return out

    def result(self, wall0: float) -> dict:
        """The returned metrics (module docstring); ``wall0``: ``time.time()`` when the flight started."""
        sim, rp, m, use_observer = self.sim, self.rp, self.metrics, self.use_observer
        summary = sim.summary()
        ev = summary["events"]
        reached = summary["goals_reached"] >= len(self.goals)
        out = {
            "success": bool(summary["success"]),
            "collision": any(e["type"] == "collision" for e in ev),
            "reached_goal": reached,
            "time_s": float(sim.t - (self.t_goal if self.t_goal is not None else sim.t)),
            "t_goal_s": self.t_goal,
            "min_clearance_m": float(summary["min_clearance"]),
            "tracking_err_avg_m": float(np.mean(m.errs)) if m.errs else None,
            "tracking_err_max_m": float(np.max(m.errs)) if m.errs else None,
            "frs_coverage": (m.covered / m.with_radius) if m.with_radius else None,
            "replans": max(rp.replans - 1, 0),
            "path_length_m": m.path_len,
            "plans_after_settled": m.settled_plans if use_observer else None,
            "zero_bound_plans": m.zero_bound_plans if use_observer else None,
            "planner": self.planner,
            "observer": use_observer,
            "plan_ms_p50": float(np.percentile(m.plan_ms, 50)) if m.plan_ms else None,
            "plan_ms_p99": float(np.percentile(m.plan_ms, 99)) if m.plan_ms else None,
            "planner_mode": rp.mode.value,
            "planner_message": rp.message,
            "reason": _end_reason(ev, rp, reached),
            "events": ev,
            "wall_s": time.time() - wall0,
        }
        out["real_time_factor"] = float(sim.t) / max(out["wall_s"], 1e-9)
        if self.trace is not None:
            out.update(self.trace.result())
            out["trajectories"] = self.trajectories
            out["plans"] = self.trace.plans
            out["scenario"] = self.sc
            out["limits"] = self._limits()
        return out

    def _limits(self) -> dict:
        """The planner's clearances and the vehicle's limits the trace is checked against (plots)."""
        pcfg, vehicle = self.pcfg, self.vehicle
        return {"d_s": pcfg.d_s, "d_c": pcfg.d_c, "frs": pcfg.frs, "delta": pcfg.delta, "v_max": pcfg.v_max,
                "r_ego": vehicle.radius, "thrust_min": vehicle.thrust_min, "thrust_max": vehicle.thrust_max,
                "body_rate_max": list(vehicle.body_rate_max)}
