"""Two processes over DDS: one publishes an Odometry built by convert, the other decodes the same state."""
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from seal_msgs_py import frames

PUB = textwrap.dedent("""
    import time, rclpy
    import numpy as np
    from nav_msgs.msg import Odometry
    from seal_msgs_py import convert, topics
    from seal_msgs_py.types import State
    rclpy.init()
    node = rclpy.create_node("test_odom_pub")
    pub = node.create_publisher(Odometry, topics.ODOM, convert.qos_profile(topics.SENSOR))
    s = State(p=[1.5, -2.0, 3.25], v=[0.5, 1.0, -0.25], q=[0.1, -0.2, 0.3, 0.9], w=[0.01, 0.02, -0.03], t=42.5)
    end = time.time() + 30
    while time.time() < end:
        pub.publish(convert.state_to_odometry(s))
        rclpy.spin_once(node, timeout_sec=0.05)
""")

SUB = textwrap.dedent("""
    import json, time, rclpy
    from nav_msgs.msg import Odometry
    from seal_msgs_py import convert, topics
    rclpy.init()
    node = rclpy.create_node("test_odom_sub")
    got = []
    node.create_subscription(Odometry, topics.ODOM, lambda m: got.append(convert.odometry_to_state(m)),
                             convert.qos_profile(topics.SENSOR))
    end = time.time() + 25
    while not got and time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    s = got[0]
    print(json.dumps({"p": s.p.tolist(), "v": s.v.tolist(), "q": s.q.tolist(), "w": s.w.tolist(), "t": s.t}))
""")


@pytest.mark.ros
def test_odometry_crosses_processes(ros_env):
    pub = subprocess.Popen([sys.executable, "-c", PUB], env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        r = subprocess.run([sys.executable, "-c", SUB], env=ros_env, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr[-2000:]
        s = json.loads(r.stdout.strip().splitlines()[-1])
    finally:
        pub.kill()
        pub.wait()
    q = frames.quat_normalize([0.1, -0.2, 0.3, 0.9])
    assert np.allclose(s["p"], [1.5, -2.0, 3.25]) and np.allclose(s["w"], [0.01, 0.02, -0.03])
    assert np.allclose(s["v"], [0.5, 1.0, -0.25]) and np.allclose(s["q"], q) and s["t"] == 42.5
