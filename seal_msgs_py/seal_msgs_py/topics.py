"""Topic names, message types and QoS of the SEAL-py graph (``seal_topics`` prints every topic with its type and QoS).

QoS is described by :class:`QosSpec` (pure Python); ``seal_msgs_py.convert.qos_profile``
turns a spec into an ``rclpy.qos.QoSProfile``. Rules: sensor-like streams are
best-effort keep-last with a small depth, commands and trajectories reliable, maps
transient-local (a late subscriber still gets the last map).

The command ``/seal/cmd`` is a ``geometry_msgs/TwistStamped`` (there is no standard
thrust + rates message in common_interfaces):
``twist.angular`` = body rates [rad/s, FLU], ``twist.linear.z`` = collective thrust [N]
along body +z, ``twist.linear.x = twist.linear.y = 0``, ``header.frame_id = base_link``,
``header.stamp`` = time the command was computed.

The disturbance is two ``geometry_msgs/WrenchStamped`` with the same stamp:
``/seal/disturbance`` (``wrench.force`` = F_hat [N, world]; torque zero, so RViz shows the
force arrow) and ``/seal/disturbance/rate_bound`` (``wrench.force`` = F_hat_dot [N/s],
``wrench.torque`` = per-axis bound b_bar [N]).

Run ``seal_topics`` (or ``ros2 run seal_msgs_py seal_topics``) to print this table.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class QosSpec:
    """Transport-independent QoS description."""

    reliability: str  # "reliable" | "best_effort"
    durability: str  # "volatile" | "transient_local"
    depth: int  # keep-last depth


SENSOR = QosSpec("best_effort", "volatile", 5)
RELIABLE = QosSpec("reliable", "volatile", 10)
COMMAND = QosSpec("reliable", "volatile", 10)  # a reliable keep-last-1 writer overwrites what a busy reader has not acked
LATCHED = QosSpec("reliable", "transient_local", 1)
CLOCK = QosSpec("best_effort", "volatile", 1)  # like ROS 2's own /clock subscription
RECORDER_DEPTH = 200  # keep-last depth of a recorder's subscriptions: a busy moment loses nothing

FRAME_WORLD = "world"
FRAME_BODY = "base_link"

CLOCK_TOPIC = "/clock"
ODOM = "/seal/odom"
MAP_CLOUD = "/seal/map/cloud"
OBSTACLES = "/seal/obstacles"
GOAL = "/goal_pose"
TRAJECTORY = "/seal/trajectory"
CMD = "/seal/cmd"
DISTURBANCE = "/seal/disturbance"
DISTURBANCE_RATE_BOUND = "/seal/disturbance/rate_bound"
EVENTS = "/seal/events"
PLANNER_STATE = "/seal/planner/state"
DIAGNOSTICS = "/diagnostics"
VIZ_PREFIX = "/seal/viz/"
# simulator ground truth (for logs and tests; a real vehicle has none of these)
SIM_ODOM_TRUE = "/seal/sim/odom_true"
SIM_WIND = "/seal/sim/wind"
SIM_DISTURBANCE_TRUE = "/seal/sim/disturbance_true"
SIM_RESET = "/seal/sim/reset"  # std_srvs/Trigger service
VEHICLE_STATUS = "/seal/vehicle_status"  # bridge mode: armed / landed / active (seal_msgs_py.vehicle_status)


def viz(name: str) -> str:
    """Name of a visualisation topic ``/seal/viz/<name>``."""
    return VIZ_PREFIX + name.strip("/")


#: name -> (message type, QoS, publisher -> subscribers)
TOPICS: dict[str, tuple[str, QosSpec, str]] = {
    CLOCK_TOPIC: ("rosgraph_msgs/msg/Clock", CLOCK, "sim -> all (use_sim_time)"),
    ODOM: ("nav_msgs/msg/Odometry", SENSOR, "sim or bridge -> all (pose in world, twist in base_link)"),
    MAP_CLOUD: ("sensor_msgs/msg/PointCloud2", LATCHED, "sim -> planner (occupied voxel centres x y z)"),
    OBSTACLES: ("sensor_msgs/msg/PointCloud2", SENSOR, "sim -> planner (x y z vx vy vz radius height id)"),
    GOAL: ("geometry_msgs/msg/PoseStamped", RELIABLE, "user / launcher / RViz -> planner"),
    TRAJECTORY: ("trajectory_msgs/msg/MultiDOFJointTrajectory", RELIABLE, "planner -> controller (sampled p v a)"),
    CMD: ("geometry_msgs/msg/TwistStamped", COMMAND, "controller -> sim / bridge, observer"),
    DISTURBANCE: ("geometry_msgs/msg/WrenchStamped", SENSOR, "observer -> planner, controller (F_hat)"),
    DISTURBANCE_RATE_BOUND: ("geometry_msgs/msg/WrenchStamped", SENSOR, "observer -> planner, controller (F_hat_dot, b_bar)"),
    EVENTS: ("std_msgs/msg/String", RELIABLE, "sim -> launcher (JSON run events)"),
    PLANNER_STATE: ("std_msgs/msg/String", RELIABLE, "planner -> launcher (JSON state)"),
    DIAGNOSTICS: ("diagnostic_msgs/msg/DiagnosticArray", RELIABLE, "all nodes -> monitoring"),
    VEHICLE_STATUS: ("std_msgs/msg/String", RELIABLE, "bridge -> controller, observer, launcher (JSON armed/landed/active)"),
}


def main(argv=None) -> int:
    """Print the topic table (console script ``seal_topics``)."""
    print(f"{'topic':34s} {'type':46s} {'qos':34s} flow")
    for name, (typ, q, flow) in TOPICS.items():
        qs = f"{q.reliability}/{q.durability}/depth {q.depth}"
        print(f"{name:34s} {typ:46s} {qs:34s} {flow}")
    print(f"{viz('*'):34s} {'visualization_msgs/msg/MarkerArray, nav_msgs/msg/Path':46s} {'reliable/volatile/depth 10':34s} planner, sim -> RViz/Foxglove")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
