"""The NMPC's optimal control problem (paper eqs. 25-26) transcribed for CasADi, built once.

Transcription: forward-Euler multiple shooting (eq. 26b) of the shared nominal model
``seal_msgs_py.vehicle.nominal_dynamics_casadi``, ``x_{k+1} = x_k + dt f(x_k, u_k, F_k)``.

Decision vector (stage-interleaved so hpipm sees the OCP structure), length
``nw = N (nx + nu) + nx``::

    w = [x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, x_N]     x: (9,) p v euler, u: (4,) T euler_dot

Constraints ``g`` per stage k: the gap ``x_k + dt f(x_k, u_k, F_k) - x_{k+1} = 0``
(hpipm's sign convention, DESIGN.md section 6). Rate limits, by ``rate_bounds``:

* ``euler_box`` (default): simple bounds on the Euler-angle rates, derived from the
  body-rate limits so that ``|W(phi, theta) euler_dot| <= body_rate_max`` holds for *every*
  attitude inside the tilt bound (:func:`euler_rate_box`); cheap for hpipm (box constraints).
* ``body_exact``: 3 more rows per stage, ``W(phi_k, theta_k) euler_dot_k`` in
  ``[-body_rate_max, body_rate_max]`` (exact, nonlinear, about 0.4 ms more per QP here).

Simple bounds: ``x_0`` fixed to the measured state, thrust in ``[thrust_min, thrust_max]``,
roll and pitch of ``x_1..x_N`` in ``[-tilt_max, tilt_max]`` (relaxed per tick when the
measured tilt is already beyond it, see :meth:`Ocp.tilt_bounds`).

Parameter vector ``p = [x_ref (N+1, 9) row-major, u_ref (N, 4), F (N, 3) [N, world]]``.

Cost (eq. 25, diagonal weights): ``sum_k 1/2 |x_k - x_ref,k|^2_Gp + 1/2 |u_k - u_ref,k|^2_Gu
+ 1/2 |x_N - x_ref,N|^2_GN``. It is a linear least-squares cost, so the Gauss-Newton
Hessian of the Lagrangian is the constant ``diag(G)`` (constraint curvature dropped);
sqpmethod gets it as ``hess_lag``.
"""
from __future__ import annotations

import casadi as cs
import numpy as np
from seal_msgs_py.vehicle import NF, NU, NX, VehicleParams, nominal_dynamics_casadi

from .config import NmpcConfig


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
        self.stride = NX + NU
        self.nw = N * self.stride + NX
        self.exact_rates = cfg.rate_bounds == "body_exact"
        self.ng_stage = NX + (3 if self.exact_rates else 0)
        self.ng = N * self.ng_stage
        self.np = (N + 1) * NX + N * NU + N * NF
        f = nominal_dynamics_casadi(vp)

        w = cs.SX.sym("w", self.nw)
        p = cs.SX.sym("p", self.np)
        xr = p[0:(N + 1) * NX]
        ur = p[(N + 1) * NX:(N + 1) * NX + N * NU]
        Fp = p[(N + 1) * NX + N * NU:]
        q = np.asarray(cfg.weights.state_diag(), float)
        r = np.asarray(cfg.weights.input_diag(), float)
        qn = cfg.weights.terminal_scale * q
        J = 0
        g = []
        hdiag = np.zeros(self.nw)
        for k in range(N):
            xk = w[self.ix(k)]
            uk = w[self.iu(k)]
            xn = w[self.ix(k + 1)]
            ex = xk - xr[k * NX:(k + 1) * NX]
            eu = uk - ur[k * NU:(k + 1) * NU]
            J += 0.5 * cs.dot(q * ex, ex) + 0.5 * cs.dot(r * eu, eu)
            g.append(xk + dt * f(xk, uk, Fp[k * NF:(k + 1) * NF]) - xn)
            phi, th = xk[6], xk[7]
            if self.exact_rates:
                g.append(cs.vertcat(uk[1] - cs.sin(th) * uk[3],
                                cs.cos(phi) * uk[2] + cs.sin(phi) * cs.cos(th) * uk[3],
                                -cs.sin(phi) * uk[2] + cs.cos(phi) * cs.cos(th) * uk[3]))  # noqa: E128
            hdiag[self.ix(k)] = q
            hdiag[self.iu(k)] = r
        ex = w[self.ix(N)] - xr[N * NX:]
        J += 0.5 * cs.dot(qn * ex, ex)
        hdiag[self.ix(N)] = qn
        self.hess_diag = hdiag
        self.nlp = {"x": w, "p": p, "f": J, "g": cs.vertcat(*g)}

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
        self.rate_box = np.asarray(vp.body_rate_max, float) if self.exact_rates else euler_rate_box(vp)
        for k in range(N):
            iu = self.iu(k)
            self.lbx[iu.start] = vp.thrust_min
            self.ubx[iu.start] = vp.thrust_max
            if not self.exact_rates:
                self.lbx[iu.start + 1:iu.stop] = -self.rate_box
                self.ubx[iu.start + 1:iu.stop] = self.rate_box
        for k in range(1, N + 1):
            o = self.ix(k).start
            self.lbx[o + 6:o + 8] = -vp.tilt_max
            self.ubx[o + 6:o + 8] = vp.tilt_max
        wmax = np.asarray(vp.body_rate_max, float)
        self.lbg = np.zeros(self.ng)
        self.ubg = np.zeros(self.ng)
        for k in range(N if self.exact_rates else 0):
            o = k * self.ng_stage + NX
            self.lbg[o:o + 3] = -wmax
            self.ubg[o:o + 3] = wmax

    # ------------------------------------------------------------------ layout
    def ix(self, k: int) -> slice:
        """Slice of x_k in w."""
        return slice(k * self.stride, k * self.stride + NX)

    def iu(self, k: int) -> slice:
        """Slice of u_k in w (k < N)."""
        return slice(k * self.stride + NX, (k + 1) * self.stride)

    def split(self, wv: np.ndarray):
        """``(states (N+1, 9), inputs (N, 4))`` views of a decision vector."""
        body = wv[:self.N * self.stride].reshape(self.N, self.stride)
        X = np.vstack([body[:, :NX], wv[None, self.N * self.stride:]])
        return X, body[:, NX:]

    def join(self, X: np.ndarray, U: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Decision vector from states (N+1, 9) and inputs (N, 4) (written into ``out`` if given)."""
        out = np.empty(self.nw) if out is None else out
        body = out[:self.N * self.stride].reshape(self.N, self.stride)
        body[:, :NX] = X[:self.N]
        body[:, NX:] = U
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
                    lbx[o + 6:o + 8] = -tilt
                    ubx[o + 6:o + 8] = tilt
                self._tilt_relaxed = False
            return
        # Euler rates the bounds allow for roll and pitch (exact mode: a conservative half of the body limit)
        rate = self.rate_box[:2] if not self.exact_rates else 0.5 * np.asarray(self.vp.body_rate_max[:2], float)
        for k in range(1, self.N + 1):
            o = self.ix(k).start
            bnd = np.maximum(tilt, (a - k * self.dt * rate) * 1.01 + 1e-3)
            lbx[o + 6:o + 8] = -bnd
            ubx[o + 6:o + 8] = bnd
        self._tilt_relaxed = True

    # ------------------------------------------------------------------ solvers
    def make_solver(self, kind: str | None = None):
        """CasADi nlpsol for ``kind`` in ``rti`` | ``sqp`` | ``ipopt`` (default: the config's)."""
        kind = kind or self.cfg.solver
        quiet = {"print_time": False}
        if kind in ("rti", "sqp"):
            hp = {"mode": self.cfg.hpipm_mode, "iter_max": self.cfg.hpipm_iter_max}
            if self.cfg.hpipm_tol > 0.0:
                hp.update({k: self.cfg.hpipm_tol for k in ("res_g_max", "res_b_max", "res_d_max", "res_m_max")})
            qp_opts = {"error_on_fail": False, "print_time": False, "hpipm": hp}
            opts = dict(quiet, qpsol="hpipm", qpsol_options=qp_opts, hess_lag=self.hess_lag,
                        hessian_approximation="exact", print_header=False, print_iteration=False,
                        print_status=False, error_on_fail=False)
            if kind == "rti":
                # one full Gauss-Newton step; the multipliers of the bounds and parameters are never used
                # (about 45 us per call saved), the step check tolerates hpipm's 1e-8 bound slack
                opts.update(max_iter=1, max_iter_ls=0, calc_lam_p=False, calc_lam_x=False, bound_consistency=False)
            else:
                opts.update(max_iter=self.cfg.sqp_max_iter, tol_pr=1e-8, tol_du=1e-8)
            return cs.nlpsol("seal_nmpc_" + kind, "sqpmethod", self.nlp, opts)
        if kind == "ipopt":
            opts = dict(quiet, error_on_fail=False,
                        ipopt={"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 500})
            return cs.nlpsol("seal_nmpc_ipopt", "ipopt", self.nlp, opts)
        raise ValueError(f"unknown solver kind '{kind}' (rti, sqp, ipopt)")
