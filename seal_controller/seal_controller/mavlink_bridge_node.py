"""ROS 2 node ``mavlink_bridge``: /seal/cmd -> PX4 offboard setpoints, PX4 telemetry -> /seal/odom.

Thin adapter around :class:`seal_controller.core.mavlink_bridge.MavlinkBridge` (behaviour, frames
and the thrust mapping are documented there and in ``seal_controller/README_mavlink.md``).

Topics: sub ``/seal/cmd`` (TwistStamped), ``/seal/bridge/takeoff`` (std_msgs/Float64, height [m]
above the ground at arming; <= 0 uses ``takeoff_altitude``); pub ``/seal/odom`` (Odometry),
``/seal/vehicle_status`` (armed / landed / active for the controller and the observer, on change and
at 5 Hz, ``seal_msgs_py.vehicle_status``), ``/seal/bridge/status`` (std_msgs/String, JSON, 1 Hz),
``/diagnostics``, and on take-off ``/goal_pose``
(``takeoff_via: goal``) or ``/seal/trajectory`` (``takeoff_via: trajectory``).
Services (std_srvs/Trigger): ``~/arm``, ``~/disarm``, ``~/takeoff``, ``~/land``.
The vehicle runs in real time: do not run this node with ``use_sim_time`` against PX4.

The take-off reference is built with seal_msgs_py's compiled trajectory kernels; ``configure`` warms
them up (``SealNode.WARM``, ``seal_msgs_py.warmup``), so their first use (numba compilation or cache
load, 0.3-2 s) never stalls the executor in the middle of a take-off. Lifecycle: ``configure`` opens the
MAVLink link and makes the topics and services, ``activate`` starts the MAVLink I/O thread and the
timers, ``deactivate`` stops them (:class:`seal_msgs_py.seal_node.SealNode`).
"""
from __future__ import annotations

import json
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.params import package_config
from seal_msgs_py.seal_node import SealNode
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from seal_msgs_py import convert, topics

from .core.mavlink_bridge import BridgeConfig, MavlinkBridge, diagnostic_summary, takeoff_reference

STATUS_TOPIC = "/seal/bridge/status"
TAKEOFF_TOPIC = "/seal/bridge/takeoff"


class MavlinkBridgeNode(SealNode):
    WARM = ("seal_msgs_py",)  # the take-off reference: seal_msgs_py's trajectory kernels

    def __init__(self, **kwargs):
        super().__init__("mavlink_bridge", BridgeConfig, package_config("seal_controller", "mavlink_bridge.yaml"), **kwargs)

    def setup(self):
        self.core = MavlinkBridge(self.cfg, self.vehicle)
        self.pub_odom = self.publisher(Odometry, topics.ODOM, topics.SENSOR)
        self.pub_status = self.publisher(String, STATUS_TOPIC, topics.RELIABLE)
        self.pub_goal = self.publisher(PoseStamped, topics.GOAL, topics.RELIABLE)
        self.pub_traj = self.publisher(MultiDOFJointTrajectory, topics.TRAJECTORY, topics.RELIABLE)
        self.subscribe(TwistStamped, topics.CMD, self.on_cmd, topics.COMMAND)
        self.subscribe(Float64, TAKEOFF_TOPIC, self.on_takeoff_topic, topics.RELIABLE)
        for name, fn in (("arm", self.core.request_arm), ("disarm", self.core.request_disarm),
                         ("takeoff", self.core.request_takeoff), ("land", self.core.request_land)):
            self.create_service(Trigger, f"~/{name}", self._service(name, fn))
        self.pub_vstatus = self.publisher(String, topics.VEHICLE_STATUS, topics.RELIABLE)
        self.takeoff_height = self.cfg.takeoff_altitude
        self.last_state = None
        self._last_vstatus, self._vstatus_t = None, -1e9
        # MAVLink I/O runs in its own thread so a slow ROS callback can never starve the setpoint
        # stream (PX4 leaves offboard after COM_OF_LOSS_T without setpoints); a lock guards the core
        self.lock, self.halt, self.takeoff_pending = threading.Lock(), threading.Event(), False
        self.liftoff_pending = False
        self.io = None
        self.get_logger().info(f"MAVLink bridge on {self.core.link.url} (signing {'on' if self.core.link.signing else 'off'})")

    def start(self):
        self.halt.clear()
        self.io = threading.Thread(target=self.io_loop, name="mavlink_io", daemon=True)
        self.timer(0.02, self.housekeeping)
        self.timer(1.0, self.publish_status)
        self.io.start()

    def stop(self):
        self.halt.set()
        if self.io is not None:
            self.io.join(timeout=2.0)
            self.io = None

    def teardown(self):
        core, self.core = getattr(self, "core", None), None
        if core is not None:
            core.close()

    def _service(self, name, fn):
        def handler(_req, res):
            with self.lock:
                res.success, res.message = fn(self.now())
            self.log("info" if res.success else "warning", f"{name}: {res.message}")
            return res
        return handler

    def on_takeoff_topic(self, msg: Float64):
        self.takeoff_height = msg.data if np.isfinite(msg.data) and msg.data > 0 else self.cfg.takeoff_altitude
        with self.lock:
            ok, text = self.core.request_takeoff(self.now())
        self.log("info" if ok else "warning", f"takeoff {self.takeoff_height:.2f} m: {text}")

    def on_cmd(self, msg: TwistStamped):
        try:
            cmd = convert.msg_to_command(msg)
            with self.lock:
                self.core.set_command(cmd, self.now())
        except ValueError as e:
            self.warn_once("cmd", f"dropping invalid /seal/cmd: {e}")

    def io_loop(self):
        period = 0.5 / self.cfg.setpoint_rate_hz
        while not self.halt.is_set():
            t_wall = time.monotonic()
            try:
                with self.lock:
                    out = self.core.update(self.now())
                self.dispatch(out)
            except Exception as e:  # noqa: BLE001 - the stream must outlive any bug or shutdown race
                if self.halt.is_set() or not rclpy.ok():
                    break
                self.warn_once(f"io:{type(e).__name__}", f"MAVLink I/O error (continuing): {e!r}")
            self.halt.wait(max(0.0, period - (time.monotonic() - t_wall)))

    def housekeeping(self):
        if self.takeoff_pending:  # before the status that makes the controller active: it has the reference then
            self.takeoff_pending = False
            self.publish_takeoff(self.now())
        if self.liftoff_pending:
            self.liftoff_pending = False
            self.publish_takeoff(self.now(), liftoff=True)
        now = self.now()
        with self.lock:
            vs = self.core.vehicle_status(now)
        key = (vs.armed, vs.landed_state, vs.active, vs.mode)
        if key != self._last_vstatus or now - self._vstatus_t >= 0.2:  # on change and at 5 Hz
            self._last_vstatus, self._vstatus_t = key, now
            self.pub_vstatus.publish(String(data=vs.to_json()))

    def dispatch(self, out):
        for ev in out.events:
            self.get_logger().info(ev)
        for s in out.odometry:
            try:
                self.pub_odom.publish(convert.state_to_odometry(s))
                self.last_state = s
            except ValueError as e:
                self.warn_once("odom", f"dropping odometry: {e}")
        if out.takeoff:
            self.takeoff_pending = True  # published from the executor, off the I/O thread
        if out.liftoff:
            self.liftoff_pending = True

    def publish_takeoff(self, now: float, liftoff: bool = False):
        """Take-off reference from the last state; ``liftoff``: the re-timed one once airborne (climbing already: the
        reference starts at the airborne state and velocity, not at the ground position of the arming time)."""
        s = self.last_state
        if s is None:
            self.get_logger().error("take-off: no odometry from the vehicle yet, no reference published")
            with self.lock:
                self.core.request_disarm(now)
            return
        with self.lock:
            climb = self.core.takeoff_height(s, self.takeoff_height)
        goal, traj = takeoff_reference(s, climb, now, from_velocity=liftoff, yaw=self.cfg.takeoff_yaw if self.cfg.takeoff_turn else None)
        if self.cfg.takeoff_via == "goal":
            self.pub_goal.publish(convert.pose_stamped(goal, now, float(s.euler[2])))
        else:  # straight to the NMPC (no planner in the graph)
            self.pub_traj.publish(convert.trajectory_to_msg(traj))
        with self.lock:
            self.core.takeoff_reference_sent()
        self.get_logger().info(f"take-off reference{' (re-timed at lift-off)' if liftoff else ''}: "
                               f"{goal.round(2).tolist()} via {self.cfg.takeoff_via}")

    def publish_status(self):
        with self.lock:
            st = self.core.status(self.now())
        self.pub_status.publish(String(data=json.dumps(st)))
        level, message, fields = diagnostic_summary(st)
        self.publish_diagnostic("seal/mavlink_bridge", message, fields, level, hardware_id=st["url"])


def _close(node):
    node.stop()
    node.teardown()


def main(args=None) -> int:
    return run_node(MavlinkBridgeNode, "mavlink_bridge_node", args, on_exit=_close)


if __name__ == "__main__":
    raise SystemExit(main())
