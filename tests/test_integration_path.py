"""One integration path: the node graph's loop classes and the headless runner give the same flight.

* ``test_nodes_in_process_and_headless_runner_send_identical_commands``: the scenario ``default``
  (wind, a moving column) with a vehicle file of its own, flown for ``N_TICKS`` control ticks twice:
  (a) through the real node objects (``observer_node``, ``controller_node``, ``planner_node``) built
  in-process, every input a ROS message handed to the node's callback, their publishers captured, the
  clock set per tick; (b) through ``closed_loop.fly``. Compared, tick by tick and bit for bit: the
  command sent to the plant (stamp [s], collective thrust [N], body rates [rad/s]); and every
  trajectory the planner published (start t0 and the sampled points of its message). Both feed
  the simulator in the order ``closed_loop`` documents; the run covers the hold before the observer
  settled, the goal, the first plans and tracking with the estimate.
* the goal-rate limit under a flood of 1,000 goals per second, and the staleness rules of
  :class:`seal_planner.core.planner_loop.PlannerLoop` (no ROS);
* the headless runner sends the first goal once the observer settled (as the launcher);
* one vehicle file for every consumer: the scenario's (or a named one) in the headless flight stack,
  ``vehicle_config`` in the nodes (an unreadable one: exit 2 with one line).
"""
from __future__ import annotations

import numpy as np
import pytest
from seal_msgs_py.types import Disturbance, Obstacle, State

N_TICKS = 500  # 5 s: ~1.3 s hold until the observer settled, the goal, the first plans, 3.7 s of tracking and replans


class _Capture:
    """Stands in for an rclpy publisher: keeps what is published."""

    def __init__(self):
        self.msgs = []

    def publish(self, msg):
        self.msgs.append(msg)

    def get_subscription_count(self):
        return 0


def _vehicle_file(tmp_path):
    from seal_msgs_py.params import package_config

    text = package_config("seal_msgs_py", "vehicle.yaml").read_text()
    assert "radius: 0.25 " in text
    f = tmp_path / "vehicle_wide.yaml"
    assert "rate_delay" not in text
    # a wider vehicle with a dead time: the planner's r_ego, the NMPC's delay compensation and the observer's
    # applied-thrust pairing all depend on the file
    f.write_text(text.replace("radius: 0.25 ", "radius: 0.27 ").rstrip("\n") + "\n    rate_delay: 0.03\n")
    return f


def _fly_nodes(scenario, overrides, n_ticks):
    """Fly ``n_ticks`` through the node objects (see the module docstring); returns (commands, trajectory messages, nodes)."""
    import rclpy
    from rclpy.parameter import Parameter
    from seal_controller.controller_node import ControllerNode
    from seal_observer.observer_node import ObserverNode
    from seal_planner.core.config import load_planner_config
    from seal_planner.planner_node import PlannerNode
    from seal_sim.core.scenario import load_scenario, vehicle_file
    from seal_sim.core.simulator import Simulator

    from seal_msgs_py import convert

    sc = load_scenario(scenario, overrides=overrides)
    lo, hi = sc.bounds
    vfile = vehicle_file(sc)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        veh = [Parameter("vehicle_config", value=vfile)]
        obs = ObserverNode(context=ctx, parameter_overrides=veh)
        ctl = ControllerNode(context=ctx, parameter_overrides=veh)
        pln = PlannerNode(context=ctx, parameter_overrides=veh + [
            Parameter("deterministic", value=True), Parameter("publish_viz", value=False),
            Parameter("map_min", value=[float(x) for x in lo]), Parameter("map_max", value=[float(x) for x in hi])])
        clock = [0.0]
        ctl.now = pln.now = obs.now = lambda: clock[0]
        ctl.pub_cmd, ctl.pub_path, ctl.pub_diag = _Capture(), _Capture(), _Capture()
        obs.pub_force, obs.pub_rate, obs.pub_diag = _Capture(), _Capture(), _Capture()
        pln.pub_traj, pln.pub_state = _Capture(), _Capture()
        period = 1.0 / load_planner_config().update_rate
        sim = Simulator(sc)
        s = sim.reset()
        pln.on_map(convert.points_to_cloud(sim.occupied_points(pln.cfg.map_resolution), 0.0))
        goal_sent, next_plan, pending, n_traj = False, 0.0, [], 0
        commands = []
        for _ in range(n_ticks):
            t = clock[0] = sim.t
            odom = convert.state_to_odometry(s)
            nf, nr = len(obs.pub_force.msgs), len(obs.pub_rate.msgs)
            obs.on_odom(odom)
            for f, r in zip(obs.pub_force.msgs[nf:], obs.pub_rate.msgs[nr:]):  # the observer publishes force, then rate/bound
                ctl.on_dist(f)
                pln.on_dist(f)
                ctl.on_rate_bound(r)
                pln.on_dist_rb(r)
            pln.on_odom(odom)
            if not goal_sent and obs.gpio.settled:  # the launcher sends the goal once the observer settled
                pln.on_goal(convert.pose_stamped(sc.goals[0], t))
                goal_sent = True
            if t >= next_plan - 1e-9:
                next_plan = t + period
                pln.on_obstacles(convert.obstacles_to_cloud(sim.moving_obstacles(t), t))
                pln.tick()
                for m in pln.pub_traj.msgs[n_traj:]:
                    pending.append(m)
                n_traj = len(pln.pub_traj.msgs)
            while pending and t >= convert.time_from_msg(pending[0].header.stamp) - 1e-9:
                ctl.on_traj(pending.pop(0))  # delivered at its start t0 (closed_loop's latency model)
            nc = len(ctl.pub_cmd.msgs)
            ctl.on_odom(odom)  # ticks the controller at the odometry's stamp
            assert len(ctl.pub_cmd.msgs) == nc + 1, "the controller sent no command"
            cmd_msg = ctl.pub_cmd.msgs[-1]
            obs.on_cmd(cmd_msg)
            cmd = convert.msg_to_command(cmd_msg)
            commands.append((t, cmd.thrust, np.array(cmd.rates)))
            s = sim.step(cmd, 0.01)
        info = {"vehicle": tuple((v.radius, v.rate_delay) for v in (ctl.sup.vp, pln.vehicle)) + ((None, obs.thrusts.delay),),
                "modes": ctl.sup.mode, "settled": obs.gpio.settled}
        for n in (obs, ctl, pln):
            n.destroy_node()
        return commands, list(pln.pub_traj.msgs), info
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.ros
@pytest.mark.slow
def test_nodes_in_process_and_headless_runner_send_identical_commands(tmp_path):
    import closed_loop

    from seal_msgs_py import convert

    overrides = {"vehicle": str(_vehicle_file(tmp_path))}
    node_cmds, node_trajs, info = _fly_nodes("default", overrides, N_TICKS)
    r = closed_loop.fly("default", overrides=overrides, keep_trace=True, max_ticks=N_TICKS)
    cl_cmds = r["commands"]
    # every consumer took the scenario's vehicle file
    assert info["vehicle"] == ((0.27, 0.03), (0.27, 0.03), (None, 0.03)) and r["limits"]["r_ego"] == 0.27
    # not a trivial run: the hold before the goal, plans, tracking with the disturbance estimate
    modes = list(r["trace"]["mode"])
    assert modes[0] == "hold" and modes[-1] == "track", modes[::40]
    assert r["t_goal_s"] is not None and 0.5 < r["t_goal_s"] < 2.5 and info["settled"]
    assert len(node_trajs) >= 3 and len(r["trajectories"]) == len(node_trajs)
    assert np.all(np.isfinite(r["trace"]["F_hat"][-1])) and np.linalg.norm(r["trace"]["F_hat"][-1]) > 0.1
    # identical commands, tick by tick
    assert len(cl_cmds) == len(node_cmds) == N_TICKS
    for k, ((ta, fa, wa), (tb, fb, wb)) in enumerate(zip(node_cmds, cl_cmds)):
        assert ta == tb and fa == fb and np.array_equal(wa, wb), f"tick {k} (t = {ta:.2f} s): nodes {fa, wa} vs headless {fb, wb}"
    # identical trajectories as published: stamp and every point (position, velocity, acceleration, time)
    def points(m):
        return [(p.time_from_start.sec, p.time_from_start.nanosec, p.transforms[0].translation, p.velocities[0].linear,
                 p.accelerations[0].linear) for p in m.points]

    for m, tr in zip(node_trajs, r["trajectories"]):
        ref = convert.trajectory_to_msg(tr)
        assert m.header.stamp == ref.header.stamp and points(m) == points(ref)


# --------------------------------------------------------------------------- PlannerLoop without ROS
def _wall_points():
    """A wall at x in [5, 6], y in [-3, 3], 0..4 m high: occupied voxel centres (0.1 m)."""
    xs, ys, zs = np.arange(5.05, 6.0, 0.1), np.arange(-2.95, 3.0, 0.1), np.arange(0.05, 4.0, 0.1)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def _loop(**over):
    from seal_msgs_py.vehicle import load_vehicle
    from seal_planner.core.config import load_planner_config
    from seal_planner.core.planner_loop import PlannerLoop

    cfg = load_planner_config(overrides={"deterministic": True, "map_min": [0.0, -5.0, 0.0], "map_max": [12.0, 5.0, 4.0],
                                         **over})
    loop = PlannerLoop(cfg, load_vehicle())
    loop.on_map(_wall_points())
    return loop


def test_goal_flood_does_not_starve_the_planner(monkeypatch):
    """1,000 goals per second for 5 s of node-clock time (three goals in turn, then a last one), the
    timer ticking at 20 Hz: the state machine takes at most one goal per goal_min_interval, each message
    costs no map work, the planner keeps planning, and the flood's last goal is the one flown."""
    loop = _loop()
    calls = {"set_goal": 0}
    orig = loop.rp.set_goal

    def counting(g, esdf):
        calls["set_goal"] += 1
        return orig(g, esdf)

    monkeypatch.setattr(loop.rp, "set_goal", counting)
    goals = [np.array([10.0, 2.0, 1.5]), np.array([10.0, -2.0, 1.5]), np.array([9.0, 0.0, 1.5])]
    last = np.array([10.0, 0.5, 1.5])
    n_sent, t, ticks, plans = 0, 0.0, 0, 0
    for ms in range(5000):
        t = ms * 1e-3
        loop.on_goal(last if ms == 4999 else goals[ms % 3])
        n_sent += 1
        if ms % 50 == 0:
            loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=t))
            res = loop.tick(t)
            ticks += 1
            plans += res.planned
    assert calls["set_goal"] <= 5.0 / loop.cfg.goal_min_interval + 1
    assert calls["set_goal"] >= 10  # ... but goals are taken all along
    assert loop.goals_received == n_sent and loop.goals_superseded >= n_sent - calls["set_goal"] - 1
    assert plans >= calls["set_goal"] * 0.9  # each taken goal was planned (no tick starved)
    for k in range(1, 10):  # the flood's last goal is taken once the interval has passed, and flown
        loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=t + 0.05 * k))
        loop.tick(t + 0.05 * k)
    assert np.allclose(loop.rp.goal, last)
    assert loop.rp.trajectory is not None and np.linalg.norm(loop.rp.trajectory.position(loop.rp.trajectory.t_end) - last) < 0.3
    st = loop.status()
    assert st["goals_received"] == n_sent and st["goals_superseded"] == loop.goals_superseded


def test_resending_the_goal_being_flown_does_not_replan():
    loop = _loop()
    g = [10.0, 0.5, 1.5]
    for k in range(40):  # the same goal 20 times per second for 2 s
        t = 0.05 * k
        loop.on_goal(g)
        loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=t))
        loop.tick(t)
    assert loop.rp.replans <= 3  # the first plan + periodic replans, no "new goal" replans


def test_goals_outside_the_map_or_in_an_obstacle_get_a_clear_reason_and_wait_for_the_map():
    from seal_msgs_py.vehicle import load_vehicle
    from seal_planner.core.config import load_planner_config
    from seal_planner.core.planner_loop import PlannerLoop

    cfg = load_planner_config(overrides={"deterministic": True, "map_min": [0.0, -5.0, 0.0], "map_max": [12.0, 5.0, 4.0]})
    loop = PlannerLoop(cfg, load_vehicle())
    loop.on_goal([10.0, 0.5, 1.5])
    assert ("info", "goal received, waiting for the map") in loop.take_logs()
    loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=0.0))
    assert not loop.tick(0.0).goal_taken and loop.rp.goal is None
    loop.on_map(_wall_points())
    res = loop.tick(0.05)
    assert res.goal_taken and res.trajectory is not None
    loop.on_goal([50.0, 0.0, 1.5])
    res = loop.tick(1.0)
    assert any(lv == "error" and "outside the map" in tx for lv, tx in res.logs) and loop.goals_rejected == 1
    assert np.allclose(loop.rp.goal, [10.0, 0.5, 1.5])  # the goal in force stays
    loop.on_goal([5.5, 0.0, 1.5])  # inside the wall: moved to the nearest free point
    res = loop.tick(1.5)
    assert any("moved to nearest free point" in tx for _, tx in res.logs)
    assert loop.esdf.distance(loop.rp.goal[None])[0] >= loop.vehicle.radius + cfg.d_s
    loop.on_goal([np.nan, 0.0, 1.5])
    res = loop.tick(2.0)
    assert any(lv == "error" and "not finite" in tx for lv, tx in res.logs)


def test_stale_odometry_stops_planning_and_fresh_odometry_resumes():
    loop = _loop()
    loop.on_goal([10.0, 0.5, 1.5])
    loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=0.0))
    assert loop.tick(0.0).trajectory is not None
    # no new odometry: beyond odom_timeout the state machine is not called (one warning)
    late = loop.cfg.odom_timeout + 0.01
    res = loop.tick(late + 2.0)
    assert not res.ran and any(lv == "warning" and "odometry is" in tx for lv, tx in res.logs)
    res = loop.tick(late + 2.05)
    assert not res.ran and not res.logs  # warned once per stale spell
    loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=late + 2.1))
    res = loop.tick(late + 2.1)
    assert res.ran and ("info", "odometry fresh again: planning") in res.logs


def test_disturbance_newest_complete_estimate_and_timeout():
    loop = _loop()
    loop.on_goal([10.0, 0.5, 1.5])
    d1 = Disturbance(force=[0.0, 2.0, 0.0], bound=[0.3, 0.3, 0.3], t=3.0)
    d0 = Disturbance(force=[0.0, 9.0, 0.0], bound=[0.0, 0.0, 0.0], t=2.9)
    assert loop.on_disturbance(d1) and not loop.on_disturbance(d0)  # an older stamp changes nothing
    loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=3.0))
    res = loop.tick(3.0)
    assert res.disturbance is d1 and res.planned
    # older than disturbance_timeout: planned without it, one warning
    t = 3.0 + loop.cfg.disturbance_timeout + 0.05
    loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=t))
    res = loop.tick(t)
    assert res.ran and res.disturbance is None and any("disturbance estimate is" in tx for _, tx in res.logs)
    st = loop.status()  # the state JSON counts planner runs without a usable bound (the graph's zero-bound count)
    assert st["plans"] == 1 + res.planned and st["plans_zero_bound"] == int(res.planned)
    assert st["plan_bound"] == ([0.3, 0.3, 0.3] if not res.planned else None)
    # a clock jump back by more than 1 s (episode restart) starts over from the new estimate
    d_new = Disturbance(force=[0.0, 1.0, 0.0], bound=[0.2, 0.2, 0.2], t=0.5)
    assert loop.on_disturbance(d_new) and loop.disturbance is d_new


def test_stale_moving_obstacles_are_planned_against_conservatively():
    loop = _loop()
    loop.on_goal([10.0, 0.5, 1.5])
    mover = Obstacle(id=3, position=[8.0, -3.0, 2.0], velocity=[0.0, 1.0, 0.0], radius=0.3, height=4.0, t=0.0)
    loop.on_obstacles([mover])
    loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=0.0))
    assert loop.tick(0.0).obstacles[0].radius == pytest.approx(0.3)
    t = loop.cfg.obstacle_timeout + 1.5
    loop.on_odometry(State(p=[1.0, 0.0, 1.5], t=t))
    (o,) = loop.tick(t).obstacles
    assert o.radius == pytest.approx(0.3 + 1.0 * 1.5) and np.allclose(o.velocity, 0.0)


@pytest.mark.slow
def test_headless_runner_waits_for_the_observer_to_settle():
    import closed_loop
    from seal_msgs_py.vehicle import load_vehicle
    from seal_observer.core.config import load_observer_config
    from seal_observer.core.gpio import Gpio

    settle = Gpio(load_observer_config(), load_vehicle()).settle_time
    r = closed_loop.fly("default", keep_trace=True, max_ticks=250)
    t, modes = r["trace"]["t"], r["trace"]["mode"]
    assert settle <= r["t_goal_s"] <= settle + 0.05, (settle, r["t_goal_s"])
    assert set(modes[t < r["t_goal_s"]]) == {"hold"}  # no plan before the goal
    assert all(p["t"] >= r["t_goal_s"] for p in r["plans"]) and r["plans"]
    r0 = closed_loop.fly("default", use_observer=False, max_ticks=5)
    assert r0["t_goal_s"] == 0.0


def test_headless_flight_stack_takes_the_scenario_vehicle_or_a_named_one(tmp_path):
    import closed_loop
    from seal_msgs_py.vehicle import load_vehicle, vehicle_file
    from seal_sim.core.scenario import load_scenario

    sc = load_scenario("default", overrides={"vehicle": str(_vehicle_file(tmp_path))})
    vp, pcfg, loop, obs, sup = closed_loop.flight_stack(sc)
    assert vp.radius == loop.vehicle.radius == sup.vp.radius == 0.27 and pcfg.vehicle_config.endswith("vehicle_wide.yaml")
    sih = load_vehicle(vehicle_file("px4_sih"))
    vp, pcfg, loop, obs, sup = closed_loop.flight_stack(sc, vehicle="px4_sih")  # as seal_launch.py --vehicle px4_sih
    assert vp == sih and obs.mass == sih.mass and sup.vp == sih and loop.vehicle == sih


@pytest.mark.ros
@pytest.mark.parametrize("exe", ["planner_node", "controller_node"])
def test_node_with_an_unreadable_vehicle_config_exits_2_with_one_line(exe, ros_env, tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    bad = tmp_path / "missing_vehicle.yaml"
    p = subprocess.run([str(Path(sys.executable).parent / exe), "--ros-args", "-p", f"vehicle_config:={bad}"], env=ros_env,
                       capture_output=True, text=True, timeout=180)
    assert p.returncode == 2, p.stderr[-2000:]
    lines = [ln for ln in p.stderr.splitlines() if str(bad) in ln]
    assert len(lines) == 1 and "Traceback" not in p.stderr


def test_headless_run_cli_names_a_bad_vehicle_in_one_line():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "scripts" / "seal_experiment.py"
    p = subprocess.run([sys.executable, str(script), "run", "default", "--vehicle", "no_such_vehicle", "--json"],
                       capture_output=True, text=True, timeout=180)
    assert p.returncode == 2 and "unknown vehicle 'no_such_vehicle'" in p.stderr and "Traceback" not in p.stderr
