"""The known map of bridge mode: a scenario's static obstacles and moving obstacles, without a simulator.

PX4 SITL and a bare flight controller perceive no obstacles, so in bridge mode the planner gets the
scenario's map as prior knowledge on the topics the simulator would use (``/seal/map/cloud``: occupied
voxel centres; ``/seal/obstacles``: the moving cylinders, advanced on the node clock). A user with a real
mapping/tracking stack switches this off and publishes those two topics from it instead.

Scenario time (the moving obstacles, the time limit) is ``tau = t_node - t_origin``, held at 0
(obstacles parked where the scenario starts them, velocity 0; no time limit running) until the origin
is known. :class:`ScenarioClock` decides the origin:

* ``clock_start: takeoff`` (default, the bridge-mode handshake): the stamp of the first ``/seal/odom``
  sample at least ``clock_start_height`` (0.3 m) above the scenario's ground, i.e. the take-off. A
  flight's scenario starts when the vehicle leaves the ground, however long the graph took to come up
  (a cold numba cache: ~40 s). ``px4_endpoint`` starts its simulated scenario on the same rule, judged
  on the very ODOMETRY message it sends (its float32 height above home), and the bridge stamps that
  message with PX4's sample time: the published obstacles, the referee and the endpoint's physics share
  one origin, up to the bridge's PX4-to-node time mapping (ms; one odometry period, 20 ms, if that
  message is lost), with no extra message, launcher signal or clock agreement. The same rule serves
  PX4 SITL and hardware (where only the published obstacles exist). It needs the odometry's height
  above the ground, i.e. the bridge's ``world_offset`` z = the ground under the start (``seal_launch.py``
  sets that), the node running before the take-off (started in the air, it starts its clock at its
  first sample), and ``clock_start_height`` equal on both sides.
* ``clock_start: node_start``: the node's first tick (no vehicle needed: for tests without one).
* ``time_origin > 0``: that fixed node-clock time (e.g. unix time; obstacles parked before it), to be
  shared with ``px4_endpoint --time-origin``. It races the start-up and is kept for scripted tests.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from seal_msgs_py.params import param, parse_overrides
from seal_msgs_py.types import Obstacle

from . import obstacles as obs
from .scenario import load_scenario


@dataclass(kw_only=True)
class KnownMapConfig:
    """Parameters of ``map_publisher_node`` (``seal_sim/config/map_publisher.yaml``)."""

    scenario: str = param("default", doc="shipped scenario name or path to a scenario YAML")
    overrides: str = param("", doc="JSON scenario overrides, as for sim_node")
    map_resolution: float = param(0.1, unit="m", lo=0.02, hi=2.0, doc="voxel size of /seal/map/cloud")
    obstacles_rate: float = param(20.0, unit="Hz", gt=0.0, hi=200.0, doc="/seal/obstacles rate (node clock)")
    markers_rate: float = param(5.0, unit="Hz", gt=0.0, hi=50.0, doc="marker rate")
    time_origin: float = param(0.0, unit="s", lo=0.0, hi=1e10, doc="fixed node-clock time of scenario time 0 (0: clock_start decides)")
    clock_start: str = param("takeoff", choices=("takeoff", "node_start"),
                             doc="scenario time 0 when time_origin is 0: take-off seen on /seal/odom, or the node's start")
    clock_start_height: float = param(0.3, unit="m", gt=0.0, hi=10.0,
                                      doc="take-off: height above the scenario ground (= px4_endpoint's clock_start_height)")
    publish_map: bool = param(True, doc="publish the static map (off: a mapping stack provides it)")
    publish_moving: bool = param(True, doc="publish the moving obstacles (off: a tracker provides them)")
    publish_viz: bool = param(True, doc="obstacle markers on /seal/viz/obstacles")
    publish_events: bool = param(True, doc="judge /seal/odom against the known map: events on /seal/events")
    truth_url: str = param("", doc="SIH ground truth (HIL_STATE_QUATERNION), e.g. udpin:127.0.0.1:19410; "
                                   "the referee judges on it instead of /seal/odom while it flows; empty: none")
    truth_timeout: float = param(0.5, unit="s", gt=0.0, hi=10.0, doc="truth older than this: judge on /seal/odom")
    flip_tilt_deg: float = param(60.0, unit="deg", gt=0.0, hi=180.0, doc="tilt beyond this after take-off = crash (flip)")
    impact_speed: float = param(1.0, unit="m/s", gt=0.0, hi=20.0, doc="descent faster than this at the ground = crash")


class KnownMap:
    """A scenario's obstacles: :meth:`static_points` (voxel centres) and :meth:`moving_at` (absolute times)."""

    def __init__(self, cfg: KnownMapConfig):
        self.cfg = cfg
        self.scenario = load_scenario(cfg.scenario, parse_overrides(cfg.overrides, "parameter 'overrides'"))
        self.arrays = self.scenario.arrays()

    def static_points(self) -> np.ndarray:
        """Occupied voxel centres (N, 3) [m, world ENU] of the static obstacles at ``map_resolution``."""
        lo, hi = self.scenario.bounds
        occ, origin = obs.occupancy(self.arrays, lo, hi, self.cfg.map_resolution)
        return obs.voxel_centres(occ, origin, self.cfg.map_resolution)

    def moving_at(self, t: float, t_origin: float | None) -> list[Obstacle]:
        """Moving obstacles at node time t [s], scenario time ``t - t_origin``; stamped with t.

        Before the origin (or with ``t_origin`` None: not known yet) they are parked at their scenario
        time 0 positions with zero velocity (they do not move before the scenario starts)."""
        if t_origin is None or t < t_origin:
            return [dataclasses.replace(o, t=float(t), velocity=np.zeros(3)) for o in obs.moving_obstacles(self.arrays, 0.0)]
        return [dataclasses.replace(o, t=float(t)) for o in obs.moving_obstacles(self.arrays, t - t_origin)]

    def moving_state(self, t: float, t_origin: float | None) -> np.ndarray:
        """(nm, 4) [x, y, vx, vy] of the moving cylinders at node time t (for markers); parked as moving_at."""
        if t_origin is None or t < t_origin:
            st = obs.moving_state(self.arrays, 0.0)
            st[:, 2:] = 0.0
            return st
        return obs.moving_state(self.arrays, t - t_origin)


class ScenarioClock:
    """Scenario time 0 of bridge mode (module docstring): fixed, the node's start, or the take-off.

    ``origin`` (node-clock seconds) is None until known; :meth:`tau` is 0 until then and never negative.
    Feed it :meth:`on_tick` (node clock) and :meth:`on_odometry` (each /seal/odom sample); each returns
    True once, when it set the origin.
    """

    def __init__(self, cfg: KnownMapConfig, ground_z: float):
        self.mode = "fixed" if cfg.time_origin > 0 else cfg.clock_start
        self.origin: float | None = float(cfg.time_origin) if cfg.time_origin > 0 else None
        self.height = float(cfg.clock_start_height)
        self.ground_z = float(ground_z)

    @property
    def started(self) -> bool:
        return self.origin is not None

    def on_tick(self, t: float) -> bool:
        if self.origin is None and self.mode == "node_start" and t > 0.0:
            self.origin = float(t)
            return True
        return False

    def on_odometry(self, z: float, t: float) -> bool:
        """Take-off: the first sample with height ``z - ground_z >= clock_start_height`` is scenario time 0."""
        if self.origin is None and self.mode == "takeoff" and z - self.ground_z >= self.height:
            self.origin = float(t)
            return True
        return False

    def tau(self, t: float) -> float:
        """Scenario time [s] at node time t."""
        return 0.0 if self.origin is None else max(0.0, float(t) - self.origin)


class Referee:
    """Scenario events in bridge mode, judged against the known map (no simulator).

    Same event dicts as :class:`seal_sim.core.simulator.Simulator` (``type``, ``t``, ``position``,
    ``details``; ``t`` is scenario time, as the simulator's): ``goal_reached`` (goals in order, within
    ``goal_tolerance``), ``collision`` (centre closer than the vehicle radius to a static or moving
    obstacle of the scenario; or a crash: ``obstacle.kind`` ``"flip"`` for a tilt beyond ``flip_tilt``
    [deg], ``"ground"`` for reaching the ground (centre within 5 cm of ``ground_z``) descending faster
    than ``impact_speed`` [m/s]; the ground itself is no obstacle: PX4 takes off and lands on it),
    ``out_of_bounds``, ``time_limit`` (scenario time ``t - t_origin`` >= the scenario's limit).

    The ground phase is not judged: before the scenario clock starts (``t_origin`` None: the vehicle
    has not taken off) nothing is checked, because PX4's estimate of a vehicle on the ground may sit
    below the ground or drift. Each sample carries its ``source`` (``"truth"``: SIH's ground truth,
    ``"estimate"``: /seal/odom); every event says which one it was judged on. Checked at each sample
    (not between samples, unlike the simulator's per-substep check): at 25-100 Hz and 2 m/s that is
    one check per 2-8 cm of flight.
    """

    def __init__(self, known: KnownMap, radius: float, ground_z: float = 0.0, flip_tilt: float = 60.0,
                 impact_speed: float = 1.0):
        self.known, self.radius = known, float(radius)
        self.ground_z, self.flip_tilt, self.impact_speed = float(ground_z), float(flip_tilt), float(impact_speed)
        self.max_tilt_deg = 0.0
        self.samples = {"truth": 0, "estimate": 0}
        self.goals = [np.asarray(g, float) for g in known.scenario.goals]
        self.goal_index = 0
        self.done = False
        self.collided = False
        self.min_clearance = np.inf

    def update(self, p, t: float, t_origin: float | None, v=None, tilt_deg: float | None = None,
               source: str = "estimate") -> list[dict]:
        """Events (possibly none) for the vehicle at p (3,) [m, world] at node time t [s]; v (3,) [m/s, world] and
        tilt [deg] enable the crash checks; ``source`` ("truth" | "estimate") is reported in each event."""
        if self.done or t_origin is None:  # ground phase: nothing judged before the take-off
            return []
        p = np.asarray(p, float)
        sc, out = self.known.scenario, []
        tau = max(0.0, float(t) - t_origin)
        self.samples[source] = self.samples.get(source, 0) + 1

        def ev(kind, details):
            out.append({"type": kind, "t": round(tau, 6), "position": [float(x) for x in p], "details": {**details, "judged_on": source}})

        if tilt_deg is not None:
            self.max_tilt_deg = max(self.max_tilt_deg, float(tilt_deg))
        if not self.collided and tilt_deg is not None and tilt_deg > self.flip_tilt:
            ev("collision", {"obstacle": {"kind": "flip"}, "tilt_deg": float(tilt_deg)})
            self.collided = True
            self.done = self.done or sc.stop_on_collision
        if (not self.collided and v is not None and p[2] - self.ground_z < 0.05 and float(v[2]) < -self.impact_speed):
            ev("collision", {"obstacle": {"kind": "ground"}, "vertical_speed": float(v[2])})
            self.collided = True
            self.done = self.done or sc.stop_on_collision

        d, kind, idx = obs.signed_distance(p, self.known.arrays, tau)
        self.min_clearance = min(self.min_clearance, d - self.radius)
        if d < self.radius and not self.collided:
            o = {"kind": kind, "index": idx}
            if kind == "moving_cylinder":
                o["id"] = self.known.arrays.moving_ids[idx]
            ev("collision", {"obstacle": o, "distance": float(d)})
            self.collided = True
            self.done = self.done or sc.stop_on_collision
        if self.goal_index < len(self.goals):
            g = self.goals[self.goal_index]
            dist = float(np.linalg.norm(p - g))
            if dist <= sc.goal_tolerance:
                ev("goal_reached", {"index": self.goal_index, "goal": g.tolist(), "distance": dist})
                self.goal_index += 1
                self.done = self.done or (self.goal_index >= len(self.goals) and sc.stop_at_goal)
        lo, hi = sc.bounds
        lo = np.array([lo[0], lo[1], lo[2] - 0.05])  # the ground: a vehicle resting there may read a few mm below it
        if np.any(p < lo) or np.any(p > hi):
            ev("out_of_bounds", {"min": lo.tolist(), "max": hi.tolist()})
            self.done = True
        if t_origin is not None and tau >= sc.time_limit and not self.done:
            ev("time_limit", {"time_limit": sc.time_limit})
            self.done = True
        return out
