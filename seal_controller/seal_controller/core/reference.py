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
from numba import njit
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


@njit(cache=True)
def _nb_force(f, fdot, t_stamp, t0, dt, fmax, horizon, out):  # pragma: no cover - compiled
    """``out[k] = clip(f + tau_k fdot, -fmax, fmax)``, ``tau_k = min(max(t0 + k dt - t_stamp, 0), horizon)``
    (predict_disturbance's force at the N node times, without temporaries)."""
    for k in range(out.shape[0]):
        tau = min(max(t0 + dt * k - t_stamp, 0.0), horizon)
        for i in range(3):
            out[k, i] = min(max(f[i] + tau * fdot[i], -fmax[i]), fmax[i])


_GPV0, _GEU0, _GU0, _GR0 = _G_PV.start, _G_EULER.start, _G_U.start, _G_RATES.start
_XEU0, _XW0, _UR0 = X_EULER.start, X_W.start, U_RATES.start


@njit(cache=True)
def _nb_nodes_from_grid(G, i0, fr, N, rate_states, yaw_now, tmin, tmax, xref, uref):  # pragma: no cover
    """The N + 1 nodes interpolated from the grid rows ``i0 + GRID_STEPS k`` (fraction ``fr`` towards the next
    row) into ``xref``/``uref``, as :meth:`HorizonReference.nodes_from_grid_numpy` does (yaw within pi of
    ``yaw_now``, thrust clipped to ``[tmin, tmax]``)."""
    for k in range(N + 1):
        r = i0 + GRID_STEPS * k
        for c in range(6):
            xref[k, c] = G[r, _GPV0 + c] * (1.0 - fr) + G[r + 1, _GPV0 + c] * fr
        for c in range(3):
            xref[k, _XEU0 + c] = G[r, _GEU0 + c] * (1.0 - fr) + G[r + 1, _GEU0 + c] * fr
        if rate_states:
            for c in range(3):
                xref[k, _XW0 + c] = G[r, _GR0 + c] * (1.0 - fr) + G[r + 1, _GR0 + c] * fr
        if k < N:
            for c in range(NU):
                uref[k, c] = G[r, _GU0 + c] * (1.0 - fr) + G[r + 1, _GU0 + c] * fr
            if rate_states:
                for c in range(3):
                    uref[k, _UR0 + c] = G[r, _GR0 + 3 + c] * (1.0 - fr) + G[r + 1, _GR0 + 3 + c] * fr
            uref[k, 0] = min(max(uref[k, 0], tmin), tmax)
    shift = 2.0 * np.pi * np.round((yaw_now - xref[0, _XEU0 + 2]) / (2.0 * np.pi))
    if shift != 0.0:
        for k in range(N + 1):
            xref[k, _XEU0 + 2] += shift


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
        z3 = np.zeros(3)
        _nb_force(z3, z3, 0.0, 0.0, dt, self.force_max, 0.0, np.zeros((N, NF)))
        _nb_nodes_from_grid(np.zeros((self.M + 1, 15 + NU)), 0, 0.0, N, self.rate_states, 0.0, 0.0, 1.0,
                            np.zeros_like(self.xref), np.zeros_like(self.uref))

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
        if dist is None:
            self.force[:] = 0.0
        else:
            _nb_force(dist.force, dist.force_rate, float(dist.t), float(t), self.dt, self.force_max, self.rate_horizon,
                      self.force)
        tau = self.vp.rate_time_constant
        if self.refresh > 0.0:
            if self._stale(traj, t, times[-1], dist):
                gt = t + self.h * np.arange(self.M + 1)
                cols = flat_at(traj, gt, dist, self.vp, self.force_max, self.rate_horizon, self.iterations)
                if self.rate_states:
                    cols = cols + (rate_columns(cols[2], cols[3], self.h, tau),)
                self._grid = np.concatenate(cols, axis=1)
                self._t_grid, self._traj = t, traj
                self._f_grid = None if dist is None else dist.force.copy()
                self.recomputed += 1
            # nodes are GRID_STEPS grid steps apart, so every node has the same fractional grid offset
            s0 = (t - self._t_grid) / self.h
            i0 = min(int(s0), self.M - 1 - GRID_STEPS * self.N)
            _nb_nodes_from_grid(self._grid, i0, s0 - i0, self.N, self.rate_states, float(yaw_now),
                                self.vp.thrust_min, self.vp.thrust_max, self.xref, self.uref)
            return self.xref, self.uref, self.force
        P, V, euler, u = flat_at(traj, times, dist, self.vp, self.force_max, self.rate_horizon, self.iterations)
        self.xref[:, X_P] = P
        self.xref[:, X_V] = V
        self._finish(euler, u, rate_columns(euler, u, self.dt, tau) if self.rate_states else None, yaw_now)
        return self.xref, self.uref, self.force

    def nodes_from_grid_numpy(self, t: float, yaw_now: float = 0.0):
        """The cached-grid interpolation of :meth:`compute` in numpy (the reference :func:`_nb_nodes_from_grid`
        is tested against); needs a grid (a :meth:`compute` call with ``refresh > 0`` before)."""
        S = GRID_STEPS
        s0 = (t - self._t_grid) / self.h
        i0 = min(int(s0), self.M - 1 - S * self.N)
        fr = s0 - i0
        G = self._grid
        stop = i0 + S * self.N + 1
        val = G[i0:stop:S] * (1.0 - fr) + G[i0 + 1:stop + 1:S] * fr
        self.xref[:, _G_PV] = val[:, _G_PV]
        self._finish(val[:, _G_EULER], val[:, _G_U], val[:, _G_RATES] if self.rate_states else None, yaw_now)
        return self.xref, self.uref

    def _finish(self, euler, u, rc, yaw_now):
        """Euler angles (yaw within pi of ``yaw_now``), inputs (thrust clipped) and rate columns into the buffers."""
        self.xref[:, X_EULER] = euler
        shift = 2.0 * np.pi * np.round((yaw_now - euler[0, 2]) / (2.0 * np.pi))
        if shift != 0.0:
            self.xref[:, X_YAW] += shift
        self.uref[:] = u[:self.N]
        if rc is not None:
            self.xref[:, X_W] = rc[:, _RC_W]
            self.uref[:, U_RATES] = rc[:self.N, _RC_CMD]
        T = self.uref[:, U_T]
        np.minimum(np.maximum(T, self.vp.thrust_min, out=T), self.vp.thrust_max, out=T)
