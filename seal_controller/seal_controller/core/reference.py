"""Horizon reference by differential flatness, and the disturbance predicted over the horizon.

For the node times ``t_k = t + k dt`` (k = 0..N) the trajectory gives p, v, a, jerk [world,
SI] and yaw, yaw rate; ``seal_msgs_py.vehicle.flat_reference`` maps them, with the
disturbance predicted at ``t_k``, to the nominal Euler angles and inputs
``u = [T, phi_dot, theta_dot, psi_dot]`` (the NMPC's input, paper eq. 26). The reference yaw is
shifted by a multiple of 2 pi to lie within pi of the measured yaw, so the Euler-angle
error the NMPC sees is never a full turn.

Disturbance prediction (eq. 26b with ``F_hat``): ``F_k = clip(F_hat + tau_k F_hat_dot,
-force_max, force_max)`` with ``tau_k = min(t_k - t_stamp, force_rate_horizon)`` (at least 0):
the estimate's rate is extrapolated from the estimate's own stamp, for at most
``force_rate_horizon`` seconds, because a rate extrapolated over a whole second of gusts
overshoots more often than it helps. ``None`` (the baseline NMPC) is ``F = 0``.

Cost: both halves are compiled kernels: ``Trajectory.sample`` gives p, v, a, jerk, yaw and
yaw rate at once (11-20 us for the 113 grid times; six numpy ``derivative``/``yaw_at`` calls
take 0.3-0.55 ms) and ``flat_reference`` maps them (~15-40 us; ~0.7-1.5 ms as numpy); one grid
recompute costs 0.1-0.17 ms (0.4-0.75 ms with the numpy versions). Evaluating at every tick
would still cost more than interpolating, so :class:`HorizonReference`
evaluates it on a fine grid (step ``dt / GRID_STEPS``, 5) covering the horizon plus
``reference_refresh`` seconds and linearly interpolates the Euler angles and inputs at the
node times (positions and velocities too: the interpolation error is below
``|a| h^2 / 8``, 0.06 mm at 5 m/s^2 for h = 0.01 s). The grid is recomputed when the
trajectory changes, when it no longer covers the horizon, when it is older than
``reference_refresh`` or when ``F_hat`` moved by more than ``reference_force_tol``. The
model disturbance ``F_k`` of the prediction is always the fresh one: the cached part
only shapes the cost (the attitude and input references). ``reference_refresh = 0``
evaluates everything exactly at the nodes on every call.

Rate states (``rate_states=True``, the NMPC's ``rate_lag`` model): the reference state gets the
body rates ``w_ref = W(euler_ref) euler_dot_ref`` and the rate inputs become the commands that
make the lagged rates follow them, ``w_cmd,ref = w_ref + tau dw_ref/dt`` (``tau`` the vehicle's
``rate_time_constant``; the derivative by central differences on the grid, one-sided at its ends).
"""
from __future__ import annotations

import numpy as np
from seal_msgs_py.frames import euler_rates_to_body_rates
from seal_msgs_py.types import Disturbance, Trajectory
from seal_msgs_py.vehicle import NF, NU, NX, NX_RATE, U_RATES, U_T, X_EULER, X_P, X_V, X_W, X_YAW, VehicleParams, flat_reference

#: fine-grid steps per shooting interval of the cached reference (grid step h = dt / GRID_STEPS): the
#: nodes are GRID_STEPS grid steps apart, so every node has the same fractional grid offset
GRID_STEPS = 5
# columns of the cached grid: P, V (x's first 6), Euler angles, u, then [w_ref, w_cmd,ref] with rate states
_G_PV, _G_EULER, _G_U, _G_RATES = slice(0, 6), slice(6, 9), slice(9, 9 + NU), slice(9 + NU, 15 + NU)
# columns of rate_columns' result
_RC_W, _RC_CMD = slice(0, 3), slice(3, 6)


def predict_disturbance(dist: Disturbance | None, times: np.ndarray, force_max, rate_horizon: float, with_rate: bool = True):
    """Force (K, 3) [N, world] and, if ``with_rate``, its rate (K, 3) [N/s] at absolute ``times`` (K,) [s]
    (else the rate is None)."""
    K = times.shape[0]
    if dist is None:
        return np.zeros((K, NF)), (np.zeros((K, NF)) if with_rate else None)
    fm = np.asarray(force_max, float)
    tau = np.minimum(np.maximum(times - dist.t, 0.0), rate_horizon)
    F = dist.force[None, :] + tau[:, None] * dist.force_rate[None, :]
    np.minimum(np.maximum(F, -fm, out=F), fm, out=F)
    if not with_rate:
        return F, None
    Fd = np.broadcast_to(dist.force_rate, (K, NF)).copy()
    Fd[(np.abs(F) >= fm) | (times[:, None] - dist.t >= rate_horizon)] = 0.0  # the prediction stops changing there
    return F, Fd


def flat_at(traj: Trajectory, times: np.ndarray, dist: Disturbance | None, vp: VehicleParams, force_max, rate_horizon: float,
            iterations: int):
    """Positions, velocities, Euler angles (K, 3 each) and inputs (K, 4) of the flatness map at ``times`` (K,) [s]."""
    (P, V, A, Jk), (yaw, yaw_rate) = traj.sample(times, (0, 1, 2, 3), (0, 1))
    F, Fd = predict_disturbance(dist, times, force_max, rate_horizon)
    euler, u = flat_reference(V, A, Jk, yaw, yaw_rate, F, Fd, vp, iterations=iterations)
    return P, V, np.asarray(euler, float), np.asarray(u, float)


def rate_columns(euler: np.ndarray, u: np.ndarray, h: float, tau: float) -> np.ndarray:
    """``[w_ref (K, 3), w_cmd,ref (K, 3)]`` (K, 6) from Euler angles (K, 3) and inputs (K, 4) sampled every h [s]
    (module docstring)."""
    w = euler_rates_to_body_rates(euler, u[:, U_RATES])
    wd = np.gradient(w, h, axis=0) if w.shape[0] > 1 else np.zeros_like(w)
    return np.concatenate([w, w + tau * wd], axis=1)


class HorizonReference:
    """Reference states (N+1, 9 or 12), inputs (N, 4) and model disturbance (N, 3) for the horizon."""

    def __init__(self, N: int, dt: float, vp: VehicleParams, force_max, rate_horizon: float,
                 refresh: float, force_tol: float, iterations: int, rate_states: bool = False):
        self.N, self.dt, self.vp = N, dt, vp
        self.force_max = np.asarray(force_max, float)
        self.rate_horizon = float(rate_horizon)
        self.refresh, self.force_tol = float(refresh), float(force_tol)
        self.iterations = int(iterations)
        self.h = dt / GRID_STEPS
        self.M = int(np.ceil((N * dt + refresh) / self.h)) + 2
        self.offsets = dt * np.arange(N + 1)
        self.rate_states = bool(rate_states)
        self.xref = np.zeros((N + 1, NX_RATE if rate_states else NX))
        self.uref = np.zeros((N, NU))
        self.force = np.zeros((N, NF))
        self.recomputed = 0  #: grid evaluations so far (statistics)
        self.invalidate()
        Trajectory.hold(np.zeros(3), 0.0).sample(0.0)  # numba warm-up (cache load or compile) before the first tick

    def invalidate(self):
        """Forget the cached grid (next call recomputes)."""
        self._traj = None
        self._grid = None

    def _stale(self, traj, t, t_last, dist):
        if self._grid is None or traj is not self._traj:
            return True
        if t < self._t_grid or t_last > self._t_grid + self.M * self.h or t - self._t_grid > self.refresh:
            return True
        if (dist is None) != (self._f_grid is None):
            return True
        return dist is not None and float(np.max(np.abs(dist.force - self._f_grid))) > self.force_tol

    def compute(self, traj: Trajectory, t: float, dist: Disturbance | None, yaw_now: float = 0.0):
        """Fill and return ``(xref (N+1, 9 or 12), uref (N, 4), force (N, 3))`` for the horizon starting at ``t`` [s].

        The returned arrays are this object's buffers (overwritten by the next call).
        """
        times = t + self.offsets
        F, _ = predict_disturbance(dist, times[:self.N], self.force_max, self.rate_horizon, with_rate=False)
        self.force[:] = F
        tau = self.vp.rate_time_constant
        if self.refresh <= 0.0:
            P, V, euler, u = flat_at(traj, times, dist, self.vp, self.force_max, self.rate_horizon, self.iterations)
            self.xref[:, X_P] = P
            self.xref[:, X_V] = V
            if self.rate_states:
                rc = rate_columns(euler, u, self.dt, tau)
        else:
            if self._stale(traj, t, times[-1], dist):
                gt = t + self.h * np.arange(self.M + 1)
                cols = flat_at(traj, gt, dist, self.vp, self.force_max, self.rate_horizon, self.iterations)
                if self.rate_states:
                    cols = cols + (rate_columns(cols[2], cols[3], self.h, tau),)
                self._grid = np.concatenate(cols, axis=1)
                self._t_grid, self._traj = t, traj
                self._f_grid = None if dist is None else dist.force.copy()
                self.recomputed += 1
            # nodes are GRID_STEPS grid steps apart, so every node has the same fractional grid offset: slices, no gather
            S = GRID_STEPS
            s0 = (t - self._t_grid) / self.h
            i0 = min(int(s0), self.M - 1 - S * self.N)
            fr = s0 - i0
            G = self._grid
            stop = i0 + S * self.N + 1
            val = G[i0:stop:S] * (1.0 - fr) + G[i0 + 1:stop + 1:S] * fr
            self.xref[:, _G_PV] = val[:, _G_PV]
            euler, u = val[:, _G_EULER], val[:, _G_U]
            if self.rate_states:
                rc = val[:, _G_RATES]
        self.xref[:, X_EULER] = euler
        shift = 2.0 * np.pi * np.round((yaw_now - euler[0, 2]) / (2.0 * np.pi))
        if shift != 0.0:
            self.xref[:, X_YAW] += shift
        self.uref[:] = u[:self.N]
        if self.rate_states:
            self.xref[:, X_W] = rc[:, _RC_W]
            self.uref[:, U_RATES] = rc[:self.N, _RC_CMD]
        T = self.uref[:, U_T]
        np.minimum(np.maximum(T, self.vp.thrust_min, out=T), self.vp.thrust_max, out=T)
        return self.xref, self.uref, self.force
