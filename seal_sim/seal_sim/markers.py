"""RViz/Foxglove markers of the simulated scene (ROS side; the node publishes them).

``obstacle_markers``: static boxes (grey CUBEs), static cylinders (grey CYLINDERs) and moving
cylinders (red CYLINDERs at their current position). ``wind_zone_markers``: each zone as a
translucent blue CUBE plus an ARROW along its wind velocity (length = speed [m/s] in metres),
and the uniform mean wind as an arrow at the map centre. Frame ``world``.
"""
from __future__ import annotations

import numpy as np
from seal_msgs_py.convert import marker as _marker
from seal_msgs_py.convert import point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

GREY = ColorRGBA(r=0.55, g=0.55, b=0.6, a=0.9)
RED = ColorRGBA(r=0.9, g=0.15, b=0.1, a=0.9)
BLUE = ColorRGBA(r=0.2, g=0.45, b=1.0, a=0.15)
ARROW = ColorRGBA(r=0.1, g=0.3, b=1.0, a=0.9)


def obstacle_markers(arrays, moving_state: np.ndarray, t: float) -> MarkerArray:
    """Markers of :class:`seal_sim.core.obstacles.ObstacleArrays`; moving_state (nm, 4) [x, y, vx, vy]."""
    out = MarkerArray()
    for i, b in enumerate(arrays.boxes):
        out.markers.append(_marker("boxes", i, Marker.CUBE, t, GREY, 0.5 * (b[:3] + b[3:]), b[3:] - b[:3]))
    for i, c in enumerate(arrays.cylinders):
        cx, cy, r, zlo, zhi = c
        out.markers.append(_marker("cylinders", i, Marker.CYLINDER, t, GREY, [cx, cy, 0.5 * (zlo + zhi)], [2 * r, 2 * r, zhi - zlo]))
    for i, (m, s) in enumerate(zip(arrays.moving, moving_state)):
        r, zlo, zhi = m[0:3]
        out.markers.append(_marker("moving", arrays.moving_ids[i], Marker.CYLINDER, t, RED, [s[0], s[1], 0.5 * (zlo + zhi)],
                                   [2 * r, 2 * r, zhi - zlo]))
    return out


def _arrow(ns, mid, t, start, vec) -> Marker:
    m = _marker(ns, mid, Marker.ARROW, t, ARROW, [0, 0, 0], [0.08, 0.16, 0.2])
    m.points = [point(start), point([start[0] + vec[0], start[1] + vec[1], start[2] + vec[2]])]
    return m


def wind_zone_markers(zones: np.ndarray, mean, bounds_min, bounds_max, t: float) -> MarkerArray:
    """Zones (nz, 10) [min, max, velocity, edge] as boxes + arrows; the mean wind as an arrow."""
    out = MarkerArray()
    for i, z in enumerate(zones):
        c = 0.5 * (z[0:3] + z[3:6])
        out.markers.append(_marker("wind_zones", i, Marker.CUBE, t, BLUE, c, z[3:6] - z[0:3]))
        out.markers.append(_arrow("wind_zone_arrows", i, t, c, z[6:9]))
    if np.linalg.norm(mean) > 0:
        out.markers.append(_arrow("wind_mean", 0, t, 0.5 * (np.asarray(bounds_min) + np.asarray(bounds_max)), mean))
    return out
