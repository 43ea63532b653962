"""MINCO with s = 3 (minimum jerk, quintic pieces): the map ``(q, T) -> c`` and its adjoint.

Paper eqs. 9-11. An ``M``-piece trajectory has coefficients ``c`` (6M, 3):
row ``6 i + k`` is the ``t^k`` coefficient of piece ``i`` (ascending powers, local time
``t in [0, T_i]``, world ENU [m]), exactly ``Trajectory.coeffs.reshape(6M, 3)``.
Given the head and tail states ``head``/``tail`` (3, 3) (rows p [m], v [m/s], a [m/s^2]),
the inner waypoints ``q`` (M-1, 3) [m] and the durations ``T`` (M,) [s], the minimum-jerk
trajectory solves the banded system ``A(T) c = b(q)`` (6M x 6M, 6 sub- and 6
super-diagonals) whose rows are, per piece boundary ``i`` (0-based):

====== ==========================================================================
row    constraint
====== ==========================================================================
0..2   p_0(0) = head p, v_0(0) = head v, a_0(0) = head a
6i+3   jerk_i(T_i) - jerk_{i+1}(0) = 0
6i+4   snap_i(T_i) - snap_{i+1}(0) = 0
6i+5   p_i(T_i) = q_i
6i+6   p_i(T_i) - p_{i+1}(0) = 0
6i+7   v_i(T_i) - v_{i+1}(0) = 0
6i+8   a_i(T_i) - a_{i+1}(0) = 0
6M-3.. p, v, a of the last piece at T_{M-1} = tail
====== ==========================================================================

With this row order the diagonal is never structurally zero and the band LU needs no
pivoting (the same choice as the MINCO reference implementation); the numpy reference
``MincoS3`` (``tests/reference/planner.py``) uses LAPACK ``dgbtrf`` (partial pivoting) instead, so the two
implementations check each other. The factorisation is done once per evaluation and
reused for the adjoint solve ``A^T Lambda = dK/dc``; then

* ``dK/dq_i = Lambda[6i+5]``,
* ``dK/dT_i = dK/dT_i|_c - sum_r Lambda[r] . ((dA/dT_i) c)[r]``, where the only rows of
  ``A`` that depend on ``T_i`` are those of boundary ``i`` (or the tail rows for the last
  piece) and ``(dA/dT_i) c`` there is the next derivative of piece ``i`` at ``T_i``.

Jerk energy per piece (``c_k`` = row of the ``t^k`` coefficient)::

    J_i = 36 c3.c3 T + 144 c3.c4 T^2 + 192 c4.c4 T^3 + 240 c3.c5 T^3 + 720 c4.c5 T^4 + 720 c5.c5 T^5

and ``dJ_i/dT_i`` at fixed ``c`` is ``|jerk_i(T_i)|^2``.

Time variables: the optimiser works on unconstrained ``tau`` mapped to durations by a C^2
diffeomorphism: ``"rational"`` ``T = tau^2/2 + tau + 1`` (tau > 0),
``T = 2 / (tau^2 - 2 tau + 2)`` (tau <= 0), range (0, inf); or ``"bounded"``
``T = lo + (hi - lo) (1 + tau / sqrt(1 + tau^2)) / 2``, range (lo, hi) per piece (C^inf).

The ``_nb_*`` functions are the ``@njit(cache=True)`` kernels the objective compiles into
its single evaluation function; ``MincoS3`` in ``tests/reference/planner.py`` is the plain numpy/scipy reference
the tests compare them with.
"""
from __future__ import annotations

import numpy as np
from numba import njit

BW = 6  #: number of sub- (= super-) diagonals of A(T)
TIME_MAPS = ("rational", "bounded")


# =========================================================================== time diffeomorphism
def time_from_tau(tau, mode: str = "rational", lo=None, hi=None) -> np.ndarray:
    """Durations T [s] from unconstrained variables ``tau`` (any shape); see the module docstring."""
    tau = np.asarray(tau, float)
    if mode == "rational":
        return np.where(tau > 0, 0.5 * tau * tau + tau + 1.0, 2.0 / (tau * tau - 2.0 * tau + 2.0))
    if mode == "bounded":
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        return lo + (hi - lo) * 0.5 * (1.0 + tau / np.sqrt(1.0 + tau * tau))
    raise ValueError(f"unknown time map {mode!r} (choose from {TIME_MAPS})")


def dtime_dtau(tau, mode: str = "rational", lo=None, hi=None) -> np.ndarray:
    """dT/dtau (same shape as tau) of :func:`time_from_tau`."""
    tau = np.asarray(tau, float)
    if mode == "rational":
        den = tau * tau - 2.0 * tau + 2.0
        return np.where(tau > 0, tau + 1.0, 4.0 * (1.0 - tau) / (den * den))
    if mode == "bounded":
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        return (hi - lo) * 0.5 / (1.0 + tau * tau) ** 1.5
    raise ValueError(f"unknown time map {mode!r} (choose from {TIME_MAPS})")


def tau_from_time(T, mode: str = "rational", lo=None, hi=None) -> np.ndarray:
    """Inverse of :func:`time_from_tau`; T must lie in the map's range (ValueError otherwise)."""
    T = np.asarray(T, float)
    if mode == "rational":
        if np.any(~np.isfinite(T)) or np.any(T <= 0):
            raise ValueError("durations must be finite and > 0")
        return np.where(T > 1.0, np.sqrt(np.maximum(2.0 * T - 1.0, 0.0)) - 1.0,
                        1.0 - np.sqrt(np.maximum(2.0 / T - 1.0, 0.0)))
    if mode == "bounded":
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        if np.any(~(T > lo)) or np.any(~(T < hi)):
            raise ValueError("durations must lie strictly inside (lo, hi) for the bounded time map")
        u = 2.0 * (T - lo) / (hi - lo) - 1.0
        return u / np.sqrt(1.0 - u * u)
    raise ValueError(f"unknown time map {mode!r} (choose from {TIME_MAPS})")


@njit(cache=True)
def _nb_time_map(tau, mode, lo, hi, T, dT):
    """In place: T[i] = T(tau[i]), dT[i] = dT/dtau; mode 0 = rational, 1 = bounded."""
    for i in range(tau.shape[0]):
        t = tau[i]
        if mode == 0:
            if t > 0.0:
                T[i] = 0.5 * t * t + t + 1.0
                dT[i] = t + 1.0
            else:
                den = t * t - 2.0 * t + 2.0
                T[i] = 2.0 / den
                dT[i] = 4.0 * (1.0 - t) / (den * den)
        else:
            s = np.sqrt(1.0 + t * t)
            T[i] = lo[i] + (hi[i] - lo[i]) * 0.5 * (1.0 + t / s)
            dT[i] = (hi[i] - lo[i]) * 0.5 / (s * s * s)


# =========================================================================== njit kernels
@njit(cache=True)
def _nb_fill(T, head, tail, q, band, c):
    """Fill the band storage band (6M, 13) of A(T) (A[i, j] at band[i, j - i + 6]) and c = b(q)."""
    M = T.shape[0]
    band[:, :] = 0.0
    c[:, :] = 0.0
    band[0, 6] = 1.0
    band[1, 6] = 1.0
    band[2, 6] = 2.0
    for d in range(3):
        c[0, d] = head[0, d]
        c[1, d] = head[1, d]
        c[2, d] = head[2, d]
    for i in range(M):
        t1 = T[i]
        t2 = t1 * t1
        t3 = t2 * t1
        t4 = t3 * t1
        t5 = t4 * t1
        c0 = 6 * i
        if i < M - 1:
            r = 6 * i
            # A[i, j] -> band[i, j - i + 6]
            band[r + 3, 6] = 6.0
            band[r + 3, 7] = 24.0 * t1
            band[r + 3, 8] = 60.0 * t2
            band[r + 3, 12] = -6.0
            band[r + 4, 6] = 24.0
            band[r + 4, 7] = 120.0 * t1
            band[r + 4, 12] = -24.0
            # row r+5: columns c0..c0+5 -> offsets 1..6
            band[r + 5, 1] = 1.0
            band[r + 5, 2] = t1
            band[r + 5, 3] = t2
            band[r + 5, 4] = t3
            band[r + 5, 5] = t4
            band[r + 5, 6] = t5
            # row r+6: columns c0..c0+5 -> offsets 0..5, c0+6 -> 6
            band[r + 6, 0] = 1.0
            band[r + 6, 1] = t1
            band[r + 6, 2] = t2
            band[r + 6, 3] = t3
            band[r + 6, 4] = t4
            band[r + 6, 5] = t5
            band[r + 6, 6] = -1.0
            # row r+7: columns c0+1..c0+5 -> offsets 0..4, c0+7 -> 6
            band[r + 7, 0] = 1.0
            band[r + 7, 1] = 2.0 * t1
            band[r + 7, 2] = 3.0 * t2
            band[r + 7, 3] = 4.0 * t3
            band[r + 7, 4] = 5.0 * t4
            band[r + 7, 6] = -1.0
            # row r+8: columns c0+2..c0+5 -> offsets 0..3, c0+8 -> 6
            band[r + 8, 0] = 2.0
            band[r + 8, 1] = 6.0 * t1
            band[r + 8, 2] = 12.0 * t2
            band[r + 8, 3] = 20.0 * t3
            band[r + 8, 6] = -2.0
            for d in range(3):
                c[r + 5, d] = q[i, d]
        else:
            r = 6 * M - 3  # rows r, r+1, r+2; columns c0..c0+5 with c0 = r - 3
            band[r, 3] = 1.0
            band[r, 4] = t1
            band[r, 5] = t2
            band[r, 6] = t3
            band[r, 7] = t4
            band[r, 8] = t5
            band[r + 1, 3] = 1.0
            band[r + 1, 4] = 2.0 * t1
            band[r + 1, 5] = 3.0 * t2
            band[r + 1, 6] = 4.0 * t3
            band[r + 1, 7] = 5.0 * t4
            band[r + 2, 3] = 2.0
            band[r + 2, 4] = 6.0 * t1
            band[r + 2, 5] = 12.0 * t2
            band[r + 2, 6] = 20.0 * t3
            for d in range(3):
                c[r, d] = tail[0, d]
                c[r + 1, d] = tail[1, d]
                c[r + 2, d] = tail[2, d]
            _ = c0


@njit(cache=True)
def _nb_band_lu(band, n):
    """In-place LU (no pivoting) of the band matrix; returns False if a pivot is ~0."""
    for k in range(n):
        piv = band[k, 6]
        if not (abs(piv) > 1e-300):
            return False
        iend = min(k + BW + 1, n)
        jend = min(k + BW + 1, n)
        for i in range(k + 1, iend):
            oi = k - i + 6
            lik = band[i, oi]
            if lik != 0.0:
                lik /= piv
                band[i, oi] = lik
                for j in range(k + 1, jend):
                    band[i, j - i + 6] -= lik * band[k, j - k + 6]
    return True


@njit(cache=True)
def _nb_band_solve(band, n, x):
    """Solve (L U) x = rhs in place for x (n, 3)."""
    for i in range(n):
        for j in range(max(0, i - BW), i):
            l_ = band[i, j - i + 6]
            if l_ != 0.0:
                for d in range(3):
                    x[i, d] -= l_ * x[j, d]
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, min(n, i + BW + 1)):
            u_ = band[i, j - i + 6]
            if u_ != 0.0:
                for d in range(3):
                    x[i, d] -= u_ * x[j, d]
        inv = 1.0 / band[i, 6]
        for d in range(3):
            x[i, d] *= inv


@njit(cache=True)
def _nb_band_solve_adj(band, n, x):
    """Solve (L U)^T x = rhs in place for x (n, 3): U^T w = rhs, then L^T x = w."""
    for i in range(n):
        for j in range(max(0, i - BW), i):
            u_ = band[j, i - j + 6]
            if u_ != 0.0:
                for d in range(3):
                    x[i, d] -= u_ * x[j, d]
        inv = 1.0 / band[i, 6]
        for d in range(3):
            x[i, d] *= inv
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, min(n, i + BW + 1)):
            l_ = band[j, i - j + 6]
            if l_ != 0.0:
                for d in range(3):
                    x[i, d] -= l_ * x[j, d]


@njit(cache=True)
def _nb_energy(c, T, w, gc, gT):
    """Add w * jerk energy partials to gc (6M, 3), gT (M,); returns w * energy."""
    M = T.shape[0]
    E = 0.0
    for i in range(M):
        t1 = T[i]
        t2 = t1 * t1
        t3 = t2 * t1
        t4 = t3 * t1
        t5 = t4 * t1
        r = 6 * i
        js = 0.0
        for d in range(3):
            c3 = c[r + 3, d]
            c4 = c[r + 4, d]
            c5 = c[r + 5, d]
            E += (36.0 * c3 * c3 * t1 + 144.0 * c3 * c4 * t2 + 192.0 * c4 * c4 * t3 + 240.0 * c3 * c5 * t3
                  + 720.0 * c4 * c5 * t4 + 720.0 * c5 * c5 * t5)
            gc[r + 3, d] += w * (72.0 * c3 * t1 + 144.0 * c4 * t2 + 240.0 * c5 * t3)
            gc[r + 4, d] += w * (144.0 * c3 * t2 + 384.0 * c4 * t3 + 720.0 * c5 * t4)
            gc[r + 5, d] += w * (240.0 * c3 * t3 + 720.0 * c4 * t4 + 1440.0 * c5 * t5)
            je = 6.0 * c3 + 24.0 * c4 * t1 + 60.0 * c5 * t2
            js += je * je
        gT[i] += w * js
    return w * E


@njit(cache=True)
def _nb_propagate(band, c, T, lam, gT):
    """Adjoint: lam (6M, 3) holds dK/dc on entry and Lambda = A^-T dK/dc on exit; gT (M,) gets
    the -Lambda . (dA/dT_i) c terms. dK/dq_i is then lam[6i+5]."""
    M = T.shape[0]
    n = 6 * M
    _nb_band_solve_adj(band, n, lam)
    for i in range(M):
        t1 = T[i]
        t2 = t1 * t1
        t3 = t2 * t1
        t4 = t3 * t1
        r = 6 * i
        acc_sum = 0.0
        for d in range(3):
            c1 = c[r + 1, d]
            c2 = c[r + 2, d]
            c3 = c[r + 3, d]
            c4 = c[r + 4, d]
            c5 = c[r + 5, d]
            vel = c1 + 2.0 * c2 * t1 + 3.0 * c3 * t2 + 4.0 * c4 * t3 + 5.0 * c5 * t4
            acc = 2.0 * c2 + 6.0 * c3 * t1 + 12.0 * c4 * t2 + 20.0 * c5 * t3
            jerk = 6.0 * c3 + 24.0 * c4 * t1 + 60.0 * c5 * t2
            if i < M - 1:
                snap = 24.0 * c4 + 120.0 * c5 * t1
                crackle = 120.0 * c5
                acc_sum += (lam[r + 3, d] * snap + lam[r + 4, d] * crackle + lam[r + 5, d] * vel
                            + lam[r + 6, d] * vel + lam[r + 7, d] * acc + lam[r + 8, d] * jerk)
            else:
                acc_sum += lam[n - 3, d] * vel + lam[n - 2, d] * acc + lam[n - 1, d] * jerk
        gT[i] -= acc_sum


@njit(cache=True)
def _nb_solve_coeffs(T, head, tail, q, band, c):
    """Fill, factor and solve: c (6M, 3) on exit, band holds the LU. Returns False if singular."""
    _nb_fill(T, head, tail, q, band, c)
    n = 6 * T.shape[0]
    if not _nb_band_lu(band, n):
        return False
    _nb_band_solve(band, n, c)
    return True


def solve_coeffs(q, T, head, tail) -> np.ndarray:
    """Coefficients c (6M, 3) from the njit band solver (convenience wrapper; no pivoting)."""
    T = np.ascontiguousarray(T, dtype=float).reshape(-1)
    q = np.ascontiguousarray(q, dtype=float).reshape(-1, 3)
    M = T.shape[0]
    if q.shape[0] != M - 1:
        raise ValueError(f"need M-1 = {M - 1} inner waypoints, got {q.shape[0]}")
    band = np.zeros((6 * M, 2 * BW + 1))
    c = np.zeros((6 * M, 3))
    if not _nb_solve_coeffs(T, np.ascontiguousarray(head, float), np.ascontiguousarray(tail, float), q, band, c):
        raise ValueError("MINCO system is singular")
    return c
