"""References for seal_observer's kernels: discretisation by expm, one propagation, window statistics, b_bar.

Each restates in plain numpy/scipy what a compiled kernel of ``seal_observer.core`` computes
(the module named in each docstring documents the mathematics).
"""
from __future__ import annotations

import numpy as np
from seal_msgs_py.frames import rot_to_euler
from seal_msgs_py.vehicle import VehicleParams, nominal_dynamics
from seal_observer.core.config import ObserverConfig
from seal_observer.core.discretization import continuous_matrices
from seal_observer.core.residuals import MAX_RATE, MEAN_INNOV, RMS_INNOV
from seal_observer.core.theory import LAG_L1


def discretize_expm(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Phi, Ga, Gb)`` of ``seal_observer.core.discretization`` from the matrix exponential of the augmented system.

    ``expm([[A, B, 0], [0, 0, I/h], [0, 0, 0]] h) = [[Phi, Ga, Gb], [0, I, I], [0, 0, I]]``.
    """
    from scipy.linalg import expm

    n, p = B.shape
    M = np.zeros((n + 2 * p, n + 2 * p))
    M[:n, :n] = A
    M[:n, n:n + p] = B
    M[n:n + p, n + p:] = np.eye(p) / h
    E = expm(M * h)
    return E[:n, :n].copy(), E[:n, n:n + p].copy(), E[:n, n + p:].copy()


def step_reference(X, u_prev, t_prev, t, v, R, thrust, vp: VehicleParams, cfg: ObserverConfig):
    """One accepted propagation of ``Gpio`` (``seal_observer.core.gpio``): ``(X_new (3, 3), u_now (2, 3))``.

    Uses :func:`seal_msgs_py.vehicle.nominal_dynamics` (F = 0) for the model acceleration and
    :func:`discretize_expm` for the discretisation.
    """
    x9 = np.concatenate([np.zeros(3), v, rot_to_euler(R)])
    a_m = nominal_dynamics(x9, np.array([thrust, 0.0, 0.0, 0.0]), np.zeros(3), vp)[3:6]
    u_now = np.stack([a_m, np.asarray(v, float)])
    A, B = continuous_matrices(cfg.bandwidth, vp.mass)
    Phi, Ga, Gb = discretize_expm(A, B, t - t_prev)
    Xn = Phi @ X + Ga @ u_prev
    if cfg.input_hold == "foh":
        Xn = Xn + Gb @ (u_now - u_prev)
    Xn[1] = np.clip(Xn[1], -cfg.force_limit, cfg.force_limit)
    Xn[2] = np.clip(Xn[2], -cfg.force_rate_limit, cfg.force_rate_limit)
    return Xn, u_now


def window_stats_reference(t, innov, rate, window: float, capacity: int | None = None) -> np.ndarray:
    """Statistics (5, 3) of ``ResidualStats`` for the last of the samples ``t`` (n,), ``innov`` (n, 3), ``rate`` (n, 3)."""
    t, innov, rate = np.asarray(t, float), np.asarray(innov, float), np.asarray(rate, float)
    keep = t >= t[-1] - window
    if capacity is not None:
        keep &= np.arange(t.size) >= t.size - capacity
    e, r = innov[keep], rate[keep]
    return np.stack([e.mean(0), np.sqrt((e ** 2).mean(0)), np.abs(e).max(0),
                     np.sqrt((r ** 2).mean(0)), np.abs(r).max(0)])


def disturbance_bound(force, stats, *, lam: float, mass: float, noise_ratio: float, floor: float,
                      fraction: float, sigma: float, cap: float, warmup: float | None) -> np.ndarray:
    """The b_bar rule of ``seal_observer.core.residuals`` (its ``bound_into``), (3,) [N]; ``warmup`` None once settled."""
    force = np.asarray(force, float)
    b = (floor + fraction * np.abs(force) + (LAG_L1 / lam) * stats[MAX_RATE]
         + 3.0 * lam * mass * np.abs(stats[MEAN_INNOV]) + sigma * noise_ratio * stats[RMS_INNOV])
    if warmup is not None:
        b = np.maximum(b, warmup)
    return np.minimum(b, cap)
