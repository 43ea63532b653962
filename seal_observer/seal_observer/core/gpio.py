"""Generalized proportional-integral observer (GPIO, paper eq. 24) of the wind force, per world axis.

    v_hat_dot  = a_m + z1 / m + G1 (v_meas - v_hat)
    z1_dot     = z2 + G2 (v_meas - v_hat)          z1 = F_hat      [N, world ENU]
    z2_dot     = G3 (v_meas - v_hat)               z2 = F_hat_dot  [N/s]

    a_m = (R e3 T - R D R^T v_meas) / m - g e3     (nominal model of seal_msgs_py.vehicle, F = 0)

with ``G1 = 3 lam, G2 = 3 lam^2 m, G3 = lam^3 m`` (triple pole of the error dynamics at
``-lam``). The drag term uses the *measured* velocity, which makes the observer linear in
its inputs (a_m, v_meas); it is discretised exactly for each sample period
(:mod:`.discretization`), with the inputs interpolated linearly between two samples
(``input_hold: foh``, default) or held (``zoh``).

Sample handling (:meth:`Gpio.update`, the returned :class:`Update` code says what happened):

* NaN/Inf in any input or a negative thrust: rejected, state untouched.
* stamp <= the last accepted one: rejected (``STALE``); a stamp more than ``timeout``
  *before* the last one is a clock reset (simulator restart, bag loop): full reset
  (``RESET_CLOCK``) on the new time base.
* gap > ``timeout``: no propagation across the gap; ``v_hat = v_meas``, ``F_hat`` kept (still
  the best guess), ``F_hat_dot = 0``, statistics cleared, warm-up restarts (``RESET_GAP``).
* ``z1``/``z2`` are clamped to ``force_limit``/``force_rate_limit`` every sample.
* ``|v_meas - v_hat| > innovation_limit`` on any axis for ``divergence_samples`` consecutive
  samples, or a non-finite state: full reset (``RESET_DIVERGED``): ``v_hat = v_meas``,
  ``F_hat = initial_force``, ``F_hat_dot = 0``.

The outputs are finite by construction: inputs are checked before they touch the state
and the state is clamped.
"""
from __future__ import annotations

import enum

import numpy as np
from numba import njit
from seal_msgs_py.types import Disturbance
from seal_msgs_py.vehicle import VehicleParams

from .config import ObserverConfig
from .discretization import discretize_into
from .residuals import ResidualStats, _push_and_reduce, bound_into
from .theory import noise_gains, settling_time


class Update(enum.IntEnum):
    """Result of :meth:`Gpio.update` (>= 0: the sample was used)."""

    REJECTED_NONFINITE = -2  #: NaN/Inf input or negative thrust; nothing changed
    STALE = -1  #: stamp not after the last accepted one; nothing changed
    OK = 0  #: propagated
    INITIALISED = 1  #: first sample
    RESET_GAP = 2  #: gap longer than the timeout
    RESET_DIVERGED = 3  #: innovation too large for too long / non-finite state
    RESET_CLOCK = 4  #: time jumped back by more than the timeout


# --------------------------------------------------------------------------- kernels
@njit(cache=True)
def model_input_into(v, R, thrust, drag, mass, gravity, u):
    """``u (2, 3) = [a_m, v]``: rows model acceleration [m/s^2] and measured velocity [m/s], world."""
    for j in range(3):
        vb = R[0, j] * v[0] + R[1, j] * v[1] + R[2, j] * v[2]
        u[1, j] = drag[j] * vb  # temporarily D R^T v (body)
    for i in range(3):
        d = R[i, 0] * u[1, 0] + R[i, 1] * u[1, 1] + R[i, 2] * u[1, 2]
        u[0, i] = (R[i, 2] * thrust - d) / mass
    u[0, 2] -= gravity
    for i in range(3):
        u[1, i] = v[i]


@njit(cache=True)
def propagate_into(X, u_prev, u_now, Phi, Ga, Gb, foh, force_limit, rate_limit, innov):
    """One exact step for the three axes: ``X (3 states, 3 axes)`` in place; innovation (3,) out.

    Returns False (X then holds the unclamped non-finite values) if the result is not finite.
    """
    ok = True
    for ax in range(3):
        x0, x1, x2 = X[0, ax], X[1, ax], X[2, ax]
        a0, a1 = u_prev[0, ax], u_prev[1, ax]
        d0, d1 = u_now[0, ax] - a0, u_now[1, ax] - a1
        for i in range(3):
            val = Phi[i, 0] * x0 + Phi[i, 1] * x1 + Phi[i, 2] * x2 + Ga[i, 0] * a0 + Ga[i, 1] * a1
            if foh:
                val += Gb[i, 0] * d0 + Gb[i, 1] * d1
            X[i, ax] = val
        if not (np.isfinite(X[0, ax]) and np.isfinite(X[1, ax]) and np.isfinite(X[2, ax])):
            ok = False
        X[1, ax] = min(max(X[1, ax], -force_limit), force_limit)
        X[2, ax] = min(max(X[2, ax], -rate_limit), rate_limit)
        innov[ax] = u_now[1, ax] - X[0, ax]
    return ok


@njit(cache=True)
def _inputs_finite(t, v, R, thrust):
    if not (np.isfinite(t) and np.isfinite(thrust)) or thrust < 0.0:
        return False
    for i in range(3):
        if not np.isfinite(v[i]):
            return False
        for j in range(3):
            if not np.isfinite(R[i, j]):
                return False
    return True


# --------------------------------------------------------------------------- one-sample kernel
# packed parameters p[...] and scalar state s[...] of the kernel
(P_LAM, P_MASS, P_GRAV, P_D0, P_D1, P_D2, P_FOH, P_FLIM, P_RLIM, P_ILIM, P_NDIV, P_TIMEOUT, P_WINDOW,
 P_FLOOR, P_FRAC, P_SIGMA, P_CAP, P_WARM, P_SETTLE, P_F0, _P_F0Y, _P_F0Z, P_RHO, N_P) = range(24)
S_TLAST, S_INIT, S_TRESET, S_DT, S_OVER, S_DTMEAN, N_S = range(7)


@njit(cache=True)
def _restart(p, s, X, u_prev, u_now, innov, buf_t, buf_e, buf_r, meta, stats, t, keep_force):
    for i in range(3):
        X[0, i] = u_now[1, i]
        if not keep_force:
            X[1, i] = p[P_F0 + i]
        X[2, i] = 0.0
        u_prev[0, i] = u_now[0, i]
        u_prev[1, i] = u_now[1, i]
        innov[i] = 0.0
    meta[0] = 0
    meta[1] = 0
    _push_and_reduce(buf_t, buf_e, buf_r, meta, t, innov, X[2], p[P_WINDOW], stats)
    s[S_TLAST] = t
    s[S_TRESET] = t
    s[S_INIT] = 1.0
    s[S_OVER] = 0.0


@njit(cache=True)
def _sample(p, s, X, u_prev, u_now, innov, Phi, Ga, Gb, buf_t, buf_e, buf_r, meta, stats, drag, bound,
            t, v, R, thrust):
    """Everything :meth:`Gpio.update` does for one sample, in place; returns the :class:`Update` code."""
    if not _inputs_finite(t, v, R, thrust):
        return -2
    init = s[S_INIT] > 0.5
    t_last = s[S_TLAST]
    if init and t <= t_last:
        if t >= t_last - p[P_TIMEOUT]:
            return -1
        model_input_into(v, R, thrust, drag, p[P_MASS], p[P_GRAV], u_now)
        _restart(p, s, X, u_prev, u_now, innov, buf_t, buf_e, buf_r, meta, stats, t, False)
        code = 4
    else:
        model_input_into(v, R, thrust, drag, p[P_MASS], p[P_GRAV], u_now)
        if not init:
            _restart(p, s, X, u_prev, u_now, innov, buf_t, buf_e, buf_r, meta, stats, t, False)
            code = 1
        elif t - t_last > p[P_TIMEOUT]:
            _restart(p, s, X, u_prev, u_now, innov, buf_t, buf_e, buf_r, meta, stats, t, True)
            code = 2
        else:
            dt = t - t_last
            if abs(dt - s[S_DT]) > 1e-9:  # the closed form is cached for a repeating period
                discretize_into(p[P_LAM], p[P_MASS], dt, Phi, Ga, Gb)
                s[S_DT] = dt
            ok = propagate_into(X, u_prev, u_now, Phi, Ga, Gb, p[P_FOH] > 0.5, p[P_FLIM], p[P_RLIM], innov)
            lim = p[P_ILIM]
            if abs(innov[0]) > lim or abs(innov[1]) > lim or abs(innov[2]) > lim:
                s[S_OVER] += 1.0
            else:
                s[S_OVER] = 0.0
            if not ok or s[S_OVER] >= p[P_NDIV]:
                _restart(p, s, X, u_prev, u_now, innov, buf_t, buf_e, buf_r, meta, stats, t, False)
                code = 3
            else:
                for i in range(3):
                    u_prev[0, i] = u_now[0, i]
                    u_prev[1, i] = u_now[1, i]
                s[S_TLAST] = t
                s[S_DTMEAN] = dt if s[S_DTMEAN] == 0.0 else 0.98 * s[S_DTMEAN] + 0.02 * dt
                _push_and_reduce(buf_t, buf_e, buf_r, meta, t, innov, X[2], p[P_WINDOW], stats)
                code = 0
    warm = -1.0 if t - s[S_TRESET] >= p[P_SETTLE] else p[P_WARM]
    bound_into(X[1], stats, p[P_LAM], p[P_MASS], p[P_RHO], p[P_FLOOR], p[P_FRAC], p[P_SIGMA], p[P_CAP], warm, bound)
    return code


_CODES = {c.value: c for c in Update}


# --------------------------------------------------------------------------- observer
class Gpio:
    """The observer for the three world axes (module docstring).

    ``Gpio(cfg, vehicle)``; feed samples with :meth:`update` (or :meth:`update_state`);
    read :attr:`force`, :attr:`force_rate`, :attr:`innovation`, :attr:`bound` or
    :meth:`disturbance`. Counters: :attr:`n_rejected`, :attr:`n_resets`, :attr:`n_updates`;
    :attr:`last_event` is a human-readable reason of the last non-OK update (for a node to
    log once). All per-sample work (checks, model, discretisation, statistics, bound) is one
    numba call on preallocated arrays.
    """

    def __init__(self, cfg: ObserverConfig, vehicle: VehicleParams):
        self.cfg = cfg
        self.vehicle = vehicle
        self.lam = float(cfg.bandwidth)
        self.mass = float(vehicle.mass)
        self.settle_time = settling_time(self.lam, cfg.settle_tolerance)
        p = np.zeros(N_P)
        p[P_LAM], p[P_MASS], p[P_GRAV] = self.lam, self.mass, vehicle.gravity
        p[P_D0:P_D0 + 3] = vehicle.drag
        p[P_FOH] = 1.0 if cfg.input_hold == "foh" else 0.0
        p[P_FLIM], p[P_RLIM], p[P_ILIM] = cfg.force_limit, cfg.force_rate_limit, cfg.innovation_limit
        p[P_NDIV], p[P_TIMEOUT], p[P_WINDOW] = cfg.divergence_samples, cfg.timeout, cfg.stats_window
        p[P_FLOOR], p[P_FRAC], p[P_SIGMA] = cfg.bound_floor, cfg.bound_fraction, cfg.bound_sigma
        p[P_CAP], p[P_WARM], p[P_SETTLE] = cfg.bound_cap, min(cfg.bound_warmup, cfg.bound_cap), self.settle_time
        p[P_F0:P_F0 + 3] = cfg.initial_force
        self._p = p
        self._s = np.zeros(N_S)
        self._s[S_DT] = -1.0
        self._drag = np.asarray(vehicle.drag, float).copy()
        self._X = np.zeros((3, 3))  # rows v_hat, F_hat, F_hat_dot; columns x y z
        self._u_prev = np.zeros((2, 3))
        self._u_now = np.zeros((2, 3))
        self._innov = np.zeros(3)
        self._Phi, self._Ga, self._Gb = np.zeros((3, 3)), np.zeros((3, 2)), np.zeros((3, 2))
        self._bound = np.full(3, min(max(cfg.bound_warmup, cfg.bound_floor), cfg.bound_cap))
        self.stats = ResidualStats(cfg.stats_window, cfg.stats_max_samples)
        self._noise_dt = -1.0
        self.n_rejected = 0
        self.n_resets = 0
        self.n_updates = 0
        self.last_event = ""
        # a first noise ratio for the nominal 100 Hz odometry; refined from the measured mean dt
        self._refresh_noise_ratio(0.01)

    # ---------------------------------------------------------------- properties
    @property
    def initialised(self) -> bool:
        return self._s[S_INIT] > 0.5

    @property
    def t_last(self) -> float | None:
        """Stamp [s] of the last accepted sample (None before the first)."""
        return float(self._s[S_TLAST]) if self.initialised else None

    @property
    def force(self) -> np.ndarray:
        """F_hat (3,) [N, world] (a copy)."""
        return self._X[1].copy()

    @property
    def force_rate(self) -> np.ndarray:
        """F_hat_dot (3,) [N/s, world] (a copy)."""
        return self._X[2].copy()

    @property
    def velocity(self) -> np.ndarray:
        """v_hat (3,) [m/s, world] (a copy)."""
        return self._X[0].copy()

    @property
    def innovation(self) -> np.ndarray:
        """v_meas - v_hat (3,) [m/s] after the last update (a copy)."""
        return self._innov.copy()

    @property
    def bound(self) -> np.ndarray:
        """Per-axis bound ``b_bar`` (3,) [N] on the uncompensated disturbance (:mod:`.residuals`), a copy."""
        return self._bound.copy()

    @property
    def settled(self) -> bool:
        """True once ``settle_time`` has passed since the last reset or gap."""
        return self.initialised and self._s[S_TLAST] - self._s[S_TRESET] >= self.settle_time

    @property
    def mean_dt(self) -> float:
        """Running mean of the accepted sample periods [s] (0 before two samples)."""
        return float(self._s[S_DTMEAN])

    @property
    def noise_ratio(self) -> float:
        """``rho = std(F_hat)/std(innovation)`` for white velocity noise at the mean dt [N s/m]."""
        return float(self._p[P_RHO])

    def _refresh_noise_ratio(self, dt: float):
        g = noise_gains(self.lam, self.mass, dt, self.cfg.input_hold)
        self._p[P_RHO] = g["force"] / g["innovation"]
        self._noise_dt = dt

    # ---------------------------------------------------------------- resets
    def reset(self):
        """Forget everything; the next sample initialises the observer."""
        self._s[:] = 0.0
        self._s[S_DT] = -1.0
        self._X[:] = 0.0
        self._innov[:] = 0.0
        self.stats.clear()
        c = self.cfg
        self._bound[:] = min(max(c.bound_warmup, c.bound_floor), c.bound_cap)

    # ---------------------------------------------------------------- update
    def update(self, t: float, v, R, thrust: float) -> Update:
        """Process one sample: propagate the estimate to ``t`` and update the bound.

        Parameters
        ----------
        t : float
            Measurement stamp [s].
        v : array_like, shape (3,)
            Measured velocity [m/s], world ENU.
        R : array_like, shape (3, 3)
            Measured attitude, the rotation matrix body FLU -> world ENU.
        thrust : float
            Collective thrust [N] >= 0 applied at ``t``, along body +z.

        Returns
        -------
        Update
            What the sample did (>= 0: used; ``STALE`` and ``REJECTED_NONFINITE``: nothing
            changed; the ``RESET_*`` codes: the estimate restarted). The outputs
            (:attr:`force`, :attr:`force_rate`, :attr:`bound`) are always finite.

        Raises
        ------
        ValueError
            Arguments that are not numbers (e.g. ``thrust=None``) or arrays of the wrong shape.
            Non-finite numbers do not raise: they are rejected samples (``REJECTED_NONFINITE``).
        """
        try:
            t, thrust = float(t), float(thrust)
            if type(v) is not np.ndarray or v.dtype != np.float64:
                v = np.asarray(v, dtype=np.float64)
            if type(R) is not np.ndarray or R.dtype != np.float64:
                R = np.asarray(R, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ValueError(f"Gpio.update: t and thrust must be numbers, v (3,) and R (3, 3) arrays of numbers ({e})") from None
        if v.shape != (3,) or R.shape != (3, 3):
            raise ValueError(f"Gpio.update: v must be (3,) and R (3, 3), got {v.shape} and {R.shape}")
        st = self.stats
        t_prev = self._s[S_TLAST]
        code = _sample(self._p, self._s, self._X, self._u_prev, self._u_now, self._innov, self._Phi, self._Ga,
                       self._Gb, st._t, st._e, st._r, st._meta, st.stats, self._drag, self._bound,
                       t, v, R, thrust)
        if code == 0:
            self.n_updates += 1
            dtm = self._s[S_DTMEAN]
            if abs(dtm - self._noise_dt) > 0.05 * self._noise_dt:  # refresh rho on a 5 % change of the mean dt
                self._refresh_noise_ratio(dtm)
            return Update.OK
        return self._record(code, t, t_prev)

    def _record(self, code: int, t: float, t_prev: float) -> Update:
        """Count a sample the estimate did not simply use (code != 0) and say why in :attr:`last_event`."""
        result = _CODES[code]
        if code < 0:
            self.n_rejected += 1
            if code == -2:
                self.last_event = "rejected a sample with NaN/Inf or negative thrust"
            else:
                self.last_event = f"rejected a sample stamped {t:.6f} s, not after {t_prev:.6f} s"
        elif code == 1:
            self.last_event = "initialised"
        else:
            self.n_resets += 1
            self.last_event = {
                2: f"gap of {t - t_prev:.3f} s > timeout {self.cfg.timeout} s: velocity re-initialised, F_hat kept",
                3: "diverged (innovation above innovation_limit or non-finite state): full reset",
                4: f"time jumped back from {t_prev:.3f} s to {t:.3f} s: full reset",
            }[code]
        return result

    def update_state(self, state, thrust: float) -> Update:
        """:meth:`update` from a :class:`seal_msgs_py.types.State` (uses ``state.t``, ``state.v``, ``state.R``)."""
        return self.update(state.t, state.v, state.R, thrust)

    # ---------------------------------------------------------------- outputs
    def status(self) -> dict:
        """Counters, state and residual statistics for diagnostics (plain Python values)."""
        return {"initialised": self.initialised, "settled": self.settled, "t_last": self.t_last,
                "updates": self.n_updates, "rejected": self.n_rejected, "resets": self.n_resets,
                "mean_dt": self.mean_dt, "force": self._X[1].tolist(), "force_rate": self._X[2].tolist(),
                "bound": self._bound.tolist(), "last_event": self.last_event, **self.stats.as_dict()}

    def disturbance(self) -> Disturbance:
        """The estimate as a :class:`~seal_msgs_py.types.Disturbance` stamped with the last sample time."""
        return Disturbance(force=self._X[1], force_rate=self._X[2], bound=self._bound,
                           t=self._s[S_TLAST] if self.initialised else 0.0)
