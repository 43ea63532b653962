"""Obstacles: static axis-aligned boxes, static vertical cylinders, moving cylinders; a seeded
random forest/box generator; exact signed distances; voxel occupancy for the planner's map.

Geometry (world ENU, metres):

* box: ``[min (3), max (3)]`` corners;
* cylinder: vertical axis through ``center (x, y)``, ``radius``, spanning ``z_min .. z_max``;
* moving cylinder: a cylinder whose axis goes back and forth (ping-pong) along a polyline of
  ``waypoints (x, y)`` at constant ``speed``, starting at arc length ``phase`` (in metres
  along the path) at t = 0, like the paper's UGV carrying a column.

Signed distances are exact (negative inside). :func:`signed_distance` is the plain numpy
reference for the compiled kernels in :mod:`seal_sim.core.plant`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from seal_msgs_py.params import param
from seal_msgs_py.types import Obstacle

from . import plant as _k


@dataclass(kw_only=True)
class BoxSpec:
    """Axis-aligned box obstacle."""

    min: list[float] = param(unit="m", length=3, lo=-1e4, hi=1e4, doc="lower corner (world)")
    max: list[float] = param(unit="m", length=3, lo=-1e4, hi=1e4, doc="upper corner (world)")

    def __post_init__(self):
        if any(a >= b for a, b in zip(self.min, self.max)):
            raise ValueError(f"box min {self.min} must be below max {self.max} on every axis")


@dataclass(kw_only=True)
class CylinderSpec:
    """Static vertical cylinder."""

    center: list[float] = param(unit="m", length=2, lo=-1e4, hi=1e4, doc="axis position (x, y)")
    radius: float = param(unit="m", gt=0.0, hi=100.0, doc="radius")
    z_min: float = param(0.0, unit="m", lo=-1e4, hi=1e4, doc="bottom")
    z_max: float = param(4.0, unit="m", lo=-1e4, hi=1e4, doc="top")

    def __post_init__(self):
        if self.z_min >= self.z_max:
            raise ValueError(f"cylinder z_min {self.z_min} must be below z_max {self.z_max}")


@dataclass(kw_only=True)
class MovingCylinderSpec:
    """Vertical cylinder moving back and forth along waypoints at constant speed."""

    waypoints: list[list[float]] = param(unit="m", lo=-1e4, hi=1e4, doc="polyline [[x, y], ...] (>= 2 points)")
    speed: float = param(unit="m/s", lo=0.0, hi=50.0, doc="constant speed along the path")
    radius: float = param(unit="m", gt=0.0, hi=100.0, doc="radius")
    z_min: float = param(0.0, unit="m", lo=-1e4, hi=1e4, doc="bottom")
    z_max: float = param(2.5, unit="m", lo=-1e4, hi=1e4, doc="top")
    phase: float = param(0.0, unit="m", lo=0.0, hi=1e5, doc="arc length along the path at t = 0")
    id: int = param(-1, lo=-1, hi=1_000_000, doc="obstacle id on /seal/obstacles (-1: 1000 + index)")

    def __post_init__(self):
        if len(self.waypoints) < 2 or any(len(w) != 2 for w in self.waypoints):
            raise ValueError(f"waypoints must be >= 2 points [x, y], got {self.waypoints}")
        if self.z_min >= self.z_max:
            raise ValueError(f"moving cylinder z_min {self.z_min} must be below z_max {self.z_max}")

    @property
    def length(self) -> float:
        w = np.asarray(self.waypoints, float)
        return float(np.sum(np.linalg.norm(np.diff(w, axis=0), axis=1)))


MAX_RANDOM_OBSTACLES = 20000  # largest count a RandomObstacles spec may ask for (density x region area)


@dataclass(kw_only=True)
class RandomObstacles:
    """Seeded generator of a forest of cylinders and boxes (see :func:`generate_obstacles`)."""

    seed: int = param(0, lo=0, hi=2**32 - 1, doc="generator seed (the map is fixed by it, independent of the run seed)")
    region_min: list[float] = param(unit="m", length=2, lo=-1e4, hi=1e4, doc="(x, y) lower corner of the area to fill")
    region_max: list[float] = param(unit="m", length=2, lo=-1e4, hi=1e4, doc="(x, y) upper corner")
    density: float = param(0.05, unit="1/m^2", lo=0.0, hi=10.0, doc="obstacles per square metre of the region")
    box_fraction: float = param(0.3, lo=0.0, hi=1.0, doc="fraction of the obstacles that are boxes")
    radius: list[float] = param([0.3, 0.6], unit="m", length=2, gt=0.0, hi=100.0, doc="cylinder radius range")
    box_size: list[float] = param([0.6, 1.6], unit="m", length=2, gt=0.0, hi=100.0, doc="box side length range (x and y)")
    height: list[float] = param([3.0, 4.0], unit="m", length=2, gt=0.0, hi=1000.0, doc="obstacle height range (from z = 0)")
    min_gap: float = param(1.2, unit="m", lo=0.0, hi=100.0, doc="smallest free gap between two obstacles")
    keep_clear: float = param(1.5, unit="m", lo=0.0, hi=100.0, doc="free radius around the start and the goals")
    max_tries: int = param(20000, gt=0, hi=50_000, doc="rejection-sampling attempts (50000 take ~2-7 s)")

    def __post_init__(self):
        if any(a >= b for a, b in zip(self.region_min, self.region_max)):
            raise ValueError(f"region_min {self.region_min} must be below region_max {self.region_max}")
        n = self.density * math.prod(b - a for a, b in zip(self.region_min, self.region_max))
        if n > MAX_RANDOM_OBSTACLES:
            raise ValueError(f"density x region area asks for {n:.3g} obstacles, more than {MAX_RANDOM_OBSTACLES}")
        for name in ("radius", "box_size", "height"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name} range [{lo}, {hi}] is reversed")


@dataclass(kw_only=True)
class ObstacleSet:
    """Obstacles of a scenario (``obstacles:`` in the scenario YAML)."""

    boxes: list[BoxSpec] = param([], doc="static boxes")
    cylinders: list[CylinderSpec] = param([], doc="static cylinders")
    moving: list[MovingCylinderSpec] = param([], doc="moving cylinders")
    # Optional[...] rather than "X | None": the shared loader understands typing.Union
    random: Optional[RandomObstacles] = param(None, doc="random generator (adds to the listed obstacles)")  # noqa: UP045, UP007


# --------------------------------------------------------------------------- generator
def generate_obstacles(spec: RandomObstacles, keep_points=(), rng=None):
    """Random cylinders and boxes in ``spec``'s region, deterministic for ``spec.seed``.

    Obstacles are placed by rejection sampling: each keeps a free gap of ``min_gap`` to every
    other (bounding circles) and ``keep_clear`` plus its size from every keep point (x, y[, z]).
    Returns ``(boxes: list[BoxSpec], cylinders: list[CylinderSpec])``; the count is
    ``round(density * area)`` or fewer if the region is too full (the generator never loops forever).
    """
    rng = np.random.default_rng(spec.seed) if rng is None else rng
    lo, hi = np.asarray(spec.region_min, float), np.asarray(spec.region_max, float)
    n_target = int(round(spec.density * float(np.prod(hi - lo))))
    keep = np.asarray([np.asarray(p, float)[:2] for p in keep_points]).reshape(-1, 2)
    placed_c = np.empty((min(n_target, spec.max_tries), 2))  # bounding circles: centres, radii
    placed_r = np.empty(placed_c.shape[0])
    n = 0
    boxes, cyls = [], []
    tries = 0
    while n < n_target and tries < spec.max_tries:
        tries += 1
        is_box = rng.random() < spec.box_fraction
        h = rng.uniform(*spec.height)
        if is_box:
            sx, sy = rng.uniform(*spec.box_size, size=2)
            r_bound = 0.5 * math.hypot(sx, sy)
        else:
            r = rng.uniform(*spec.radius)
            r_bound = r
        c = rng.uniform(lo + r_bound, hi - r_bound) if np.all(hi - lo > 2 * r_bound) else rng.uniform(lo, hi)
        if keep.size and np.min(np.linalg.norm(keep - c, axis=1)) < spec.keep_clear + r_bound:
            continue
        d = placed_c[:n] - c  # one vector test against all placed (a Python loop made this quadratic in time)
        if np.any(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) < placed_r[:n] + r_bound + spec.min_gap):
            continue
        placed_c[n], placed_r[n] = c, r_bound
        n += 1
        if is_box:
            boxes.append(BoxSpec(min=[c[0] - sx / 2, c[1] - sy / 2, 0.0], max=[c[0] + sx / 2, c[1] + sy / 2, h]))
        else:
            cyls.append(CylinderSpec(center=[float(c[0]), float(c[1])], radius=float(r), z_min=0.0, z_max=float(h)))
    return boxes, cyls


def generate_forest(size, density: float, seed: int = 0, origin=(0.0, 0.0), **kwargs):
    """Convenience: a random map of ``size`` (x, y) [m] from ``origin`` with ``density`` [1/m^2].

    Keyword arguments are :class:`RandomObstacles` fields (``box_fraction``, ``radius``, ...) plus
    ``keep_points``. Returns ``(boxes, cylinders)`` like :func:`generate_obstacles`.
    """
    keep = kwargs.pop("keep_points", ())
    o = np.asarray(origin, float)
    spec = RandomObstacles(seed=seed, region_min=list(o), region_max=list(o + np.asarray(size, float)),
                           density=density, **kwargs)
    return generate_obstacles(spec, keep)


# --------------------------------------------------------------------------- arrays for the kernels
@dataclass
class ObstacleArrays:
    """Packed obstacles for the compiled checks (see :func:`seal_sim.core.plant.tick`)."""

    boxes: np.ndarray  # (nb, 6) [min xyz, max xyz]
    cylinders: np.ndarray  # (nc, 5) [cx, cy, r, zlo, zhi]
    moving: np.ndarray  # (nm, 8) [r, zlo, zhi, speed, phase, first wp row, n wp, length]
    waypoints: np.ndarray  # (N, 3) [x, y, cumulative arc length]
    moving_ids: list[int]

    def packed(self) -> np.ndarray:
        """The flat geometry array of :func:`seal_sim.core.plant.pack_geometry`."""
        return _k.pack_geometry(self.boxes, self.cylinders, self.moving, self.waypoints)


def pack(boxes: list[BoxSpec], cylinders: list[CylinderSpec], moving: list[MovingCylinderSpec]) -> ObstacleArrays:
    b = np.array([[*o.min, *o.max] for o in boxes], float).reshape(-1, 6)
    c = np.array([[*o.center, o.radius, o.z_min, o.z_max] for o in cylinders], float).reshape(-1, 5)
    m = np.zeros((len(moving), 8))
    rows = []
    ids = []
    for i, o in enumerate(moving):
        w = np.asarray(o.waypoints, float)
        cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))]
        m[i] = [o.radius, o.z_min, o.z_max, o.speed, o.phase, len(rows), len(w), cum[-1]]
        rows.extend(np.column_stack([w, cum]).tolist())
        ids.append(o.id if o.id >= 0 else 1000 + i)
    wp = np.array(rows, float).reshape(-1, 3)
    return ObstacleArrays(np.ascontiguousarray(b), np.ascontiguousarray(c), np.ascontiguousarray(m),
                          np.ascontiguousarray(wp), ids)


def moving_state(arr: ObstacleArrays, t: float) -> np.ndarray:
    """(nm, 4) [x, y, vx, vy] of every moving cylinder at time t [s]."""
    out = np.zeros((arr.moving.shape[0], 4))
    for k in range(arr.moving.shape[0]):
        _k.moving_position(k, float(t), arr.moving, arr.waypoints, out[k])
    return out


def moving_obstacles(arr: ObstacleArrays, t: float) -> list[Obstacle]:
    """Moving cylinders as :class:`seal_msgs_py.types.Obstacle` (centre, velocity at time t)."""
    st = moving_state(arr, t)
    out = []
    for k in range(arr.moving.shape[0]):
        r, zlo, zhi = arr.moving[k, 0:3]
        out.append(Obstacle(id=arr.moving_ids[k], position=[st[k, 0], st[k, 1], 0.5 * (zlo + zhi)],
                            velocity=[st[k, 2], st[k, 3], 0.0], radius=r, height=zhi - zlo, t=t))
    return out


def signed_distance(p, arr: ObstacleArrays, t: float = 0.0) -> tuple[float, str, int]:
    """Reference (numpy) minimum signed distance [m] from point p (3,) to all obstacles at time t.

    Returns ``(distance, kind, index)`` with kind in {"box", "cylinder", "moving_cylinder", ""}.
    """
    p = np.asarray(p, float)
    best = (math.inf, "", -1)
    for i, b in enumerate(arr.boxes):
        d = p - np.clip(p, b[:3], b[3:])
        out = np.linalg.norm(d)
        inside = np.max(np.maximum(b[:3] - p, p - b[3:]))
        dist = out if out > 0 else inside
        if dist < best[0]:
            best = (float(dist), "box", i)
    cyl = [(i, "cylinder", c[0], c[1], c[2], c[3], c[4]) for i, c in enumerate(arr.cylinders)]
    st = moving_state(arr, t)
    cyl += [(k, "moving_cylinder", st[k, 0], st[k, 1], *arr.moving[k, 0:3]) for k in range(arr.moving.shape[0])]
    for i, kind, cx, cy, r, zlo, zhi in cyl:
        dr = math.hypot(p[0] - cx, p[1] - cy) - r
        dz = max(zlo - p[2], p[2] - zhi)
        dist = math.hypot(max(dr, 0), max(dz, 0)) if (dr > 0 or dz > 0) else max(dr, dz)
        if dist < best[0]:
            best = (float(dist), kind, i)
    return best


# --------------------------------------------------------------------------- occupancy
_SNAP = 1e-6  # [voxels] rounding tolerance of the occupancy grid (faces on voxel boundaries stay on them)


def occupancy(arr: ObstacleArrays, bounds_min, bounds_max, resolution: float, inflate: float = 0.0):
    """Voxel grid of the *static* obstacles (moving ones are not in the map).

    A voxel is occupied when the obstacle (inflated by ``inflate`` [m]) intersects the voxel's
    cube (conservative: thin obstacles are never lost between voxel centres). Touching is not
    intersecting: a face on a voxel boundary (up to ``_SNAP`` voxels of floating-point rounding,
    e.g. ``(2.1 + 6) / 0.1 = 80.999...``) occupies only the voxels on its own side, so a gap whose
    walls lie on voxel boundaries keeps its full width in the grid.
    Returns ``(occ (nx, ny, nz) bool, origin (3,))``: ``origin`` is the world position of the
    *min corner* of voxel (0, 0, 0); voxel (i, j, k) has its centre at
    ``origin + (i + 0.5, j + 0.5, k + 0.5) * resolution``; n = ceil((max - min) / resolution).
    """
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be > 0, got {resolution}")
    lo, hi = np.asarray(bounds_min, float), np.asarray(bounds_max, float)
    n = np.maximum(np.ceil((hi - lo) / resolution - 1e-9).astype(int), 1)
    if np.prod(n) > 200_000_000:
        raise ValueError(f"occupancy grid of {n.tolist()} voxels is too large; use a coarser resolution")
    occ = np.zeros(tuple(n), dtype=bool)
    h = resolution
    for b in arr.boxes:
        # a face within _SNAP voxels of a voxel boundary lies on it (2.1 m / 0.1 m is 20.999...)
        i0 = np.clip(np.floor((b[:3] - inflate - lo) / h + _SNAP).astype(int), 0, n)
        i1 = np.clip(np.ceil((b[3:] + inflate - lo) / h - _SNAP).astype(int), 0, n)
        occ[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]] = True
    for c in arr.cylinders:
        cx, cy, r, zlo, zhi = c
        r = r + inflate
        i0 = np.clip(np.floor((np.array([cx - r, cy - r, zlo - inflate]) - lo) / h + _SNAP).astype(int), 0, n)
        i1 = np.clip(np.ceil((np.array([cx + r, cy + r, zhi + inflate]) - lo) / h - _SNAP).astype(int), 0, n)
        if np.any(i1 <= i0):
            continue
        xs = lo[0] + np.arange(i0[0], i1[0]) * h
        ys = lo[1] + np.arange(i0[1], i1[1]) * h
        # distance from the axis to the nearest point of each voxel's xy square
        dx = np.maximum(np.maximum(xs - cx, cx - (xs + h)), 0.0)
        dy = np.maximum(np.maximum(ys - cy, cy - (ys + h)), 0.0)
        hit = dx[:, None] ** 2 + dy[None, :] ** 2 < (r - _SNAP * h) ** 2
        occ[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]] |= hit[:, :, None]
    return occ, lo.copy()


def voxel_centres(occ: np.ndarray, origin, resolution: float) -> np.ndarray:
    """World centres (N, 3) [m] of the occupied voxels of :func:`occupancy`'s grid."""
    idx = np.argwhere(occ)
    return np.asarray(origin, float) + (idx + 0.5) * resolution
