"""The known map of bridge mode: a scenario's static obstacles and moving obstacles, without a simulator.

PX4 SITL and a bare flight controller perceive no obstacles, so in bridge mode the planner gets the
scenario's map as prior knowledge on the topics the simulator would use (``/seal/map/cloud``: occupied
voxel centres; ``/seal/obstacles``: the moving cylinders, advanced on the node clock). A user with a real
mapping/tracking stack switches this off and publishes those two topics from it instead.

Moving-obstacle time: scenario time ``tau = t_node - t_origin`` where ``t_origin`` is ``time_origin``
(seconds on the node clock, e.g. unix time under the wall clock) or, when 0, the node's start time.
Give the PX4-like endpoint the same origin (``px4_endpoint --time-origin``) and the published
obstacles coincide with the simulated ones.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

import numpy as np
from seal_msgs_py.params import param
from seal_msgs_py.types import Obstacle

from . import obstacles as obs
from .scenario import load_scenario


@dataclass(kw_only=True)
class KnownMapConfig:
    """Parameters of ``map_publisher_node`` (``seal_sim/config/map_publisher.yaml``)."""

    scenario: str = param("default", doc="shipped scenario name or path to a scenario YAML")
    overrides: str = param("", doc="JSON scenario overrides, as for sim_node")
    map_resolution: float = param(0.1, unit="m", gt=0.0, hi=2.0, doc="voxel size of /seal/map/cloud")
    obstacles_rate: float = param(20.0, unit="Hz", gt=0.0, hi=200.0, doc="/seal/obstacles rate (node clock)")
    markers_rate: float = param(5.0, unit="Hz", gt=0.0, hi=50.0, doc="marker rate")
    time_origin: float = param(0.0, unit="s", lo=0.0, doc="node-clock time of scenario time 0 (0: node start)")
    publish_map: bool = param(True, doc="publish the static map (off: a mapping stack provides it)")
    publish_moving: bool = param(True, doc="publish the moving obstacles (off: a tracker provides them)")
    publish_viz: bool = param(True, doc="obstacle markers on /seal/viz/obstacles")
    publish_events: bool = param(True, doc="judge /seal/odom against the known map: events on /seal/events")


class KnownMap:
    """A scenario's obstacles: :meth:`static_points` (voxel centres) and :meth:`moving_at` (absolute times)."""

    def __init__(self, cfg: KnownMapConfig):
        self.cfg = cfg
        self.scenario = load_scenario(cfg.scenario, json.loads(cfg.overrides) if cfg.overrides else None)
        self.arrays = self.scenario.arrays()

    def static_points(self) -> np.ndarray:
        """Occupied voxel centres (N, 3) [m, world ENU] of the static obstacles at ``map_resolution``."""
        lo, hi = self.scenario.bounds
        occ, origin = obs.occupancy(self.arrays, lo, hi, self.cfg.map_resolution)
        return obs.voxel_centres(occ, origin, self.cfg.map_resolution)

    def moving_at(self, t: float, t_origin: float) -> list[Obstacle]:
        """Moving obstacles at node time t [s], scenario time ``t - t_origin``; stamped with t."""
        return [dataclasses.replace(o, t=float(t)) for o in obs.moving_obstacles(self.arrays, t - t_origin)]

    def moving_state(self, t: float, t_origin: float) -> np.ndarray:
        """(nm, 4) [x, y, vx, vy] of the moving cylinders at node time t (for markers)."""
        return obs.moving_state(self.arrays, t - t_origin)


class Referee:
    """Scenario events in bridge mode, judged from odometry against the known map (no simulator).

    Same event dicts as :class:`seal_sim.core.simulator.Simulator` (``type``, ``t``, ``position``,
    ``details``): ``goal_reached`` (goals in order, within ``goal_tolerance``), ``collision`` (centre
    closer than the vehicle radius to a static or moving obstacle of the scenario; the ground is not
    an obstacle here: PX4 takes off and lands on it), ``out_of_bounds``, ``time_limit`` (scenario time
    ``t - t_origin``). Checked at each odometry sample (not between samples, unlike the simulator's
    per-substep check): at 50 Hz and 2 m/s that is one check per 4 cm of flight.
    """

    def __init__(self, known: KnownMap, radius: float):
        self.known, self.radius = known, float(radius)
        self.goals = [np.asarray(g, float) for g in known.scenario.goals]
        self.goal_index = 0
        self.done = False
        self.collided = False
        self.min_clearance = np.inf

    def update(self, p, t: float, t_origin: float) -> list[dict]:
        """Events (possibly none) for the vehicle at p (3,) [m, world] at node time t [s]."""
        if self.done:
            return []
        p = np.asarray(p, float)
        sc, out = self.known.scenario, []

        def ev(kind, details):
            out.append({"type": kind, "t": round(float(t), 6), "position": [float(v) for v in p], "details": details})

        d, kind, idx = obs.signed_distance(p, self.known.arrays, t - t_origin)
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
        if np.any(p < lo) or np.any(p > hi):
            ev("out_of_bounds", {"min": lo.tolist(), "max": hi.tolist()})
            self.done = True
        if t - t_origin >= sc.time_limit and not self.done:
            ev("time_limit", {"time_limit": sc.time_limit})
            self.done = True
        return out
