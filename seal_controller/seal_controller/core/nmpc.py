"""Disturbance-aware NMPC tracker (paper eqs. 25-26).

``Nmpc.solve(state, reference, t, disturbance) -> Command`` runs one real-time iteration
(RTI): a single Gauss-Newton SQP step of CasADi ``sqpmethod`` with the structure-exploiting
QP solver hpipm, warm-started from the previous solution shifted to the current time. The
prediction model is the shared nominal model with the disturbance estimate
``F_hat + tau F_hat_dot`` inside (``disturbance=None``: the baseline NMPC, ``F = 0``); the
reference states and inputs come from differential flatness (see :mod:`.reference`), the
problem layout from :mod:`.ocp`.

Output: collective thrust [N] along body +z and body rates [rad/s, FLU], the latter
``W(phi, theta) euler_dot_0`` at the *measured* attitude (``seal_msgs_py.frames``), both
clipped to the vehicle limits.

Failure handling (never NaN): if the solver reports a failure, or its solution is not
finite, the previous solution shifted to ``t`` supplies the command for at most
``fallback_ticks`` consecutive calls (``status = "fallback_shifted"``); after that, or without
a usable previous solution, a level hover command (``"fallback_hover"``: thrust ``m g``,
body rates ``-level_gain * [phi, theta, 0]``) is returned and the warm start is dropped.
Non-finite *inputs* (state, disturbance, time) raise ``ValueError`` and change nothing.

Per-call cost: everything CasADi is built in ``__init__``; the RTI solver is called
through a preallocated ``Function.buffer()`` (no numpy -> DM conversion per call).
``__init__`` also calls the compiled flatness map once, so its numba start-up (~0.3 s loading
the on-disk cache, ~1.5 s compiling on a cold one) is not paid by the first solve.
"""
from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
from seal_msgs_py.frames import euler_rates_to_body_rates
from seal_msgs_py.types import Command, Disturbance, State, Trajectory
from seal_msgs_py.vehicle import NU, U_RATES, U_T, X_EULER, X_W, X_YAW, VehicleParams, flat_reference, load_vehicle

from . import nmpc_kernels
from .config import NmpcConfig, NmpcWeights, load_nmpc_config
from .ocp import Ocp
from .reference import HorizonReference
from .solver_backend import USABLE_STATUS, SolveStats, SolveStatus, make_backend

__all__ = ["Nmpc", "NmpcConfig", "NmpcWeights", "load_nmpc_config"]

class Nmpc:
    """NMPC tracker. ``Nmpc(config, vehicle=None)``; vehicle defaults to ``load_vehicle()``.

    After each :meth:`solve`: ``last_prediction = (states (N+1, nx), inputs (N, 4))`` (the
    solution the command came from: p v euler [w] / T and the rate inputs, world ENU; nx = 12
    with the ``rate_lag`` model, 9 with ``euler_rates``), ``last_reference``
    the same shapes for the reference, and ``last_stats``
    (:class:`~seal_controller.core.solver_backend.SolveStats`: ``solve_ms``, ``status`` (``SolveStatus``
    ok | fallback_shifted | fallback_hover), ``solver_status``, ``iterations``, ``cost``,
    ``reference_recomputed``, ``failures`` (consecutive), ``nlp_ms`` (the backend's solve alone),
    ``solve_cpu_ms`` (thread CPU time of the call: what it costs on a machine shared with other jobs)).
    The solver itself is ``backend`` (:mod:`.solver_backend`: CasADi RTI, SQP or IPOPT).
    """

    def __init__(self, config: NmpcConfig | None = None, vehicle: VehicleParams | None = None):
        self.cfg = config if config is not None else load_nmpc_config()
        self.vp = vehicle if vehicle is not None else load_vehicle()
        self.ocp = Ocp(self.cfg, self.vp)
        self.N, self.dt = self.cfg.horizon_steps, self.cfg.dt
        #: the OCP's solver (:mod:`.solver_backend`); the NMPC writes ``backend.args`` and reads ``backend.res``
        self.backend = make_backend(self.ocp, self.cfg.solver)
        self.reference = HorizonReference(self.N, self.dt, self.vp, self.cfg.force_max, self.cfg.force_rate_horizon,
                                          self.cfg.reference_refresh, self.cfg.reference_force_tol,
                                          self.cfg.flatness_iterations, rate_states=self.ocp.rate_states)
        o = self.ocp
        NX = self.nx = o.nx
        self._rate_max = np.asarray(self.vp.body_rate_max, float)
        self._prev_w: np.ndarray | None = None  # the previous accepted solution (a view of _prev_buf)
        self._prev_t = 0.0
        self._failures = 0
        self._X = np.zeros((self.N + 1, NX))
        self._U = np.zeros((self.N, NU))
        self._prev_buf = np.zeros(o.nw)
        self._viol = np.zeros(o.nw)  # scratch for the bound check
        self._pred = None  # ("w", decision vector) or ("xu", X, U): what last_prediction shows
        self._pad = np.zeros((self.N + 1, NX + NU))  # previous solution, one row per node (u_N := u_{N-1})
        self._shift_cache = (None, None, None, None)
        self.last_stats = SolveStats.before_first()  #: statistics of the last solve
        #: (stamp [s], [T, w_cmd]) of the commands returned over the last dead time (delay compensation)
        self._sent: deque = deque(maxlen=max(8, int(4 * self.vp.rate_delay / 0.005) + 8))
        if self.ocp.delay_fn is not None:
            self._Ud = np.zeros((NU, self.ocp.delay_steps), order="F")
        z = np.zeros(3)
        flat_reference(z, z, z, 0.0, 0.0, z, z, self.vp, iterations=self.cfg.flatness_iterations)  # numba warm-up
        scratch = np.zeros(o.nw)
        nmpc_kernels.shift_warm_start(scratch, self.N, NX, o.stride, 0.0, np.zeros(NX), X_YAW, self._viol)
        nmpc_kernels.step_ok(scratch, scratch, scratch, np.zeros(o.ng), self.N, o.ng_stage, NX, 1.0, 1e-6)

    # ------------------------------------------------------------------ public
    @property
    def _args(self) -> dict:
        """The backend's input arrays (written in place every tick)."""
        return self.backend.args

    @property
    def _res(self) -> dict:
        """The backend's output arrays."""
        return self.backend.res

    @property
    def last_prediction(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(states (N+1, 9), inputs (N, 4))`` the last command came from (copies), None after a hover fallback."""
        if self._pred is None:
            return None
        if self._pred[0] == "w":
            X, U = self.ocp.split(self._pred[1])
            return X.copy(), U.copy()
        return self._pred[1].copy(), self._pred[2].copy()

    @property
    def last_reference(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x_ref (N+1, 9), u_ref (N, 4))`` of the last solve (copies)."""
        return self.reference.xref.copy(), self.reference.uref.copy()

    def reset(self):
        """Forget the warm start, the failure count and the cached reference."""
        self._prev_w = None
        self._pred = None
        self._failures = 0
        self._sent.clear()
        self.reference.invalidate()

    def solve(self, state: State, reference: Trajectory, t: float, disturbance: Disturbance | None = None) -> Command:
        """One NMPC step at time ``t`` [s] (node clock) from the measured ``state``.

        Parameters
        ----------
        state : State
            The measured state (position, velocity and attitude in world ENU, body rates FLU).
        reference : Trajectory
            The trajectory to track, evaluated at ``t + k dt`` (from ``t + rate_delay`` when the
            vehicle has a dead time), clamped to its ends.
        t : float
            Time of the measurement [s], node clock; the command is stamped with it.
        disturbance : Disturbance or None, optional
            The observer's estimate (``force`` enters the model as ``F``); None = the baseline
            NMPC without a disturbance estimate.

        Returns
        -------
        Command
            Collective thrust [N] and body rates [rad/s, FLU], stamp ``t``; never NaN. When the
            solver fails, the shifted previous solution or a level hover command
            (``last_stats["status"]`` says which, module docstring).

        Raises
        ------
        ValueError
            An argument of the wrong type (e.g. ``reference=None``), or a non-finite state,
            disturbance or time.
        """
        tic, tic_cpu = time.perf_counter(), time.thread_time()
        self._check_inputs(state, reference, t, disturbance)
        x0, tp, euler0 = self._initial_state(state, t, disturbance)
        recomputed = self.reference.recomputed
        self._load_problem(reference, tp, x0, euler0, disturbance)
        w, solver_status, iterations = self._call_solver()
        ok = solver_status in USABLE_STATUS  # includes the step check (finite, bounds, gaps)
        cmd = None
        if ok:
            iu = self.nx  # u_0 follows x_0 in w
            cmd = self._command(w[iu + U_T], w[iu + U_RATES.start:iu + U_RATES.stop], euler0, t)
            ok = cmd is not None
        if ok:
            self._failures = 0
            np.copyto(self._prev_buf, w)
            self._prev_w = self._prev_buf
            self._prev_t = tp
            self._pred = ("w", self._prev_w)
            status = SolveStatus.OK
        else:
            self._failures += 1
            cmd, status = self._fallback(state, euler0, t, tp)
        if self.ocp.delay_fn is not None:
            self._sent.append((t, np.array([cmd.thrust, *cmd.rates])))
        self.last_stats = SolveStats(
            solve_ms=(time.perf_counter() - tic) * 1e3, status=status, solver_status=solver_status, iterations=iterations,
            cost=float(self._res["f"][0]) if ok else float("nan"),
            reference_recomputed=self.reference.recomputed != recomputed or self.cfg.reference_refresh <= 0.0,
            failures=self._failures, nlp_ms=self._nlp_ms, solve_cpu_ms=(time.thread_time() - tic_cpu) * 1e3)
        return cmd

    @staticmethod
    def _check_inputs(state, reference, t, disturbance) -> None:
        """ValueError for a wrong type or a non-finite state, disturbance or time (nothing is changed)."""
        if not (isinstance(state, State) and isinstance(reference, Trajectory)
                and (disturbance is None or isinstance(disturbance, Disturbance))):
            raise ValueError(f"Nmpc.solve: expected (State, Trajectory, t, Disturbance | None), got ({type(state).__name__}, "
                             f"{type(reference).__name__}, t, {type(disturbance).__name__})")
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) or not math.isfinite(t):
            raise ValueError(f"Nmpc.solve: time {t!r} is not a finite number")
        if not math.isfinite(float(np.sum(state.p) + np.sum(state.v) + np.sum(state.q))):
            state.check_finite()  # raises ValueError naming the field
        if disturbance is not None and not math.isfinite(float(np.sum(disturbance.force) + np.sum(disturbance.force_rate))):
            disturbance.check_finite()

    def _initial_state(self, state: State, t: float, disturbance):
        """``(x0 (nx,), tp, euler0)``: the OCP's initial state at the time it starts, ``tp`` = the measurement
        time ``t``, or ``t + rate_delay`` with the state predicted over the dead time; euler0 the attitude at tp."""
        euler0 = state.euler
        x0 = np.concatenate([state.p, state.v, euler0, state.w] if self.ocp.rate_states else [state.p, state.v, euler0])
        if self.ocp.delay_fn is None:
            return x0, t, euler0
        x0 = self._predict_delay(x0, t, disturbance)
        return x0, t + self.vp.rate_delay, x0[X_EULER]

    def _load_problem(self, reference: Trajectory, tp: float, x0, euler0, disturbance) -> None:
        """Parameters (reference states, inputs, force), warm start and bounds of this tick into the backend's args."""
        NX, a = self.nx, self._args
        xref, uref, force = self.reference.compute(reference, tp, disturbance, yaw_now=float(euler0[2]))
        p = a["p"]
        n1, n2 = (self.N + 1) * NX, (self.N + 1) * NX + self.N * NU
        p[:n1] = xref.ravel()
        p[n1:n2] = uref.ravel()
        p[n2:] = force.ravel()
        self._warm_start(tp, x0, xref, uref)
        a["lbx"][:NX] = x0
        a["ubx"][:NX] = x0
        self.ocp.tilt_bounds(a["lbx"], a["ubx"], euler0)

    def hover_command(self, state: State | None = None, t: float = 0.0) -> Command:
        """Level hover: thrust ``m g`` [N]; body rates ``-level_gain [phi, theta, 0]`` from ``state``
        (zero rates without a state, e.g. when odometry is stale), clipped to the limits."""
        rates = np.zeros(3)
        if state is not None and state.is_finite():
            e = state.euler
            rates[:2] = -self.cfg.level_gain * e[:2]  # roll and pitch back to level, no yaw rate
            rates = np.clip(rates, -self._rate_max, self._rate_max)
        return Command(thrust=float(np.clip(self.vp.hover_thrust, self.vp.thrust_min, self.vp.thrust_max)),
                       rates=rates, t=t)

    # ------------------------------------------------------------------ internals
    def _call_solver(self):
        """Run the backend on ``self._args``; returns ``(w (nw,), status str, iterations)``, the status with
        ``_invalid`` appended when the iterate fails :meth:`_step_ok` (a failed QP passes as "rti_step")."""
        tic = time.perf_counter()
        try:
            status, iterations = self.backend.solve()
        except RuntimeError as e:  # CasADi raises on ill-posed input or internal errors
            self._nlp_ms = (time.perf_counter() - tic) * 1e3
            return self._res["x"], f"exception: {str(e).splitlines()[-1][:120]}", 0
        self._nlp_ms = (time.perf_counter() - tic) * 1e3
        return self._res["x"], status if self._step_ok() else status + "_invalid", iterations

    def _step_ok(self) -> bool:
        """The new iterate is finite, inside the simple bounds (1e-6 slack) and its
        dynamics residual ``max |g_gap|`` is below ``gap_tol`` (a failed QP leaves large gaps);
        compiled (:func:`.nmpc_kernels.step_ok`), :meth:`_step_ok_numpy` is the same in numpy."""
        a = self._args
        return bool(nmpc_kernels.step_ok(self._res["x"], a["lbx"], a["ubx"], self._res["g"], self.N,
                                         self.ocp.ng_stage, self.nx, self.cfg.gap_tol, 1e-6))

    def _step_ok_numpy(self) -> bool:
        w, a = self._res["x"], self._args
        if not math.isfinite(float(w.sum())):  # a sum is finite iff every term is (overflow would be inf too)
            return False
        buf = self._viol
        if float(np.subtract(a["lbx"], w, out=buf).max()) > 1e-6 or float(np.subtract(w, a["ubx"], out=buf).max()) > 1e-6:
            return False
        gaps = self._res["g"].reshape(self.N, self.ocp.ng_stage)[:, :self.nx]
        gmax = float(np.max(np.abs(gaps)))
        return math.isfinite(gmax) and gmax <= self.cfg.gap_tol

    def _shifted(self, t: float):
        """Previous solution shifted to ``t`` by linear interpolation between nodes (the last node and
        input are held): ``(X (N+1, 9), U (N, 4))`` views of a scratch buffer, or None if unusable."""
        if self._prev_w is None:
            return None
        s = (t - self._prev_t) / self.dt
        if not (0.0 <= s < self.N):
            return None
        if self._shift_cache[0] != s:
            k = np.arange(self.N + 1) + s
            i0 = np.minimum(k.astype(np.int64), self.N)
            i1 = np.minimum(i0 + 1, self.N)
            self._shift_cache = (s, i0, i1, (k - i0)[:, None])
        _, i0, i1, fr = self._shift_cache
        P = self._pad
        P[:self.N] = self._prev_w[:self.N * self.ocp.stride].reshape(self.N, self.ocp.stride)
        NX = self.nx
        P[self.N, :NX] = self._prev_w[self.N * self.ocp.stride:]
        P[self.N, NX:] = P[self.N - 1, NX:]
        S = P[i0] * (1.0 - fr) + P[i1] * fr
        return S[:, :NX], S[:self.N, NX:]

    def _warm_start(self, t, x0, xref, uref):
        """Initial guess: the previous solution shifted to ``t`` (compiled,
        :func:`.nmpc_kernels.shift_warm_start`; :meth:`_shifted` is its numpy twin), else the reference;
        node 0's state is the measured ``x0`` either way."""
        if self._prev_w is not None and 0.0 <= (t - self._prev_t) / self.dt < self.N:
            nmpc_kernels.shift_warm_start(self._prev_w, self.N, self.nx, self.ocp.stride, (t - self._prev_t) / self.dt,
                                          x0, X_YAW, self._args["x0"])
            return
        X, U = self._X, self._U
        X[:] = xref
        U[:] = uref
        X[0] = x0
        self.ocp.join(X, U, out=self._args["x0"])

    def _predict_delay(self, x0: np.ndarray, t: float, disturbance: Disturbance | None) -> np.ndarray:
        """The state (12,) at ``t + rate_delay`` from the measured ``x0`` at ``t``: the model driven over the
        dead time by the commands stamped ``rate_delay`` earlier (zero-order hold on the stamps of
        :attr:`_sent`; before the first one, hover thrust and the measured rates), force ``F_hat``."""
        D, K = self.vp.rate_delay, self.ocp.delay_steps
        U = self._Ud
        sent = self._sent
        while len(sent) > 1 and sent[1][0] <= t - D:  # the newest command at or before t - D stays first
            sent.popleft()
        h = D / K
        j = 0
        default = None
        for k in range(K):
            tau = t - D + (k + 0.5) * h  # the stamp of the command acting in the middle of step k
            while j + 1 < len(sent) and sent[j + 1][0] <= tau:
                j += 1
            if sent and sent[j][0] <= tau:
                U[:, k] = sent[j][1]
            else:
                if default is None:
                    default = np.r_[self.vp.hover_thrust, x0[X_W]]
                U[:, k] = default
        F = disturbance.force if disturbance is not None else np.zeros(3)
        xd = np.asarray(self.ocp.delay_fn(x0, U, F), float).ravel()
        return xd if math.isfinite(float(xd.sum())) else x0

    def _command(self, thrust, rate_input, euler0, t) -> Command | None:
        """Command from the first input: the body-rate command itself (rate_lag) or the Euler rates
        converted at the measured attitude (euler_rates)."""
        rates = np.array(rate_input, float) if self.ocp.rate_states else euler_rates_to_body_rates(euler0, rate_input)
        thrust = min(max(float(thrust), self.vp.thrust_min), self.vp.thrust_max)
        np.minimum(np.maximum(rates, -self._rate_max, out=rates), self._rate_max, out=rates)
        if not math.isfinite(thrust + float(rates.sum())):  # NaN survives min/max: caught here
            return None
        return Command(thrust=thrust, rates=rates, t=t)

    def _fallback(self, state, euler0, t, tp):
        if self._failures <= self.cfg.fallback_ticks:
            sh = self._shifted(tp)
            if sh is not None:
                X, U = sh
                cmd = self._command(U[0, U_T], U[0, U_RATES], euler0, t)
                if cmd is not None:
                    self._pred = ("xu", X.copy(), U.copy())
                    return cmd, SolveStatus.FALLBACK_SHIFTED
        self._prev_w = None
        self.reference.invalidate()
        self._pred = None
        return self.hover_command(state, t), SolveStatus.FALLBACK_HOVER


