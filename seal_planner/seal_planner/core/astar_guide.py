"""The kinodynamic A* front end's obstacle-aware guide: a breadth-first distance-to-goal on a coarse
grid (:mod:`seal_planner.core.kinodynamic_astar`, "Obstacle-aware guide" and "Unreachable goals").

:func:`build_guide` makes the field for a map, goal and clearance, :func:`guide_distance` is its
breadth-first search and :func:`_guide_length` the compiled lookup the search calls.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def guide_distance(free, goal_idx, cell):
    """Breadth-first 26-connected distance [m] (steps x ``cell``) from every cell of ``free`` to ``goal_idx``.

    Every move (face, edge or corner neighbour) costs one cell, so the value is a Chebyshev
    geodesic: never more than the Euclidean length of the shortest free path, and longer than
    the straight line where walls force a detour. Blocked or unreachable cells get ``inf``.
    A FIFO queue, no heap: O(cells).
    """
    nx, ny, nz = free.shape
    dist = np.full((nx, ny, nz), np.inf)
    queue = np.empty(nx * ny * nz, dtype=np.int64)
    gi, gj, gk = goal_idx[0], goal_idx[1], goal_idx[2]
    dist[gi, gj, gk] = 0.0
    queue[0] = (gi * ny + gj) * nz + gk
    head = 0
    tail = 1
    while head < tail:
        idx = queue[head]
        head += 1
        i = idx // (ny * nz)
        j = (idx // nz) % ny
        k0 = idx % nz
        nd = dist[i, j, k0] + cell
        for a in range(-1, 2):
            ia = i + a
            if ia < 0 or ia >= nx:
                continue
            for b in range(-1, 2):
                jb = j + b
                if jb < 0 or jb >= ny:
                    continue
                for c in range(-1, 2):
                    kc = k0 + c
                    if kc < 0 or kc >= nz or not free[ia, jb, kc]:
                        continue
                    if dist[ia, jb, kc] == np.inf:
                        dist[ia, jb, kc] = nd
                        queue[tail] = (ia * ny + jb) * nz + kc
                        tail += 1
    return dist


@njit(cache=True)
def _guide_length(guide, gprm, x, y, z):
    """Lower bound [m] on the remaining path length from the guide (0 without a guide, 1e9 if unreachable)."""
    if gprm[0] <= 0.0:
        return 0.0
    cell = gprm[0]
    i = int(math.floor((x - gprm[1]) / cell))
    j = int(math.floor((y - gprm[2]) / cell))
    k = int(math.floor((z - gprm[3]) / cell))
    nx, ny, nz = guide.shape
    i = min(max(i, 0), nx - 1)
    j = min(max(j, 0), ny - 1)
    k = min(max(k, 0), nz - 1)
    d = guide[i, j, k]
    if d == math.inf:
        return 1e9
    return max(d - gprm[4], 0.0)


def build_guide(esdf, goal, clearance: float, cell: float):
    """Obstacle-aware distance-to-goal field on a coarse grid of ``cell`` [m].

    Cells whose centre has ESDF distance ``>= clearance - cell sqrt(3)/2`` (the half diagonal: a cell
    with any admissible point in it stays free) are free; a 26-connected breadth-first search from the
    goal's cell gives the remaining length (:func:`guide_distance`), minus one cell diagonal when used as
    a bound. Returns ``(field, params [cell, x0, y0, z0, slack])`` for :func:`_guide_length`.
    """
    bmin = esdf.bounds_min
    shape = np.maximum(np.ceil((esdf.bounds_max - bmin) / cell - 1e-9).astype(np.int64), 1)
    gidx = guide_goal_cell(esdf, goal, cell)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    centres = np.minimum(bmin + (idx + 0.5) * cell, esdf.bounds_max)
    free = (esdf.distance(centres) >= clearance - cell * math.sqrt(3) / 2).reshape(tuple(shape))
    free[tuple(gidx)] = True
    field_ = guide_distance(free, gidx, cell)
    return field_, np.array([cell, bmin[0], bmin[1], bmin[2], cell * math.sqrt(3)])


def guide_goal_cell(esdf, goal, cell: float) -> np.ndarray:
    """Index (3,) of the guide cell holding ``goal``."""
    bmin = esdf.bounds_min
    shape = np.maximum(np.ceil((esdf.bounds_max - bmin) / cell - 1e-9).astype(np.int64), 1)
    return np.minimum(np.floor((np.asarray(goal, float) - bmin) / cell).astype(np.int64), shape - 1)
