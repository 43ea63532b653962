"""RViz/Foxglove markers of a plan (ROS messages: not part of the ROS-free core).

``planner_markers`` returns one MarkerArray on ``/seal/viz/planner`` with the namespaces
``frs`` (a sphere of radius d_q^k every few constraint samples: the reachable-set
clearance the plan keeps), ``front_end`` (the kinodynamic A* path that seeded it, when the
plan result carries one) and ``predicted_obstacles`` (each moving obstacle's constant-velocity
prediction over the plan, as translucent cylinders at 0.5 s steps).
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from seal_msgs_py.convert import marker as _marker
from visualization_msgs.msg import Marker, MarkerArray


def planner_markers(traj, radii, delta: float, result, obstacles, t: float, every: int = 4) -> MarkerArray:
    arr = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    arr.markers.append(clear)
    if radii is not None and len(radii):
        ts = traj.t0 + np.arange(len(radii)) * delta
        P = traj.position(ts)
        for i in range(0, len(radii), every):
            m = _marker("frs", i, Marker.SPHERE, t, (1.0, 0.55, 0.0, 0.25))
            m.pose.position = Point(x=float(P[i, 0]), y=float(P[i, 1]), z=float(P[i, 2]))
            d = 2.0 * float(radii[i])
            m.scale.x = m.scale.y = m.scale.z = d
            arr.markers.append(m)
    path = getattr(result, "astar_positions", None) if result is not None else None
    if path is not None and len(path) > 1:
        m = _marker("front_end", 0, Marker.LINE_STRIP, t, (0.6, 0.6, 0.6, 0.9))
        m.scale.x = 0.03
        m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in path]
        arr.markers.append(m)
    k = 0
    for o in obstacles:
        for tau in np.arange(0.0, max(traj.t_end - t, 0.0) + 1e-9, 0.5):
            c = o.predict(t + tau)
            m = _marker("predicted_obstacles", k, Marker.CYLINDER, t, (0.9, 0.1, 0.1, 0.12))
            m.pose.position = Point(x=float(c[0]), y=float(c[1]), z=float(c[2]))
            m.scale.x = m.scale.y = 2.0 * o.radius
            m.scale.z = o.height
            arr.markers.append(m)
            k += 1
    return arr
