"""References for seal_planner's kernels: MINCO's dense system (LAPACK), the objective in numpy, the
L-BFGS two-loop recursion, the ESDF's trilinear interpolation, the FRS's matrix exponential.

Each restates in plain numpy/scipy what a compiled kernel of ``seal_planner.core`` computes (the
module named in each docstring documents the mathematics); the tests compare the two.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack
from seal_planner.core import minco
from seal_planner.core.minco import BW, _nb_propagate, _nb_solve_coeffs
from seal_planner.core.objective import ObjectiveProblem
from seal_planner.core.reachable_set import _expm_into


# --------------------------------------------------------------------------- MINCO (seal_planner.core.minco)
def minco_matrix(T) -> np.ndarray:
    """The dense system matrix A(T) (6M, 6M) of the module docstring (reference / tests)."""
    T = np.asarray(T, float)
    M = T.shape[0]
    A = np.zeros((6 * M, 6 * M))
    A[0, 0], A[1, 1], A[2, 2] = 1.0, 1.0, 2.0
    for i in range(M):
        t = T[i]
        pw = t ** np.arange(6)
        pos = pw
        vel = np.array([0, 1, 2 * t, 3 * t**2, 4 * t**3, 5 * t**4], float)
        acc = np.array([0, 0, 2, 6 * t, 12 * t**2, 20 * t**3], float)
        c0 = 6 * i
        if i < M - 1:
            r = 6 * i
            A[r + 3, c0 + 3:c0 + 6] = [6.0, 24.0 * t, 60.0 * t * t]
            A[r + 3, c0 + 9] = -6.0
            A[r + 4, c0 + 4:c0 + 6] = [24.0, 120.0 * t]
            A[r + 4, c0 + 10] = -24.0
            A[r + 5, c0:c0 + 6] = pos
            A[r + 6, c0:c0 + 6] = pos
            A[r + 6, c0 + 6] = -1.0
            A[r + 7, c0:c0 + 6] = vel
            A[r + 7, c0 + 7] = -1.0
            A[r + 8, c0:c0 + 6] = acc
            A[r + 8, c0 + 8] = -2.0
        else:
            A[6 * M - 3, c0:c0 + 6] = pos
            A[6 * M - 2, c0:c0 + 6] = vel
            A[6 * M - 1, c0:c0 + 6] = acc
    return A


def minco_rhs(head, tail, q) -> np.ndarray:
    """Right-hand side b(q) (6M, 3) for head/tail (3, 3) and inner waypoints q (M-1, 3)."""
    head, tail = np.asarray(head, float), np.asarray(tail, float)
    q = np.asarray(q, float).reshape(-1, 3)
    M = q.shape[0] + 1
    b = np.zeros((6 * M, 3))
    b[0:3] = head
    for i in range(M - 1):
        b[6 * i + 5] = q[i]
    b[6 * M - 3:6 * M] = tail
    return b


def boundary_derivatives(c, T) -> np.ndarray:
    """(dA/dT_i) c restricted to the rows that depend on T_i: (M, 6, 3).

    For an inner boundary i, the six rows 6i+3..6i+8 give snap, crackle, vel, vel, acc, jerk
    of piece i at T_i; for the last piece only the three tail rows (vel, acc, jerk) are used
    (entries 0..2 of its block).
    """
    c = np.asarray(c, float).reshape(-1, 6, 3)
    T = np.asarray(T, float)
    M = c.shape[0]
    out = np.zeros((M, 6, 3))
    for i in range(M):
        ci, t = c[i], T[i]
        vel = ci[1] + 2 * ci[2] * t + 3 * ci[3] * t**2 + 4 * ci[4] * t**3 + 5 * ci[5] * t**4
        acc = 2 * ci[2] + 6 * ci[3] * t + 12 * ci[4] * t**2 + 20 * ci[5] * t**3
        jerk = 6 * ci[3] + 24 * ci[4] * t + 60 * ci[5] * t**2
        snap = 24 * ci[4] + 120 * ci[5] * t
        crackle = 120 * ci[5]
        if i < M - 1:
            out[i] = [snap, crackle, vel, vel, acc, jerk]
        else:
            out[i, :3] = [vel, acc, jerk]
    return out


def jerk_energy(c, T):
    """Jerk energy sum_i J_i and its partials at fixed c: (E, dE/dc (6M, 3), dE/dT (M,))."""
    c = np.asarray(c, float).reshape(-1, 6, 3)
    T = np.asarray(T, float)
    c3, c4, c5 = c[:, 3], c[:, 4], c[:, 5]
    t1, t2, t3, t4, t5 = T, T**2, T**3, T**4, T**5
    d = lambda a, b: np.sum(a * b, axis=1)  # noqa: E731
    E = np.sum(36 * d(c3, c3) * t1 + 144 * d(c3, c4) * t2 + 192 * d(c4, c4) * t3 + 240 * d(c3, c5) * t3
               + 720 * d(c4, c5) * t4 + 720 * d(c5, c5) * t5)
    gc = np.zeros_like(c)
    gc[:, 3] = 72 * c3 * t1[:, None] + 144 * c4 * t2[:, None] + 240 * c5 * t3[:, None]
    gc[:, 4] = 144 * c3 * t2[:, None] + 384 * c4 * t3[:, None] + 720 * c5 * t4[:, None]
    gc[:, 5] = 240 * c3 * t3[:, None] + 720 * c4 * t4[:, None] + 1440 * c5 * t5[:, None]
    jerk_end = 6 * c3 + 24 * c4 * t1[:, None] + 60 * c5 * t2[:, None]
    gT = np.sum(jerk_end**2, axis=1)
    return float(E), gc.reshape(-1, 3), gT


class MincoS3:
    """Plain numpy/scipy reference of the s = 3 MINCO map (LAPACK banded LU with pivoting).

    ``MincoS3(head, tail)`` with head/tail (3, 3) rows p, v, a; :meth:`set` (q (M-1, 3), T (M,))
    solves for ``c``; :meth:`propagate` maps partial gradients w.r.t. (c, T) to total gradients
    w.r.t. (q, T), reusing the factorisation of the last :meth:`set`.
    """

    def __init__(self, head, tail):
        self.head = np.asarray(head, float).reshape(3, 3).copy()
        self.tail = np.asarray(tail, float).reshape(3, 3).copy()
        self.c = None
        self.T = None

    def set(self, q, T) -> np.ndarray:
        """Solve A(T) c = b(q); returns c (6M, 3). Raises ValueError on bad input or a singular system."""
        T = np.asarray(T, float).reshape(-1)
        q = np.asarray(q, float).reshape(-1, 3)
        if q.shape[0] != T.shape[0] - 1:
            raise ValueError(f"need M-1 = {T.shape[0] - 1} inner waypoints, got {q.shape[0]}")
        if not (np.all(np.isfinite(T)) and np.all(T > 0) and np.all(np.isfinite(q))):
            raise ValueError("durations must be finite and > 0, waypoints finite")
        A = minco_matrix(T)
        n = A.shape[0]
        ab = np.zeros((3 * BW + 1, n))
        for j in range(n):
            for i in range(max(0, j - BW), min(n, j + BW + 1)):
                ab[2 * BW + i - j, j] = A[i, j]
        lu, piv, info = lapack.dgbtrf(ab, BW, BW)
        if info != 0:
            raise ValueError(f"MINCO system is singular (dgbtrf info {info})")
        self._lu, self._piv = lu, piv
        c, info = lapack.dgbtrs(lu, BW, BW, minco_rhs(self.head, self.tail, q), piv)[:2]
        if info != 0:
            raise ValueError(f"dgbtrs failed (info {info})")
        self.c, self.T, self.q = c, T.copy(), q.copy()
        return c

    @property
    def num_pieces(self) -> int:
        return int(self.T.shape[0])

    def coeffs(self) -> np.ndarray:
        """Coefficients as (M, 6, 3), the layout of ``seal_msgs_py`` ``Trajectory.coeffs``."""
        return self.c.reshape(-1, 6, 3).copy()

    def energy(self):
        """(E, dE/dc (6M, 3), dE/dT (M,)) of the current trajectory (partials at fixed c)."""
        return jerk_energy(self.c, self.T)

    def propagate(self, gc, gT):
        """Total gradients (dK/dq (M-1, 3), dK/dT (M,)) from partials gc (6M, 3), gT (M,)."""
        gc = np.asarray(gc, float).reshape(-1, 3)
        lam, info = lapack.dgbtrs(self._lu, BW, BW, gc, self._piv, trans=1)[:2]
        if info != 0:
            raise ValueError(f"adjoint dgbtrs failed (info {info})")
        M = self.num_pieces
        gq = lam[[6 * i + 5 for i in range(M - 1)]].copy()
        dA = boundary_derivatives(self.c, self.T)
        gT_tot = np.asarray(gT, float).copy()
        for i in range(M):
            if i < M - 1:
                rows = lam[6 * i + 3:6 * i + 9]
                gT_tot[i] -= np.sum(rows * dA[i])
            else:
                rows = lam[6 * M - 3:6 * M]
                gT_tot[i] -= np.sum(rows * dA[i, :3])
        return gq, gT_tot


def propagate_gradient(q, T, head, tail, gc, gT):
    """Compiled path: total gradients (dK/dq (M-1, 3), dK/dT (M,)) of a cost K(c, T) with partials
    gc (6M, 3) and gT (M,) at the trajectory (q, T); also returns c (6M, 3). For tests/tools."""
    T = np.ascontiguousarray(T, dtype=float).reshape(-1)
    q = np.ascontiguousarray(q, dtype=float).reshape(-1, 3)
    M = T.shape[0]
    band = np.zeros((6 * M, 2 * BW + 1))
    c = np.zeros((6 * M, 3))
    if not _nb_solve_coeffs(T, np.ascontiguousarray(head, float), np.ascontiguousarray(tail, float), q, band, c):
        raise ValueError("MINCO system is singular")
    lam = np.array(gc, dtype=float).reshape(6 * M, 3)
    gT_tot = np.array(gT, dtype=float).reshape(M)
    _nb_propagate(band, c, T, lam, gT_tot)
    return c, lam[5:6 * M - 3:6].copy(), gT_tot


# --------------------------------------------------------------------------- objective (seal_planner.core.objective)
def _poly_eval(c, s):
    """p, v, a, jerk (K, 3) of pieces c (K, 6, 3) at local times s (K,)."""
    pw = s[:, None] ** np.arange(6)[None, :]  # (K, 6)
    k = np.arange(6)
    d1 = np.zeros_like(pw)
    d1[:, 1:] = k[1:] * pw[:, :-1]
    d2 = np.zeros_like(pw)
    d2[:, 2:] = (k[2:] * (k[2:] - 1)) * pw[:, :-2]
    d3 = np.zeros_like(pw)
    d3[:, 3:] = (k[3:] * (k[3:] - 1) * (k[3:] - 2)) * pw[:, :-3]
    ev = lambda basis: np.einsum("kn,knd->kd", basis, c)  # noqa: E731
    return ev(pw), ev(d1), ev(d2), ev(d3), (pw, d1, d2)


def sample_penalties_reference(p, v, a, t_abs, dq, pb: ObjectiveProblem):
    """Vectorised penalties at samples: P (K,) weighted sum, gp, gv, ga (K, 3), unweighted terms (K, 4)."""
    K = p.shape[0]
    P = np.zeros(K)
    gp = np.zeros((K, 3))
    gv = np.zeros((K, 3))
    ga = np.zeros((K, 3))
    raw = np.zeros((K, 4))
    if pb.grid is not None:
        dist, grad = trilinear_reference(pb.grid, pb.origin, pb.resolution, p)
        psi = dq + pb.d_s - dist
        on = psi > 0
        raw[on, 0] = psi[on] ** 3
        gp[on] += (-3.0 * pb.lambda_s * psi[on] ** 2)[:, None] * grad[on]
    dr = dq + pb.d_c
    for mu in range(pb.obstacles.shape[0]):
        o = pb.obstacles[mu]
        rel = p - (o[None, 0:3] + t_abs[:, None] * o[None, 3:6])
        dz = rel[:, 2]
        dz = np.where(dz > o[7], dz - o[7], np.where(dz < -o[7], dz + o[7], 0.0))
        vec = np.stack([rel[:, 0], rel[:, 1], dz], axis=1)
        psi = (dr + o[6]) ** 2 - np.sum(vec**2, axis=1)
        on = (psi > 0) & (t_abs <= pb.obstacle_tmax[mu])
        raw[on, 1] += psi[on] ** 3
        gp[on] += (-6.0 * pb.lambda_d * psi[on] ** 2)[:, None] * vec[on]
    vv = np.sum(v**2, axis=1) - pb.v_max**2
    on = vv > 0
    raw[on, 2] = vv[on] ** 3
    gv[on] = (6.0 * pb.lambda_f * vv[on] ** 2)[:, None] * v[on]
    aa = np.sum(a**2, axis=1) - pb.a_max**2
    on = aa > 0
    raw[on, 3] = aa[on] ** 3
    ga[on] = (6.0 * pb.lambda_f * aa[on] ** 2)[:, None] * a[on]
    P = pb.lambda_s * raw[:, 0] + pb.lambda_d * raw[:, 1] + pb.lambda_f * (raw[:, 2] + raw[:, 3])
    return P, gp, gv, ga, raw


def reference_objective(x, pb: ObjectiveProblem):
    """Numpy/scipy reference of :class:`Objective`: (cost, gradient (n,))."""
    x = np.asarray(x, float)
    M = pb.num_pieces
    nq = 3 * (M - 1)
    q, T = pb.unpack(x)
    dT = minco.dtime_dtau(x[nq:], pb.time_map, pb.t_lo, pb.t_hi)
    mc = MincoS3(pb.head, pb.tail)
    c = mc.set(q, T)
    E, gc, gT = mc.energy()
    cost = pb.w_energy * E
    gc = pb.w_energy * gc
    gT = pb.w_energy * gT
    Tsum = float(np.sum(T))
    cost += pb.rho * Tsum
    gT = gT + pb.rho
    kappa = int(math.floor(Tsum / pb.delta))
    partial = 0.5 * (Tsum - kappa * pb.delta)
    knots = np.concatenate([[0.0], np.cumsum(T)])
    k = np.arange(kappa + 1)
    t_abs = k * pb.delta
    # piece of each sample: the same rule as the kernel (t >= knot -> next piece)
    j = np.zeros(kappa + 1, dtype=int)
    for i in range(1, M):
        j[t_abs >= knots[i]] = i
    s = t_abs - knots[j]
    w = np.full(kappa + 1, pb.delta)
    if kappa == 0:
        w[0] = partial
    else:
        w[0] = 0.5 * pb.delta
        w[-1] = 0.5 * pb.delta + partial
    # append the end sample
    j = np.append(j, M - 1)
    s = np.append(s, T[-1])
    t_abs = np.append(t_abs, (kappa + 1) * pb.delta)
    w = np.append(w, partial)
    dq = pb.dq[np.minimum(np.arange(kappa + 2), pb.dq.shape[0] - 1)]
    C = c.reshape(M, 6, 3)[j]
    p, v, a, jk, (b0, b1, b2) = _poly_eval(C, s)
    P, gp, gv, ga, _ = sample_penalties_reference(p, v, a, t_abs, dq, pb)
    cost += float(np.sum(w * P))
    gcs = (np.einsum("kn,kd->knd", b0, w[:, None] * gp) + np.einsum("kn,kd->knd", b1, w[:, None] * gv)
           + np.einsum("kn,kd->knd", b2, w[:, None] * ga))
    gc3 = gc.reshape(M, 6, 3).copy()
    np.add.at(gc3, j, gcs)
    dts = w * (np.sum(gp * v, axis=1) + np.sum(gv * a, axis=1) + np.sum(ga * jk, axis=1))
    # regular samples: d t_local / d T_i = -1 for i < j
    for kk in range(kappa + 1):
        gT[: j[kk]] -= dts[kk]
    gT[M - 1] += dts[-1]  # end sample: local time = T_{M-1}
    gT += 0.5 * (P[kappa] + P[-1])
    gq, gT_tot = mc.propagate(gc3.reshape(-1, 3), gT)
    return cost, np.concatenate([gq.ravel(), gT_tot * dT])


# --------------------------------------------------------------------------- L-BFGS, ESDF, FRS
def two_loop_reference(g, pairs, ys_yy=None) -> np.ndarray:
    """Plain numpy two-loop recursion: d = -H g for pairs [(s, y), ...] oldest first.

    H_0 = (s.y / y.y) I of the newest pair (or ``ys_yy`` = that ratio given explicitly).
    """
    d = -np.asarray(g, float).copy()
    if not pairs:
        return d
    alphas = []
    for s, y in reversed(pairs):
        a = (s @ d) / (y @ s)
        alphas.append(a)
        d = d - a * y
    s_new, y_new = pairs[-1]
    d = d * ((s_new @ y_new) / (y_new @ y_new) if ys_yy is None else ys_yy)
    for (s, y), a in zip(pairs, reversed(alphas)):
        b = (y @ d) / (y @ s)
        d = d + (a - b) * s
    return d


def trilinear_reference(grid, origin, resolution, points):
    """Plain-numpy reference of :func:`trilinear_distance_gradient` over ``points`` (K, 3): (d (K,), g (K, 3))."""
    grid = np.asarray(grid, float)
    points = np.asarray(points, float).reshape(-1, 3)
    n = np.array(grid.shape)
    u = (points - origin) / resolution
    uc = np.clip(u, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(uc).astype(int), np.maximum(n - 2, 0))
    i1 = np.minimum(i0 + 1, n - 1)
    t = uc - i0
    d = np.zeros(len(points))
    g = np.zeros((len(points), 3))
    for corner in range(8):
        bits = [(corner >> a) & 1 for a in range(3)]
        idx = tuple(np.where(bits[a], i1[:, a], i0[:, a]) for a in range(3))
        val = grid[idx]
        w = [np.where(bits[a], t[:, a], 1.0 - t[:, a]) for a in range(3)]
        dw = [np.where(bits[a], 1.0, -1.0) for a in range(3)]
        d += val * w[0] * w[1] * w[2]
        g[:, 0] += val * dw[0] * w[1] * w[2]
        g[:, 1] += val * w[0] * dw[1] * w[2]
        g[:, 2] += val * w[0] * w[1] * dw[2]
    g /= resolution
    g[(u != uc) | (n[None, :] == 1)] = 0.0
    off = (u - uc) * resolution
    out = np.linalg.norm(off, axis=1)
    m = out > 0
    d[m] -= out[m]
    g[m] -= off[m] / out[m, None]
    bad = ~np.all(np.isfinite(points), axis=1)
    d[bad] = np.nan
    g[bad] = np.nan
    return d, g


def expm_taylor(M):
    """exp(M) with the FRS kernel's method (``reachable_set._expm_into``)."""
    M = np.ascontiguousarray(M, dtype=float)
    out, w1, w2 = np.empty_like(M), np.empty_like(M), np.empty_like(M)
    _expm_into(M, out, w1, w2)
    return out
