"""planner_node in its own process answers a /goal_pose with a trajectory (and rejects a bad goal)."""
import json
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def wall_points():
    """A 1 m thick wall at x in [5, 6], y in [-3, 3], 0..4 m high: occupied voxel centres (0.1 m)."""
    xs, ys, zs = np.arange(5.05, 6.0, 0.1), np.arange(-2.95, 3.0, 0.1), np.arange(0.05, 4.0, 0.1)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def test_planner_node_answers_a_goal(ros_env):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from seal_msgs_py.types import State
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from seal_msgs_py import convert, topics

    node_proc = subprocess.Popen([sys.executable, "-m", "seal_planner.planner_node", "--ros-args",
                                  "-p", "map_min:=[0.0, -5.0, 0.0]", "-p", "map_max:=[12.0, 5.0, 4.0]"],
                                 env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    node = rclpy.create_node("test_planner_driver")
    try:
        q = convert.qos_profile
        p_map = node.create_publisher(PointCloud2, topics.MAP_CLOUD, q(topics.LATCHED))
        p_odom = node.create_publisher(Odometry, topics.ODOM, q(topics.SENSOR))
        p_goal = node.create_publisher(PoseStamped, topics.GOAL, q(topics.RELIABLE))
        got, states = [], []
        node.create_subscription(MultiDOFJointTrajectory, topics.TRAJECTORY, lambda m: got.append(convert.msg_to_trajectory(m)),
                                 q(topics.RELIABLE))
        node.create_subscription(String, topics.PLANNER_STATE, lambda m: states.append(json.loads(m.data)), q(topics.RELIABLE))
        p_map.publish(convert.points_to_cloud(wall_points(), 0.0))
        start = np.array([1.0, 0.0, 1.5])
        goal = np.array([10.0, 0.5, 1.5])

        def spin(seconds, until=lambda: False):
            end = time.time() + seconds
            while time.time() < end and not until():
                now = node.get_clock().now().nanoseconds * 1e-9
                p_odom.publish(convert.state_to_odometry(State(p=start, t=now)))
                rclpy.spin_once(node, timeout_sec=0.02)

        spin(60.0, lambda: len(states) > 0)  # node up (it publishes its state every second)
        assert states, "planner_node published no state"
        # a goal outside the map is rejected with a reason, no trajectory
        p_goal.publish(convert.pose_stamped([50.0, 0.0, 1.5], 0.0))
        spin(20.0, lambda: any("outside the map" in s.get("message", "") for s in states))
        if not any("outside the map" in s.get("message", "") for s in states):
            node_proc.terminate()
            pytest.fail(node_proc.communicate(timeout=10)[0][-3000:])
        assert not got
        p_goal.publish(convert.pose_stamped(goal, 0.0))
        spin(30.0, lambda: len(got) > 0)
        if not got:
            node_proc.terminate()
            pytest.fail("no trajectory for a valid goal:\n" + node_proc.communicate(timeout=10)[0][-3000:])
        tr = got[0]
        assert np.allclose(tr.position(tr.t0), start, atol=0.05)
        assert np.linalg.norm(tr.position(tr.t_end) - goal) < 0.3
        ts = np.linspace(tr.t0, tr.t_end, 300)
        P = tr.position(ts)
        in_wall = (P[:, 0] > 5.0 - 0.25) & (P[:, 0] < 6.0 + 0.25) & (np.abs(P[:, 1]) < 3.0 + 0.25)
        assert not np.any(in_wall), "trajectory passes through the wall"
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        node_proc.terminate()
        try:
            out, _ = node_proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            node_proc.kill()
            out, _ = node_proc.communicate()
    assert "Traceback" not in out, out[-3000:]
