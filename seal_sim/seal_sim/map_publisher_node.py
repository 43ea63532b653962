"""map_publisher_node: the scenario's static map and moving obstacles as known prior (bridge mode).

Publishes ``/seal/map/cloud`` (transient-local, once), ``/seal/obstacles`` at ``obstacles_rate`` with
the moving cylinders advanced on the node clock, and ``/seal/viz/obstacles`` markers; the same topics
and QoS as sim_node, so the planner works unchanged. With ``publish_events`` it also judges
``/seal/odom`` against the known map (:class:`~seal_sim.core.px4_known_map.Referee`) and publishes
the scenario events on ``/seal/events`` as sim_node does (``t``: scenario time, ``stamp``: node time,
``min_clearance``), so a launcher sees goals and collisions. With ``truth_url`` (PX4 SIH's display
link, ``seal_sim.core.sih_truth``) the referee judges on the simulator's ground truth while it flows
(PX4's estimate can be a metre off: a ground strike would go unseen), on ``/seal/odom`` otherwise;
each event's ``details.judged_on`` and the ``seal_sim: referee`` status on ``/diagnostics`` (1 Hz:
``judged_on``, ``max_tilt_deg``, sample counts) say which. Nothing is judged before the take-off.

Scenario clock (:class:`~seal_sim.core.px4_known_map.ScenarioClock`): by default scenario time 0 is
the take-off, the first ``/seal/odom`` sample ``clock_start_height`` above the ground, the same rule
``px4_endpoint`` applies to the odometry it sends; until then the moving obstacles are parked at their
start positions (velocity 0) and no time limit runs, so a slow start-up (cold numba cache) costs the
scenario nothing. ``clock_start: node_start`` or a fixed ``time_origin`` instead; switching parts off:
:mod:`seal_sim.core.px4_known_map`. Timers run on the node clock (``use_sim_time`` works). Parameters:
``config/map_publisher.yaml`` or the ``config`` parameter's file; the vehicle is the scenario's plant
(no ``vehicle_config``); clock, logging, diagnostics: :class:`seal_msgs_py.seal_node.SealNode`.
"""
from __future__ import annotations

import json

from nav_msgs.msg import Odometry
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.params import package_config
from seal_msgs_py.seal_node import SealNode
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from seal_msgs_py import convert, topics

from . import markers
from .core.px4_known_map import KnownMap, KnownMapConfig, Referee, ScenarioClock
from .core.sih_truth import SihTruth, tilt_deg


class MapPublisherNode(SealNode):
    WARM = ("seal_sim",)

    def __init__(self, **kwargs):
        super().__init__("map_publisher", KnownMapConfig, package_config("seal_sim", "map_publisher.yaml"), vehicle=False,
                         **kwargs)

    def setup(self):
        c = self.cfg
        self.map = KnownMap(c)
        self.p_map = self.publisher(PointCloud2, topics.MAP_CLOUD, topics.LATCHED)
        self.p_obst = self.publisher(PointCloud2, topics.OBSTACLES, topics.SENSOR)
        self.p_viz = self.publisher(MarkerArray, topics.viz("obstacles"), topics.RELIABLE)
        pp = self.map.scenario.plant_params
        self.clock = ScenarioClock(c, pp.ground_z)
        self.referee = (Referee(self.map, pp.vehicle.radius, pp.ground_z, c.flip_tilt_deg, c.impact_speed)
                        if c.publish_events else None)
        self.truth = None
        self.truth_rx = -1e9
        if c.publish_events:
            self.p_events = self.publisher(String, topics.EVENTS, topics.RELIABLE)
            if c.truth_url:
                start = self.map.scenario.start.position
                self.truth = SihTruth(c.truth_url, [float(start[0]), float(start[1]), pp.ground_z])
                self._next_truth_open = 0.0
        if c.publish_events or self.clock.mode == "takeoff":
            self.subscribe(Odometry, topics.ODOM, self.on_odom, topics.SENSOR)
        self.map_sent = False
        self.get_logger().info(f"known map of scenario '{self.map.scenario.name}': map {'on' if c.publish_map else 'off'}, "
                               f"{len(self.map.arrays.moving)} moving obstacles {'on' if c.publish_moving else 'off'}; "
                               f"scenario clock: {self._clock_text()}")

    def start(self):
        c = self.cfg
        if c.publish_events:
            self.timer(1.0, self.publish_referee_status)
            if self.truth is not None:
                self.timer(0.01, self.poll_truth)
        self.timer(1.0 / c.obstacles_rate, self.tick)
        if c.publish_viz:
            self.timer(1.0 / c.markers_rate, self.viz)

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
        if self.referee is None or self.truth_fresh(self.now()):
            return
        self.judge(self.referee.update(s.p, s.t, self.t_origin, v=s.v, tilt_deg=tilt_deg(s.q)), s.t)

    def truth_fresh(self, now: float) -> bool:
        return self.truth is not None and now - self.truth_rx <= self.cfg.truth_timeout

    def poll_truth(self):
        now = self.now()
        if not self.truth.link.is_open:
            if now < self._next_truth_open:
                return
            try:
                self.truth.open()
            except OSError as e:  # e.g. the port is taken: judge on the estimate, retry every 2 s
                self._next_truth_open = now + 2.0
                self.get_logger().warning(f"cannot listen for ground truth on {self.cfg.truth_url}: {e}; "
                                          "judging on /seal/odom", throttle_duration_sec=30.0)
                return
        for ts in self.truth.poll(now):
            if self.truth_rx < 0:
                self.get_logger().info(f"ground truth flowing from {self.cfg.truth_url}: the referee judges on it")
            self.truth_rx = now
            self.judge(self.referee.update(ts.p, ts.t, self.t_origin, v=ts.v, tilt_deg=ts.tilt_deg, source="truth"), ts.t)

    def judge(self, events: list[dict], stamp: float):
        for ev in events:
            self.p_events.publish(convert.event_to_msg(ev, stamp, self.referee.min_clearance))
            self.get_logger().info(f"event {ev['type']} at t = {ev['t']:.2f} s: {json.dumps(ev['details'])}")

    def publish_referee_status(self):
        now = self.now()
        r = self.referee
        src = "truth" if self.truth_fresh(now) else "estimate"
        vals = {"judged_on": src, "max_tilt_deg": f"{r.max_tilt_deg:.2f}", "truth_samples": str(r.samples.get("truth", 0)),
                "estimate_samples": str(r.samples.get("estimate", 0)), "truth_url": self.cfg.truth_url or "none",
                "min_clearance": f"{r.min_clearance:.3f}"}
        self.publish_diagnostic("seal_sim: referee", f"judging on {'SIH ground truth' if src == 'truth' else '/seal/odom (estimate)'}",
                                vals, hardware_id="map_publisher", stamp=max(now, 0.0))

    def viz(self):
        t = self.now()
        if t <= 0.0:
            return
        self.p_viz.publish(markers.obstacle_markers(self.map.arrays, self.map.moving_state(t, self.t_origin), t))


def main(args=None) -> int:
    return run_node(MapPublisherNode, "map_publisher_node", args)


if __name__ == "__main__":
    raise SystemExit(main())
