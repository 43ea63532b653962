"""Exact discretisation of the per-axis GPIO (paper eq. 24) for an arbitrary sample period.

Per world axis the observer is the linear system

    x = [v_hat (m/s), z1 = F_hat (N), z2 = F_hat_dot (N/s)]
    x_dot = A x + B u,   u = [a_m (m/s^2), v_meas (m/s)]

    A = [[-G1, 1/m, 0],      B = [[1, G1],
         [-G2,  0,  1],           [0, G2],
         [-G3,  0,  0]]           [0, G3]]

where ``a_m = (R e3 T - R D R^T v_meas)/m - g e3`` is the nominal model's acceleration
without disturbance. With ``G1 = 3 lam, G2 = 3 lam^2 m, G3 = lam^3 m`` the characteristic
polynomial of A is ``(s + lam)^3`` (a triple pole), so ``N = A + lam I`` is nilpotent
(``N^3 = 0``, Cayley-Hamilton) and everything has a closed form:

    e^{A s} = e^{-lam s} (I + N s + N^2 s^2 / 2)
    Phi = e^{A h}
    Ga  = int_0^h e^{A s} ds B                        = (I0 I + I1 N + I2 N^2/2) B
    Gb  = int_0^h e^{A s} (h - s)/h ds B = Ga - (I1 I + I2 N + I3 N^2/2) B / h
    I_k = int_0^h s^k e^{-lam s} ds

so that, for inputs varying linearly over the sample (first-order hold, FOH),
``x_{k+1} = Phi x_k + Ga u_k + Gb (u_{k+1} - u_k)`` exactly; zero-order hold (ZOH)
drops the ``Gb`` term. The moments use a power series for ``lam h < 1`` (no cancellation
at tiny steps) and the incomplete-gamma closed form otherwise, so the result is exact to
rounding for any ``h > 0`` (from microseconds to seconds; ``Phi -> 0`` for long gaps and
the discrete observer stays stable for every ``lam h``: its eigenvalue is ``e^{-lam h}``).

:func:`discretize_into` is the numba kernel used per sample (the tests check it against
``scipy.linalg.expm`` of the augmented matrix, ``tests/reference/observer.py``).
"""
from __future__ import annotations

import numpy as np
from numba import njit


def gains(lam: float, mass: float) -> tuple[float, float, float]:
    """Observer gains ``(G1 [1/s], G2 [N s/m = kg/s^2 * s], G3 [kg/s^3])`` for a triple pole at ``-lam``."""
    return 3.0 * lam, 3.0 * lam * lam * mass, lam ** 3 * mass


def continuous_matrices(lam: float, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A (3, 3), B (3, 2))`` of the per-axis observer (module docstring)."""
    g1, g2, g3 = gains(lam, mass)
    A = np.array([[-g1, 1.0 / mass, 0.0], [-g2, 0.0, 1.0], [-g3, 0.0, 0.0]])
    B = np.array([[1.0, g1], [0.0, g2], [0.0, g3]])
    return A, B


@njit(cache=True)
def _moments(lam, h, out):
    """``out[k] = int_0^h s^k e^{-lam s} ds`` for k = 0..3 (exact to rounding for any lam h >= 0)."""
    x = lam * h
    if x < 1.0:
        # I_k = h^{k+1} sum_n (-x)^n / (n! (n + k + 1)); 24 terms: x^24/24! < 1e-23
        for k in range(4):
            term = 1.0
            acc = 0.0
            for n in range(24):
                acc += term / (n + k + 1)
                term *= -x / (n + 1)
            out[k] = acc * h ** (k + 1)
    else:
        ex = np.exp(-x)
        fact = 1.0  # k!
        partial = 0.0  # sum_{j<=k} x^j / j!
        xj = 1.0
        for k in range(4):
            if k > 0:
                fact *= k
                xj *= x / k
            partial += xj
            out[k] = fact / lam ** (k + 1) * (1.0 - ex * partial)


@njit(cache=True)
def discretize_into(lam, mass, h, Phi, Ga, Gb):
    """Closed-form ``Phi (3, 3), Ga (3, 2), Gb (3, 2)`` for sample period ``h`` [s], written in place."""
    g1 = 3.0 * lam
    g2 = 3.0 * lam * lam * mass
    g3 = lam * lam * lam * mass
    # N = A + lam I
    N = np.empty((3, 3))
    N[0, 0] = -g1 + lam
    N[0, 1] = 1.0 / mass
    N[0, 2] = 0.0
    N[1, 0] = -g2
    N[1, 1] = lam
    N[1, 2] = 1.0
    N[2, 0] = -g3
    N[2, 1] = 0.0
    N[2, 2] = lam
    N2 = N @ N
    B = np.empty((3, 2))
    B[0, 0] = 1.0
    B[1, 0] = 0.0
    B[2, 0] = 0.0
    B[0, 1] = g1
    B[1, 1] = g2
    B[2, 1] = g3
    mom = np.empty(4)
    _moments(lam, h, mom)
    e = np.exp(-lam * h)
    S0 = np.empty((3, 3))
    S1 = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            eye = 1.0 if i == j else 0.0
            Phi[i, j] = e * (eye + N[i, j] * h + 0.5 * N2[i, j] * h * h)
            S0[i, j] = mom[0] * eye + mom[1] * N[i, j] + 0.5 * mom[2] * N2[i, j]
            S1[i, j] = (mom[1] * eye + mom[2] * N[i, j] + 0.5 * mom[3] * N2[i, j]) / h
    for i in range(3):
        for j in range(2):
            a = 0.0
            b = 0.0
            for k in range(3):
                a += S0[i, k] * B[k, j]
                b += S1[i, k] * B[k, j]
            Ga[i, j] = a
            Gb[i, j] = a - b


def discretize(lam: float, mass: float, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Phi, Ga, Gb)`` for period ``h`` [s] > 0 (closed form; see the module docstring)."""
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"sample period must be finite and > 0, got {h}")
    Phi, Ga, Gb = np.empty((3, 3)), np.empty((3, 2)), np.empty((3, 2))
    discretize_into(float(lam), float(mass), float(h), Phi, Ga, Gb)
    return Phi, Ga, Gb
