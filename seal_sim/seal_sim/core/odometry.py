"""Measured odometry: the true state with white Gaussian noise and a latency of whole ticks.

* position += N(0, position^2 I) [m]; velocity += N(0, velocity^2 I) [m/s, world];
  attitude: q_meas = q_true (x) exp(delta / 2), delta ~ N(0, attitude^2 I) [rad, body];
  body rates += N(0, rates^2 I) [rad/s].
* latency L [s]: the returned sample is the true state of ``floor(L / dt + 1e-9)`` ticks ago,
  stamped with *its own* time (the time it was measured, as a motion-capture or VIO system
  stamps it); until enough history exists the oldest sample is returned.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np
from seal_msgs_py.types import State

from .plant import S_P, S_Q, S_V, S_W, OdometryNoise, fast_state


class OdometryModel:
    """Noise + latency applied to plant state vectors (14,) (see the module docstring)."""

    def __init__(self, noise: OdometryNoise, rng: np.random.Generator):
        self.noise = noise
        self.rng = rng
        self._sig = np.array([noise.position] * 3 + [noise.velocity] * 3 + [noise.attitude] * 3 + [noise.rates] * 3)
        self._noisy = bool(np.any(self._sig > 0))
        self._buf: deque = deque(maxlen=1)

    def reset(self, x: np.ndarray, t: float, dt: float) -> State:
        n = int(math.floor(self.noise.latency / dt + 1e-9)) if dt > 0 else 0
        self._buf = deque(maxlen=n + 1)
        return self.measure(x, t)

    def measure(self, x: np.ndarray, t: float) -> State:
        """Record the true state x (14,) at time t and return the measured :class:`State`."""
        if self._buf.maxlen == 1 and not self._noisy:
            return fast_state(x, t)
        self._buf.append((x.copy(), t))
        xs, ts = self._buf[0]
        if not self._noisy:
            return fast_state(xs, ts)
        e = self._sig * self.rng.standard_normal(12)
        q = xs[S_Q]
        a = e[6:9]
        ang = float(np.linalg.norm(a))
        if ang > 0:
            s = math.sin(ang / 2) / ang
            dq = np.array([a[0] * s, a[1] * s, a[2] * s, math.cos(ang / 2)])
            x1, y1, z1, w1 = q
            x2, y2, z2, w2 = dq
            q = np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                          w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])
        return State(p=xs[S_P] + e[0:3], v=xs[S_V] + e[3:6], q=q, w=xs[S_W] + e[9:12], t=ts)
