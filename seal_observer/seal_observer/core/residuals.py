"""Windowed residual statistics of the observer and the rule that turns them into ``b_bar``.

Statistics (per world axis, over the samples of the last ``window`` seconds, exact, in a
preallocated ring buffer) -- the rows of :attr:`ResidualStats.stats` (5, 3):

    MEAN_INNOV  mean of the innovation  e = v_meas - v_hat        [m/s]
    RMS_INNOV   RMS of the innovation                             [m/s]
    MAX_INNOV   max |e|                                           [m/s]
    RMS_RATE    RMS of F_hat_dot                                  [N/s]
    MAX_RATE    max |F_hat_dot|                                   [N/s]

Bound rule (:func:`bound_into`; the planner's reachable set uses it, seal_planner/README.md), per axis i, on the
*uncompensated* disturbance ``|F_i - F_hat_i|`` that the planner's reachable set assumes:

    b_i = b_floor                                  floor (numerical / unmodelled residue)
        + frac * |F_hat_i|                         the wind force changes along the plan, model error
        + (LAG_L1 / lam) * MAX_RATE_i              observer lag: |e1| <= 1.68/lam sup|F_dot| (theory.py)
        + 3 lam m * |MEAN_INNOV_i|                 steady residual: e1 = 3 lam m e in steady state
        + k_sigma * rho * RMS_INNOV_i              estimate noise: rho = std(F_hat)/std(e) for white
                                                   velocity noise (theory.noise_gains at the mean dt)
    b_i = min(max(b_i, b_warmup if not settled else 0), b_cap)

Every term is >= 0 and finite, so ``b_bar`` is a valid ``Disturbance.bound``.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .theory import LAG_L1

MEAN_INNOV, RMS_INNOV, MAX_INNOV, RMS_RATE, MAX_RATE = range(5)
STAT_NAMES = ("mean_innovation", "rms_innovation", "max_innovation", "rms_rate", "max_rate")


@njit(cache=True)
def _push_and_reduce(buf_t, buf_e, buf_r, meta, t, e, r, window, out):
    """Append sample (t, e (3,), r (3,)) and write the window statistics into out (5, 3).

    meta = [head, count] (int64). Returns the number of samples in the window.
    """
    cap = buf_t.shape[0]
    head = meta[0]
    buf_t[head] = t
    for i in range(3):
        buf_e[head, i] = e[i]
        buf_r[head, i] = r[i]
    meta[0] = (head + 1) % cap
    if meta[1] < cap:
        meta[1] += 1
    for k in range(5):
        for i in range(3):
            out[k, i] = 0.0
    n = 0
    idx = head
    t_min = t - window
    for _ in range(meta[1]):
        if buf_t[idx] < t_min:
            break
        for i in range(3):
            ei = buf_e[idx, i]
            ri = buf_r[idx, i]
            out[0, i] += ei
            out[1, i] += ei * ei
            if abs(ei) > out[2, i]:
                out[2, i] = abs(ei)
            out[3, i] += ri * ri
            if abs(ri) > out[4, i]:
                out[4, i] = abs(ri)
        n += 1
        idx = idx - 1 if idx > 0 else cap - 1
    for i in range(3):
        out[0, i] /= n
        out[1, i] = np.sqrt(out[1, i] / n)
        out[3, i] = np.sqrt(out[3, i] / n)
    return n


class ResidualStats:
    """Exact sliding-window statistics of the innovation and of ``F_hat_dot`` (module docstring).

    window [s]; capacity: ring-buffer size (if the window holds more samples, only the
    newest ``capacity`` count). No allocation per sample.
    """

    def __init__(self, window: float, capacity: int = 1024):
        if not window > 0:
            raise ValueError(f"window must be > 0 s, got {window}")
        self.window = float(window)
        self._t = np.zeros(int(capacity))
        self._e = np.zeros((int(capacity), 3))
        self._r = np.zeros((int(capacity), 3))
        self._meta = np.zeros(2, dtype=np.int64)
        self.stats = np.zeros((5, 3))
        self.count = 0

    def clear(self):
        self._meta[:] = 0
        self.stats[:] = 0.0
        self.count = 0

    def push(self, t: float, innovation: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """Add a sample at time t [s] (non-decreasing); returns :attr:`stats` (5, 3)."""
        self.count = _push_and_reduce(self._t, self._e, self._r, self._meta, t, innovation, rate,
                                      self.window, self.stats)
        return self.stats

    def as_dict(self) -> dict:
        return {name: self.stats[k].tolist() for k, name in enumerate(STAT_NAMES)}


@njit(cache=True)
def bound_into(force, stats, lam, mass, noise_ratio, floor, fraction, sigma, cap, warmup, out):
    """The bound rule (module docstring) writing ``out`` (3,) [N]; ``warmup < 0`` = settled."""
    lag = LAG_L1 / lam
    resid = 3.0 * lam * mass
    for i in range(3):
        b = (floor + fraction * abs(force[i]) + lag * stats[MAX_RATE, i] + resid * abs(stats[MEAN_INNOV, i])
             + sigma * noise_ratio * stats[RMS_INNOV, i])
        if warmup >= 0.0 and b < warmup:
            b = warmup
        out[i] = min(b, cap)
