"""Moving obstacles as the planner sees them: one geometry for the cost, the check, the front end and the replanner.

An obstacle (``seal_msgs_py.types.Obstacle``) is a vertical cylinder of radius ``r`` and height
``2 h`` whose centre moves with constant velocity. The planner measures clearance to it as the
distance to its **capsule**: the set of points within ``r`` of the cylinder's axis segment
(centre ``+- h`` along z). Signed surface distance::

    dist(p) = | p - nearest point of the axis segment | - r

Why the capsule and not the exact cylinder:

* it contains the cylinder, so a clearance measured on it is never larger than the true one
  (at the side, within the obstacle's height, the two are equal; above the top or below the
  bottom the capsule's rounded end reaches at most ``r`` further);
* the distance to the axis segment is smooth (C^1 away from the segment itself) and grows
  monotonically with depth inside the obstacle, so the optimiser's penalty on its square has a
  gradient that always points out, also near the rim and inside, where the exact cylinder's signed
  distance has edges;
* one distance then serves the cost kernel, the post-optimisation check, the front end and the
  replanner's check, so ``min_dynamic_clearance`` and the replan margin measure the same thing.

The simulator judges collisions on the exact cylinder (its own model, independent of this one).

Functions: :func:`axis_offset` and :func:`surface_distance` are numba scalar functions for the
compiled kernels (cost, A*), :func:`min_surface_distance` the smallest distance over packed
obstacles inside their prediction horizon, :func:`surface_distances` and
:func:`obstacle_distance` the vectorised numpy versions (check, replanner). :func:`pack` builds
the packed arrays the kernels take.

Packed layout (``obs (n, OBS_COLUMNS)``, float64): ``OBS_CENTRE`` centre [m, world ENU] at the
reference time, ``OBS_VELOCITY`` [m/s], ``OBS_RADIUS`` r [m], ``OBS_HALF_HEIGHT`` h [m]; with
``tmax (n,)`` [s from the reference time], the last time each obstacle's prediction covers.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit
from seal_msgs_py.types import Obstacle

OBS_CENTRE = slice(0, 3)
OBS_VELOCITY = slice(3, 6)
OBS_RADIUS = 6
OBS_HALF_HEIGHT = 7
OBS_COLUMNS = 8


@njit(cache=True)
def axis_offset(px, py, pz, cx, cy, cz, half_height):
    """Vector (dx, dy, dz) [m] from the nearest point of the axis segment (centre (cx, cy, cz),
    ``+- half_height`` along z) to the point (px, py, pz); its norm minus the radius is the
    surface distance."""
    dz = pz - cz
    if dz > half_height:
        dz = dz - half_height
    elif dz < -half_height:
        dz = dz + half_height
    else:
        dz = 0.0
    return px - cx, py - cy, dz


@njit(cache=True)
def surface_distance(px, py, pz, cx, cy, cz, radius, half_height):
    """Signed distance [m] from the point to the capsule's surface (negative inside)."""
    dx, dy, dz = axis_offset(px, py, pz, cx, cy, cz, half_height)
    return math.sqrt(dx * dx + dy * dy + dz * dz) - radius


@njit(cache=True)
def min_surface_distance(obs, tmax, x, y, z, t):
    """Smallest surface distance [m] from (x, y, z) at time t [s from the reference time] to the
    packed obstacles ``obs`` predicted with constant velocity, counting only those with
    ``t <= tmax``; inf when none counts."""
    best = math.inf
    for i in range(obs.shape[0]):
        if t > tmax[i]:
            continue
        d = surface_distance(x, y, z, obs[i, 0] + obs[i, 3] * t, obs[i, 1] + obs[i, 4] * t,
                             obs[i, 2] + obs[i, 5] * t, obs[i, OBS_RADIUS], obs[i, OBS_HALF_HEIGHT])
        if d < best:
            best = d
    return best


def surface_distances(P: np.ndarray, C: np.ndarray, radius: float, half_height: float) -> np.ndarray:
    """Signed distances (K,) [m] from points P (K, 3) to capsules centred at C (K, 3) or (3,)."""
    P = np.asarray(P, float)
    C = np.broadcast_to(np.asarray(C, float), P.shape)
    dz = P[:, 2] - C[:, 2]
    dz = np.where(dz > half_height, dz - half_height, np.where(dz < -half_height, dz + half_height, 0.0))
    return np.sqrt((P[:, 0] - C[:, 0]) ** 2 + (P[:, 1] - C[:, 1]) ** 2 + dz**2) - radius


def obstacle_distance(P: np.ndarray, ts: np.ndarray, o: Obstacle) -> np.ndarray:
    """Signed distances (K,) [m] from points P (K, 3) at absolute times ts (K,) [s] to obstacle ``o``
    as predicted then."""
    return surface_distances(P, o.predict(ts), o.radius, 0.5 * o.height)


def pack(obstacles, t0: float, horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """Packed arrays ``(obs (n, OBS_COLUMNS), tmax (n,))`` of ``Obstacle`` instances, centres predicted
    to ``t0`` [s]; each prediction covers ``horizon`` [s] from the obstacle's own measurement time
    (``tmax = o.t + horizon - t0``). Raises ``ValueError`` on anything but finite ``Obstacle``s."""
    rows, tmax = [], []
    for o in obstacles or ():
        if not isinstance(o, Obstacle):
            raise ValueError(f"obstacles must be Obstacle instances, got {type(o).__name__}")
        o.check_finite()
        rows.append([*o.predict(t0), *o.velocity, o.radius, 0.5 * o.height])
        tmax.append(o.t + horizon - t0)
    return np.array(rows, float).reshape(-1, OBS_COLUMNS), np.array(tmax, float)
