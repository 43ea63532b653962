"""The launcher's own ROS node: records every topic of the graph, watches it, sends goals.

* Subscribes to every topic of ``seal_msgs_py.topics.TOPICS`` and, as they appear, every
  ``/seal/viz/*`` topic, as *raw* subscriptions: the serialized CDR bytes go to the MCAP log
  unchanged (log time = receive time on the wall clock, publish time = the simulated time at
  receipt; only the topics below are deserialized, to keep the recorder cheap).
* Decodes what the launcher needs: run events, odometry (flown path), trajectories (planned
  path, replan count), commands (command rate and gaps), planner state and diagnostics
  (solve times).
* Publishes goals on ``/goal_pose``.

It runs with ``use_sim_time`` so its clock is the simulator's ``/clock``.
"""
from __future__ import annotations

import json
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from seal_msgs_py.node_runner import make_executor
from seal_msgs_py.vehicle_status import VehicleStatus

from seal_msgs_py import convert, topics

PLANNER_MARKERS = topics.viz("planner")
DECODED = {topics.EVENTS, topics.ODOM, topics.TRAJECTORY, topics.CMD, topics.PLANNER_STATE, topics.DIAGNOSTICS,
           topics.OBSTACLES, PLANNER_MARKERS, topics.VEHICLE_STATUS}


def _recorder_qos(spec: topics.QosSpec) -> topics.QosSpec:
    """The publisher's QoS with a deep queue (latched topics keep their depth: only the last matters)."""
    if spec.durability == "transient_local":
        return spec
    return topics.QosSpec(spec.reliability, spec.durability, max(spec.depth, topics.RECORDER_DEPTH))


class GraphMonitor(Node):
    def __init__(self, log=None, use_sim_time: bool = True):
        super().__init__("seal_launcher", parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)])
        self.log = log
        self._executor = None
        self.subs = {}
        self.types = {}
        self.msg_classes = {}
        self.events: list[dict] = []
        self.odom: list[tuple[float, np.ndarray]] = []  # (t, p)
        self.trajectories: list = []  # seal_msgs_py Trajectory, in arrival order
        self.cmd_times: list[float] = []
        # receive times [ns, monotonic] of odometry and commands: pipeline latency. (DDS sample timestamps
        # would exclude the monitor's own scheduling, but rclpy 7.1.6 fails on callbacks that take the
        # MessageInfo: "SystemError: null argument to internal routine", with either executor.)
        self.odom_wall: list[int] = []
        self.cmd_wall: list[int] = []
        self.planner_states: list[dict] = []
        self.obstacle_tracks: dict[int, list] = {}  # id -> [position (3,)] as seen on /seal/obstacles
        self.frs_plans: list[tuple] = []  # per plan, in arrival order: (centres (K, 3), radii (K,)) of its FRS spheres
        self.diagnostics: list[dict] = []
        self.vehicle_status: dict | None = None  # bridge mode: the last /seal/vehicle_status (armed, landed_state, active, mode)
        self.vehicle_status_wall = 0.0  # time.time() of its receipt
        self.first_seen: dict[str, float] = {}
        self.interrupted = False  #: set by the launcher's signal handler; spin_for then raises KeyboardInterrupt
        self.bad_messages = 0  #: messages that could not be decoded or made no sense (counted, never fatal)
        self.bad_message_examples: dict[str, str] = {}  # topic -> the first error seen on it
        self.goal_pub = self.create_publisher(convert.message_class("geometry_msgs/msg/PoseStamped"), topics.GOAL,
                                              convert.qos_profile(topics.RELIABLE))
        for name, (typ, spec, _flow) in topics.TOPICS.items():
            if log is not None or name in DECODED:  # without a log only what the launcher reads
                self._subscribe(name, typ, spec)
        if log is not None:  # the simulator's ground truth too (absent in bridge mode)
            for name, typ in ((topics.SIM_ODOM_TRUE, "nav_msgs/msg/Odometry"), (topics.SIM_WIND, "geometry_msgs/msg/Vector3Stamped"),
                              (topics.SIM_DISTURBANCE_TRUE, "geometry_msgs/msg/WrenchStamped")):
                self._subscribe(name, typ, topics.SENSOR)
            self.create_timer(1.0, self._discover, clock=self._wall_clock())

    def _wall_clock(self):
        from rclpy.clock import Clock, ClockType

        return Clock(clock_type=ClockType.STEADY_TIME)

    def sim_time(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _subscribe(self, name: str, typ: str, spec):
        if name in self.subs:
            return
        cls = convert.message_class(typ)
        self.msg_classes[name] = cls
        self.types[name] = typ
        self.subs[name] = self.create_subscription(cls, name, lambda data, n=name: self._on_raw(n, data),
                                                   convert.qos_profile(_recorder_qos(spec)), raw=True)

    def _discover(self):
        for name, types in self.get_topic_names_and_types():
            if name.startswith(topics.VIZ_PREFIX) and types:
                self._subscribe(name, types[0], topics.RELIABLE)

    def _on_raw(self, name: str, data: bytes):
        now_wall = time.time_ns()
        t_sim = self.sim_time()
        self.first_seen.setdefault(name, time.time())
        stamp_ns = int(t_sim * 1e9)
        msg = None
        if name in DECODED:
            try:
                msg = deserialize_message(data, self.msg_classes[name])
            except Exception as e:  # noqa: BLE001 - a bad message is counted, never fatal
                self._bad(name, e)
                return
        if self.log is not None:
            self.log.write(name, self.types[name], data, now_wall, stamp_ns)
        if name in DECODED:
            try:
                self._decode(name, msg, t_sim)
            except Exception as e:  # noqa: BLE001 - every handler is total: one odd message must not end the run
                self._bad(name, e)

    def _bad(self, name: str, e: Exception):
        self.bad_messages += 1
        self.bad_message_examples.setdefault(name, f"{type(e).__name__}: {e}"[:200])

    def _decode(self, name, msg, t_sim):
        if name == topics.EVENTS:
            ev = json.loads(msg.data)
            if not isinstance(ev, dict):
                raise ValueError("event is not a JSON object")
            ev.setdefault("t", t_sim)
            self.events.append(ev)
        elif name == topics.ODOM:  # only stamp and position (100 Hz: the full conversion is not needed here)
            self.odom_wall.append(time.perf_counter_ns())
            q = msg.pose.pose.position
            p = np.array((q.x, q.y, q.z))
            if not np.all(np.isfinite(p)):
                raise ValueError("odometry position holds NaN or Inf")
            self.odom.append((convert.time_from_msg(msg.header.stamp), p))
        elif name == topics.TRAJECTORY:
            self.trajectories.append(convert.msg_to_trajectory(msg))
        elif name == topics.CMD:
            self.cmd_wall.append(time.perf_counter_ns())
            self.cmd_times.append(convert.time_from_msg(msg.header.stamp))
        elif name == topics.OBSTACLES:
            for o in convert.cloud_to_obstacles(msg):
                self.obstacle_tracks.setdefault(o.id, []).append(o.position)
        elif name == PLANNER_MARKERS:
            spheres = [m for m in msg.markers if m.ns == "frs"]
            if spheres:
                self.frs_plans.append((np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in spheres]),
                                       np.array([m.scale.x / 2.0 for m in spheres])))
        elif name == topics.PLANNER_STATE:
            st = json.loads(msg.data)
            if not isinstance(st, dict):
                raise ValueError("planner state is not a JSON object")
            st.setdefault("t", t_sim)
            self.planner_states.append(st)
        elif name == topics.VEHICLE_STATUS:
            self.vehicle_status = VehicleStatus.from_json(msg.data).__dict__.copy()
            self.vehicle_status_wall = time.time()
        elif name == topics.DIAGNOSTICS:
            for status in msg.status:
                self.diagnostics.append({"name": status.name, "level": int.from_bytes(status.level, "little")
                                         if isinstance(status.level, bytes) else int(status.level),
                                         "message": status.message, **{kv.key: kv.value for kv in status.values}})

    def send_goal(self, p, yaw: float = 0.0):
        self.goal_pub.publish(convert.pose_stamped(p, max(self.sim_time(), 0.0), yaw))

    def spin_for(self, seconds: float):
        """Process callbacks for ``seconds`` of wall time (on the nodes' executor, see node_runner)."""
        if self._executor is None:
            self._executor = make_executor()
            self._executor.add_node(self)
        end = time.time() + seconds
        while time.time() < end and rclpy.ok():
            self._executor.spin_once(timeout_sec=min(0.05, max(end - time.time(), 0.0)))
            if self.interrupted:  # Ctrl-C / SIGTERM arrived while a callback ran (the executor may swallow it)
                raise KeyboardInterrupt("stop requested")

    def close(self):
        """Detach from the executor and destroy the node."""
        if self._executor is not None:
            self._executor.remove_node(self)
            self._executor.shutdown(timeout_sec=1.0)
            self._executor = None
        self.destroy_node()
