"""map_publisher_node: the scenario's static map and moving obstacles as known prior (bridge mode).

Publishes ``/seal/map/cloud`` (transient-local, once), ``/seal/obstacles`` at ``obstacles_rate`` with
the moving cylinders advanced on the node clock, and ``/seal/viz/obstacles`` markers; the same topics
and QoS as sim_node, so the planner works unchanged. With ``publish_events`` it also judges
``/seal/odom`` against the known map (:class:`~seal_sim.core.px4_known_map.Referee`) and publishes
the scenario events on ``/seal/events`` as sim_node does (``t``: scenario time, ``stamp``: node time,
``min_clearance``), so a launcher sees goals and collisions.

Scenario clock (:class:`~seal_sim.core.px4_known_map.ScenarioClock`): by default scenario time 0 is
the take-off, the first ``/seal/odom`` sample ``clock_start_height`` above the ground, the same rule
``px4_endpoint`` applies to the odometry it sends; until then the moving obstacles are parked at their
start positions (velocity 0) and no time limit runs, so a slow start-up (cold numba cache) costs the
scenario nothing. ``clock_start: node_start`` or a fixed ``time_origin`` instead; switching parts off:
:mod:`seal_sim.core.px4_known_map`. Timers run on the node clock (``use_sim_time`` works).
"""
from __future__ import annotations

import json

from nav_msgs.msg import Odometry
from rclpy.node import Node
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.params import declare_node_config, package_config
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from seal_msgs_py import convert, topics

from . import markers
from .core.px4_known_map import KnownMap, KnownMapConfig, Referee, ScenarioClock


class MapPublisherNode(Node):
    def __init__(self):
        super().__init__("map_publisher")
        self.cfg = c = declare_node_config(self, KnownMapConfig, package_config("seal_sim", "map_publisher.yaml"))
        self.map = KnownMap(c)
        q = convert.qos_profile
        self.p_map = self.create_publisher(PointCloud2, topics.MAP_CLOUD, q(topics.LATCHED))
        self.p_obst = self.create_publisher(PointCloud2, topics.OBSTACLES, q(topics.SENSOR))
        self.p_viz = self.create_publisher(MarkerArray, topics.viz("obstacles"), q(topics.RELIABLE))
        pp = self.map.scenario.plant_params
        self.clock = ScenarioClock(c, pp.ground_z)
        self.referee = Referee(self.map, pp.vehicle.radius) if c.publish_events else None
        if c.publish_events:
            self.p_events = self.create_publisher(String, topics.EVENTS, q(topics.RELIABLE))
        if c.publish_events or self.clock.mode == "takeoff":
            self.create_subscription(Odometry, topics.ODOM, self.on_odom, q(topics.SENSOR))
        self.map_sent = False
        self.create_timer(1.0 / c.obstacles_rate, self.tick)
        if c.publish_viz:
            self.create_timer(1.0 / c.markers_rate, self.viz)
        self.get_logger().info(f"known map of scenario '{self.map.scenario.name}': map {'on' if c.publish_map else 'off'}, "
                               f"{len(self.map.arrays.moving)} moving obstacles {'on' if c.publish_moving else 'off'}; "
                               f"scenario clock: {self._clock_text()}")

    def _clock_text(self) -> str:
        if self.clock.mode == "takeoff":
            return f"starts at take-off ({self.clock.height:.2f} m above the ground on /seal/odom)"
        if self.clock.mode == "node_start":
            return "starts with the node"
        return f"fixed origin {self.clock.origin:.3f} s"

    @property
    def t_origin(self) -> float | None:
        """Node-clock time of scenario time 0 (None: not started)."""
        return self.clock.origin

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def tick(self):
        t = self.now()
        if t <= 0.0:
            return  # use_sim_time and no /clock yet
        if self.clock.on_tick(t):
            self.get_logger().info(f"scenario clock started with the node at {t:.3f} s")
        if self.cfg.publish_map and not self.map_sent:
            self.p_map.publish(convert.points_to_cloud(self.map.static_points(), t))
            self.map_sent = True
        if self.cfg.publish_moving:
            self.p_obst.publish(convert.obstacles_to_cloud(self.map.moving_at(t, self.t_origin), t))

    def on_odom(self, msg: Odometry):
        try:
            s = convert.odometry_to_state(msg)
        except ValueError:
            return
        if self.clock.on_odometry(float(s.p[2]), s.t):
            self.get_logger().info(f"scenario clock started: take-off at {s.t:.3f} s, "
                                   f"{s.p[2] - self.clock.ground_z:.3f} m above the ground")
        if self.referee is None:
            return
        for ev in self.referee.update(s.p, s.t, self.t_origin):
            out = {**ev, "stamp": round(float(s.t), 9), "min_clearance": float(self.referee.min_clearance)}
            self.p_events.publish(String(data=json.dumps(out)))
            self.get_logger().info(f"event {ev['type']} at t = {ev['t']:.2f} s: {json.dumps(ev['details'])}")

    def viz(self):
        t = self.now()
        if t <= 0.0:
            return
        self.p_viz.publish(markers.obstacle_markers(self.map.arrays, self.map.moving_state(t, self.t_origin), t))


def main(args=None) -> int:
    return run_node(MapPublisherNode, "map_publisher_node", args)


if __name__ == "__main__":
    raise SystemExit(main())
