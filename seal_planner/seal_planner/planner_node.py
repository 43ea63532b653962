"""planner_node: SEAL planner + replanning state machine as a ROS 2 node.

Subscribes ``/seal/odom``, ``/seal/map/cloud`` (transient-local; the ESDF is rebuilt when a
new map arrives), ``/seal/obstacles``, ``/seal/disturbance`` (+ ``/rate_bound``),
``/goal_pose``. Publishes ``/seal/trajectory``, ``/seal/planner/state`` (JSON) and, unless
``publish_viz`` is false, ``/seal/viz/trajectory`` (Path) and ``/seal/viz/planner``
(MarkerArray: FRS spheres, front-end path, predicted obstacles). The state machine runs on
a timer of ``update_rate`` on the node clock (simulated time works).

Stale inputs (documented decisions): no map -> goals are held until one arrives; odometry
older than ``odom_timeout`` -> no planning (the controller holds); obstacles are
extrapolated with constant velocity for at most ``obstacle_timeout`` after their stamp,
after that they are kept where last predicted with their radius grown by ``speed * age``
(conservative); a disturbance estimate older than ``disturbance_timeout`` is dropped (the
planner then uses no estimate, as without the observer).
"""
from __future__ import annotations

import json

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from seal_msgs_py.node_runner import run_node
from seal_msgs_py.params import declare_node_config, package_config
from seal_msgs_py.types import Obstacle
from seal_msgs_py.vehicle import load_vehicle
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from seal_msgs_py import convert, topics
from seal_planner.core.config import PlannerConfig
from seal_planner.core.esdf import Esdf
from seal_planner.core.optimizer import Planner
from seal_planner.core.replan import Replanner, conservative_obstacles
from seal_planner.markers import planner_markers


class PlannerNode(Node):
    def __init__(self):
        super().__init__("planner_node")
        self.declare_parameter("config", "")
        path = self.get_parameter("config").value or str(package_config("seal_planner", "planner.yaml"))
        self.cfg: PlannerConfig = declare_node_config(self, PlannerConfig, path)
        self.vehicle = load_vehicle()
        self.planner = Planner(self.cfg, self.vehicle)
        self.rp = Replanner(self.cfg.replan, self.planner, r_ego=self.vehicle.radius, d_s=self.cfg.d_s)
        self.warm_up()
        self.esdf = None
        self.state = None
        self.odom_msg = None
        self.obstacles: list[Obstacle] = []
        self.joiner = convert.DisturbanceJoiner()  # force + rate/bound pairs, either arrival order
        self.pending_goal = None
        self.warned = set()
        q = convert.qos_profile
        self.create_subscription(Odometry, topics.ODOM, self.on_odom, q(topics.SENSOR))
        self.create_subscription(PointCloud2, topics.MAP_CLOUD, self.on_map, q(topics.LATCHED))
        self.create_subscription(PointCloud2, topics.OBSTACLES, self.on_obstacles, q(topics.SENSOR))
        self.create_subscription(WrenchStamped, topics.DISTURBANCE, self.on_dist, q(topics.SENSOR))
        self.create_subscription(WrenchStamped, topics.DISTURBANCE_RATE_BOUND, self.on_dist_rb, q(topics.SENSOR))
        self.create_subscription(PoseStamped, topics.GOAL, self.on_goal, q(topics.RELIABLE))
        self.pub_traj = self.create_publisher(MultiDOFJointTrajectory, topics.TRAJECTORY, q(topics.RELIABLE))
        self.pub_state = self.create_publisher(String, topics.PLANNER_STATE, q(topics.RELIABLE))
        if self.cfg.publish_viz:
            self.pub_path = self.create_publisher(Path, topics.viz("trajectory"), q(topics.RELIABLE))
            self.pub_markers = self.create_publisher(MarkerArray, topics.viz("planner"), q(topics.RELIABLE))
        self.create_timer(1.0 / self.cfg.update_rate, self.tick)
        self.create_timer(1.0, self.publish_state)

    def warm_up(self):
        """Log that the kernels are ready: ``run_node`` compiled or loaded them before this node
        was built (``seal_planner.warmup``), and the planner's constructor ran each one."""
        self.get_logger().info("planner ready (kernels loaded)")

    # ------------------------------------------------------------------ inputs
    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def warn_once(self, key, msg):
        if key not in self.warned:
            self.warned.add(key)
            self.get_logger().warning(msg)

    def _convert(self, fn, msg, what):
        try:
            return fn(msg)
        except ValueError as e:
            self.warn_once(f"bad {what}", f"dropping bad {what}: {e}")
            return None

    def on_odom(self, msg):
        self.odom_msg = msg  # converted when a tick needs it (100 Hz in, update_rate used)

    def latest_state(self):
        """The newest odometry as a State (the last good one if the newest is bad)."""
        if self.odom_msg is not None:
            s = self._convert(convert.odometry_to_state, self.odom_msg, "odometry")
            self.odom_msg = None
            if s is not None:
                self.state = s
        return self.state

    def on_map(self, msg):
        pts = self._convert(convert.cloud_to_points, msg, "map cloud")
        if pts is None:
            return
        self.esdf = Esdf.from_points(pts, self.cfg.map_min, self.cfg.map_max, self.cfg.map_resolution)
        self.get_logger().info(f"map: {len(pts)} occupied voxels, ESDF {self.esdf.shape.tolist()} at {self.cfg.map_resolution} m")
        if self.pending_goal is not None:
            self.accept_goal(self.pending_goal)

    def on_obstacles(self, msg):
        obs = self._convert(convert.cloud_to_obstacles, msg, "obstacles")
        if obs is not None:
            self.obstacles = obs

    def on_dist(self, msg):
        self._convert(self.joiner.force, msg, "disturbance")

    def on_dist_rb(self, msg):
        self._convert(self.joiner.rate_bound, msg, "disturbance rate/bound")

    def on_goal(self, msg):
        g = self._convert(convert.pose_stamped_to_goal, msg, "goal")
        if g is None:
            return
        if self.esdf is None:
            self.pending_goal = g[0]
            self.get_logger().info("goal received, waiting for the map")
            return
        self.accept_goal(g[0])

    def accept_goal(self, p):
        self.pending_goal = None
        ok, why = self.rp.set_goal(p, self.esdf)
        if ok:
            self.get_logger().info(why)
        else:
            self.get_logger().error(why)
        self.publish_state()

    # ------------------------------------------------------------------ the state machine
    def current_disturbance(self, t: float):
        d = self.joiner.latest()
        if d is None:
            return None
        if t - d.t > self.cfg.disturbance_timeout:
            self.warn_once("stale disturbance", "disturbance estimate is stale: planning without it")
            return None
        return d

    def tick(self):
        if self.esdf is None or self.latest_state() is None or self.rp.goal is None:
            return
        t = self.now()
        if t - self.state.t > self.cfg.odom_timeout:
            self.warn_once("stale odom", f"odometry is {t - self.state.t:.2f} s old: not planning")
            return
        obstacles = conservative_obstacles(self.obstacles, t, self.cfg.obstacle_timeout)
        traj = self.rp.update(t, self.state, self.esdf, obstacles, self.current_disturbance(t))
        if traj is None:
            return
        self.pub_traj.publish(convert.trajectory_to_msg(traj))
        res = self.rp.last_result
        self.get_logger().info(f"{self.rp.message}; {res.status if res else ''} "
                               f"{'' if res is None else f'{res.total_ms:.1f} ms'}")
        if self.cfg.publish_viz:
            self.pub_path.publish(convert.trajectory_to_path(traj))
            self.pub_markers.publish(planner_markers(traj, self.rp.radii, self.cfg.delta, res, obstacles, t))
        self.publish_state(plan=traj)

    def publish_state(self, plan=None):
        """The state JSON; after a new trajectory ``plan`` it also carries that plan's clearance
        terms (``"plan"``: its start ``t0`` [s], the FRS radii d_q^k [m] every ``delta`` from t0,
        null for a braking trajectory, ``d_s``/``d_c``/``r_ego`` [m]) for the flight report."""
        st = self.rp.status()
        res = self.rp.last_result
        if res is not None:
            st.update({"status": res.status, "plan_ms": round(res.total_ms, 3)})
        if plan is not None:
            radii = None if self.rp.radii is None else [round(float(r), 4) for r in self.rp.radii]
            st["plan"] = {"t0": plan.t0, "delta": self.cfg.delta, "frs_radii": radii, "frs": self.cfg.frs,
                          "d_s": self.cfg.d_s, "d_c": self.cfg.d_c, "r_ego": self.vehicle.radius, "v_max": self.cfg.v_max}
        self.pub_state.publish(String(data=json.dumps(st)))


def main(args=None) -> int:
    return run_node(PlannerNode, "planner_node", args, warm=("seal_planner",))


if __name__ == "__main__":
    main()
