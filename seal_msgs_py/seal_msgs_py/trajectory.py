"""Piecewise-polynomial trajectory (the planner's output, the controller's reference).

A :class:`Trajectory` of ``M`` pieces holds ``durations`` (M,) [s] and ``coeffs``
(M, n+1, 3): piece ``i`` is ``p_i(tau) = sum_k coeffs[i, k] tau^k`` for local time
``tau`` in ``[0, durations[i]]`` (ascending powers, the paper's ``beta(t)``), in the world
frame ENU [m]. ``t0`` is the absolute start time [s] (node clock). Yaw is either a constant
[rad] or its own piecewise polynomial ``yaw_coeffs`` (M, k+1).

Evaluation clamps the query time to ``[t0, t_end]``: before the start it returns the start
state, after the end the end state (SEAL's planner ends trajectories at rest, so the
reference then holds the goal).

:meth:`Trajectory.sample` evaluates several position derivative orders and yaw derivative
orders at the same times in one call of the numba ``@njit(cache=True)`` kernel
:func:`_nb_sample` (one loop over the times: the piece is located once per time, then one
Horner loop per order, the derivative factors applied on the fly, no coefficient cache);
:meth:`Trajectory.derivative`, :meth:`Trajectory.yaw_at` and the named derivatives go through it.
Measured on the shared 2-core machine (hence ranges), 250 pieces, 113 sorted times: 11-20 us
for p, v, a, jerk, yaw and yaw rate together (250 times: 24-44 us), against 320-540 us for
six separate numpy calls (55-100 us each, mostly recomputing the derivative coefficients of
every piece); one scalar ``derivative`` 4-7 us (55-100 us in numpy). The numpy
evaluation (:func:`_poly_derivative_coeffs`, :func:`_horner`) stays as ``backend="numpy"``,
the reference the tests compare the kernel with (equal to the last bit: the same operations
in the same order; the tests allow 1e-12).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numba import njit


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


# --------------------------------------------------------------------------- compiled evaluation
@njit(cache=True)
def _nb_sample(knots, t0, times, coeffs, orders, out, yaw_coeffs, yaw_orders, yaw_out):
    """Fill ``out`` (L, K, 3) and ``yaw_out`` (Ly, K) with derivatives at absolute ``times`` (K,) [s].

    knots (M+1,) piece start times from 0 [s] (``Trajectory.knots``), t0 [s]; coeffs (M, n+1, 3)
    and yaw_coeffs (M, k+1) ascending powers; orders (L,), yaw_orders (Ly,) int64 >= 0
    (``yaw_orders`` empty when the yaw is constant: ``yaw_coeffs`` is then not read).
    Each time is clamped to ``[0, knots[M]]`` after ``t0`` and located as
    ``clip(searchsorted(knots, rel, "right") - 1, 0, M - 1)`` (a NaN time: the last piece, as numpy):
    the previous time's piece or the next one if it holds the time (sorted times, the usual
    case), else by bisection.
    Per coefficient the operations of the numpy reference: ``c[k] * k * (k-1) * ...`` (one factor
    per differentiation, left to right, as :func:`_poly_derivative_coeffs`), then Horner from the
    top starting at 0 (as :func:`_horner`; an order above the degree is the zero polynomial,
    evaluated), so the results agree bit for bit.
    """
    M = knots.shape[0] - 1
    dur = knots[M]
    n1 = coeffs.shape[1]
    ny1 = yaw_coeffs.shape[1]
    i = 0
    for j in range(times.shape[0]):
        rel = times[j] - t0
        if rel < 0.0:
            rel = 0.0
        elif rel > dur:
            rel = dur
        if rel != rel:
            i = M - 1
        elif knots[i] <= rel and (i == M - 1 or rel < knots[i + 1]):
            pass  # same piece as the previous time (sorted times: no search)
        elif i < M - 2 and knots[i + 1] <= rel and rel < knots[i + 2]:
            i += 1  # the next piece
        else:
            lo, hi = 0, M + 1  # first knot > rel
            while lo < hi:
                mid = (lo + hi) >> 1
                if knots[mid] <= rel:
                    lo = mid + 1
                else:
                    hi = mid
            i = min(max(lo - 1, 0), M - 1)
        tau = rel - knots[i]
        for l in range(orders.shape[0]):
            r = orders[l]
            x = y = z = 0.0  # the three axes side by side: independent Horner chains overlap
            if r >= n1:
                x, y, z = x * tau, y * tau, z * tau
            for k in range(n1 - 1, r - 1, -1):
                cx, cy, cz = coeffs[i, k, 0], coeffs[i, k, 1], coeffs[i, k, 2]
                for m in range(r):
                    f = float(k - m)
                    cx, cy, cz = cx * f, cy * f, cz * f
                x, y, z = x * tau + cx, y * tau + cy, z * tau + cz
            out[l, j, 0], out[l, j, 1], out[l, j, 2] = x, y, z
        for l in range(yaw_orders.shape[0]):
            r = yaw_orders[l]
            acc = 0.0
            if r >= ny1:
                acc = acc * tau
            for k in range(ny1 - 1, r - 1, -1):
                c = yaw_coeffs[i, k]
                for m in range(r):
                    c *= float(k - m)
                acc = acc * tau + c
            yaw_out[l, j] = acc


@lru_cache(maxsize=64)
def _order_array(orders: tuple) -> np.ndarray:
    """Validated derivative orders as a read-only int64 (L,) array (cached per tuple)."""
    o = np.array(orders, dtype=np.int64).reshape(-1)
    if len(orders) != o.shape[0] or any(int(x) != x or x < 0 for x in orders):
        raise ValueError(f"derivative orders must be integers >= 0, got {orders!r}")
    o.flags.writeable = False
    return o


def _kernel_array(a) -> np.ndarray:
    """``a`` as a writeable C-contiguous float64 array (a copy only if it is not one already): the one
    layout :func:`_nb_sample` is compiled for (another layout or a read-only array would compile again)."""
    a = np.ascontiguousarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()


_NO_ORDERS = _order_array(())
_NO_YAW_COEFFS = np.zeros((1, 1))  #: stands in for yaw_coeffs when the yaw is constant (not read)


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
        self.coeffs = _kernel_array(self.coeffs)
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
            self.yaw_coeffs = _kernel_array(self.yaw_coeffs)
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
    def sample(self, t, orders=(0, 1, 2, 3), yaw_orders=(0, 1), backend: str = "numba"):
        """Position derivatives of several ``orders`` and yaw derivatives of ``yaw_orders`` at the same times.

        t: scalar or (K,) absolute times [s], clamped to ``[t0, t_end]``; orders, yaw_orders:
        sequences of integers >= 0 (0 = position / yaw itself). Returns ``(pos, yaw)`` with
        ``pos`` (L, K, 3) world ENU [m/s^order], ``pos[l] = derivative(t, orders[l])``, and
        ``yaw`` (Ly, K) [rad/s^order], ``yaw[l] = yaw_at(t, yaw_orders[l])``; for a scalar t
        ``pos`` is (L, 3) and ``yaw`` (Ly,). Unpacks as ``(p, v, a, j), (psi, psi_dot) = traj.sample(t)``
        (each row C-contiguous).

        ``backend="numba"`` (default) runs the compiled kernel :func:`_nb_sample` (pieces located
        once for all orders); ``backend="numpy"`` the vectorised reference (one pass per order).
        Raises ValueError for negative or non-integer orders, t that is not numbers, NaN (it
        would give NaN samples; +-inf clamps like any time outside) or has more than one axis,
        or an unknown backend.
        """
        o, yo = _order_array(tuple(orders)), _order_array(tuple(yaw_orders))
        try:
            ts = np.asarray(t, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"Trajectory.sample: t must be a number or an array of numbers, got {type(t).__name__}") from None
        scalar = ts.ndim == 0
        if ts.ndim > 1:
            raise ValueError(f"Trajectory.sample: t must be a scalar or (K,), got shape {ts.shape}")
        if np.isnan(ts).any():
            raise ValueError("Trajectory.sample: t must be a number, not NaN")
        if backend == "numpy":
            pos, yaw = self._sample_numpy(ts.reshape(-1), o, yo)
        elif backend == "numba":
            ts = _kernel_array(ts.reshape(-1))
            K = ts.shape[0]
            pos = np.empty((o.shape[0], K, 3))
            yaw = np.empty((yo.shape[0], K))
            if self.yaw_coeffs is None:
                yaw[:] = 0.0
                yaw[yo == 0] = self.yaw
                _nb_sample(self.knots, self.t0, ts, self.coeffs, o, pos, _NO_YAW_COEFFS, _NO_ORDERS, yaw)
            else:
                _nb_sample(self.knots, self.t0, ts, self.coeffs, o, pos, self.yaw_coeffs, yo, yaw)
        else:
            raise ValueError(f"Trajectory.sample: backend must be 'numba' or 'numpy', got {backend!r}")
        return (pos[:, 0], yaw[:, 0]) if scalar else (pos, yaw)

    def _locate(self, t):
        """Piece indices (K,) and local times tau (K,) [s] of absolute times ``t`` (numpy reference)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        rel = np.clip(t - self.t0, 0.0, self.duration)
        idx = np.clip(np.searchsorted(self.knots, rel, side="right") - 1, 0, self.num_pieces - 1)
        tau = rel - self.knots[idx]
        return idx, tau

    def _sample_numpy(self, t: np.ndarray, orders: np.ndarray, yaw_orders: np.ndarray):
        """Numpy reference of :meth:`sample` for t (K,): ``(pos (L, K, 3), yaw (Ly, K))``."""
        idx, tau = self._locate(t)
        pos = np.empty((orders.shape[0], t.shape[0], 3))
        yaw = np.empty((yaw_orders.shape[0], t.shape[0]))
        for l, order in enumerate(orders):
            pos[l] = _horner(_poly_derivative_coeffs(self.coeffs, int(order))[idx], tau)
        for l, order in enumerate(yaw_orders):
            if self.yaw_coeffs is None:
                yaw[l] = self.yaw if order == 0 else 0.0
            else:
                yaw[l] = _horner(_poly_derivative_coeffs(self.yaw_coeffs[:, :, None], int(order))[idx], tau)[:, 0]
        return pos, yaw

    def derivative(self, t, order: int = 0) -> np.ndarray:
        """``order``-th time derivative of the position at absolute times ``t``.

        t: scalar or (K,) [s]. Returns (3,) for a scalar t, else (K, 3); units m/s^order.
        Several orders at the same times: :meth:`sample` (one pass).
        """
        return self.sample(t, (order,), ())[0][0]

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
        """Yaw [rad] (order 0) or its ``order``-th derivative [rad/s^order] at absolute times ``t``.

        t: scalar or (K,) [s]; returns a float for a scalar t, else (K,).
        """
        yaw = self.sample(t, (), (order,))[1][0]
        return float(yaw) if np.ndim(t) == 0 else yaw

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
