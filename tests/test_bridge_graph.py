"""The full graph in bridge mode: planner + controller + observer + MAVLink bridge + map publisher fly the default
scenario's goal through MAVLink to the PX4-like endpoint (which runs the scenario: wind zone, obstacles, moving
column, collision checks). Take-off: the bridge's ~/takeoff (a climb trajectory straight to the NMPC: the planner
does not plan from the ground), then the goal on /goal_pose. Pass: the endpoint's simulator reports success (goal
reached, no collision), the tracking error against the planned trajectories stays within the stated bound, and the
scenario clocks of the endpoint and the map publisher started on the same take-off sample (no time origin is given:
the take-off handshake, however long the graph took to start).
"""
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: stated bounds on the position tracking error |odom - planned reference| while following the planner [m]
MEAN_TRACKING_BOUND = 0.30
MAX_TRACKING_BOUND = 1.00


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_graph_flies_the_default_scenario_through_mavlink(ros_env, tmp_path):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from seal_sim.core.scenario import load_scenario, scenario_path
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from seal_msgs_py import convert, topics

    sc = load_scenario(scenario_path("default"))
    lo, hi = sc.bounds
    py, port = sys.executable, free_port()
    argv = {
        "endpoint": [py, "-m", "seal_sim.px4_endpoint", "--scenario", "default", "--url", f"udpout:127.0.0.1:{port}",
                     "--duration", "240"],  # scenario time 0: the take-off (handshake with the map publisher)
        "bridge": [py, "-m", "seal_controller.mavlink_bridge_node", "--ros-args", "-p", f"url:=udpin:127.0.0.1:{port}",
                   "-p", "takeoff_via:=trajectory", "-p", f"takeoff_altitude:={sc.start.position[2]}",
                   "-p", f"world_offset:={[float(sc.start.position[0]), float(sc.start.position[1]), 0.0]}"],
        "map": [py, "-m", "seal_sim.map_publisher_node"],
        "observer": [py, "-m", "seal_observer.observer_node"],
        "controller": [py, "-m", "seal_controller.controller_node"],
        "planner": [py, "-m", "seal_planner.planner_node", "--ros-args", "-p", f"map_min:={list(map(float, lo))}",
                    "-p", f"map_max:={list(map(float, hi))}", "-p", "publish_viz:=false"],
    }
    logs = {k: open(tmp_path / f"{k}.log", "w+") for k in argv}
    procs = {k: subprocess.Popen(a, env=ros_env, stdout=logs[k] if k != "endpoint" else subprocess.PIPE,
                                 stderr=logs[k], text=True, start_new_session=True) for k, a in argv.items()}
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()  # a private context: the test's ROS_DOMAIN_ID, whatever other tests did
    rclpy.init(context=ctx)
    node = rclpy.create_node("test_bridge_graph", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    got = {"odom": [], "traj": [], "status": None, "planner": None}
    q = convert.qos_profile
    node.create_subscription(Odometry, topics.ODOM, lambda m: got["odom"].append(convert.odometry_to_state(m)),
                             q(topics.SENSOR))
    node.create_subscription(MultiDOFJointTrajectory, topics.TRAJECTORY,
                             lambda m: got["traj"].append(convert.msg_to_trajectory(m)), q(topics.RELIABLE))
    node.create_subscription(String, "/seal/bridge/status", lambda m: got.update(status=json.loads(m.data)),
                             q(topics.RELIABLE))
    node.create_subscription(String, topics.PLANNER_STATE, lambda m: got.update(planner=m.data), q(topics.RELIABLE))
    goal_pub = node.create_publisher(PoseStamped, topics.GOAL, q(topics.RELIABLE))
    cli = node.create_client(Trigger, "/mavlink_bridge/takeoff")

    def spin_until(cond, timeout):
        end = time.time() + timeout
        while time.time() < end:
            executor.spin_once(timeout_sec=0.05)
            dead = [k for k, p in procs.items() if p.poll() is not None]
            assert not dead, f"{dead} exited"
            if cond():
                return True
        return False

    ep_out = ""
    try:
        up = spin_until(lambda: got["status"] is not None and got["status"]["link"] == "ok" and got["planner"]
                        and cli.service_is_ready() and got["odom"], 150)
        assert up, f"graph not up: status {got['status']}, planner {got['planner']}"
        fut = cli.call_async(Trigger.Request())
        assert spin_until(fut.done, 10) and fut.result().success, fut.result()
        assert spin_until(lambda: got["odom"][-1].p[2] > sc.start.position[2] - 0.2, 30), got["status"]
        n_traj_before_goal = len(got["traj"])
        t_goal = node.get_clock().now().nanoseconds * 1e-9
        goal_pub.publish(convert.pose_stamped(sc.goals[0], t_goal))
        g = np.asarray(sc.goals[0])
        assert spin_until(lambda: np.linalg.norm(got["odom"][-1].p - g) < sc.goal_tolerance, sc.time_limit), \
            (got["odom"][-1].p, got["planner"])
        spin_until(lambda: False, 1.0)
    finally:
        for p in procs.values():
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        deadline = time.time() + 15
        for p in procs.values():
            try:
                p.wait(max(0.1, deadline - time.time()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        ep_out = procs["endpoint"].stdout.read()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        for f in logs.values():
            f.close()
    final = json.loads(ep_out.strip().splitlines()[-1])
    scen = final["scenario"]
    # one scenario origin: the endpoint's take-off message (its wall time) = the map publisher's take-off stamp
    map_log = (tmp_path / "map.log").read_text()
    m = re.search(r"scenario clock started: take-off at ([0-9.]+) s", map_log)
    assert m and final["clock_origin_unix"], (map_log[-2000:], final)
    origin_gap = float(m.group(1)) - final["clock_origin_unix"]
    assert abs(origin_gap) < 0.02, origin_gap  # the bridge's PX4-to-node time mapping (plus the endpoint's own jitter)
    assert scen["success"] and not [e for e in scen["events"] if e["type"] == "collision"], scen
    # tracking error against the planner's trajectories (each valid from its stamp until the next one)
    plans = got["traj"][n_traj_before_goal:]
    assert plans, "the planner published no trajectory for the goal"
    starts = np.array([tr.t0 for tr in plans])
    errs = []
    for s in got["odom"]:
        k = np.searchsorted(starts, s.t, side="right") - 1
        if k >= 0 and s.t <= plans[k].t_end and s.t >= t_goal:
            errs.append(np.linalg.norm(s.p - plans[k].position(s.t)))
    errs = np.asarray(errs)
    print(f"bridge graph: scenario origin gap endpoint/map publisher {origin_gap * 1e3:+.1f} ms; "
          f"goal in {scen['events'][-1]['t']:.1f} s scenario time, min clearance "
          f"{scen['min_clearance']:.2f} m, tracking error mean {errs.mean():.3f} m, max {errs.max():.3f} m, n {errs.size}")
    assert errs.size > 100
    assert errs.mean() < MEAN_TRACKING_BOUND and errs.max() < MAX_TRACKING_BOUND, (errs.mean(), errs.max())


def test_launcher_ends_a_bridge_run_within_2s_of_losing_the_vehicle(ros_env, tmp_path):
    """The vehicle (here the PX4-like endpoint) dies 1 s after the goal: odometry stops and the launcher ends the
    run "link lost" within 2 s (it had waited 137 s for its wall-clock guard against real PX4); no landing is tried."""
    import seal_launch

    s = seal_launch.run(scenario="default", bridge="endpoint", headless=True, record=False, plot=False, out=str(tmp_path),
                        quiet=True, kill_after={"endpoint": 1.0})
    assert "endpoint" in s["killed_unix"], s["reason"]
    assert s["reason"].startswith("link lost: no odometry"), s["reason"]
    assert 0.0 < s["ended_unix"] - s["killed_unix"]["endpoint"] < 2.0, (s["ended_unix"] - s["killed_unix"]["endpoint"], s["reason"])
    assert not s["landed_disarmed"]  # nothing could be landed over a dead link
