"""Headless closed loop: the same cores as the node graph, in one process, in lockstep.

* plant + wind + obstacle events: ``seal_sim`` ``Simulator`` (RK4 at the plant rate >= 500 Hz,
  stepped in 10 ms control ticks);
* observer and NMPC: every 10 ms tick, on the *measured* odometry (noise/latency of the
  scenario), the observer seeing the previously applied thrust;
* planner: the ``Replanner`` state machine every ``planner_period`` (default 0.1 s) of
  simulated time; it replans on its own period, on short remaining trajectories and when
  its collision check fails.

Planner latency: simulated time is frozen while the planner computes; a new trajectory
starts ``latency`` seconds (``replan.latency``, default 0.05 s) after the request, from the
reference state at that time, and the controller keeps tracking the previous trajectory
until then. So a plan's effect is delayed by a fixed, documented latency rather than by this
machine's compute time (which would make results depend on the machine); the measured plan
times are reported (``plan_ms_p50``/``plan_ms_p99``) so the assumption can be checked.

Without the observer (``use_observer=False``) neither the controller nor the planner gets a
disturbance estimate (the planner's FRS then only has its epsilon/initial-set terms).

Metrics (returned dict): ``success`` (last goal reached, no collision), ``collision``,
``reached_goal``, ``time_s`` (simulated), ``min_clearance_m`` (exact, from the simulator),
``tracking_err_avg_m``/``max`` (true position vs the reference in force, per control tick),
``frs_coverage`` (fraction of ticks with an FRS radius at which the true tracking error is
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
#: per-tick series of ``keep_trace``: t [s]; p, p_ref [m] (true / reference position); radius [m] (FRS d_q in force,
#: NaN without); v [m/s] true velocity (world); thrust [N], rates [rad/s, FLU] the command; F_hat, bound [N] the
#: observer's estimate and b_bar (NaN before it is initialised); F_true [N] the simulator's disturbance force.
TRACE_KEYS = ("t", "p", "p_ref", "radius", "v", "thrust", "rates", "F_hat", "bound", "F_true")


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


def fly(scenario, planner: str = "seal", use_observer: bool = True, seed: int | None = None, overrides: dict | None = None,
        planner_period: float = 0.1, keep_trace: bool = False, progress=None, tracker: str = "nmpc") -> dict:
    """Fly one scenario (path or shipped name) headless; see the module docstring.

    tracker: ``nmpc`` (the disturbance-aware NMPC) or ``se3`` (the geometric SE(3) peer, which
    ignores the estimate); the plant is the scenario's (``plant_overrides``, e.g.
    ``{"plant_overrides": {"rate_loop": "px4_pid"}}``)."""
    from seal_controller.core.config import load_controller_config
    from seal_controller.core.se3 import make_tracker
    from seal_msgs_py.params import config_from_dict, to_dict
    from seal_msgs_py.types import Trajectory
    from seal_observer.core.config import load_observer_config
    from seal_observer.core.gpio import Gpio
    from seal_planner.core.config import load_planner_config
    from seal_planner.core.esdf import Esdf
    from seal_planner.core.optimizer import Planner
    from seal_planner.core.replan import Mode, Replanner
    from seal_sim.core.scenario import load_scenario
    from seal_sim.core.simulator import Simulator

    if planner not in ("seal", "baseline"):
        raise ValueError(f"planner must be 'seal' or 'baseline', got {planner!r}")
    sc = load_scenario(scenario, overrides=overrides)
    sim = Simulator(sc, seed=seed)
    vehicle = sc.plant_params.vehicle  # the scenario's vehicle file (nominal parameters of the flight stack)
    pcfg = load_planner_config()
    # lockstep: budgets count A* expansions and L-BFGS iterations, never wall time (same result on any machine)
    pcfg = config_from_dict(type(pcfg), {**to_dict(pcfg), "deterministic": True, **({"frs": False} if planner == "baseline" else {})})
    plan = Planner(pcfg, vehicle)
    lo, hi = sc.bounds
    res = pcfg.map_resolution
    esdf = Esdf.from_points(sim.occupied_points(res), lo, hi, res)
    rp = Replanner(pcfg.replan, plan, r_ego=vehicle.radius, d_s=pcfg.d_s)
    obs = Gpio(load_observer_config(), vehicle)
    nmpc = make_tracker(load_controller_config(overrides={"tracker": tracker}), vehicle)

    s = sim.reset()
    active = Trajectory.hold(s.p, 0.0, yaw=float(s.euler[2]))
    pending = None
    goals = [np.asarray(g, float) for g in sc.goals]
    if not goals:
        raise ValueError(f"{sc.source}: field 'goals': a closed-loop flight needs at least one goal")
    goal_i = 0
    ok, why = rp.set_goal(goals[0], esdf)
    if not ok:
        raise ValueError(f"{sc.source}: goal rejected: {why}")
    thrust = vehicle.hover_thrust
    next_plan = 0.0
    errs, covered, with_radius, plan_ms = [], 0, 0, []
    settled_plans, zero_bound_plans, path_len, p_prev = 0, 0, 0.0, None
    trace = {k: [] for k in TRACE_KEYS} if keep_trace else None
    trajectories, plans = [], []  # plans: per new trajectory, when and why it was planned and its FRS radii
    wall0 = time.time()
    while not sim.done:
        t = sim.t
        dist = None
        if use_observer:
            obs.update_state(s, thrust)
            dist = obs.disturbance() if obs.initialised else None
        if t >= next_plan - 1e-9:
            next_plan = t + planner_period
            t_p = time.perf_counter()
            last = rp.last_result
            new = rp.update(t, s, esdf, sim.moving_obstacles(t), dist)
            plan_ms.append((time.perf_counter() - t_p) * 1e3)
            if use_observer and rp.last_result is not last and obs.settled:  # the planner ran on this estimate
                settled_plans += 1
                zero_bound_plans += dist is None or not np.any(np.asarray(dist.bound) > 0)
            if rp.mode == Mode.EMERGENCY_STOP and rp.stop_code == "no_path":
                break  # the goal is proven unreachable: the episode ends (reason "no_path")
            if new is not None:
                pending = new
                trajectories.append(new)
                if keep_trace:
                    plans.append({"t": t, "t0": new.t0, "message": rp.message,
                                  "frs_radii": None if rp.radii is None else np.array(rp.radii)})
        if pending is not None and t >= pending.t0 - 1e-9:
            active, pending = pending, None
        if rp.mode == Mode.GOAL_REACHED and goal_i + 1 < len(goals) and sim.goal_index > goal_i:
            goal_i += 1
            rp.set_goal(goals[goal_i], esdf)
        cmd = nmpc.solve(s, active, t, dist)
        thrust = cmd.thrust
        ts = sim.true_state
        e = float(np.linalg.norm(ts.p - active.position(t)))
        errs.append(e)
        if p_prev is not None:
            path_len += float(np.linalg.norm(ts.p - p_prev))
        p_prev = ts.p.copy()
        radius = None
        if rp.radii is not None and active is rp.trajectory:
            k = int(round((t - active.t0) / pcfg.delta))
            if 0 <= k < len(rp.radii):
                radius = float(rp.radii[k])
                with_radius += 1
                covered += e <= radius - vehicle.radius + 1e-9
        if keep_trace:
            trace["t"].append(t)
            trace["p"].append(ts.p.copy())
            trace["p_ref"].append(active.position(t))
            trace["radius"].append(np.nan if radius is None else radius)
            trace["v"].append(ts.v.copy())
            trace["thrust"].append(cmd.thrust)
            trace["rates"].append(np.array(cmd.rates))
            trace["F_hat"].append(dist.force.copy() if dist is not None else np.full(3, np.nan))
            trace["bound"].append(dist.bound.copy() if dist is not None else np.full(3, np.nan))
            trace["F_true"].append(sim.disturbance_force)
        s = sim.step(cmd, CONTROL_DT)
        if progress is not None and len(errs) % 500 == 0:
            progress(sim.t, sc.time_limit)
    summary = sim.summary()
    ev = summary["events"]
    out = {
        "success": bool(summary["success"]),
        "collision": any(e["type"] == "collision" for e in ev),
        "reached_goal": summary["goals_reached"] >= len(goals),
        "time_s": float(sim.t),
        "min_clearance_m": float(summary["min_clearance"]),
        "tracking_err_avg_m": float(np.mean(errs)) if errs else None,
        "tracking_err_max_m": float(np.max(errs)) if errs else None,
        "frs_coverage": (covered / with_radius) if with_radius else None,
        "replans": max(rp.replans - 1, 0),
        "path_length_m": path_len,
        "plans_after_settled": settled_plans if use_observer else None,
        "zero_bound_plans": zero_bound_plans if use_observer else None,
        "planner": planner,
        "observer": use_observer,
        "plan_ms_p50": float(np.percentile(plan_ms, 50)) if plan_ms else None,
        "plan_ms_p99": float(np.percentile(plan_ms, 99)) if plan_ms else None,
        "planner_mode": rp.mode.value,
        "planner_message": rp.message,
        "reason": _end_reason(ev, rp, summary["goals_reached"] >= len(goals)),
        "events": ev,
        "wall_s": time.time() - wall0,
    }
    out["real_time_factor"] = out["time_s"] / max(out["wall_s"], 1e-9)
    if keep_trace:
        out["trace"] = {k: np.asarray(v) for k, v in trace.items()}
        out["trajectories"] = trajectories
        out["plans"] = plans
        out["scenario"] = sc
        out["limits"] = {"d_s": pcfg.d_s, "d_c": pcfg.d_c, "frs": pcfg.frs, "delta": pcfg.delta, "v_max": pcfg.v_max,
                         "r_ego": vehicle.radius, "thrust_min": vehicle.thrust_min, "thrust_max": vehicle.thrust_max,
                         "body_rate_max": list(vehicle.body_rate_max)}
    return out
