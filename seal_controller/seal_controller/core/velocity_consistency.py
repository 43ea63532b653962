"""A velocity that agrees with the position it comes with (the bridge's odometry from PX4).

A flight controller's estimator can report a velocity that is not the derivative of the position it
reports. PX4 v1.14's EKF2 on SIH, flying ``default`` at 3 m/s, did: over the fast part of a flight
``d p / dt - v`` averaged 0.1-0.37 m/s per horizontal axis while the position stayed within ~0.1 m
(std) of SIH's ground truth, and the velocity was 0.2-0.26 m/s off the true velocity. The NMPC
weighs position and velocity errors together, so with such a velocity it settles where the two
balance: a steady 0.2-0.3 m position offset from the reference (``e_p ~ -(k_v / k_p) b`` for a
velocity bias ``b``) that no disturbance estimate removes.

:class:`ConsistentVelocity` keeps the estimator's velocity for its fast content and replaces its slow
part by the position's: ``v_out = v + b`` with ``b`` a first-order low-pass (time constant ``tau``)
of ``(p_k - p_{k-1}) / (t_k - t_{k-1}) - v_k``. On the flight above (``tau`` = 0.5 s) this cut the
velocity's mean error against the truth from [-0.20, -0.26] to [-0.07, -0.03] m/s and its rms from
[0.23, 0.33] to [0.17, 0.16] m/s. With an estimator whose velocity is consistent ``b`` stays near
zero and the output is the input.

A sample with the stamp of the previous one passes with the current correction. A gap in the samples
longer than ``max_gap``, a time that goes back, or a position step that
implies a speed difference above ``max_jump`` (an estimator reset, the ground anchor being set)
restarts the low-pass from zero; ``|b|`` is clipped to ``b_max`` per axis.
"""
from __future__ import annotations

import math

import numpy as np


class ConsistentVelocity:
    """``update(t [s], p (3,) [m], v (3,) [m/s]) -> v (3,) [m/s]``, frame-agnostic (the caller's).

    ``tau`` [s] > 0: low-pass time constant of the correction (0 disables: :meth:`update` returns
    ``v`` unchanged); ``max_gap`` [s], ``max_jump`` [m/s], ``b_max`` [m/s]: see the module text.
    """

    def __init__(self, tau: float, max_gap: float = 0.2, max_jump: float = 3.0, b_max: float = 1.0):
        for name, val in (("tau", tau), ("max_gap", max_gap), ("max_jump", max_jump), ("b_max", b_max)):
            if not (math.isfinite(val) and val >= 0.0):
                raise ValueError(f"ConsistentVelocity: {name} must be a finite number >= 0, got {val!r}")
        self.tau, self.max_gap, self.max_jump, self.b_max = float(tau), float(max_gap), float(max_jump), float(b_max)
        self.bias = np.zeros(3)  #: current correction b (3,) [m/s]
        self.resets = 0  #: restarts after a gap, a jump or a time going back
        self._last: tuple[float, np.ndarray] | None = None

    def reset(self) -> None:
        self.bias[:] = 0.0
        self._last = None

    def update(self, t: float, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        if self.tau <= 0.0:
            return v
        p = np.asarray(p, float)
        last = self._last
        if last is not None and t == last[0]:  # the same sample again (two messages of one estimate)
            return v + self.bias
        self._last = (float(t), p.copy())
        if last is None:
            return v + self.bias
        dt = t - last[0]
        if not (0.0 < dt <= self.max_gap):
            self.bias[:] = 0.0
            self.resets += 1
            return v
        innov = (p - last[1]) / dt - v - self.bias
        if not np.all(np.isfinite(innov)) or float(np.max(np.abs(innov))) > self.max_jump:
            self.bias[:] = 0.0
            self.resets += 1
            return v
        self.bias += min(1.0, dt / self.tau) * innov
        np.clip(self.bias, -self.b_max, self.b_max, out=self.bias)
        return v + self.bias
