"""The NMPC's optimal control problem (paper eqs. 25-26) transcribed for CasADi, built once.

Model (``model``), both written once in ``seal_msgs_py.vehicle``:

* ``rate_lag`` (default): ``rate_lag_dynamics_casadi``, x (12,) = p v euler w (body rates FLU),
  u (4,) = T, commanded body rates; the rates follow the command with the vehicle's
  ``rate_time_constant`` (the rate loop's lag). The measured rates start the prediction.
* ``euler_rates``: the paper's ``nominal_dynamics_casadi``, x (9,) = p v euler, u (4,) = T, Euler
  rates as instantaneous inputs.

Dead time (``rate_lag`` with the vehicle's ``rate_delay`` D > 0): the commands already sent keep
acting for D after a measurement, so the OCP starts from the state predicted over D with them
(``delay_fn``, built here; :class:`~seal_controller.core.nmpc.Nmpc` keeps the command history).

Transcription: multiple shooting (eq. 26b), ``x_{k+1} = Phi(x_k, u_k, F_k)`` with ``Phi`` =
``substeps`` classical RK4 steps over ``dt`` (``integrator: rk4``, default; for ``rate_lag`` at
least ``ceil(dt / (2 tau))`` steps so the lag stays inside RK4's stability region) or forward
Euler ``x + dt f`` (``integrator: euler``). The 50 ms Euler step alone cost ~1.5 cm of tracking
on the figure-eight; RK4 removes that at the price of a longer expression (CasADi evaluates
it as compiled SX either way).

Decision vector (stage-interleaved so hpipm sees the OCP structure), length
``nw = N (nx + nu) + nx``::

    w = [x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, x_N]

Constraints ``g`` per stage k: the gap ``Phi(x_k, u_k, F_k) - x_{k+1} = 0``
(hpipm's sign convention). Rate limits: ``rate_lag`` bounds the commanded body rates by
``body_rate_max`` directly (simple bounds). ``euler_rates``, by ``rate_bounds``:

* ``euler_box`` (default): simple bounds on the Euler-angle rates, derived from the
  body-rate limits so that ``|W(phi, theta) euler_dot| <= body_rate_max`` holds for *every*
  attitude inside the tilt bound (:func:`euler_rate_box`); cheap for hpipm (box constraints).
* ``body_exact``: 3 more rows per stage, ``W(phi_k, theta_k) euler_dot_k`` in
  ``[-body_rate_max, body_rate_max]`` (exact, nonlinear, about 0.4 ms more per QP here).

Simple bounds: ``x_0`` fixed to the measured state, thrust in ``[thrust_min, thrust_max]``,
roll and pitch of ``x_1..x_N`` in ``[-tilt_max, tilt_max]`` (relaxed per tick when the
measured tilt is already beyond it, see :meth:`Ocp.tilt_bounds`).

Parameter vector ``p = [x_ref (N+1, nx) row-major, u_ref (N, 4), F (N, 3) [N, world]]``.

Cost (eq. 25, diagonal weights): ``sum_k 1/2 |x_k - x_ref,k|^2_Gp + 1/2 |u_k - u_ref,k|^2_Gu
+ 1/2 |x_N - x_ref,N|^2_GN``. It is a linear least-squares cost, so the Gauss-Newton
Hessian of the Lagrangian is the constant ``diag(G)`` (constraint curvature dropped);
sqpmethod gets it as ``hess_lag``.
"""
from __future__ import annotations

import math

import casadi as cs
import numpy as np
from seal_msgs_py.vehicle import NF, NU, NX, NX_RATE, U_RATES, X_EULER, VehicleParams, nominal_dynamics_casadi, rate_lag_dynamics_casadi

from .config import NmpcConfig

#: roll and pitch within a stage's state (the tilt bounds)
_TILT = slice(X_EULER.start, X_EULER.start + 2)
#: gcc flags of ``codegen: cached`` (part of the cache key)
CODEGEN_FLAGS = ("-fPIC", "-shared", "-O1")


def euler_rate_box(vp: VehicleParams) -> np.ndarray:
    """Euler-rate bounds b (3,) [rad/s] with ``|W euler_dot| <= body_rate_max`` whenever
    ``|euler_dot_i| <= b_i`` and ``|phi|, |theta| <= tilt_max``.

    With ``s = sin(tilt_max)`` and the row-wise worst cases of W
    (``|W00| = 1, |W02| <= s, |W11| <= 1, |W12| <= s, |W21| <= s, |W22| <= 1``) the sufficient
    conditions are linear: ``b0 + s b2 <= w0``, ``b1 + s b2 <= w1``, ``s b1 + b2 <= w2``. Among
    those, maximise ``sum b_i / w_i`` with every ``b_i >= w_i / 4`` (a small LP solved once).
    """
    from scipy.optimize import linprog

    w = np.asarray(vp.body_rate_max, float)
    s = float(np.sin(vp.tilt_max))
    A = np.array([[1.0, 0.0, s], [0.0, 1.0, s], [0.0, s, 1.0]])
    res = linprog(-1.0 / w, A_ub=A, b_ub=w, bounds=[(wi / 4.0, wi) for wi in w], method="highs")
    if not res.success:  # the quarter floor itself infeasible (extreme tilt): uniform scaling
        return w / (1.0 + 2.0 * s)
    return np.asarray(res.x, float)


class Ocp:
    """Symbolic problem, index layout, default bounds and solver construction."""

    def __init__(self, cfg: NmpcConfig, vp: VehicleParams):
        self.cfg, self.vp = cfg, vp
        N, dt = cfg.horizon_steps, cfg.dt
        self.N, self.dt = N, dt
        self.rate_states = cfg.model == "rate_lag"
        self.nx = nx = NX_RATE if self.rate_states else NX
        self.nu = NU
        self.stride = nx + NU
        self.nw = N * self.stride + nx
        self.exact_rates = cfg.rate_bounds == "body_exact" and not self.rate_states
        self.ng_stage = nx + (3 if self.exact_rates else 0)
        self.ng = N * self.ng_stage
        self.np = (N + 1) * nx + N * NU + N * NF
        f = rate_lag_dynamics_casadi(vp) if self.rate_states else nominal_dynamics_casadi(vp)
        self.substeps = cfg.substeps
        if self.rate_states and cfg.integrator == "rk4":
            self.substeps = max(self.substeps, math.ceil(dt / (2.0 * vp.rate_time_constant) - 1e-9))
        self.step_fn = self._discretise(f, nx)  #: CasADi Function (x, u, F) -> x_next over one shooting interval
        #: CasADi Function (x, U (NU, K), F) -> x after the vehicle's ``rate_delay`` (None without one), see delay_predictor
        self.delay_fn, self.delay_steps = self.delay_predictor(f, nx) if self.rate_states and vp.rate_delay > 0 else (None, 0)
        self.hess_diag = np.zeros(self.nw)
        self.nlp = self._transcribe(cs.SX)
        w, p = self.nlp["x"], self.nlp["p"]
        hdiag = self.hess_diag
        lam_f = cs.SX.sym("lam_f")
        lam_g = cs.SX.sym("lam_g", self.ng)
        hess = cs.SX(cs.Sparsity.diag(self.nw))
        for i in range(self.nw):
            hess[i, i] = lam_f * hdiag[i]
        self.hess_lag = cs.Function("nlp_hess_l", [w, p, lam_f, lam_g], [hess],
                                    ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

        # default bounds
        big = np.inf
        self.lbx = np.full(self.nw, -big)
        self.ubx = np.full(self.nw, big)
        self.rate_box = (np.asarray(vp.body_rate_max, float) if self.exact_rates or self.rate_states
                         else euler_rate_box(vp))
        self._bounds(N, nx, vp)

    def _transcribe(self, sym):
        """The NLP dict ``{x, p, f, g}`` in ``sym`` (``cs.SX``: one flat expression, fast in CasADi's VM;
        ``cs.MX``: calls of the one shooting Function per stage, small generated C); fills ``hess_diag``."""
        cfg, N, nx, NU_ = self.cfg, self.N, self.nx, NU
        w = sym.sym("w", self.nw)
        p = sym.sym("p", self.np)
        xr = p[0:(N + 1) * nx]
        ur = p[(N + 1) * nx:(N + 1) * nx + N * NU_]
        Fp = p[(N + 1) * nx + N * NU_:]
        q = np.asarray(cfg.weights.state_diag(self.rate_states), float)
        r = np.asarray(cfg.weights.input_diag(), float)
        qn = cfg.weights.terminal_scale * q
        qd, rd, qnd = cs.DM(q), cs.DM(r), cs.DM(qn)
        J = 0
        g = []
        hdiag = self.hess_diag
        for k in range(N):
            xk = w[self.ix(k)]
            uk = w[self.iu(k)]
            xn = w[self.ix(k + 1)]
            ex = xk - xr[k * nx:(k + 1) * nx]
            eu = uk - ur[k * NU:(k + 1) * NU]
            J += 0.5 * cs.dot(qd * ex, ex) + 0.5 * cs.dot(rd * eu, eu)
            g.append(self.step_fn(xk, uk, Fp[k * NF:(k + 1) * NF]) - xn)
            phi, th = xk[X_EULER.start], xk[X_EULER.start + 1]
            if self.exact_rates:
                er = uk[U_RATES]  # Euler-angle rates phi_dot, theta_dot, psi_dot
                g.append(cs.vertcat(er[0] - cs.sin(th) * er[2],
                                cs.cos(phi) * er[1] + cs.sin(phi) * cs.cos(th) * er[2],
                                -cs.sin(phi) * er[1] + cs.cos(phi) * cs.cos(th) * er[2]))  # noqa: E128
            hdiag[self.ix(k)] = q
            hdiag[self.iu(k)] = r
        ex = w[self.ix(N)] - xr[N * nx:]
        J += 0.5 * cs.dot(qnd * ex, ex)
        hdiag[self.ix(N)] = qn
        return {"x": w, "p": p, "f": J, "g": cs.vertcat(*g)}

    def _bounds(self, N, nx, vp):
        """Default simple bounds (thrust, rate inputs, tilt) and constraint bounds (gaps 0, exact rate rows)."""
        for k in range(N):
            iu = self.iu(k)
            self.lbx[iu.start] = vp.thrust_min
            self.ubx[iu.start] = vp.thrust_max
            if not self.exact_rates:
                self.lbx[iu.start + 1:iu.stop] = -self.rate_box
                self.ubx[iu.start + 1:iu.stop] = self.rate_box
        for k in range(1, N + 1):
            o = self.ix(k).start
            self.lbx[o + _TILT.start:o + _TILT.stop] = -vp.tilt_max
            self.ubx[o + _TILT.start:o + _TILT.stop] = vp.tilt_max
        wmax = np.asarray(vp.body_rate_max, float)
        self.lbg = np.zeros(self.ng)
        self.ubg = np.zeros(self.ng)
        for k in range(N if self.exact_rates else 0):
            o = k * self.ng_stage + nx
            self.lbg[o:o + 3] = -wmax
            self.ubg[o:o + 3] = wmax

    def _discretise(self, f, nx: int):
        """One shooting interval of ``f``: ``substeps`` RK4 steps (or one forward-Euler step) as a CasADi Function."""
        x, u, F = cs.SX.sym("x", nx), cs.SX.sym("u", NU), cs.SX.sym("F", NF)
        if self.cfg.integrator == "euler":
            xn = x + self.dt * f(x, u, F)
        else:
            h = self.dt / self.substeps
            xn = x
            for _ in range(self.substeps):
                k1 = f(xn, u, F)
                k2 = f(xn + 0.5 * h * k1, u, F)
                k3 = f(xn + 0.5 * h * k2, u, F)
                k4 = f(xn + h * k3, u, F)
                xn = xn + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return cs.Function("seal_shoot", [x, u, F], [xn], ["x", "u", "F"], ["x_next"])

    def delay_predictor(self, f, nx: int):
        """The state after the dead time ``D = rate_delay``: ``K`` RK4 steps of ``D / K`` (at most 10 ms and at
        most twice the rate time constant each), input ``U[:, j]`` held over step j (the command sent ``D``
        earlier). Returns ``(Function (x, U (NU, K), F) -> x_D, K)``."""
        D, tau = self.vp.rate_delay, self.vp.rate_time_constant
        K = max(1, math.ceil(D / 0.01 - 1e-9), math.ceil(D / (2.0 * tau) - 1e-9))
        h = D / K
        x, U, F = cs.SX.sym("x", nx), cs.SX.sym("U", NU, K), cs.SX.sym("F", NF)
        xn = x
        for j in range(K):
            u = U[:, j]
            k1 = f(xn, u, F)
            k2 = f(xn + 0.5 * h * k1, u, F)
            k3 = f(xn + 0.5 * h * k2, u, F)
            k4 = f(xn + h * k3, u, F)
            xn = xn + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return cs.Function("seal_delay", [x, U, F], [xn], ["x", "U", "F"], ["x_delayed"]), K

    # ------------------------------------------------------------------ layout
    def ix(self, k: int) -> slice:
        """Slice of x_k in w."""
        return slice(k * self.stride, k * self.stride + self.nx)

    def iu(self, k: int) -> slice:
        """Slice of u_k in w (k < N)."""
        return slice(k * self.stride + self.nx, (k + 1) * self.stride)

    def split(self, wv: np.ndarray):
        """``(states (N+1, nx), inputs (N, 4))`` views of a decision vector."""
        body = wv[:self.N * self.stride].reshape(self.N, self.stride)
        X = np.vstack([body[:, :self.nx], wv[None, self.N * self.stride:]])
        return X, body[:, self.nx:]

    def join(self, X: np.ndarray, U: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Decision vector from states (N+1, nx) and inputs (N, 4) (written into ``out`` if given)."""
        out = np.empty(self.nw) if out is None else out
        body = out[:self.N * self.stride].reshape(self.N, self.stride)
        body[:, :self.nx] = X[:self.N]
        body[:, self.nx:] = U
        out[self.N * self.stride:] = X[self.N]
        return out

    def tilt_bounds(self, lbx: np.ndarray, ubx: np.ndarray, euler0: np.ndarray):
        """Write roll/pitch bounds of x_1..x_N into lbx/ubx (in place).

        Nominally ``+-tilt_max``; if the measured attitude is beyond it, node k's bound is
        widened to what the rate limits can reach, ``|angle_0| - k dt rate_max`` (+1 % margin),
        so the QP stays feasible while it returns the vehicle inside the bound.
        """
        tilt = self.vp.tilt_max
        a = np.abs(euler0[:2])
        if np.all(a <= tilt):
            if getattr(self, "_tilt_relaxed", False):
                for k in range(1, self.N + 1):
                    o = self.ix(k).start
                    lbx[o + _TILT.start:o + _TILT.stop] = -tilt
                    ubx[o + _TILT.start:o + _TILT.stop] = tilt
                self._tilt_relaxed = False
            return
        # Euler rates the bounds allow for roll and pitch (exact mode: a conservative half of the body limit)
        rate = self.rate_box[:2] if not self.exact_rates else 0.5 * np.asarray(self.vp.body_rate_max[:2], float)  # roll, pitch
        for k in range(1, self.N + 1):
            o = self.ix(k).start
            bnd = np.maximum(tilt, (a - k * self.dt * rate) * 1.01 + 1e-3)
            lbx[o + _TILT.start:o + _TILT.stop] = -bnd
            ubx[o + _TILT.start:o + _TILT.stop] = bnd
        self._tilt_relaxed = True

    # ------------------------------------------------------------------ solvers
    def _jit_options(self) -> dict:
        """CasADi's own JIT (``codegen: jit``): the NLP's functions compiled with gcc on every construction."""
        if self.cfg.codegen != "jit":
            return {}
        return {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"], "verbose": False}}

    def _compiled_solver(self, name: str, opts: dict):
        """``codegen: cached``: sqpmethod over the NLP's functions generated as C (the MX transcription: one
        shooting Function and its Jacobian, called per stage) and compiled once with gcc into
        ``SEAL_CASADI_CACHE`` (default ``~/.cache/seal_py/casadi``), keyed by a hash of the generated code,
        so a second process with the same problem loads the library in milliseconds. Without gcc, or if
        compiling fails, the uncompiled SX solver is returned (a warning says why)."""
        import hashlib
        import os
        import subprocess
        import tempfile
        import warnings
        from pathlib import Path

        cache = Path(os.environ.get("SEAL_CASADI_CACHE", Path.home() / ".cache" / "seal_py" / "casadi"))
        flags = list(CODEGEN_FLAGS)
        try:
            cache.mkdir(parents=True, exist_ok=True)
            base = cs.nlpsol(name, "sqpmethod", self._transcribe(cs.MX), opts)
            with tempfile.TemporaryDirectory(dir=cache) as tmp:
                src = Path(tmp) / "seal_nlp.c"
                here = os.getcwd()
                os.chdir(tmp)  # CasADi writes the file under a bare name into the working directory
                try:
                    base.generate_dependencies(src.name)
                finally:
                    os.chdir(here)
                code = src.read_bytes()
                digest = hashlib.sha256(code + " ".join(flags).encode() + cs.__version__.encode()).hexdigest()[:20]
                lib = cache / f"seal_nlp_{digest}.so"
                if not lib.is_file():
                    part = Path(tmp) / "seal_nlp.so"
                    subprocess.run(["gcc", *flags, str(src), "-o", str(part)], check=True, capture_output=True, timeout=900)
                    os.replace(part, lib)  # atomic: a concurrent process sees the whole library or none
            return cs.nlpsol(name, "sqpmethod", str(lib), opts)
        except (OSError, subprocess.SubprocessError, RuntimeError) as e:
            warnings.warn(f"NMPC code generation failed ({type(e).__name__}: {str(e)[:200]}); using the uncompiled solver",
                          RuntimeWarning, stacklevel=2)
            return cs.nlpsol(name, "sqpmethod", self.nlp, opts)

    def qp_options(self) -> dict:
        """CasADi ``conic`` options of the hpipm QP solver (mode, iterations, tolerances from the config)."""
        hp = {"mode": self.cfg.hpipm_mode, "iter_max": self.cfg.hpipm_iter_max}
        if self.cfg.hpipm_tol > 0.0:
            hp.update({k: self.cfg.hpipm_tol for k in ("res_g_max", "res_b_max", "res_d_max", "res_m_max")})
        return {"error_on_fail": False, "print_time": False, "hpipm": hp}

    def rti_step(self):
        """One Gauss-Newton step as a CasADi Function (MX) ``(x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0) ->
        (x, f, g, lam_x, lam_g, lam_p)`` (nlpsol's names; ``lam_x0``, ``lam_g0`` unused, ``lam_p`` zero):
        ``jac_fg`` at ``x0`` (the ``rti`` nlpsol's Jacobian function, so ``codegen: cached`` uses the compiled
        library's), the hpipm QP (:meth:`qp_options`; Hessian ``diag(hess_diag)``, the constant Gauss-Newton
        Hessian of the linear least-squares cost) with bounds shifted by ``x0`` and ``g(x0)``, the full step
        ``x = x0 + dx``, and the NLP's ``f``, ``g`` at ``x`` (the nonlinear dynamics gaps)."""
        nlp = self.make_solver("rti")
        jac_fg, fg = nlp.get_function("nlp_jac_fg"), nlp.oracle()
        qp = cs.conic("seal_rti_qp", "hpipm", {"h": cs.Sparsity.diag(self.nw), "a": jac_fg.sparsity_out(3)},
                      self.qp_options())
        M = cs.MX
        w0, p = M.sym("x0", self.nw), M.sym("p", self.np)
        lbx, ubx, lbg, ubg = M.sym("lbx", self.nw), M.sym("ubx", self.nw), M.sym("lbg", self.ng), M.sym("ubg", self.ng)
        lam_x0, lam_g0 = M.sym("lam_x0", self.nw), M.sym("lam_g0", self.ng)
        _, gf, g0, jac = jac_fg(w0, p)
        sol = qp(h=cs.DM(cs.Sparsity.diag(self.nw), self.hess_diag), g=gf, a=jac, lba=lbg - g0, uba=ubg - g0,
                 lbx=lbx - w0, ubx=ubx - w0)
        w = w0 + sol["x"]
        f, g = fg(w, p)
        return cs.Function("seal_rti_step", [w0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0],
                           [w, f, g, sol["lam_x"], sol["lam_a"], M.zeros(self.np)],
                           ["x0", "p", "lbx", "ubx", "lbg", "ubg", "lam_x0", "lam_g0"],
                           ["x", "f", "g", "lam_x", "lam_g", "lam_p"])

    def make_solver(self, kind: str | None = None):
        """CasADi nlpsol for ``kind`` in ``rti`` (= ``rti_sqpmethod``) | ``sqp`` | ``ipopt`` (default: the config's)."""
        kind = kind or self.cfg.solver
        kind = "rti" if kind == "rti_sqpmethod" else kind
        quiet = {"print_time": False}
        if kind in ("rti", "sqp"):
            opts = dict(quiet, qpsol="hpipm", qpsol_options=self.qp_options(), hess_lag=self.hess_lag,
                        **self._jit_options(), hessian_approximation="exact", print_header=False,
                        print_iteration=False, print_status=False, error_on_fail=False)
            if kind == "rti":
                # one full Gauss-Newton step; the multipliers of the bounds and parameters are never used
                # (about 45 us per call saved), the step check tolerates hpipm's 1e-8 bound slack
                opts.update(max_iter=1, max_iter_ls=0, calc_lam_p=False, calc_lam_x=False, bound_consistency=False)
            else:
                opts.update(max_iter=self.cfg.sqp_max_iter, tol_pr=1e-8, tol_du=1e-8)
            if self.cfg.codegen == "cached":
                return self._compiled_solver("seal_nmpc_" + kind, opts)
            return cs.nlpsol("seal_nmpc_" + kind, "sqpmethod", self.nlp, opts)
        if kind == "ipopt":
            opts = dict(quiet, error_on_fail=False,
                        ipopt={"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 500})
            return cs.nlpsol("seal_nmpc_ipopt", "ipopt", self.nlp, opts)
        raise ValueError(f"unknown solver kind '{kind}' (rti, sqp, ipopt)")
