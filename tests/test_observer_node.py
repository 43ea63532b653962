"""observer_node in a subprocess: odometry + command in, disturbance + rate/bound out; staleness; SIGINT."""
from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("sim_time", [False, True], ids=["wall_clock", "use_sim_time"])
def test_observer_node_estimates_publishes_and_goes_quiet_on_stale_commands(ros_env, sim_time):
    import rclpy
    import seal_msgs_py.convert as convert
    import seal_msgs_py.topics as topics
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from seal_msgs_py.types import Command, State
    from seal_msgs_py.vehicle import load_vehicle

    vp = load_vehicle()
    extra = 0.9  # [N] thrust above hover while the vehicle does not move: F_hat_z -> -0.9 N
    proc = subprocess.Popen([sys.executable, "-m", "seal_observer.observer_node", "--ros-args",
                             "-p", "cmd_timeout:=0.3", "-p", "bandwidth:=8.0", "-p", f"use_sim_time:={str(sim_time).lower()}"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("observer_test_driver", context=ctx)
    got_f, got_rb, got_diag = [], [], []
    try:
        sensor = convert.qos_profile(topics.SENSOR)
        pub_odom = node.create_publisher(Odometry, topics.ODOM, sensor)
        pub_cmd = node.create_publisher(TwistStamped, topics.CMD, convert.qos_profile(topics.COMMAND))
        pub_clock = node.create_publisher(Clock, topics.CLOCK_TOPIC, convert.qos_profile(topics.CLOCK))
        node.create_subscription(WrenchStamped, topics.DISTURBANCE, got_f.append, sensor)
        node.create_subscription(WrenchStamped, topics.DISTURBANCE_RATE_BOUND, got_rb.append, sensor)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, got_diag.append, convert.qos_profile(topics.RELIABLE))
        exe = rclpy.executors.SingleThreadedExecutor(context=ctx)
        exe.add_node(node)

        deadline = time.monotonic() + 60.0  # first start may compile the numba kernels
        while pub_odom.get_subscription_count() == 0 or pub_cmd.get_subscription_count() == 0:
            assert proc.poll() is None, proc.stdout.read()
            assert time.monotonic() < deadline, "observer_node did not subscribe"
            exe.spin_once(timeout_sec=0.05)

        t0 = 100.0
        k = 0

        def send(with_cmd: bool, nan: bool = False):
            nonlocal k
            t = t0 + 0.01 * k
            k += 1
            if sim_time:  # simulated time advances with the samples (staleness is judged on it)
                pub_clock.publish(convert.clock_to_msg(t))
            if with_cmd:
                pub_cmd.publish(convert.command_to_msg(Command(thrust=vp.hover_thrust + extra, t=t)))
            msg = convert.state_to_odometry(State(p=[0, 0, 2.0], t=t))
            if nan:
                msg.twist.twist.linear.x = math.nan
            pub_odom.publish(msg)
            for _ in range(4):  # force, rate/bound and diagnostics callbacks
                exe.spin_once(timeout_sec=0.0)
            time.sleep(0.01)

        end = time.monotonic() + 2.0
        while time.monotonic() < end or len(got_f) < 150 or len(got_rb) < 150:  # the two halves arrive separately
            send(True, nan=(k == 50))
            assert time.monotonic() < end + 20.0, f"only {len(got_f)} / {len(got_rb)} estimates received"
        for _ in range(20):
            exe.spin_once(timeout_sec=0.01)
        assert len(got_f) >= 150 and len(got_rb) >= 150
        last = got_f[-1]
        assert last.header.frame_id == topics.FRAME_WORLD
        fz = last.wrench.force.z
        assert fz == pytest.approx(-extra, abs=0.03)
        assert abs(last.wrench.force.x) < 0.01 and abs(last.wrench.force.y) < 0.01
        pair = {convert.time_from_msg(m.header.stamp): m for m in got_rb}
        d = convert.msgs_to_disturbance(last, pair[convert.time_from_msg(last.header.stamp)])
        assert np.all(d.bound > 0) and np.all(np.isfinite(d.force_rate))
        assert d.bound[2] >= 0.2 * extra  # the bound grows with |F_hat|
        for m in got_f + got_rb:  # never NaN
            vals = [m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x, m.wrench.torque.y,
                    m.wrench.torque.z]
            assert all(math.isfinite(x) for x in vals)

        ours = [s for m in got_diag for s in m.status if s.name == "seal_observer: gpio"]
        settled = [s for s in ours if s.message == "settled"]
        assert settled, [s.message for s in ours]
        vals = {kv.key: kv.value for kv in settled[-1].values}
        assert int(vals["updates"]) > 100 and "rms_innovation" in vals

        # commands stop: after cmd_timeout (0.3 s; 60 samples are >= 0.6 s on either clock) no fresh
        # estimates although odometry keeps coming
        n_diag = len(got_diag)
        for _ in range(60):
            send(False)
        for _ in range(10):
            exe.spin_once(timeout_sec=0.01)
        n_before = len(got_f)
        for _ in range(60):
            send(False)
        for _ in range(20):
            exe.spin_once(timeout_sec=0.01)
        assert len(got_f) == n_before, "estimates kept coming with a stale command"
        assert any(s.message.startswith("inputs stale") for m in got_diag[n_diag:] for s in m.status)
    except BaseException as e:
        failure = e
    else:
        failure = None
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    if failure is not None:
        raise AssertionError(f"{failure!r}\n--- observer_node output ---\n{out}") from failure
    assert proc.returncode == 0, out
    assert out.count("no command on /seal/cmd") == 1, out
    assert "dropping bad odometry" in out, out
