"""Closed-form properties of the GPIO with a triple pole at ``-lam`` (used by the bound rule and the tests).

Continuous time, one axis, true force ``F`` (N), estimate ``F_hat = z1``. From eq. 24 with
``G1 = 3 lam, G2 = 3 lam^2 m, G3 = lam^3 m``:

* force transfer ``H(s) = F_hat/F = (3 lam^2 s + lam^3) / (s + lam)^3`` (unity DC gain;
  the error ``1 - H = s^2 (s + 3 lam)/(s + lam)^3`` vanishes for constant and ramp forces);
  ``|H(j w)|`` peaks at 1.30 at ``w = lam / sqrt(3)`` and is -3 dB at ``w = 1.64 lam``.
* rate transfer ``F_hat_dot / F_dot = lam^3 / (s + lam)^3`` (positive impulse response, so
  ``|F_hat_dot| <= sup |F_dot|``).
* after a force step the normalised error is ``e(t) = e^{-tau} (1 + tau - tau^2)``,
  ``tau = lam t``: a zero crossing at ``tau = 1.618`` and an overshoot of
  ``5 e^{-3} = 24.9 %`` at ``tau = 3``; within 2 % from ``tau = 7.89`` (:func:`settling_time`).
* lag bound: the error is ``e1 = g * F_dot`` with ``g(t) = e^{-lam t}(1 + lam t - lam^2 t^2)``,
  so ``|e1| <= (LAG_L1 / lam) sup |F_dot|`` with ``LAG_L1 = int |g| lam dt = 2 (phi + phi^2) e^{-phi}``
  = 1.680 (``phi`` = golden ratio), for every force whose rate is bounded (after transients).
* innovation: ``v_meas - v_hat = e1 / (m (s + 3 lam))`` (noise-free), so in steady state
  ``e1 = 3 lam m (v_meas - v_hat)``.
* model error: with nominal mass ``m_n`` and drag ``D_n`` on a vehicle of mass ``m_t`` and
  linear drag ``D_t`` the estimate converges to the *equivalent* force
  (:func:`equivalent_force`) -- the force that makes the nominal model reproduce the true
  acceleration -- not to the aerodynamic force itself.
* measurement noise: :func:`noise_gains` gives the stationary standard deviations of
  ``F_hat``, ``F_hat_dot`` and the innovation per unit standard deviation of white velocity
  noise, for the discretised observer (discrete Lyapunov equation).
"""
from __future__ import annotations

import math

import numpy as np

from .discretization import discretize

GOLDEN = (1.0 + math.sqrt(5.0)) / 2.0
#: ``lam * ||g||_1``: the L1 norm of the force-rate-to-error impulse response times lam.
LAG_L1 = 2.0 * (GOLDEN + GOLDEN ** 2) * math.exp(-GOLDEN)
#: Largest (negative) error after a force step, as a fraction of the step.
STEP_OVERSHOOT = 5.0 * math.exp(-3.0)


def force_transfer(omega, lam: float):
    """``H(j omega)`` (complex, shape of ``omega``) of the force estimate; omega [rad/s]."""
    s = 1j * np.asarray(omega, float)
    return (3.0 * lam ** 2 * s + lam ** 3) / (s + lam) ** 3


def step_error(t, lam: float):
    """Normalised error ``(F - F_hat)/F_step`` at times ``t`` [s] >= 0 after a force step at t = 0."""
    tau = lam * np.asarray(t, float)
    return np.exp(-tau) * (1.0 + tau - tau * tau)


def settling_time(lam: float, tol: float = 0.02) -> float:
    """Time [s] after which the step error stays within ``tol`` (fraction of the step)."""
    from scipy.optimize import brentq

    if not 0.0 < tol < 1.0:
        raise ValueError(f"tol must be in (0, 1), got {tol}")
    if tol >= STEP_OVERSHOOT:  # only the initial positive lobe exceeds tol
        tau = brentq(lambda x: math.exp(-x) * (1 + x - x * x) - tol, 0.0, GOLDEN)
    else:  # for tau > 3 the error rises monotonically from -overshoot to 0
        tau = brentq(lambda x: math.exp(-x) * (1 + x - x * x) + tol, 3.0, 200.0)
    return tau / lam


def equivalent_force(aero_force, acc, vel, R, mass_nominal, mass_true, drag_nominal, drag_true):
    """Force [N, world] the observer converges to under model error.

    ``aero_force`` (..., 3): the true disturbance as the plant defines it relative to its
    own linear drag (``F_aero + R D_t R^T v``); ``acc`` (..., 3) true acceleration [m/s^2];
    ``vel`` (..., 3) [m/s]; ``R`` (..., 3, 3) body->world; drags are the diagonals (3,).
    ``F_eq = F + (m_n - m_t)(a + g e3) + R (D_n - D_t) R^T v``.
    The gravity term uses 9.81 m/s^2.
    """
    g = np.array([0.0, 0.0, 9.81])
    R = np.asarray(R, float)
    dd = np.asarray(drag_nominal, float) - np.asarray(drag_true, float)
    vb = np.einsum("...ji,...j->...i", R, np.asarray(vel, float))
    return (np.asarray(aero_force, float) + (mass_nominal - mass_true) * (np.asarray(acc, float) + g)
            + np.einsum("...ij,...j->...i", R, dd * vb))


def noise_gains(lam: float, mass: float, dt: float, hold: str = "foh") -> dict:
    """Stationary std of the estimates per unit std of white velocity noise (sample period dt).

    Returns ``{"force": N per m/s, "rate": N/s per m/s, "innovation": (m/s) per (m/s),
    "velocity": (m/s) per (m/s)}``. With FOH the sample ``n_k`` enters ``x_k`` directly
    (``x_k = xi_k + Gb n_k``, ``xi`` driven by ``(Phi Gb + Ga - Gb) n_k``); with ZOH it
    enters one sample later.
    """
    from scipy.linalg import solve_discrete_lyapunov

    Phi, Ga, Gb = discretize(lam, mass, dt)
    gv_a, gv_b = Ga[:, 1], Gb[:, 1]
    if hold == "foh":
        drive, direct = Phi @ gv_b + gv_a - gv_b, gv_b
    elif hold == "zoh":
        drive, direct = gv_a, np.zeros(3)
    else:
        raise ValueError(f"hold must be 'foh' or 'zoh', got {hold!r}")
    P = solve_discrete_lyapunov(Phi, np.outer(drive, drive))
    var = np.diag(P) + direct ** 2
    innov = P[0, 0] + (1.0 - direct[0]) ** 2
    return {"velocity": float(math.sqrt(var[0])), "force": float(math.sqrt(var[1])),
            "rate": float(math.sqrt(var[2])), "innovation": float(math.sqrt(innov))}
