"""controller_node in a subprocess under simulated time: hold, bad-trajectory rejection (NaN, wrong frame),
tracking, horizon Path, diagnostics, stale odometry, SIGINT exit 0."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from seal_msgs_py.types import Disturbance, State, Trajectory
from seal_msgs_py.vehicle import load_vehicle


@pytest.mark.ros
def test_controller_node_modes_under_sim_time(ros_env, tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped, WrenchStamped
    from nav_msgs.msg import Odometry, Path
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from seal_msgs_py import convert, topics

    vp = load_vehicle()
    log = open(tmp_path / "node.log", "w+")
    proc = subprocess.Popen([sys.executable, "-m", "seal_controller.controller_node", "--ros-args", "-p", "use_sim_time:=true"],
                            env=ros_env, stdout=log, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("test_controller_driver", context=ctx)
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        q = convert.qos_profile
        pub_clock = node.create_publisher(Clock, topics.CLOCK_TOPIC, q(topics.CLOCK))
        pub_odom = node.create_publisher(Odometry, topics.ODOM, q(topics.SENSOR))
        pub_traj = node.create_publisher(MultiDOFJointTrajectory, topics.TRAJECTORY, q(topics.RELIABLE))
        pub_dist = node.create_publisher(WrenchStamped, topics.DISTURBANCE, q(topics.SENSOR))
        pub_rb = node.create_publisher(WrenchStamped, topics.DISTURBANCE_RATE_BOUND, q(topics.SENSOR))
        cmds, paths, diags = [], [], []
        node.create_subscription(TwistStamped, topics.CMD, lambda m: cmds.append((sim[0], convert.msg_to_command(m))), q(topics.COMMAND))
        node.create_subscription(Path, topics.viz("nmpc_horizon"), paths.append, q(topics.RELIABLE))
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, diags.append, q(topics.RELIABLE))
        sim = [0.0]
        state = State.from_euler([0.0, 0.0, 1.0], [0, 0, 0], [0, 0, 0])

        def advance(seconds, odom=True, dist=False):
            for _ in range(int(round(seconds / 0.01))):
                sim[0] = round(sim[0] + 0.01, 6)
                pub_clock.publish(convert.clock_to_msg(sim[0]))
                if odom:
                    state.t = sim[0]
                    pub_odom.publish(convert.state_to_odometry(state))
                if dist:
                    w, rb = convert.disturbance_to_msgs(Disturbance(force=[0.5, 0, 0], force_rate=[0, 0, 0], t=sim[0]))
                    pub_rb.publish(rb)
                    pub_dist.publish(w)
                end = time.monotonic() + 0.008  # about real time: the node has a 10 ms budget per tick
                while time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.001)

        # wait for discovery: the node publishes nothing before odometry, so wait for commands after odometry
        deadline = time.monotonic() + 40
        while not cmds and time.monotonic() < deadline:
            advance(0.1)
            assert proc.poll() is None, open(tmp_path / "node.log").read()
        assert cmds, "no command from controller_node"
        # A: odometry, no trajectory -> holds the current position at hover thrust, stamps are simulated time
        n0 = len(cmds)
        advance(1.0, dist=True)
        hold = [c for t, c in cmds[n0:]]
        # the timer runs on the simulated clock: one command per 10 ms of simulated time at most (a loaded
        # machine may skip ticks, so the count is only bounded loosely from below)
        assert 25 <= len(hold) <= 110, len(hold)
        stamps = np.array([c.t for c in hold])
        gaps = np.diff(stamps)
        # stamps never go back, and ticks follow the 10 ms odometry grid. Once in a while on a loaded machine the
        # watchdog ticks at the node clock just before the odometry of that instant is taken, and the odometry's
        # own tick then carries the same stamp (the node compares ticks in the odometry's time base on purpose:
        # comparing with the watchdog's clock skipped every other tick against PX4). Such pairs stay rare.
        assert np.all(gaps >= 0.0) and int(np.sum(gaps < 0.0095)) <= 3, gaps
        assert all(c.t < 1000.0 for c in hold)  # simulated time, not the wall clock
        assert abs(np.median([c.thrust for c in hold]) - vp.hover_thrust) < 0.3
        assert max(abs(c.rates[1]) for c in hold[-20:]) < 1.0
        # B: a trajectory with a NaN is rejected with a log line
        good = Trajectory.from_hermite(sim[0] + np.array([0.0, 2.0, 4.0]), [[0, 0, 1], [2, 0, 1], [4, 0, 1]],
                                       [[0, 0, 0], [1, 0, 0], [0, 0, 0]], np.zeros((3, 3)))
        bad = convert.trajectory_to_msg(good)
        bad.points[3].transforms[0].translation.x = float("nan")
        pub_traj.publish(bad)
        advance(0.15, dist=True)
        wrong_frame = convert.trajectory_to_msg(good)
        wrong_frame.header.frame_id = "map"
        pub_traj.publish(wrong_frame)
        advance(0.15, dist=True)
        # C: a good trajectory is tracked: the vehicle is commanded to pitch towards +x
        n1 = len(cmds)
        pub_traj.publish(convert.trajectory_to_msg(good))

        def modes():
            return [kv.value for d in diags for s in d.status for kv in s.values if kv.key == "mode"]

        advance(0.5, dist=True)
        for _ in range(10):  # a loaded machine may take longer to deliver the trajectory and the 10 Hz diagnostics
            if "track" in modes():
                break
            advance(0.2, dist=True)
        track = [c for t, c in cmds[n1:]]
        assert max(abs(c.rates[1]) for c in track) > 0.2
        assert paths and len(paths[-1].poses) == 21
        assert "hold" in modes() and "track" in modes()
        # D: odometry stops -> level hover: m g, zero rates
        t_last_odom = sim[0]
        advance(0.8, odom=False)
        # computed after the odometry went stale: odom_timeout (0.1 s) counts from the node's receipt of the last
        # sample on its clock, which a loaded machine delays by up to ~0.1 s more
        late = [c for t, c in cmds if c.t > t_last_odom + 0.3]
        assert len(late) >= 3 and all(c.thrust == pytest.approx(vp.hover_thrust) and np.all(c.rates == 0.0) for c in late)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0
        text = open(tmp_path / "node.log").read()
        assert "rejected trajectory" in text and "NaN" in text and "'map'" in text
        assert "trajectory accepted" in text
        assert "level hover" in text
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        log.close()
