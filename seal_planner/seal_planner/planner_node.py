"""planner_node: SEAL planner + replanning state machine as a ROS 2 node.

Subscribes ``/seal/odom``, ``/seal/map/cloud`` (transient-local; the ESDF is rebuilt when a
new map arrives), ``/seal/obstacles``, ``/seal/disturbance`` (+ ``/rate_bound``),
``/goal_pose``. Publishes ``/seal/trajectory``, ``/seal/planner/state`` (JSON) and, unless
``publish_viz`` is false, ``/seal/viz/trajectory`` (Path) and ``/seal/viz/planner``
(MarkerArray: FRS spheres, front-end path, predicted obstacles). The state machine runs on
a timer of ``update_rate`` on the node clock (simulated time works).

Everything between a message and the state machine (odometry, obstacle and disturbance
staleness, the goal inbox and its rate limit, goal validation) is
:class:`seal_planner.core.planner_loop.PlannerLoop`, which the headless runner
(``scripts/closed_loop.py``) uses too; this node converts messages (``seal_msgs_py.convert``; the
two disturbance halves through ``DisturbanceJoiner``, which hands out only complete estimates),
feeds the loop, calls its ``tick`` on the timer and publishes what it returns. Parameters:
``config/planner.yaml`` or the ``config`` parameter's file (every key is a ROS parameter;
``vehicle_config`` names the vehicle YAML, ``goal_min_interval`` the goal-rate limit); clock and
logging helpers: :class:`seal_msgs_py.seal_node.SealNode`.
"""
from __future__ import annotations

import json

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.params import package_config
from seal_msgs_py.seal_node import SealNode
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from seal_msgs_py import convert, topics
from seal_planner.core.config import PlannerConfig
from seal_planner.core.planner_loop import PlannerLoop
from seal_planner.markers import planner_markers


class PlannerNode(SealNode):
    WARM = ("seal_planner",)
    DIAGNOSTICS = False  # its status goes to /seal/planner/state

    def __init__(self, **kwargs):
        super().__init__("planner_node", PlannerConfig, package_config("seal_planner", "planner.yaml"), **kwargs)

    def setup(self):
        self.loop = PlannerLoop(self.cfg, self.vehicle)
        self.rp = self.loop.rp
        self.get_logger().info("planner ready (kernels loaded)")  # by on_configure (SealNode.WARM), then run by the constructor
        self.odom_msg = None
        self.joiner = convert.DisturbanceJoiner()  # force + rate/bound of one stamp, either arrival order
        self.subscribe(Odometry, topics.ODOM, self.on_odom, topics.SENSOR)
        self.subscribe(PointCloud2, topics.MAP_CLOUD, self.on_map, topics.LATCHED)
        self.subscribe(PointCloud2, topics.OBSTACLES, self.on_obstacles, topics.SENSOR)
        self.subscribe(WrenchStamped, topics.DISTURBANCE, self.on_dist, topics.SENSOR)
        self.subscribe(WrenchStamped, topics.DISTURBANCE_RATE_BOUND, self.on_dist_rb, topics.SENSOR)
        self.subscribe(PoseStamped, topics.GOAL, self.on_goal, topics.RELIABLE)
        self.pub_traj = self.publisher(MultiDOFJointTrajectory, topics.TRAJECTORY, topics.RELIABLE)
        self.pub_state = self.publisher(String, topics.PLANNER_STATE, topics.RELIABLE)
        if self.cfg.publish_viz:
            self.pub_path = self.publisher(Path, topics.viz("trajectory"), topics.RELIABLE)
            self.pub_markers = self.publisher(MarkerArray, topics.viz("planner"), topics.RELIABLE)

    def start(self):
        self.timer(1.0 / self.cfg.update_rate, self.tick)
        self.timer(1.0, self.publish_state)

    # ------------------------------------------------------------------ inputs
    def _convert(self, fn, msg, what):
        try:
            return fn(msg)
        except ValueError as e:
            self.warn_once(f"bad {what}", f"dropping bad {what}: {e}")
            return None

    def on_odom(self, msg):
        self.odom_msg = msg  # converted when a tick needs it (100 Hz in, update_rate used)

    def latest_state(self):
        """Hand the newest odometry to the loop (the last good one stays if the newest is bad)."""
        if self.odom_msg is not None:
            s = self._convert(convert.odometry_to_state, self.odom_msg, "odometry")
            self.odom_msg = None
            if s is not None:
                self.loop.on_odometry(s)
        return self.loop.state

    def on_map(self, msg):
        pts = self._convert(convert.cloud_to_points, msg, "map cloud")
        if pts is not None:
            self.get_logger().info(self.loop.on_map(pts))

    def on_obstacles(self, msg):
        obs = self._convert(convert.cloud_to_obstacles, msg, "obstacles")
        if obs is not None:
            self.loop.on_obstacles(obs)

    def on_dist(self, msg):
        self.loop.on_disturbance(self._convert(self.joiner.force, msg, "disturbance"))

    def on_dist_rb(self, msg):
        self.loop.on_disturbance(self._convert(self.joiner.rate_bound, msg, "disturbance rate/bound"))

    def on_goal(self, msg):
        g = self._convert(convert.pose_stamped_to_goal, msg, "goal")
        if g is not None:
            self.loop.on_goal(g[0])  # O(1): validated and taken on the next tick (rate limit: core.planner_loop)
            self._log(self.loop.take_logs())

    # ------------------------------------------------------------------ the state machine
    def _log(self, logs):
        for level, text in logs:
            self.log(level, text)

    def tick(self):
        self.latest_state()
        t = self.now()
        res = self.loop.tick(t)
        self._log(res.logs)
        traj = res.trajectory
        if traj is None:
            if res.goal_taken:
                self.publish_state()
            return
        self.pub_traj.publish(convert.trajectory_to_msg(traj))
        if self.cfg.publish_viz:
            self.pub_path.publish(convert.trajectory_to_path(traj))
            self.pub_markers.publish(planner_markers(traj, self.rp.radii, self.cfg.delta, self.rp.last_result,
                                                     res.obstacles, t))
        self.publish_state(plan=traj)

    def publish_state(self, plan=None):
        """The state JSON (:meth:`PlannerLoop.status`; after a new trajectory ``plan`` with its clearance terms)."""
        self.pub_state.publish(String(data=json.dumps(self.loop.status(plan))))


def main(args=None) -> int:
    return run_node(PlannerNode, "planner_node", args)


if __name__ == "__main__":
    main()
