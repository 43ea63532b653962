"""``controller_node``: the NMPC tracker as a ROS 2 node (thin adapter over ``core.supervisor``).

Subscribes ``/seal/odom`` (nav_msgs/Odometry), ``/seal/trajectory``
(trajectory_msgs/MultiDOFJointTrajectory via ``convert.msg_to_trajectory``),
``/seal/disturbance`` + ``/seal/disturbance/rate_bound`` (WrenchStamped pair), ``/seal/vehicle_status``
(bridge mode: idle and NMPC held while the vehicle cannot act, see ``seal_msgs_py.vehicle_status``). Publishes
``/seal/cmd`` (TwistStamped: thrust [N] in linear.z, body rates FLU) on a ``rate_hz`` timer
of the node clock (``use_sim_time`` works), the predicted horizon as nav_msgs/Path on
``/seal/viz/nmpc_horizon`` and solve time / status / mode on ``/diagnostics`` (10 Hz).
Ticks are driven by odometry: each odometry message triggers a tick at its stamp (if the last
one was at least half a period earlier; ``Supervisor.measurement_time``), so a command leaves
within the solve time of the measurement it uses (odometry -> command latency ~1 ms instead of
up to one timer period) and command stamps follow the odometry's 10 ms grid. The ``rate_hz`` timer
is the watchdog: when odometry is late by more than half a period it ticks on its own, so
commands keep flowing (hover on stale odometry) whatever the odometry does.
Modes and staleness rules: :mod:`seal_controller.core.supervisor`. Parameters:
``config/controller.yaml`` or the ``config`` parameter's file (every key is a ROS parameter, e.g.
``-p nmpc.dt:=0.04``), and ``vehicle_config``: the vehicle YAML (empty: ``seal_msgs_py/config/vehicle.yaml``);
clock, logging and diagnostics helpers: :class:`seal_msgs_py.seal_node.SealNode`.
"""
from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.seal_node import SealNode
from seal_msgs_py.vehicle_status import VehicleStatus
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from seal_msgs_py import convert, topics

from .core.config import NODE_NAME, ControllerConfig, default_config_path
from .core.se3 import make_tracker
from .core.supervisor import Supervisor

_LEVEL = {"track": DiagnosticStatus.OK, "hold": DiagnosticStatus.OK, "no_odometry": DiagnosticStatus.WARN,
          "stale_odometry": DiagnosticStatus.ERROR, "error": DiagnosticStatus.ERROR, "held": DiagnosticStatus.OK,
          "takeoff": DiagnosticStatus.OK}


class ControllerNode(SealNode):
    WARM = ("seal_controller",)

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, ControllerConfig, default_config_path(), **kwargs)

    def setup(self):
        vp = self.vehicle
        self.sup = Supervisor(self.cfg, vp, nmpc=make_tracker(self.cfg, vp))  # tracker: nmpc | se3
        self.pub_cmd = self.publisher(TwistStamped, topics.CMD, topics.COMMAND)
        self.pub_path = self.publisher(Path, topics.viz("nmpc_horizon"), topics.RELIABLE)
        self.subscribe(Odometry, topics.ODOM, self.on_odom, topics.SENSOR)
        self.subscribe(MultiDOFJointTrajectory, topics.TRAJECTORY, self.on_traj, topics.RELIABLE)
        self.subscribe(WrenchStamped, topics.DISTURBANCE, self.on_dist, topics.SENSOR)
        self.subscribe(WrenchStamped, topics.DISTURBANCE_RATE_BOUND, self.on_rate_bound, topics.SENSOR)
        self.subscribe(String, topics.VEHICLE_STATUS, self.on_vehicle_status, topics.RELIABLE)
        self.joiner = convert.DisturbanceJoiner()  # force + rate/bound pairs, either arrival order
        self.ticks = 0
        self.last_tick = -1.0  # node-clock time [s] at which the last tick ran (watchdog)
        self.last_odom_tick = -1.0  # measurement time [s] of the last odometry-triggered tick
        self.period = 1.0 / self.cfg.rate_hz
        self.get_logger().info(f"NMPC ready: N={self.cfg.nmpc.horizon_steps}, dt={self.cfg.nmpc.dt} s, "
                               f"solver={self.cfg.nmpc.solver}, {self.cfg.rate_hz:.0f} Hz")

    def start(self):
        self.timer(self.period, self.on_timer)

    def on_odom(self, msg: Odometry):
        now = self.now()
        try:
            state = convert.odometry_to_state(msg)
            self.sup.on_odometry(state, now)
        except ValueError as e:
            self.reject("odometry", e)
            return
        t = self.sup.measurement_time(state.t, now)
        # one tick per fresh odometry sample: compared in the odometry's own time base, never with the
        # node-clock time of a watchdog tick (a stamp that lags the node clock would then suppress ticks)
        if self.active and (t - self.last_odom_tick >= 0.5 * self.period or t < self.last_odom_tick - 1.0):  # (or clock back)
            self.last_odom_tick = t
            self.tick(t)

    def on_traj(self, msg: MultiDOFJointTrajectory):
        tic = time.perf_counter()
        try:
            self.sup.on_trajectory(convert.msg_to_trajectory(msg), msg.header.frame_id)
            self.get_logger().info(f"trajectory accepted: {len(msg.points)} points ({(time.perf_counter() - tic) * 1e3:.1f} ms)")
        except ValueError as e:
            self.reject("trajectory", e)

    def on_vehicle_status(self, msg: String):
        try:
            self.sup.on_vehicle_status(VehicleStatus.from_json(msg.data), self.now())
        except ValueError as e:
            self.reject("vehicle status", e)

    def on_rate_bound(self, msg: WrenchStamped):
        self._dist(self.joiner.rate_bound, msg)

    def on_dist(self, msg: WrenchStamped):
        self._dist(self.joiner.force, msg)

    def _dist(self, join, msg: WrenchStamped):
        try:
            d = join(msg)
            if d is not None:
                self.sup.on_disturbance(d, self.now())
        except ValueError as e:
            self.reject("disturbance", e)

    def on_timer(self):
        self.flush_rejects()  # rejected input: at most one line per kind per second
        if self.now() - self.last_tick >= 1.5 * self.period:
            self.tick()  # odometry is late: the watchdog keeps the command stream going

    def tick(self, now: float | None = None):
        self.last_tick = self.now()
        now = self.last_tick if now is None else now
        res = self.sup.tick(now)
        for w in res.warnings:
            self.get_logger().warning(w)
        if res.command is not None and res.command.is_finite():
            self.pub_cmd.publish(convert.command_to_msg(res.command))
        self.ticks += 1
        every = self.cfg.horizon_viz_every  # 0 = never; only while someone listens (RViz, Foxglove, a recorder)
        pred = (self.sup.nmpc.last_prediction if every and self.ticks % every == 0 and self.pub_path.get_subscription_count()
                else None)
        if res.mode in ("track", "hold") and pred is not None:
            path = Path(header=convert.header(now, topics.FRAME_WORLD))
            dt = self.cfg.nmpc.dt
            path.poses = [convert.pose_stamped(x[:3], now + k * dt, float(x[8])) for k, x in enumerate(pred[0])]
            self.pub_path.publish(path)
        if self.ticks % max(1, int(round(self.cfg.rate_hz / 10.0))) == 0:
            self.publish_diagnostics(res)

    def publish_diagnostics(self, res):
        st = self.sup.nmpc.last_stats
        level = _LEVEL.get(res.mode, DiagnosticStatus.WARN)
        if st.get("status") not in (None, "ok") and level == DiagnosticStatus.OK:
            level = DiagnosticStatus.WARN
        vals = {"mode": res.mode, "status": st.get("status", "n/a"), "solver_status": st.get("solver_status", "n/a"),
                "solve_ms": f"{st.get('solve_ms', float('nan')):.3f}", "failures": str(st.get("failures", 0)),
                "disturbance": "used" if res.using_disturbance else "none"}
        self.publish_diagnostic("seal_controller: nmpc", f"{res.mode}: {st.get('status', 'n/a')}", vals, level,
                                hardware_id="seal_controller")


def main(args=None) -> int:
    return run_node(ControllerNode, "controller_node", args if args is not None else sys.argv)


if __name__ == "__main__":
    raise SystemExit(main())
