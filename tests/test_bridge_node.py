"""ROS side of bridge mode: mavlink_bridge_node against a px4_endpoint process, and map_publisher_node.

The test process plays the controller (a simple hold on /seal/odom towards the take-off trajectory's
end) so the bridge node is exercised through its real topics and services.
"""
import json
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(p: subprocess.Popen, sig=signal.SIGINT, timeout=15.0):
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return p.returncode


@pytest.fixture
def rclpy_node(ros_env):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()  # a private context: the test's ROS_DOMAIN_ID, whatever other tests did
    rclpy.init(context=ctx)
    node = rclpy.create_node("test_bridge_client", context=ctx)
    node.executor_for_test = SingleThreadedExecutor(context=ctx)
    node.executor_for_test.add_node(node)
    yield node
    node.executor_for_test.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def spin_until(node, cond, timeout):
    end = time.time() + timeout
    while time.time() < end:
        node.executor_for_test.spin_once(timeout_sec=0.02)
        if cond():
            return True
    return False


def test_bridge_node_takes_off_through_mavlink_with_ros_topics(ros_env, rclpy_node):
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from seal_msgs_py.vehicle import load_vehicle
    from seal_sim.core.px4_control import HoldGains, hold_command
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from seal_msgs_py import convert, topics

    vp = load_vehicle()
    port = free_port()
    ep = subprocess.Popen([sys.executable, "-m", "seal_sim.px4_endpoint", "--url", f"udpout:127.0.0.1:{port}",
                           "--duration", "90"], env=ros_env, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    br = subprocess.Popen([sys.executable, "-m", "seal_controller.mavlink_bridge_node", "--ros-args",
                           "-p", f"url:=udpin:127.0.0.1:{port}", "-p", "takeoff_via:=trajectory"],
                          env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = rclpy_node
    got = {"odom": None, "status": None, "traj": None, "n_odom": 0}
    q = convert.qos_profile

    def on_odom(m):
        got["odom"] = convert.odometry_to_state(m)
        got["n_odom"] += 1

    node.create_subscription(Odometry, topics.ODOM, on_odom, q(topics.SENSOR))
    node.create_subscription(String, "/seal/bridge/status", lambda m: got.update(status=json.loads(m.data)),
                             q(topics.RELIABLE))
    node.create_subscription(MultiDOFJointTrajectory, topics.TRAJECTORY,
                             lambda m: got.update(traj=convert.msg_to_trajectory(m)), q(topics.RELIABLE))
    pub = node.create_publisher(TwistStamped, topics.CMD, q(topics.COMMAND))
    cli = node.create_client(Trigger, "/mavlink_bridge/takeoff")
    try:
        assert spin_until(node, lambda: got["status"] is not None and got["status"]["link"] == "ok" and got["odom"],
                          30), got["status"]
        assert got["status"]["mode"] == "POSCTL" and not got["status"]["armed"]
        z0 = got["odom"].p[2]
        assert cli.wait_for_service(timeout_sec=10)
        fut = cli.call_async(Trigger.Request())
        assert spin_until(node, fut.done, 10) and fut.result().success, fut.result()

        def control():
            if got["traj"] is not None and got["odom"] is not None:
                goal = got["traj"].position(got["traj"].t_end)
                c = hold_command(got["odom"], goal, np.zeros(3), 0.0, vp, HoldGains())
                c.t = node.get_clock().now().nanoseconds * 1e-9
                pub.publish(convert.command_to_msg(c))
            return got["odom"] is not None and got["odom"].p[2] > z0 + 1.3

        assert spin_until(node, control, 40), (got["status"], got["traj"] is not None)
        st = got["status"]
        assert spin_until(node, lambda: got["status"]["armed"] and got["status"]["phase"] == "offboard", 2.5), st
        assert got["status"]["mode"] == "OFFBOARD"
        assert abs(got["traj"].position(got["traj"].t_end)[2] - (z0 + 1.5)) < 0.05
        # the stream is continuous in real time too (its exact 50 Hz is checked on the virtual clock in
        # test_bridge_core; here, on a shared loaded machine, only that it keeps flowing)
        n1, t1 = got["status"]["counters"]["setpoints"], time.time()
        assert spin_until(node, lambda: (control() or True) and time.time() - t1 > 3.0, 5)
        rate = (got["status"]["counters"]["setpoints"] - n1) / (time.time() - t1)
        assert rate > 15.0, rate
        assert got["n_odom"] > 50 and np.all(np.isfinite(got["odom"].v))
        land = node.create_client(Trigger, "/mavlink_bridge/land")
        assert land.wait_for_service(timeout_sec=5)
        fut = land.call_async(Trigger.Request())
        assert spin_until(node, fut.done, 10) and fut.result().success, fut.result()
        assert spin_until(node, lambda: got["status"]["mode"] == "AUTO.LAND", 5), got["status"]
        assert spin_until(node, lambda: not got["status"]["armed"], 25), got["status"]  # landed, auto-disarmed
        assert got["odom"].p[2] < z0 + 0.1 and got["status"]["landed_state"] == "on_ground"
    except AssertionError as e:
        _stop(br)
        _stop(ep, signal.SIGTERM)
        raise AssertionError(f"{e}\n--- bridge log ---\n{br.stdout.read()[-4000:]}\n--- endpoint ---\n"
                             f"{ep.stderr.read()[-2000:]}") from None
    finally:
        rc = _stop(br)
        _stop(ep, signal.SIGTERM)
        out = br.stdout.read()
    assert rc == 0, out[-3000:]
    assert "armed in OFFBOARD" in out and "take-off reference" in out, out[-3000:]


def test_map_publisher_publishes_the_scenario_map_and_moving_obstacles(ros_env, rclpy_node):
    from seal_sim.core.px4_known_map import KnownMap, KnownMapConfig
    from sensor_msgs.msg import PointCloud2

    from seal_msgs_py import convert, topics

    origin = time.time() - 3.0
    mp = subprocess.Popen([sys.executable, "-m", "seal_sim.map_publisher_node", "--ros-args", "-p",
                           f"time_origin:={origin}"], env=ros_env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    node = rclpy_node
    got = {}
    node.create_subscription(PointCloud2, topics.MAP_CLOUD, lambda m: got.update(map=convert.cloud_to_points(m)),
                             convert.qos_profile(topics.LATCHED))
    node.create_subscription(PointCloud2, topics.OBSTACLES, lambda m: got.update(obs=convert.cloud_to_obstacles(m)),
                             convert.qos_profile(topics.SENSOR))
    try:
        assert spin_until(node, lambda: "map" in got and "obs" in got, 30), got.keys()
    finally:
        rc = _stop(mp)
        out = mp.stdout.read()
    assert rc == 0, out[-2000:]
    km = KnownMap(KnownMapConfig())
    ref = km.static_points()
    assert got["map"].shape == ref.shape and np.allclose(np.sort(got["map"], 0), np.sort(ref, 0), atol=1e-5)
    o = got["obs"][0]
    expect = km.moving_at(o.t, origin)[0]  # where the scenario puts it at the message's stamp
    assert o.id == expect.id and np.allclose(o.position, expect.position, atol=1e-4)
    assert np.allclose(o.velocity, expect.velocity, atol=1e-4) and o.radius == pytest.approx(expect.radius)


def test_map_publisher_holds_the_scenario_clock_until_the_takeoff(ros_env, rclpy_node):
    """The take-off handshake on the ROS side: however long the vehicle sits on the ground, the moving obstacles stay
    parked (velocity 0) and no time limit runs; the first /seal/odom sample 0.3 m above the ground is scenario time 0."""
    from nav_msgs.msg import Odometry
    from seal_msgs_py.types import State
    from seal_sim.core.px4_known_map import KnownMap, KnownMapConfig
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from seal_msgs_py import convert, topics

    mp = subprocess.Popen([sys.executable, "-m", "seal_sim.map_publisher_node", "--ros-args", "-p", "publish_viz:=false",
                           "-p", "overrides:='{\"time_limit\": 2.0}'"], env=ros_env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    node = rclpy_node
    got = {"obs": [], "events": []}
    node.create_subscription(PointCloud2, topics.OBSTACLES, lambda m: got["obs"].append(convert.cloud_to_obstacles(m)[0]),
                             convert.qos_profile(topics.SENSOR))
    node.create_subscription(String, topics.EVENTS, lambda m: got["events"].append(json.loads(m.data)),
                             convert.qos_profile(topics.RELIABLE))
    pub = node.create_publisher(Odometry, topics.ODOM, convert.qos_profile(topics.SENSOR))
    km = KnownMap(KnownMapConfig())
    x0, y0 = km.scenario.start.position[:2]
    last = {"t": 0.0}

    def fly(z):  # 50 Hz odometry at height z, stamped now
        t = time.time()
        if t - last["t"] >= 0.02:
            pub.publish(convert.state_to_odometry(State(p=[x0, y0, z], t=t)))
            last["t"] = t
        return False

    try:
        assert spin_until(node, lambda: len(got["obs"]) > 3 and pub.get_subscription_count() > 0, 30)
        n0 = len(got["obs"])
        spin_until(node, lambda: fly(0.0), 3.0)  # on the ground for longer than the time limit
        parked = got["obs"][n0:]
        assert len(parked) > 20 and not got["events"]
        expect0 = km.moving_at(0.0, 0.0)[0]
        assert all(np.allclose(o.position, expect0.position, atol=1e-4) and np.allclose(o.velocity, 0.0) for o in parked)
        t_takeoff = time.time()
        pub.publish(convert.state_to_odometry(State(p=[x0, y0, 0.5], t=t_takeoff)))  # the take-off sample
        last["t"] = t_takeoff
        n1 = len(got["obs"])
        assert spin_until(node, lambda: fly(0.5) or bool(got["events"]), 10), "no time_limit 2 s after the take-off"
        assert spin_until(node, lambda: len(got["obs"]) > n1 + 5, 5)
    finally:
        rc = _stop(mp)
        out = mp.stdout.read()
    assert rc == 0, out[-2000:]
    assert "scenario clock started: take-off" in out, out[-2000:]
    ev = got["events"][0]
    assert ev["type"] == "time_limit" and ev["t"] == pytest.approx(2.0, abs=0.05), ev  # scenario time, from the take-off
    assert ev["stamp"] - t_takeoff == pytest.approx(ev["t"], abs=1e-3) and "min_clearance" in ev
    moving = [o for o in got["obs"][n1:] if o.t > t_takeoff + 0.1]
    assert moving
    for o in moving:
        e = km.moving_at(o.t, t_takeoff)[0]
        assert np.allclose(o.position, e.position, atol=1e-4) and np.allclose(o.velocity, e.velocity, atol=1e-4)
    assert max(np.linalg.norm(o.velocity) for o in moving) > 0.5
