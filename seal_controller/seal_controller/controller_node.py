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
``config/controller.yaml`` (every key is a ROS parameter, e.g. ``-p nmpc.dt:=0.04``), and
``vehicle_config``: the vehicle YAML (empty: ``seal_msgs_py/config/vehicle.yaml``).
"""
from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.vehicle_status import VehicleStatus
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from seal_msgs_py import convert, params, topics, vehicle

from .core.config import NODE_NAME, ControllerConfig, default_config_path
from .core.se3 import make_tracker
from .core.supervisor import Supervisor

_LEVEL = {"track": DiagnosticStatus.OK, "hold": DiagnosticStatus.OK, "no_odometry": DiagnosticStatus.WARN,
          "stale_odometry": DiagnosticStatus.ERROR, "error": DiagnosticStatus.ERROR, "held": DiagnosticStatus.OK,
          "takeoff": DiagnosticStatus.OK}


class RejectLog:
    """Rate-limited log of rejected input (a stream of bad odometry must not flood the log at 100 Hz).

    The first rejection of a kind is logged at once; later ones of that kind at most once per
    ``period_s`` [s, monotonic wall clock], as one line that counts the rejections since the last line
    and gives the latest reason. :meth:`flush` writes the pending counts whose period has passed (the
    node calls it from its timer), so no rejection goes unreported."""

    def __init__(self, log, period_s: float = 1.0, clock=time.monotonic):
        self._log, self.period_s, self._clock = log, float(period_s), clock
        self._last: dict[str, float] = {}  # kind -> time of its last line
        self._pending: dict[str, tuple[int, str]] = {}  # kind -> (rejections not yet logged, latest reason)

    @property
    def pending(self) -> bool:
        return bool(self._pending)

    def reject(self, kind: str, err) -> None:
        now = self._clock()
        n = self._pending.get(kind, (0, ""))[0] + 1
        last = self._last.get(kind)
        if last is None or (n == 1 and now - last >= self.period_s):  # the first after a quiet period: as it is
            self._log(f"rejected {kind}: {err}")
            self._last[kind] = now
        elif now - last >= self.period_s:
            self._write(kind, n, str(err), now)
        else:
            self._pending[kind] = (n, str(err))

    def flush(self) -> None:
        now = self._clock()
        for kind, (n, err) in list(self._pending.items()):
            if now - self._last[kind] >= self.period_s:
                self._write(kind, n, err, now)

    def _write(self, kind: str, n: int, err: str, now: float) -> None:
        self._log(f"rejected {n} {kind} message(s) in the last {now - self._last[kind]:.1f} s; latest: {err}")
        self._last[kind] = now
        self._pending.pop(kind, None)


class ControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.declare_parameter("vehicle_config", "")  # vehicle YAML ("" = seal_msgs_py/config/vehicle.yaml)
        self.cfg = params.declare_node_config(self, ControllerConfig, default_config_path())
        vp = vehicle.load_vehicle(self.get_parameter("vehicle_config").value or None)
        self.sup = Supervisor(self.cfg, vp, nmpc=make_tracker(self.cfg, vp))  # tracker: nmpc | se3
        q = convert.qos_profile
        self.pub_cmd = self.create_publisher(TwistStamped, topics.CMD, q(topics.COMMAND))
        self.pub_path = self.create_publisher(Path, topics.viz("nmpc_horizon"), q(topics.RELIABLE))
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, q(topics.RELIABLE))
        self.create_subscription(Odometry, topics.ODOM, self.on_odom, q(topics.SENSOR))
        self.create_subscription(MultiDOFJointTrajectory, topics.TRAJECTORY, self.on_traj, q(topics.RELIABLE))
        self.create_subscription(WrenchStamped, topics.DISTURBANCE, self.on_dist, q(topics.SENSOR))
        self.create_subscription(WrenchStamped, topics.DISTURBANCE_RATE_BOUND, self.on_rate_bound, q(topics.SENSOR))
        self.create_subscription(String, topics.VEHICLE_STATUS, self.on_vehicle_status, q(topics.RELIABLE))
        self.joiner = convert.DisturbanceJoiner()  # force + rate/bound pairs, either arrival order
        self.ticks = 0
        self.last_tick = -1.0  # node-clock time [s] at which the last tick ran (watchdog)
        self.last_odom_tick = -1.0  # measurement time [s] of the last odometry-triggered tick
        self.period = 1.0 / self.cfg.rate_hz
        self.rejects = RejectLog(self.get_logger().warning)  # rejected input: at most one line per kind per second
        self.timer = self.create_timer(1.0 / self.cfg.rate_hz, self.on_timer)
        self.get_logger().info(f"NMPC ready: N={self.cfg.nmpc.horizon_steps}, dt={self.cfg.nmpc.dt} s, "
                               f"solver={self.cfg.nmpc.solver}, {self.cfg.rate_hz:.0f} Hz")

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _bad(self, what: str, err: Exception):
        self.rejects.reject(what, err)

    def on_odom(self, msg: Odometry):
        now = self.now()
        try:
            state = convert.odometry_to_state(msg)
            self.sup.on_odometry(state, now)
        except ValueError as e:
            self._bad("odometry", e)
            return
        t = self.sup.measurement_time(state.t, now)
        # one tick per fresh odometry sample: compared in the odometry's own time base, never with the
        # node-clock time of a watchdog tick (a stamp that lags the node clock would then suppress ticks)
        if t - self.last_odom_tick >= 0.5 * self.period or t < self.last_odom_tick - 1.0:  # (or the clock went back)
            self.last_odom_tick = t
            self.tick(t)

    def on_traj(self, msg: MultiDOFJointTrajectory):
        tic = time.perf_counter()
        try:
            self.sup.on_trajectory(convert.msg_to_trajectory(msg), msg.header.frame_id)
            self.get_logger().info(f"trajectory accepted: {len(msg.points)} points ({(time.perf_counter() - tic) * 1e3:.1f} ms)")
        except ValueError as e:
            self._bad("trajectory", e)

    def on_vehicle_status(self, msg: String):
        try:
            self.sup.on_vehicle_status(VehicleStatus.from_json(msg.data), self.now())
        except ValueError as e:
            self._bad("vehicle status", e)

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
            self._bad("disturbance", e)

    def on_timer(self):
        if self.rejects.pending:
            self.rejects.flush()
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
        status = DiagnosticStatus(level=_LEVEL.get(res.mode, DiagnosticStatus.WARN), name="seal_controller: nmpc",
                                  hardware_id="seal_controller", message=f"{res.mode}: {st.get('status', 'n/a')}")
        if st.get("status") not in (None, "ok") and status.level == DiagnosticStatus.OK:
            status.level = DiagnosticStatus.WARN
        vals = {"mode": res.mode, "status": st.get("status", "n/a"), "solver_status": st.get("solver_status", "n/a"),
                "solve_ms": f"{st.get('solve_ms', float('nan')):.3f}", "failures": str(st.get("failures", 0)),
                "disturbance": "used" if res.using_disturbance else "none"}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        self.pub_diag.publish(DiagnosticArray(header=convert.header(self.now(), ""), status=[status]))


def main(args=None) -> int:
    return run_node(ControllerNode, "controller_node", args if args is not None else sys.argv, warm=("seal_controller",))


if __name__ == "__main__":
    raise SystemExit(main())
