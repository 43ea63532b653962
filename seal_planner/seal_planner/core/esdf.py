"""Euclidean signed distance field (ESDF) on a voxel grid, with trilinear distance and its exact gradient.

Grid and frames
---------------
Voxel ``(i, j, k)`` is the cube of edge ``resolution`` [m] centred at
``origin + resolution * (i, j, k)`` (world ENU, metres). ``grid[i, j, k]`` is the signed
distance [m] from that centre to the surface of the occupied space: ``> 0`` in free space,
``< 0`` inside obstacles. The map box (``bounds_min``, ``bounds_max``) is the union of all
voxel cubes: ``bounds_min = origin - resolution / 2``, ``bounds_max = origin + (shape - 1/2) * resolution``.

Signed distance at voxel centres
--------------------------------
Occupied space is the union of the occupied voxel cubes. ``scipy.ndimage.distance_transform_edt``
gives, for every free voxel, the nearest occupied voxel centre (and for every occupied voxel
the nearest free one); the stored value is the exact Euclidean distance from the voxel centre to
*that voxel's cube*, ``resolution * |max(|di| - 1/2, 0)|`` (``di`` the integer index offset), positive
outside and negative inside, minimised over the nearest sites of the 6 face neighbours as well
(the nearest centre need not belong to the nearest cube). For obstacles made of axis-aligned
boxes on voxel faces this is the exact signed distance (tested); in general it is an upper
bound on the distance to the union of cubes, never more than ``(sqrt(3) - 1) * resolution / 2``
too large, on top of the voxelisation of the real surface. Voxels
adjacent across an obstacle face hold ``+resolution/2`` and ``-resolution/2``: the zero level set
lies on the face.

Out of the map: outside is occupied
-----------------------------------
A planner must not plan out of the map, and what lies outside it is unknown. So the space
outside the map box is treated as an obstacle: the distance transform sees a one-voxel occupied
shell around the grid, the field falls to 0 on the faces of the map box, and a query point ``p``
outside the box of voxel centres gets ``d(p) = d(c) - |p - c|`` with ``c`` the nearest point of
that box (``clamp``), i.e. the border value continued with slope -1 outwards, so the gradient
points back into the map. This makes the floor ``z = bounds_min[2]`` and the ceiling obstacles
too; in addition every voxel whose centre lies below ``ground_z`` (default 0 m, the ground) is
marked occupied, so a map whose box reaches below the ground still treats the ground as solid.
A plan therefore keeps its clearance from the map boundary: choose the map bounds with that
in mind (the sim's map box is the flight volume).

Interpolation
-------------
Between voxel centres the distance is the trilinear interpolant of the eight surrounding
centre values; :meth:`Esdf.distance_and_gradient` returns it with its exact analytic gradient
(the gradient of the piecewise-trilinear function, discontinuous across the planes through
voxel centres). :func:`trilinear_distance_gradient` is the same math as a scalar ``@njit``
function for compiled cost functions; ``trilinear_reference`` in ``tests/reference/planner.py``
is a plain numpy version the tests compare it with. Non-finite query points give ``d = nan`` and ``g = nan`` (never a silent
"free"); the :class:`Esdf` methods reject them with ``ValueError`` instead.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt

__all__ = ["Esdf", "trilinear_distance_gradient", "trilinear_distance", "query_batch"]


# --------------------------------------------------------------------------- compiled kernels
@njit(cache=True, fastmath=False)
def trilinear_distance_gradient(grid, origin, resolution, px, py, pz):
    """Signed distance [m] and its gradient at one point (world, m), see the module docstring.

    grid: float64 (nx, ny, nz) C-contiguous; origin: (3,) centre of voxel (0, 0, 0) [m];
    resolution: voxel edge [m]. Returns ``(d, gx, gy, gz)``; outside the box of voxel
    centres the value continues as ``d(clamp(p)) - |p - clamp(p)|``. Non-finite input -> NaNs.
    """
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
        return math.nan, math.nan, math.nan, math.nan
    nx, ny, nz = grid.shape
    inv = 1.0 / resolution
    # continuous index coordinates, clamped into the box of voxel centres
    u = (px - origin[0]) * inv
    v = (py - origin[1]) * inv
    w = (pz - origin[2]) * inv
    uc = min(max(u, 0.0), nx - 1.0)
    vc = min(max(v, 0.0), ny - 1.0)
    wc = min(max(w, 0.0), nz - 1.0)
    i0 = min(int(math.floor(uc)), max(nx - 2, 0))
    j0 = min(int(math.floor(vc)), max(ny - 2, 0))
    k0 = min(int(math.floor(wc)), max(nz - 2, 0))
    i1 = min(i0 + 1, nx - 1)
    j1 = min(j0 + 1, ny - 1)
    k1 = min(k0 + 1, nz - 1)
    tx = uc - i0
    ty = vc - j0
    tz = wc - k0
    c000 = grid[i0, j0, k0]
    c100 = grid[i1, j0, k0]
    c010 = grid[i0, j1, k0]
    c110 = grid[i1, j1, k0]
    c001 = grid[i0, j0, k1]
    c101 = grid[i1, j0, k1]
    c011 = grid[i0, j1, k1]
    c111 = grid[i1, j1, k1]
    # interpolate along x, then y, then z
    c00 = c000 + (c100 - c000) * tx
    c10 = c010 + (c110 - c010) * tx
    c01 = c001 + (c101 - c001) * tx
    c11 = c011 + (c111 - c011) * tx
    c0 = c00 + (c10 - c00) * ty
    c1 = c01 + (c11 - c01) * ty
    d = c0 + (c1 - c0) * tz
    # exact derivatives of the trilinear form w.r.t. tx, ty, tz
    dx0 = (c100 - c000) + ((c110 - c010) - (c100 - c000)) * ty
    dx1 = (c101 - c001) + ((c111 - c011) - (c101 - c001)) * ty
    ddx = dx0 + (dx1 - dx0) * tz
    ddy = (c10 - c00) + ((c11 - c01) - (c10 - c00)) * tz
    ddz = c1 - c0
    # the clamped axes do not vary with p; a single-voxel axis has no slope either
    gx = ddx * inv if (u == uc and nx > 1) else 0.0
    gy = ddy * inv if (v == vc and ny > 1) else 0.0
    gz = ddz * inv if (w == wc and nz > 1) else 0.0
    ox = (u - uc) * resolution
    oy = (v - vc) * resolution
    oz = (w - wc) * resolution
    out = math.sqrt(ox * ox + oy * oy + oz * oz)
    if out > 0.0:
        d -= out
        gx -= ox / out
        gy -= oy / out
        gz -= oz / out
    return d, gx, gy, gz


@njit(cache=True, fastmath=False)
def trilinear_distance(grid, origin, resolution, px, py, pz):
    """Signed distance only (same value as :func:`trilinear_distance_gradient`)."""
    return trilinear_distance_gradient(grid, origin, resolution, px, py, pz)[0]


@njit(cache=True, fastmath=False)
def query_batch(grid, origin, resolution, points, out_d, out_g):
    """Fill ``out_d`` (K,) and ``out_g`` (K, 3) for ``points`` (K, 3); ``out_g`` may be size 0 (distance only)."""
    want_g = out_g.shape[0] == points.shape[0]
    for n in range(points.shape[0]):
        d, gx, gy, gz = trilinear_distance_gradient(grid, origin, resolution, points[n, 0], points[n, 1], points[n, 2])
        out_d[n] = d
        if want_g:
            out_g[n, 0] = gx
            out_g[n, 1] = gy
            out_g[n, 2] = gz


# --------------------------------------------------------------------------- construction
@njit(cache=True)
def _refined_cube_distance(sites, mask, out, sign):
    """For every voxel with ``mask`` set, ``out = sign * min`` cube distance [voxels] to the sites.

    sites: int (3, nx+2, ny+2, nz+2) nearest-site indices of the padded grid (from the EDT);
    mask, out: (nx, ny, nz). The candidates are the voxel's own nearest site and those of its
    6 face neighbours: the nearest *centre* need not belong to the nearest *cube*, and this local
    search recovers the exact cube distance for box-shaped obstacles (and nearly so otherwise).
    """
    nx, ny, nz = mask.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not mask[i, j, k]:
                    continue
                best = 1e300
                for n in range(7):  # the voxel itself and its 6 face neighbours
                    ia, jb, kc = i + 1, j + 1, k + 1
                    if n == 1:
                        ia -= 1
                    elif n == 2:
                        ia += 1
                    elif n == 3:
                        jb -= 1
                    elif n == 4:
                        jb += 1
                    elif n == 5:
                        kc -= 1
                    elif n == 6:
                        kc += 1
                    ox = abs(sites[0, ia, jb, kc] - (i + 1)) - 0.5
                    oy = abs(sites[1, ia, jb, kc] - (j + 1)) - 0.5
                    oz = abs(sites[2, ia, jb, kc] - (k + 1)) - 0.5
                    ox = ox if ox > 0.0 else 0.0
                    oy = oy if oy > 0.0 else 0.0
                    oz = oz if oz > 0.0 else 0.0
                    dd = ox * ox + oy * oy + oz * oz
                    if dd < best:
                        best = dd
                out[i, j, k] = sign * math.sqrt(best)


def signed_distance_grid(occ: np.ndarray, resolution: float) -> np.ndarray:
    """Signed distance [m] at voxel centres of a bool occupancy grid (3-D), outside the grid occupied."""
    occ = np.ascontiguousarray(occ, dtype=bool)
    padded = np.pad(occ, 1, mode="constant", constant_values=True)
    dist = np.zeros(occ.shape)
    # free voxels: nearest occupied voxel (edt measures the distance to the nearest zero element)
    sites = distance_transform_edt(~padded, return_distances=False, return_indices=True)
    _refined_cube_distance(sites, ~occ, dist, 1.0)
    del sites
    if occ.all():
        dist[:] = -float(sum(occ.shape))  # no free voxel anywhere: deep inside an obstacle
    elif occ.any():
        # occupied voxels: nearest free voxel (the occupied shell never is one)
        sites = distance_transform_edt(padded, return_distances=False, return_indices=True)
        _refined_cube_distance(sites, occ, dist, -1.0)
        del sites
    dist *= resolution
    return np.ascontiguousarray(dist, dtype=np.float64)


class Esdf:
    """Signed distance field on a voxel grid; see the module docstring for conventions.

    Attributes: ``origin`` (3,) [m] centre of voxel (0, 0, 0); ``resolution`` [m];
    ``shape`` (3,) ints; ``grid`` float64 C-contiguous (nx, ny, nz) signed distance [m];
    ``occupancy`` bool (nx, ny, nz) (what the field was built from, ground included);
    ``bounds_min``, ``bounds_max`` (3,) [m] the map box.
    """

    def __init__(self, grid: np.ndarray, origin, resolution: float, occupancy: np.ndarray | None = None):
        grid = np.ascontiguousarray(grid, dtype=np.float64)
        if grid.ndim != 3 or min(grid.shape) < 1:
            raise ValueError(f"Esdf grid must be 3-D and non-empty, got shape {grid.shape}")
        if not np.all(np.isfinite(grid)):
            raise ValueError("Esdf grid must be finite")
        origin = np.asarray(origin, dtype=np.float64).reshape(-1)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"Esdf origin must be 3 finite numbers, got {origin}")
        resolution = float(resolution)
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise ValueError(f"Esdf resolution must be > 0, got {resolution}")
        self.grid = grid
        self.origin = origin
        self.resolution = resolution
        self.shape = np.array(grid.shape, dtype=np.int64)
        self.occupancy = occupancy
        self.bounds_min = origin - 0.5 * resolution
        self.bounds_max = origin + (self.shape - 0.5) * resolution

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_occupancy(cls, occ: np.ndarray, origin, resolution: float, ground_z: float | None = 0.0) -> Esdf:
        """ESDF of a bool occupancy grid ``occ`` (nx, ny, nz); ``origin`` (3,) centre of voxel 0 [m].

        ground_z [m]: voxels whose centre lies below it are occupied (None: no ground).
        Outside the grid counts as occupied (module docstring).
        """
        occ = np.asarray(occ)
        if occ.ndim != 3 or min(occ.shape) < 1:
            raise ValueError(f"occupancy must be a non-empty 3-D array, got shape {occ.shape}")
        occ = occ.astype(bool, copy=True)
        origin = np.asarray(origin, dtype=np.float64).reshape(-1)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"origin must be 3 finite numbers, got {origin}")
        resolution = float(resolution)
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise ValueError(f"resolution must be > 0, got {resolution}")
        if ground_z is not None:
            if not math.isfinite(float(ground_z)):
                raise ValueError(f"ground_z must be finite or None, got {ground_z}")
            zc = origin[2] + resolution * np.arange(occ.shape[2])
            occ[:, :, zc < float(ground_z)] = True
        return cls(signed_distance_grid(occ, resolution), origin, resolution, occupancy=occ)

    @classmethod
    def from_points(cls, points, bounds_min, bounds_max, resolution: float, ground_z: float | None = 0.0) -> Esdf:
        """ESDF from occupied points (N, 3) [m] (e.g. the voxel centres of ``/seal/map/cloud``).

        The map box starts at ``bounds_min`` and has ``ceil((bounds_max - bounds_min) / resolution)``
        voxels per axis (so ``bounds_max`` is rounded up to a whole voxel). Every voxel containing
        a point is occupied (a point on a voxel face, up to 1e-6 voxel of rounding, belongs to the
        voxel above it, as in ``floor``); points outside the box and non-finite points are ignored.
        """
        bmin = np.asarray(bounds_min, dtype=np.float64).reshape(-1)
        bmax = np.asarray(bounds_max, dtype=np.float64).reshape(-1)
        resolution = float(resolution)
        if bmin.shape != (3,) or bmax.shape != (3,) or not (np.all(np.isfinite(bmin)) and np.all(np.isfinite(bmax))):
            raise ValueError("bounds_min and bounds_max must be 3 finite numbers each")
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise ValueError(f"resolution must be > 0, got {resolution}")
        if np.any(bmax <= bmin):
            raise ValueError(f"bounds_max {bmax} must exceed bounds_min {bmin} on every axis")
        shape = np.maximum(np.ceil((bmax - bmin) / resolution - 1e-6).astype(np.int64), 1)
        occ = np.zeros(tuple(shape), dtype=bool)
        pts = np.asarray(points, dtype=np.float64)
        if pts.size:
            pts = pts.reshape(-1, 3)
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            # a point within 1e-6 voxel of a voxel face belongs to the voxel above it ((2.1 + 6) / 0.1 = 80.999...)
            idx = np.floor((pts - bmin) / resolution + 1e-6).astype(np.int64)
            ok = np.all((idx >= 0) & (idx < shape), axis=1)
            idx = idx[ok]
            occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        return cls.from_occupancy(occ, bmin + 0.5 * resolution, resolution, ground_z=ground_z)

    # ------------------------------------------------------------------ queries
    def _points(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 1 and p.shape[0] == 3:
            p = p[None, :]
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points must have shape (K, 3), got {np.shape(points)}")
        if not np.all(np.isfinite(p)):
            raise ValueError("points must be finite (NaN/Inf in an ESDF query)")
        return np.ascontiguousarray(p)

    def distance(self, points) -> np.ndarray:
        """Signed distance (K,) [m] at points (K, 3) [m] (trilinear; outside the map negative)."""
        p = self._points(points)
        d = np.empty(p.shape[0])
        query_batch(self.grid, self.origin, self.resolution, p, d, np.empty((0, 3)))
        return d

    def distance_and_gradient(self, points):
        """Signed distance (K,) [m] and its exact gradient (K, 3) [m/m] at points (K, 3) [m]."""
        p = self._points(points)
        d = np.empty(p.shape[0])
        g = np.empty((p.shape[0], 3))
        query_batch(self.grid, self.origin, self.resolution, p, d, g)
        return d, g

    def is_inside_map(self, points) -> np.ndarray:
        """Bool (K,): the point lies in the map box (faces included); non-finite points are outside."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 1 and p.shape[0] == 3:
            p = p[None, :]
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points must have shape (K, 3), got {np.shape(points)}")
        with np.errstate(invalid="ignore"):
            return np.all((p >= self.bounds_min) & (p <= self.bounds_max), axis=1)

    def voxel_centers(self, index) -> np.ndarray:
        """World positions (K, 3) [m] of voxel centres for integer indices (K, 3)."""
        return self.origin + self.resolution * np.asarray(index, dtype=np.float64)

    def __repr__(self) -> str:
        return (f"Esdf(shape={tuple(int(s) for s in self.shape)}, resolution={self.resolution}, "
                f"bounds_min={self.bounds_min.tolist()}, bounds_max={self.bounds_max.tolist()})")
