"""Compiled per-tick helpers of :class:`~seal_controller.core.nmpc.Nmpc` (numba, ``cache=True``).

Both work directly on the stage-interleaved decision vector of :mod:`.ocp`
(``w = [x_0, u_0, ..., x_{N-1}, u_{N-1}, x_N]``, stride ``nx + nu``). As numpy expressions they cost
~30 us each per tick (temporaries, fancy indexing), about a tenth of the NMPC's Python-side time;
compiled, a few microseconds. The numpy versions stay in :class:`Nmpc` (``_shifted`` for the fallback,
and the tests compare the two).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def shift_warm_start(prev, N, nx, stride, s, x0, yaw, out):  # pragma: no cover - compiled
    """Write into ``out`` (nw,) the previous solution ``prev`` (nw,) shifted by ``s`` intervals (``0 <= s < N``):
    node k is the linear interpolation of nodes ``k + s`` (the last node, and the last input, held), the yaw
    column ``yaw`` moved by whole turns to within pi of ``x0[yaw]``, node 0's state replaced by ``x0`` (nx,)."""
    for k in range(N + 1):
        kf = k + s  # per node, as Nmpc._shifted does: the result is bit-identical to it
        a = min(int(kf), N)
        b = min(a + 1, N)
        fr = kf - a
        width = stride if k < N else nx
        for j in range(width):
            va = prev[a * stride + j] if (a < N or j < nx) else prev[(N - 1) * stride + j]
            vb = prev[b * stride + j] if (b < N or j < nx) else prev[(N - 1) * stride + j]
            out[k * stride + j] = va * (1.0 - fr) + vb * fr
    turns = np.round((x0[yaw] - out[yaw]) / (2.0 * np.pi))
    if turns != 0.0:
        for k in range(N + 1):
            out[k * stride + yaw] += 2.0 * np.pi * turns
    for j in range(nx):
        out[j] = x0[j]


@njit(cache=True)
def step_ok(w, lbx, ubx, g, N, ng_stage, nx, gap_tol, slack):  # pragma: no cover - compiled
    """True iff ``w`` is finite, inside ``[lbx - slack, ubx + slack]`` and the dynamics gaps (the first ``nx`` of
    each stage's ``ng_stage`` rows of ``g``) are finite with ``max |gap| <= gap_tol``."""
    for i in range(w.size):
        v = w[i]
        if not math.isfinite(v) or lbx[i] - v > slack or v - ubx[i] > slack:
            return False
    gmax = 0.0
    for k in range(N):
        for j in range(nx):
            a = abs(g[k * ng_stage + j])
            if not math.isfinite(a):
                return False
            if a > gmax:
                gmax = a
    return gmax <= gap_tol
