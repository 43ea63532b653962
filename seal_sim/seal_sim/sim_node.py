"""sim_node: runs a seal_sim scenario and owns simulated time (publishes /clock).

Pacing: a wall (steady-clock) timer steps the simulator until simulated time catches up with
``real_time_factor`` x the elapsed wall time, so the node never depends on ``use_sim_time``.
Publishes /clock (every tick), /seal/odom (measured), /seal/obstacles, /seal/map/cloud
(transient-local, once), /seal/viz/obstacles, /seal/viz/wind_zones, /seal/events (JSON),
/diagnostics (1 Hz: odometry -> command latency of the loop, ``core.loop_latency``) and, with
``publish_truth``, /seal/sim/odom_true, /seal/sim/wind, /seal/sim/disturbance_true.
Subscribes /seal/cmd; a command older than ``cmd_timeout`` (simulated) starts a PX4-like failsafe
(level and hold, then land; warned once per episode; ``core.command_hold``); before the first command of an episode the plant is held
at its start pose and the episode clock waits (/clock runs on; ``core.command_hold``). Service /seal/sim/reset (std_srvs/Trigger) restarts the
episode; /clock stays monotonic (ROS time = episode offset + episode time; events carry both).
``real_time_factor`` is live (``ros2 param set /sim_node real_time_factor 0.5``): simulated time
runs at the new factor from the moment of the change; every other parameter is read-only. The plant
is the scenario's (no ``vehicle_config``); ``config``, clock and logging: ``seal_msgs_py.seal_node``.
"""
# ruff: noqa: E402 - the SIGINT guard must precede the slow imports
from __future__ import annotations

from seal_msgs_py.sigint_guard import hold_sigint

_SIGINT = hold_sigint()  # Ctrl-C while rclpy/numba/scipy load: a clean exit, not a traceback

import json
import time

from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.params import package_config, parse_overrides
from seal_msgs_py.seal_node import SealNode
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from seal_msgs_py import convert, topics

from . import markers
from .core import obstacles as obs
from .core.command_hold import CommandHold
from .core.loop_latency import LoopLatency
from .core.node_config import SimNodeConfig
from .core.pacing import Pacer, RateGate
from .core.scenario import load_scenario
from .core.simulator import Simulator
from .loop_diagnostics import loop_report

_SIGINT.release()


class SimNode(SealNode):
    WARM = ("seal_sim",)

    def __init__(self, **kwargs):
        super().__init__("sim_node", SimNodeConfig, package_config("seal_sim", "sim_node.yaml"), vehicle=False,
                         live={"real_time_factor": self._set_real_time_factor}, **kwargs)

    def setup(self):
        c = self.cfg
        self.sim = Simulator(load_scenario(c.scenario, parse_overrides(c.overrides, "parameter 'overrides'")),
                             seed=None if c.seed < 0 else c.seed)
        self.dt = self.sim.scenario.dt
        pp = self.sim.params
        self.hold = CommandHold(pp.vehicle.hover_thrust, c.cmd_timeout, vehicle=pp.vehicle, hold_s=c.failsafe_hold_s,
                                land_speed=c.failsafe_land_speed, ground_z=pp.ground_z)
        pub = self.publisher
        self.p_clock = pub(ClockMsg, topics.CLOCK_TOPIC, topics.CLOCK)
        self.p_odom = pub(Odometry, topics.ODOM, topics.SENSOR)
        self.p_obst = pub(PointCloud2, topics.OBSTACLES, topics.SENSOR)
        self.p_map = pub(PointCloud2, topics.MAP_CLOUD, topics.LATCHED)
        self.p_events = pub(String, topics.EVENTS, topics.RELIABLE)
        self.p_viz_obs = pub(MarkerArray, topics.viz("obstacles"), topics.RELIABLE)
        self.p_viz_wind = pub(MarkerArray, topics.viz("wind_zones"), topics.LATCHED)
        if c.publish_truth:
            self.p_true = pub(Odometry, topics.SIM_ODOM_TRUE, topics.SENSOR)
            self.p_wind = pub(Vector3Stamped, topics.SIM_WIND, topics.SENSOR)
            self.p_dist = pub(WrenchStamped, topics.SIM_DISTURBANCE_TRUE, topics.SENSOR)
        self.subscribe(TwistStamped, topics.CMD, self._on_cmd, topics.COMMAND)
        self.create_service(Trigger, topics.SIM_RESET, self._on_reset)
        self.loop = LoopLatency()
        self.t_off = None
        self.pacer = Pacer(c.real_time_factor, self.dt, c.max_steps_per_callback)
        self.gates = {"odom": RateGate(c.odom_rate), "obst": RateGate(c.obstacles_rate), "viz": RateGate(c.markers_rate)}
        self._restart()
        self.map_cloud = convert.points_to_cloud(self.sim.occupied_points(c.map_resolution), 0.0)
        self.get_logger().info(f"scenario '{self.sim.scenario.name}' ({self.sim.scenario.source}), seed {self.sim.seed}, "
                               f"{self.map_cloud.width} occupied voxels, real_time_factor {c.real_time_factor}")

    def start(self):
        """Publish the map (transient-local) and the wind zones, then simulate from the present."""
        c, (lo, hi) = self.cfg, self.sim.bounds
        self.p_map.publish(self.map_cloud)
        if c.publish_viz:
            self.p_viz_wind.publish(markers.wind_zone_markers(self.sim.wind.zones, self.sim.wind.mean, lo, hi, 0.0))
        self.pacer.restart(self.sim.t, time.monotonic())
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer(min(max(self.dt / c.real_time_factor, 0.001), 0.02), self._on_timer, clock=steady)
        self.timer(1.0, self._report_loop, clock=steady)

    def _set_real_time_factor(self, cfg: SimNodeConfig) -> None:
        """Live parameter: from now on simulated time runs at ``cfg.real_time_factor`` (re-anchored at the present)."""
        self.cfg = cfg
        if getattr(self, "pacer", None) is None:  # not configured yet: setup() reads self.cfg
            return
        self.pacer.rtf = cfg.real_time_factor
        self.pacer.restart(self.sim.t, time.monotonic())
        self.get_logger().info(f"real_time_factor {cfg.real_time_factor}")

    def _restart(self):
        self.t_off = 0.0 if self.t_off is None else self.t_off + self.sim.t + self.dt  # /clock never goes back
        self.odom = self.sim.reset()
        self.hold.reset()
        self.loop.reset()
        self.n_events = 0
        self.pacer.restart(self.sim.t, time.monotonic())
        for g in self.gates.values():
            g.reset()

    def _on_cmd(self, msg):
        self.loop.received(convert.time_from_msg(msg.header.stamp), time.perf_counter())
        try:
            self.hold.update(convert.msg_to_command(msg), self.sim.t)
        except ValueError as e:
            self.warn_once("bad_cmd", f"dropping bad command on {topics.CMD}: {e} (logged once)")

    def _report_loop(self):
        self.pub_diag.publish(loop_report(self.loop, self.t_off + self.sim.t))

    def _on_reset(self, _req, resp):
        self._restart()
        resp.success, resp.message = True, f"episode restarted at t = {self.sim.t:.3f} s"
        return resp

    def _odom_msg(self, state):
        m = convert.state_to_odometry(state)
        m.header.stamp = convert.time_to_msg(self.t_off + state.t)
        return m

    def _on_timer(self):
        for _ in range(self.pacer.steps_due(self.sim.t, time.monotonic())):
            if not self.hold.started:  # no command yet in this episode: held at the start pose, scenario clock waits
                self.t_off += self.dt
                self.pacer.skip(self.dt)
                self._publish()
                continue
            cmd, warn = self.hold.select(self.sim.t, self.odom)
            if warn:
                self.get_logger().warning(warn)
            try:
                self.odom = self.sim.step(cmd, self.dt)
            except (ValueError, FloatingPointError) as e:  # never crash: report and restart the episode
                self.get_logger().error(f"simulation step failed at t = {self.sim.t:.3f} s: {e}; restarting the episode")
                self._restart()
                return
            self._publish()

    def _publish(self):
        s, c, te = self.sim, self.cfg, self.sim.t
        t = self.t_off + te  # ROS time
        if self.gates["odom"].due(t):  # odometry first: it starts the control loop; /clock follows at once
            self.p_odom.publish(self._odom_msg(self.odom))
            self.loop.published(t, time.perf_counter())
            if c.publish_truth:
                self.p_true.publish(self._odom_msg(s.true_state))
                self.p_wind.publish(Vector3Stamped(header=convert.header(t), vector=convert.vector3(s.wind_velocity)))
                d = WrenchStamped(header=convert.header(t))
                d.wrench.force = convert.vector3(s.disturbance_force)
                self.p_dist.publish(d)
        self.p_clock.publish(convert.clock_to_msg(t))
        if self.gates["obst"].due(t):
            moving = s.moving_obstacles()
            for o in moving:
                o.t += self.t_off
            self.p_obst.publish(convert.obstacles_to_cloud(moving, t))
        if c.publish_viz and self.gates["viz"].due(t):
            self.p_viz_obs.publish(markers.obstacle_markers(s.arrays, obs.moving_state(s.arrays, te), t))
        for ev in s.events[self.n_events:]:
            self.p_events.publish(convert.event_to_msg(ev, self.t_off + ev["t"], s.min_clearance))
            self.log("warning" if ev["type"] in ("collision", "out_of_bounds") else "info",
                     f"event {ev['type']} at t = {ev['t']:.3f} s: {json.dumps(ev['details'])}")
        self.n_events = len(s.events)


def main(args=None) -> int:
    if _SIGINT.interrupted:  # Ctrl-C arrived while the module was loading
        return 0
    return run_node(SimNode, "sim_node", args)


if __name__ == "__main__":
    raise SystemExit(main())
