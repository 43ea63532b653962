"""Piecewise-polynomial trajectory (the planner's output, the controller's reference).

A :class:`Trajectory` of ``M`` pieces holds ``durations`` (M,) [s] and ``coeffs``
(M, n+1, 3): piece ``i`` is ``p_i(tau) = sum_k coeffs[i, k] tau^k`` for local time
``tau`` in ``[0, durations[i]]`` (ascending powers, the paper's ``beta(t)``), in the world
frame ENU [m]. ``t0`` is the absolute start time [s] (node clock). Yaw is either a constant
[rad] or its own piecewise polynomial ``yaw_coeffs`` (M, k+1).

Evaluation clamps the query time to ``[t0, t_end]``: before the start it returns the start
state, after the end the end state (SEAL's planner ends trajectories at rest, so the
reference then holds the goal).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _poly_derivative_coeffs(coeffs: np.ndarray, order: int) -> np.ndarray:
    """Coefficients (..., n+1-order, d) of the ``order``-th derivative of ascending-power polys."""
    c = coeffs
    for _ in range(order):
        n = c.shape[-2]
        if n <= 1:
            return np.zeros(c.shape[:-2] + (1,) + c.shape[-1:])
        k = np.arange(1, n, dtype=float)
        c = c[..., 1:, :] * k[:, None]
    return c


def _horner(c: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Evaluate ascending-power polys c (K, n+1, d) at tau (K,) -> (K, d)."""
    out = np.zeros((tau.shape[0], c.shape[-1]))
    for k in range(c.shape[-2] - 1, -1, -1):
        out = out * tau[:, None] + c[:, k, :]
    return out


@dataclass
class Trajectory:
    """Piecewise polynomial in time; see the module docstring for shapes and frames."""

    durations: np.ndarray
    coeffs: np.ndarray
    t0: float = 0.0
    yaw: float = 0.0
    yaw_coeffs: np.ndarray | None = None
    frame_id: str = "world"
    knots: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.durations = np.atleast_1d(np.asarray(self.durations, dtype=float))
        self.coeffs = np.asarray(self.coeffs, dtype=float)
        M = self.durations.shape[0]
        if self.durations.ndim != 1 or M == 0:
            raise ValueError("durations must be a non-empty 1-D array")
        if self.coeffs.ndim != 3 or self.coeffs.shape[0] != M or self.coeffs.shape[2] != 3:
            raise ValueError(f"coeffs must have shape (M={M}, n+1, 3), got {self.coeffs.shape}")
        if not np.all(np.isfinite(self.durations)) or np.any(self.durations <= 0.0):
            raise ValueError("durations must be finite and > 0")
        if not np.all(np.isfinite(self.coeffs)):
            raise ValueError("coeffs must be finite")
        if not np.isfinite(self.t0):
            raise ValueError("t0 must be finite")
        self.t0 = float(self.t0)
        self.yaw = float(self.yaw)
        if not np.isfinite(self.yaw):
            raise ValueError("yaw must be finite")
        if self.yaw_coeffs is not None:
            self.yaw_coeffs = np.asarray(self.yaw_coeffs, dtype=float)
            if self.yaw_coeffs.ndim != 2 or self.yaw_coeffs.shape[0] != M or not np.all(np.isfinite(self.yaw_coeffs)):
                raise ValueError(f"yaw_coeffs must be finite with shape (M={M}, k+1)")
        self.knots = np.concatenate([[0.0], np.cumsum(self.durations)])

    # ------------------------------------------------------------------ properties
    @property
    def num_pieces(self) -> int:
        return int(self.durations.shape[0])

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return float(self.knots[-1])

    @property
    def t_end(self) -> float:
        """Absolute end time [s]."""
        return self.t0 + self.duration

    def is_finished(self, t: float) -> bool:
        return t >= self.t_end

    # ------------------------------------------------------------------ evaluation
    def _locate(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        rel = np.clip(t - self.t0, 0.0, self.duration)
        idx = np.clip(np.searchsorted(self.knots, rel, side="right") - 1, 0, self.num_pieces - 1)
        tau = rel - self.knots[idx]
        return idx, tau

    def derivative(self, t, order: int = 0) -> np.ndarray:
        """``order``-th time derivative of the position at absolute times ``t``.

        t: scalar or (K,) [s]. Returns (3,) for a scalar t, else (K, 3); units m/s^order.
        """
        scalar = np.ndim(t) == 0
        idx, tau = self._locate(t)
        c = _poly_derivative_coeffs(self.coeffs, order)[idx]
        out = _horner(c, tau)
        return out[0] if scalar else out

    def position(self, t):
        return self.derivative(t, 0)

    def velocity(self, t):
        return self.derivative(t, 1)

    def acceleration(self, t):
        return self.derivative(t, 2)

    def jerk(self, t):
        return self.derivative(t, 3)

    def snap(self, t):
        return self.derivative(t, 4)

    def yaw_at(self, t, order: int = 0):
        """Yaw [rad] (order 0) or its ``order``-th derivative at absolute times ``t``."""
        scalar = np.ndim(t) == 0
        if self.yaw_coeffs is None:
            n = np.atleast_1d(np.asarray(t, dtype=float)).shape[0]
            out = np.full(n, self.yaw if order == 0 else 0.0)
        else:
            idx, tau = self._locate(t)
            c = _poly_derivative_coeffs(self.yaw_coeffs[:, :, None], order)[idx]
            out = _horner(c, tau)[:, 0]
        return float(out[0]) if scalar else out

    def sample_times(self, dt: float) -> np.ndarray:
        """Absolute times about every ``dt`` [s] from t0 to t_end including every piece boundary (sorted;
        uniform samples closer than dt/4 to a boundary are dropped)."""
        if not dt > 0:
            raise ValueError("dt must be > 0")
        n = int(np.floor(self.duration / dt + 1e-9))
        uniform = np.arange(n + 1) * dt
        # drop uniform samples within dt/4 of a knot: tiny intervals make Hermite rebuilds ill-conditioned
        near = np.min(np.abs(uniform[:, None] - self.knots[None, :]), axis=1) < 0.25 * dt
        return self.t0 + np.union1d(uniform[~near], self.knots)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_hermite(cls, times, p, v, a, yaw=None, yaw_rate=None, frame_id: str = "world") -> Trajectory:
        """Quintic Hermite interpolation through samples, continuous in p, v and a.

        times: (K,) strictly increasing absolute times [s], K >= 2; p, v, a: (K, 3).
        yaw, yaw_rate: optional (K,) [rad, rad/s]; yaw is unwrapped and interpolated by
        cubic Hermite pieces. Exact for a quintic polynomial whose knots are among ``times``.
        """
        times = np.asarray(times, float)
        p, v, a = (np.asarray(x, float).reshape(-1, 3) for x in (p, v, a))
        K = times.shape[0]
        if K < 2 or p.shape[0] != K or v.shape[0] != K or a.shape[0] != K:
            raise ValueError("need >= 2 samples with matching p, v, a of shape (K, 3)")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            raise ValueError("trajectory samples must be finite")
        h = np.diff(times)
        if np.any(h <= 0.0):
            raise ValueError("sample times must be strictly increasing")
        H = h[:, None]
        p0, p1, v0, v1, a0, a1 = p[:-1], p[1:], v[:-1], v[1:], a[:-1], a[1:]
        c = np.zeros((K - 1, 6, 3))
        c[:, 0], c[:, 1], c[:, 2] = p0, v0, a0 / 2.0
        c[:, 3] = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * H - (3 * a0 - a1) * H**2) / (2 * H**3)
        c[:, 4] = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * H + (3 * a0 - 2 * a1) * H**2) / (2 * H**4)
        c[:, 5] = (12 * (p1 - p0) - 6 * (v1 + v0) * H - (a0 - a1) * H**2) / (2 * H**5)
        yc = None
        y0 = 0.0
        if yaw is not None:
            y = np.unwrap(np.asarray(yaw, float))
            yr = np.zeros(K) if yaw_rate is None else np.asarray(yaw_rate, float)
            if y.shape != (K,) or yr.shape != (K,) or not (np.all(np.isfinite(y)) and np.all(np.isfinite(yr))):
                raise ValueError("yaw and yaw_rate must be finite with shape (K,)")
            d = y[1:] - y[:-1]
            yc = np.stack([y[:-1], yr[:-1], (3 * d - (2 * yr[:-1] + yr[1:]) * h) / h**2,
                           (-2 * d + (yr[:-1] + yr[1:]) * h) / h**3], axis=1)
            y0 = float(y[0])
        return cls(durations=h, coeffs=c, t0=float(times[0]), yaw=y0, yaw_coeffs=yc, frame_id=frame_id)

    @classmethod
    def hold(cls, position, t0: float, yaw: float = 0.0, duration: float = 1.0) -> Trajectory:
        """A trajectory that stays at ``position`` (3,) [m] from ``t0`` (holds forever when clamped)."""
        c = np.zeros((1, 6, 3))
        c[0, 0] = np.asarray(position, float)
        return cls(durations=[duration], coeffs=c, t0=t0, yaw=yaw)
