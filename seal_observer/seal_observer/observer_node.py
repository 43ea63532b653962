"""``observer_node``: the GPIO wind-force observer as a ROS 2 node (thin adapter over ``core.gpio``).

Subscribes ``/seal/odom`` (nav_msgs/Odometry; velocity, attitude, stamp) and ``/seal/cmd``
(geometry_msgs/TwistStamped; the applied collective thrust). For every odometry message
with a fresh command it updates the observer with the thrust acting at the odometry's stamp
(the newest command, or with the vehicle's ``rate_delay`` D the newest stamped D before it:
``core.applied_thrust``) and publishes, with the odometry's stamp,
``/seal/disturbance`` (WrenchStamped, force = F_hat [N, world]) and
``/seal/disturbance/rate_bound`` (WrenchStamped, force = F_hat_dot [N/s], torque = b_bar [N])
through ``seal_msgs_py.convert.disturbance_to_msgs``; every ``status_period`` the observer's
counters and residual statistics go to ``/diagnostics`` (OK once settled, WARN while settling
or with stale inputs).

Staleness is judged on the node clock (simulated time with ``use_sim_time``) by the
receipt time of the inputs: no command within ``cmd_timeout`` -> no estimate is published
(the thrust is unknown); no odometry within ``odom_timeout`` -> nothing to publish. Each is
logged once per episode, and again once when the inputs are fresh. A bad message (NaN,
wrong frame) is dropped and logged once. Parameters: ``config/observer.yaml`` or the ``config``
parameter's file (every key is a ROS parameter; ``vehicle_config`` the vehicle YAML); clock,
logging and diagnostics helpers: :class:`seal_msgs_py.seal_node.SealNode`.

Bridge mode: while ``/seal/vehicle_status`` says the vehicle cannot act on commands or is not yet
airborne (disarmed, on the ground, the first tenths of a second of a take-off, AUTO.LAND;
``seal_msgs_py.vehicle_status``) the observer is reset and not updated (a vehicle held by the ground
would read as a huge disturbance) and publishes no estimate; it starts afresh once airborne.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.seal_node import SealNode
from seal_msgs_py.vehicle_status import VehicleStatus, is_held
from std_msgs.msg import String

from seal_msgs_py import convert, topics

from .core.applied_thrust import AppliedThrust
from .core.config import NODE_NAME, ObserverConfig, default_config_path
from .core.gpio import Gpio, Update


class ObserverNode(SealNode):
    WARM = ("seal_observer",)

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, ObserverConfig, default_config_path(), **kwargs)

    def setup(self):
        vp = self.vehicle
        self.gpio = Gpio(self.cfg, vp)
        self.thrusts = AppliedThrust(vp.rate_delay)  # the thrust acting at each odometry stamp
        self.cmd = None
        self.cmd_rx = None  # node-clock receipt times [s]
        self.odom_rx = None
        self.vstatus, self.vstatus_rx, self.held = None, -1.0, False
        self.pub_force = self.publisher(WrenchStamped, topics.DISTURBANCE, topics.SENSOR)
        self.pub_rate = self.publisher(WrenchStamped, topics.DISTURBANCE_RATE_BOUND, topics.SENSOR)
        self.subscribe(Odometry, topics.ODOM, self.on_odom, topics.SENSOR)
        self.subscribe(TwistStamped, topics.CMD, self.on_cmd, topics.COMMAND)
        self.subscribe(String, topics.VEHICLE_STATUS, self.on_vehicle_status, topics.RELIABLE)
        self.get_logger().info(f"GPIO observer: lambda = {self.gpio.lam} rad/s, mass = {self.gpio.mass} kg, "
                               f"settling {self.gpio.settle_time:.2f} s")

    def start(self):
        self.timer(self.cfg.status_period, self.on_timer)

    def on_cmd(self, msg: TwistStamped):
        try:
            self.cmd = convert.msg_to_command(msg)
        except ValueError as e:
            self.warn_once("bad_cmd", f"dropping bad command: {e}")
            return
        self.thrusts.add(self.cmd.t, self.cmd.thrust)
        self.cmd_rx = self.now()

    def on_vehicle_status(self, msg: String):
        try:
            self.vstatus, self.vstatus_rx = VehicleStatus.from_json(msg.data), self.now()
        except ValueError as e:
            self.warn_once("bad_status", f"dropping bad vehicle status: {e}")

    def on_odom(self, msg: Odometry):
        now = self.now()
        held = is_held(self.vstatus, self.vstatus_rx, now, need_airborne=True)
        if held != self.held:
            self.held = held
            self.gpio.reset()  # entering: forget; leaving: start afresh from the airborne vehicle
            self.get_logger().info("vehicle not active: observer held" if held else "vehicle active: observer running")
        if held:
            self.odom_rx = now
            return
        try:
            state = convert.odometry_to_state(msg)
        except ValueError as e:
            self.warn_once("bad_odom", f"dropping bad odometry: {e}")
            return
        self.odom_rx = now
        if self.cmd_rx == 0.0 < now:  # the command came before the first /clock: count it as received now
            self.cmd_rx = now
        if self.cmd is None:
            self.info_once("wait_cmd", f"waiting for the first command on {topics.CMD} (the applied thrust)")
            return
        if now - self.cmd_rx > self.cfg.cmd_timeout:
            self.warn_once("stale_cmd", f"no command on {topics.CMD} within {self.cfg.cmd_timeout} s: "
                                        "not publishing disturbance estimates")
            return
        self.clear("wait_cmd")
        self.clear("stale_cmd", "commands fresh again: estimating")
        code = self.gpio.update_state(state, self.thrusts.at(state.t))
        if code < 0:
            self.warn_once(f"reject{int(code)}", f"odometry sample not used: {self.gpio.last_event}")
            return
        if code in (Update.RESET_GAP, Update.RESET_DIVERGED, Update.RESET_CLOCK):
            self.get_logger().warning(self.gpio.last_event, throttle_duration_sec=5.0)
        try:
            force, rate_bound = convert.disturbance_to_msgs(self.gpio.disturbance())
        except ValueError as e:  # cannot happen (the core clamps), but never publish NaN
            self.warn_once("nan", f"not publishing a non-finite estimate: {e}")
            return
        self.pub_force.publish(force)
        self.pub_rate.publish(rate_bound)

    def on_timer(self):
        now = self.now()
        if self.odom_rx is None:
            self.info_once("wait_odom", f"waiting for odometry on {topics.ODOM}")
        elif now - self.odom_rx > self.cfg.odom_timeout:
            self.warn_once("stale_odom", f"no odometry on {topics.ODOM} within {self.cfg.odom_timeout} s: "
                                         "no disturbance estimates")
        else:
            self.clear("wait_odom")
            self.clear("stale_odom", "odometry fresh again")
        stale = self.reported("wait_odom", "stale_odom", "wait_cmd", "stale_cmd")
        st = self.gpio.status()
        level = DiagnosticStatus.WARN if stale or not st["settled"] else DiagnosticStatus.OK
        msg = "inputs stale: not estimating" if stale else ("settled" if st["settled"] else "settling")
        if self.held:
            level, msg = DiagnosticStatus.OK, "held: vehicle not active"
        self.publish_diagnostic("seal_observer: gpio", msg, st, level, hardware_id="seal_observer")


def main(args=None) -> int:
    return run_node(ObserverNode, "observer_node", args)


if __name__ == "__main__":
    raise SystemExit(main())
