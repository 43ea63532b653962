"""sim_node in a subprocess: /clock and odometry advance, commands act, lost commands fall back, events, map."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from seal_sim.core.command_hold import CommandHold


def test_command_hold_falls_back_and_warns_once():
    from seal_msgs_py.types import Command

    h = CommandHold(14.7, timeout=0.1)
    cmd, warn = h.select(0.0)
    assert cmd.thrust == 14.7 and warn and "no command" in warn
    h.update(Command(thrust=20.0, rates=[0.1, 0, 0]), 0.0)
    assert h.select(0.1)[0].thrust == 20.0
    cmd, warn = h.select(0.2)
    assert cmd.thrust == 14.7 and list(cmd.rates) == [0, 0, 0] and warn is None  # warned once per episode
    h.reset()
    assert h.select(0.0)[1] is not None
    with pytest.raises(ValueError, match="cmd_timeout"):
        CommandHold(14.7, timeout=0.0)


def _start(ros_env, *params):
    args = [sys.executable, "-m", "seal_sim.sim_node", "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc) -> tuple[int, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
    return proc.returncode, proc.stdout.read() if proc.stdout else ""


@pytest.mark.ros
def test_sim_node_clock_odometry_commands_events(ros_env):
    overrides = json.dumps({"obstacles.moving": [], "wind.sigma2": 0.0})
    proc = _start(ros_env, "real_time_factor:=2.0", f"overrides:='{overrides}'", "map_resolution:=0.25")
    import rclpy
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from seal_msgs_py.types import Command
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from seal_msgs_py import convert, topics

    rclpy.init()
    node = rclpy.create_node("sim_node_probe")
    got = {"clock": [], "odom": [], "map": [], "events": []}
    q = convert.qos_profile
    node.create_subscription(Clock, topics.CLOCK_TOPIC, lambda m: got["clock"].append(convert.clock_from_msg(m)), q(topics.CLOCK))
    node.create_subscription(Odometry, topics.ODOM, lambda m: got["odom"].append(convert.odometry_to_state(m)), q(topics.SENSOR))
    node.create_subscription(PointCloud2, topics.MAP_CLOUD, lambda m: got["map"].append(convert.cloud_to_points(m)), q(topics.LATCHED))
    node.create_subscription(String, topics.EVENTS, lambda m: got["events"].append(json.loads(m.data)), q(topics.RELIABLE))
    pub = node.create_publisher(type(convert.command_to_msg(Command())), topics.CMD, q(topics.COMMAND))
    try:
        deadline = time.monotonic() + 40
        while not got["odom"] and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            assert proc.poll() is None, proc.stdout.read()
        assert got["odom"], "no odometry from sim_node"
        # phase 1: no command yet -> the plant is held at its start pose; /clock and odometry run on
        z0 = got["odom"][-1].p[2]
        n0 = len(got["odom"])
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.02)
        held = got["odom"][n0:]
        assert len(held) > 20 and held[-1].t > held[0].t + 0.5
        assert all(np.array_equal(s.p, got["odom"][0].p) and not np.any(s.v) for s in held)
        # phase 2: full thrust commands (stamped with sim time) -> the vehicle climbs
        t_end = time.monotonic() + 15.0  # generous: discovery of the publisher is slow on a loaded machine
        while time.monotonic() < t_end and got["odom"][-1].p[2] - z0 < 0.5:
            t_sim = got["clock"][-1] if got["clock"] else 0.0
            pub.publish(convert.command_to_msg(Command(thrust=25.0, t=t_sim)))
            rclpy.spin_once(node, timeout_sec=0.01)
        climb = got["odom"][-1].p[2] - z0
        # phase 3: commands stop -> hover-level thrust again (no fall)
        n = len(got["odom"])
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.02)
        clocks = got["clock"]
        assert len(clocks) > 50 and clocks[-1] > clocks[0] and all(b >= a for a, b in zip(clocks, clocks[1:]))
        stamps = [s.t for s in got["odom"]]
        assert stamps[-1] > stamps[0] + 0.5
        assert climb > 0.3, f"vehicle did not climb under 25 N (dz = {climb})"
        assert got["odom"][-1].v[2] > -0.5 and len(got["odom"]) > n
        assert got["map"] and len(got["map"][0]) > 100  # transient-local map received
        # reset service: a new episode, and /clock keeps going forward
        from std_srvs.srv import Trigger

        cli = node.create_client(Trigger, "/seal/sim/reset")
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        assert fut.result() is not None and fut.result().success
        n_clock = len(got["clock"])
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.02)
        after = got["clock"][n_clock:]
        assert after and all(b >= a for a, b in zip(got["clock"], got["clock"][1:]))
        assert abs(got["odom"][-1].p[2] - 1.2) < 0.1  # back at the start height
        # real-time factor about 2 (wide tolerance on a loaded machine)
        assert clocks[-1] < 2.0 * 2.0 * (time.monotonic() - deadline + 40) + 1.0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        code, out = _stop(proc)
    assert code == 0, out
    # hover fallback warned once: when the commands stopped (before the first command the plant is held, no fallback)
    assert out.count("command lost") == 1, out


@pytest.mark.ros
def test_sim_node_rejects_a_bad_scenario_cleanly(ros_env):
    proc = _start(ros_env, "scenario:=/nonexistent/scenario.yaml")
    try:
        code = proc.wait(timeout=40)
    finally:
        code, out = _stop(proc)
    assert code == 2 and "no scenario" in out


def test_pacer_and_rate_gate():
    from seal_sim.core.pacing import Pacer, RateGate

    p = Pacer(real_time_factor=2.0, dt=0.01, max_steps=50)
    p.restart(0.0, 100.0)
    assert p.steps_due(0.0, 100.0) == 0
    assert p.steps_due(0.0, 100.1) == 20  # 0.1 s wall x 2 = 0.2 s simulated
    assert p.steps_due(0.2, 100.1) == 0
    assert p.steps_due(0.2, 110.0) == 50  # far behind: capped, then re-anchored (no backlog)
    assert p.steps_due(0.7, 110.0) == 0
    g = RateGate(10.0)
    ticks = [round(k * 0.01, 2) for k in range(101)]
    assert sum(g.due(t) for t in ticks) == 11  # 0.0, 0.1, ..., 1.0
    g.reset()
    assert g.due(5.0) and not g.due(5.05) and g.due(5.1)
    with pytest.raises(ValueError):
        Pacer(0.0, 0.01)


def test_command_hold_started_and_pacer_skip():
    from seal_msgs_py.types import Command
    from seal_sim.core.command_hold import CommandHold
    from seal_sim.core.pacing import Pacer

    h = CommandHold(14.7, timeout=0.1)
    assert not h.started
    h.update(Command(thrust=15.0), 0.0)
    assert h.started
    h.reset()
    assert not h.started
    p = Pacer(1.0, 0.01)
    p.restart(0.0, 100.0)
    assert p.steps_due(0.0, 100.05) == 5
    for _ in range(5):  # five held ticks: simulated time did not move, but the ticks are done
        p.skip(0.01)
    assert p.steps_due(0.0, 100.05) == 0 and p.steps_due(0.0, 100.07) == 2
