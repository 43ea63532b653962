"""The planner's cost function (paper eqs. 11-23): one function returning cost and gradient.

Decision variables ``x = [q.ravel() (3(M-1),), tau (M,)]``: inner waypoints ``q`` [m, world
ENU] and unconstrained time variables ``tau`` mapped to durations ``T`` [s] by the C^2 map
of :mod:`seal_planner.core.minco`. The cost is::

    K = w_E * sum_i J_i  +  rho * T_sum  +  lambda_s J^s + lambda_d J^d + lambda_f J^f

* ``J_i``: jerk energy of piece i (closed form, minco module).
* ``J^*`` (eq. 13): penalties sampled at fixed times ``t_k = k delta`` after the trajectory
  start, ``k = 0..kappa``, ``kappa = floor(T_sum / delta)``, trapezoid weights
  ``delta * (1/2, 1, ..., 1, 1/2)`` plus the last partial interval
  ``(T_sum - kappa delta) / 2 * [P(kappa delta) + P(T_sum)]``, so the cost is continuous in ``T``
  when ``kappa`` jumps (the end sample then uses the quantities of sample ``kappa + 1``).
  A sample at fixed time ``k delta`` lies in piece ``j`` at local time ``k delta - T_l``, so
  ``d t_local / d T_i = -1`` for the pieces ``i < j`` before it and 0 otherwise; the end sample
  ``P(T_sum)`` sits at local time ``T_{M-1}`` of the last piece.
* static clearance (eqs. 18-19): ``max(d_a^k - d(p_k), 0)^3``, ``d_a^k = d_q^k + d_s``, ``d`` the
  ESDF distance (trilinear, analytic gradient).
* dynamic clearance (eqs. 20-22): for each predicted obstacle ``mu`` (constant velocity),
  ``max((d_r^k + r_mu)^2 - dist_mu(p_k, t_k)^2, 0)^3`` with ``d_r^k = d_q^k + d_c``. Obstacles are
  vertical cylinders of radius ``r_mu`` and half height ``h_mu`` seen as capsules
  (:mod:`seal_planner.core.moving_obstacle`, the geometry the check, the front end and the
  replanner use too): ``dist`` is the distance from ``p`` to the cylinder's axis segment, i.e. the
  horizontal distance to the axis while ``p`` is within the obstacle's height and the distance to
  the segment's end point above/below it. The obstacle radius is added to ``d_r^k``
  because eq. 21 measures from the obstacle centre. Samples later than the obstacle's
  prediction horizon (eq. 20's ``tau``) are not penalised (the replanner covers them).
* feasibility (eq. 23): ``max(|v|^2 - v_max^2, 0)^3 + max(|a|^2 - a_max^2, 0)^3``.

``d_q^k`` (the FRS radius incl. the vehicle radius, one per sample, from the reachable-set
module) and the obstacle predictions at ``t_k`` are **constants within one optimisation**:
they enter the cost but not its gradient with respect to ``(q, T)``; the planner recomputes
them between optimisations (optimizer module). Samples beyond the end of the ``d_q`` array
use its last value.

:class:`Objective` evaluates everything (band fill, band LU, energy, sampling, adjoint) in a
single ``@njit(cache=True)`` call with preallocated work arrays; ``reference_objective`` in
``tests/reference/planner.py`` is the plain numpy/scipy implementation (LAPACK band LU,
vectorised sampling) the tests compare it with.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import minco
from .esdf import trilinear_distance_gradient
from .moving_obstacle import OBS_COLUMNS, OBS_HALF_HEIGHT, OBS_RADIUS, axis_offset


@dataclass(frozen=True)
class CostTerm:
    """One term of the cost, declared once.

    name: key of :meth:`Objective.terms` (its unweighted value); weight: the
    :class:`ObjectiveProblem` (and ``PlannerConfig``) field that weights it; retry_status: the status
    of the planner's post-optimisation check that raises this weight on a retry ("" = none).
    Its per-sample kernel (penalties) is one of the ``_nb_*_penalty`` functions below.
    """

    name: str
    weight: str
    retry_status: str = ""


#: every cost term, in the order of ``Objective.terms`` (a new penalty: a row here, a field in
#: ObjectiveProblem / PlannerConfig, its entry in _PAR_FIELDS, and its small kernel called from the
#: sampling loop of _nb_objective)
COST_TERMS = (
    CostTerm("energy", "w_energy"),
    CostTerm("time", "rho"),
    CostTerm("static", "lambda_s", "clearance_violated"),
    CostTerm("dynamic", "lambda_d", "dynamic_clearance_violated"),
    CostTerm("velocity", "lambda_f", "limits_violated"),
    CostTerm("acceleration", "lambda_f", "limits_violated"),
)
TERM_NAMES = tuple(t.name for t in COST_TERMS)
_T_ENERGY, _T_TIME, _T_STATIC, _T_DYNAMIC, _T_VELOCITY, _T_ACCELERATION = range(len(COST_TERMS))
#: the weight a failed check raises on a retry, per check status
RETRY_WEIGHTS = {t.retry_status: t.weight for t in COST_TERMS if t.retry_status}

#: the problem's scalar settings in the order of the kernel's ``par`` vector (then the static-map flag)
_PAR_FIELDS = ("d_s", "d_c", "v_max", "a_max", "rho", "w_energy", "lambda_s", "lambda_d", "lambda_f")
_P_DS, _P_DC, _P_VMAX, _P_AMAX, _P_RHO, _P_WE, _P_LS, _P_LD, _P_LF, _P_STATIC = range(len(_PAR_FIELDS) + 1)


@dataclass(kw_only=True)
class ObjectiveProblem:
    """Everything the cost needs besides the decision variables (SI units, world ENU).

    head, tail: (3, 3) rows p, v, a of the start and end state. num_pieces M >= 1.
    time_map: "rational" or "bounded"; t_lo, t_hi (M,) [s] bounds of the bounded map.
    delta [s] sample period; dq (K,) [m] FRS radius incl. vehicle radius per sample k.
    d_s, d_c [m] static / dynamic clearances; v_max [m/s], a_max [m/s^2]; rho [1/s] time weight;
    lambda_s, lambda_d, lambda_f penalty weights: no defaults, the planner passes its
    ``PlannerConfig`` values (one home per setting). w_energy: jerk-energy weight (1: eq. 11's scale).
    grid, origin, resolution: the ESDF (``Esdf.grid`` etc.); grid None = no static penalty.
    obstacles (n, 8): [px, py, pz] centre at the trajectory start time, [vx, vy, vz] [m/s],
    radius [m], half height [m]; obstacle_tmax (n,) [s]: last sample time (relative to the
    trajectory start) that the obstacle's prediction covers.
    """

    head: np.ndarray
    tail: np.ndarray
    num_pieces: int
    delta: float
    dq: np.ndarray
    d_s: float
    d_c: float
    v_max: float
    a_max: float
    rho: float
    lambda_s: float
    lambda_d: float
    lambda_f: float
    w_energy: float = 1.0
    time_map: str = "rational"
    t_lo: np.ndarray | None = None
    t_hi: np.ndarray | None = None
    grid: np.ndarray | None = None
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    resolution: float = 0.1
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, OBS_COLUMNS)))
    obstacle_tmax: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        self.head = np.ascontiguousarray(self.head, dtype=float).reshape(3, 3)
        self.tail = np.ascontiguousarray(self.tail, dtype=float).reshape(3, 3)
        self.num_pieces = int(self.num_pieces)
        if self.num_pieces < 1:
            raise ValueError("num_pieces must be >= 1")
        if not (self.delta > 0 and math.isfinite(self.delta)):
            raise ValueError("delta must be finite and > 0")
        self.dq = np.ascontiguousarray(np.atleast_1d(self.dq), dtype=float)
        if self.dq.ndim != 1 or self.dq.size == 0 or not np.all(np.isfinite(self.dq)) or np.any(self.dq < 0):
            raise ValueError("dq must be a non-empty 1-D array of finite radii >= 0")
        if not (np.all(np.isfinite(self.head)) and np.all(np.isfinite(self.tail))):
            raise ValueError("head and tail states must be finite")
        if self.time_map not in minco.TIME_MAPS:
            raise ValueError(f"time_map must be one of {minco.TIME_MAPS}")
        M = self.num_pieces
        if self.time_map == "bounded":
            self.t_lo = np.ascontiguousarray(np.broadcast_to(self.t_lo, (M,)), dtype=float)
            self.t_hi = np.ascontiguousarray(np.broadcast_to(self.t_hi, (M,)), dtype=float)
            if np.any(~(self.t_lo > 0)) or np.any(~(self.t_hi > self.t_lo)):
                raise ValueError("bounded time map needs 0 < t_lo < t_hi")
        else:
            self.t_lo = np.zeros(M)
            self.t_hi = np.ones(M)
        if self.grid is not None:
            self.grid = np.ascontiguousarray(self.grid, dtype=float)
        self.origin = np.ascontiguousarray(self.origin, dtype=float).reshape(3)
        self.obstacles = np.ascontiguousarray(np.asarray(self.obstacles, float).reshape(-1, OBS_COLUMNS))
        self.obstacle_tmax = np.ascontiguousarray(np.asarray(self.obstacle_tmax, float).reshape(-1))
        if self.obstacle_tmax.shape[0] != self.obstacles.shape[0]:
            raise ValueError("obstacle_tmax needs one entry per obstacle")
        if not (np.all(np.isfinite(self.obstacles)) and not np.any(np.isnan(self.obstacle_tmax))):
            raise ValueError("obstacles must be finite")

    @property
    def num_vars(self) -> int:
        return 3 * (self.num_pieces - 1) + self.num_pieces

    def params_vector(self) -> np.ndarray:
        """The kernel's ``par`` vector: the fields of ``_PAR_FIELDS``, then 1.0 with a static map."""
        return np.array([float(getattr(self, f)) for f in _PAR_FIELDS] + [0.0 if self.grid is None else 1.0])

    # ------------------------------------------------------------------ variables
    def pack(self, q, T) -> np.ndarray:
        """x from waypoints q (M-1, 3) [m] and durations T (M,) [s]."""
        q = np.asarray(q, float).reshape(-1, 3)
        T = np.asarray(T, float).reshape(-1)
        if q.shape[0] != self.num_pieces - 1 or T.shape[0] != self.num_pieces:
            raise ValueError(f"expected {self.num_pieces - 1} waypoints and {self.num_pieces} durations")
        tau = minco.tau_from_time(T, self.time_map, self.t_lo, self.t_hi)
        return np.concatenate([q.ravel(), tau])

    def unpack(self, x):
        """(q (M-1, 3), T (M,)) from x."""
        x = np.asarray(x, float)
        nq = 3 * (self.num_pieces - 1)
        q = x[:nq].reshape(-1, 3)
        T = minco.time_from_tau(x[nq:], self.time_map, self.t_lo, self.t_hi)
        return q, T


# =========================================================================== compiled kernel
@njit(cache=True)
def _nb_objective(x, head, tail, tmode, tlo, thi, delta, dq, par, grid, origin, res, obs, obs_tmax,
                  band, c, lam, q, T, dT, gT, S, grad, terms):
    """Cost; writes the gradient w.r.t. x into grad and the unweighted terms into terms (6,).

    Work arrays: band (6M, 13), c, lam (6M, 3), q (M-1, 3), T, dT, gT, S (M,). Returns inf if the MINCO
    system is singular or the cost is not finite.
    """
    M = T.shape[0]
    nq = M - 1
    rho, w_e = par[_P_RHO], par[_P_WE]
    # the settings as locals once (the per-sample kernels below get them as scalars, not through par)
    d_s, d_c, v_max, a_max = par[_P_DS], par[_P_DC], par[_P_VMAX], par[_P_AMAX]
    lam_s, lam_d, lam_f, use_static = par[_P_LS], par[_P_LD], par[_P_LF], par[_P_STATIC] > 0.5
    v2max = v_max * v_max
    a2max = a_max * a_max
    n_obs = obs.shape[0]
    grad[:] = 0.0
    for i in range(nq):
        for d in range(3):
            q[i, d] = x[3 * i + d]
    minco._nb_time_map(x[3 * nq:], tmode, tlo, thi, T, dT)
    for i in range(M):
        if not (T[i] > 0.0) or not math.isfinite(T[i]):
            return math.inf
    if not minco._nb_solve_coeffs(T, head, tail, q, band, c):
        return math.inf
    lam[:, :] = 0.0
    gT[:] = 0.0
    S[:] = 0.0
    for i in range(len(terms)):
        terms[i] = 0.0
    energy = minco._nb_energy(c, T, w_e, lam, gT)
    terms[_T_ENERGY] = energy
    Tsum = 0.0
    for i in range(M):
        Tsum += T[i]
        gT[i] += rho
    cost = energy + rho * Tsum
    terms[_T_TIME] = Tsum
    kappa = int(math.floor(Tsum / delta))
    partial = 0.5 * (Tsum - kappa * delta)
    K = dq.shape[0]
    j = 0
    tstart = 0.0
    P_kappa = 0.0
    P_end = 0.0
    for k in range(kappa + 2):
        if k <= kappa:
            t_abs = k * delta
            while j < M - 1 and t_abs >= tstart + T[j]:
                tstart += T[j]
                j += 1
            s = t_abs - tstart
            w = _nb_trapezoid_weight(k, kappa, delta, partial)
        else:  # the end point P(T_sum), with the quantities of sample kappa + 1
            j = M - 1
            s = T[M - 1]
            t_abs = (kappa + 1) * delta
            w = partial
        r = 6 * j
        s2 = s * s
        s3 = s2 * s
        s4 = s3 * s
        s5 = s4 * s
        px, vx, ax, jx = _nb_piece_eval(c, r, 0, s, s2, s3, s4, s5)
        py, vy, ay, jy = _nb_piece_eval(c, r, 1, s, s2, s3, s4, s5)
        pz, vz, az, jz = _nb_piece_eval(c, r, 2, s, s2, s3, s4, s5)
        # ---- the penalties at this sample (GCOPTER's attachPenaltyFunctional): their weighted sum P, its
        # gradient with respect to position, velocity and acceleration, and w times each unweighted term
        dqk = dq[min(k, K - 1)]
        P = 0.0
        gpx = gpy = gpz = 0.0
        if use_static:
            dist, ex, ey, ez = trilinear_distance_gradient(grid, origin, res, px, py, pz)
            pen, gg = _nb_clearance_penalty(dist, dqk + d_s, lam_s)
            if pen > 0.0:
                P += lam_s * pen
                terms[_T_STATIC] += w * pen
                gpx += gg * ex
                gpy += gg * ey
                gpz += gg * ez
        dr = dqk + d_c
        for mu in range(n_obs):
            if t_abs > obs_tmax[mu]:
                continue
            dx, dy, dz = axis_offset(px, py, pz, obs[mu, 0] + obs[mu, 3] * t_abs, obs[mu, 1] + obs[mu, 4] * t_abs,
                                     obs[mu, 2] + obs[mu, 5] * t_abs, obs[mu, OBS_HALF_HEIGHT])
            pen, gg = _nb_capsule_penalty(dx, dy, dz, dr + obs[mu, OBS_RADIUS], lam_d)
            if pen > 0.0:
                P += lam_d * pen
                terms[_T_DYNAMIC] += w * pen
                gpx += gg * dx
                gpy += gg * dy
                gpz += gg * dz
        gvx = gvy = gvz = 0.0
        pen, gg = _nb_limit_penalty(vx, vy, vz, v2max, lam_f)
        if pen > 0.0:
            P += lam_f * pen
            terms[_T_VELOCITY] += w * pen
            gvx, gvy, gvz = gg * vx, gg * vy, gg * vz
        gax = gay = gaz = 0.0
        pen, gg = _nb_limit_penalty(ax, ay, az, a2max, lam_f)
        if pen > 0.0:
            P += lam_f * pen
            terms[_T_ACCELERATION] += w * pen
            gax, gay, gaz = gg * ax, gg * ay, gg * az
        if k == kappa:
            P_kappa = P
        if k == kappa + 1:
            P_end = P
        if w != 0.0 and P != 0.0:
            cost += w * P
            gp = (gpx, gpy, gpz)
            gv = (gvx, gvy, gvz)
            ga = (gax, gay, gaz)
            for d in range(3):
                gpd = w * gp[d]
                gvd = w * gv[d]
                gad = w * ga[d]
                lam[r, d] += gpd
                lam[r + 1, d] += gpd * s + gvd
                lam[r + 2, d] += gpd * s2 + 2.0 * gvd * s + 2.0 * gad
                lam[r + 3, d] += gpd * s3 + 3.0 * gvd * s2 + 6.0 * gad * s
                lam[r + 4, d] += gpd * s4 + 4.0 * gvd * s3 + 12.0 * gad * s2
                lam[r + 5, d] += gpd * s5 + 5.0 * gvd * s4 + 20.0 * gad * s3
            dts = w * (gpx * vx + gpy * vy + gpz * vz + gvx * ax + gvy * ay + gvz * az
                       + gax * jx + gay * jy + gaz * jz)
            if k <= kappa:
                S[j] += dts
            else:
                gT[M - 1] += dts
    # derivative of the partial interval's weight w.r.t. T_sum (= every T_i)
    half = 0.5 * (P_kappa + P_end)
    acc = 0.0
    for i in range(M - 1, -1, -1):
        gT[i] += half - acc
        acc += S[i]
    # adjoint through MINCO
    minco._nb_propagate(band, c, T, lam, gT)
    for i in range(nq):
        for d in range(3):
            grad[3 * i + d] = lam[6 * i + 5, d]
    for i in range(M):
        grad[3 * nq + i] = gT[i] * dT[i]
    if not math.isfinite(cost):
        return math.inf
    return cost


@njit(cache=True, inline="always")
def _nb_trapezoid_weight(k, kappa, delta, partial):
    """Quadrature weight of regular sample k (eq. 13 with the partial last interval, module docstring)."""
    if kappa == 0:
        return partial
    if k == 0:
        return 0.5 * delta
    if k == kappa:
        return 0.5 * delta + partial
    return delta


# Per-term penalty kernels: scalars in, (unweighted penalty, d(weighted penalty)/d(argument) factor) out.
@njit(cache=True, inline="always")
def _nb_clearance_penalty(dist, clearance, lam_s):
    """Static clearance (eqs. 18-19): ``max(clearance - dist, 0)^3`` and ``lam_s d/d dist`` of it."""
    psi = clearance - dist
    if psi > 0.0:
        return psi * psi * psi, -lam_s * 3.0 * psi * psi
    return 0.0, 0.0


@njit(cache=True, inline="always")
def _nb_capsule_penalty(dx, dy, dz, R, lam_d):
    """Moving obstacle (eqs. 20-22): ``max(R^2 - |d|^2, 0)^3`` for the offset d from the capsule's axis
    (``R = d_r + r``) and the factor g of its weighted gradient ``g d``."""
    psi = R * R - (dx * dx + dy * dy + dz * dz)
    if psi > 0.0:
        return psi * psi * psi, -lam_d * 6.0 * psi * psi
    return 0.0, 0.0


@njit(cache=True, inline="always")
def _nb_limit_penalty(x, y, z, limit2, lam_f):
    """Feasibility (eq. 23): ``max(|x|^2 - limit^2, 0)^3`` and the factor g of its weighted gradient ``g x``."""
    vv = x * x + y * y + z * z - limit2
    if vv > 0.0:
        return vv * vv * vv, lam_f * 6.0 * vv * vv
    return 0.0, 0.0


@njit(cache=True)
def _nb_piece_eval(c, r, d, s, s2, s3, s4, s5):
    """Position, velocity, acceleration, jerk (axis d) of the piece whose coefficients start at row r."""
    c0, c1, c2, c3, c4, c5 = c[r, d], c[r + 1, d], c[r + 2, d], c[r + 3, d], c[r + 4, d], c[r + 5, d]
    p = c0 + c1 * s + c2 * s2 + c3 * s3 + c4 * s4 + c5 * s5
    v = c1 + 2.0 * c2 * s + 3.0 * c3 * s2 + 4.0 * c4 * s3 + 5.0 * c5 * s4
    a = 2.0 * c2 + 6.0 * c3 * s + 12.0 * c4 * s2 + 20.0 * c5 * s3
    j = 6.0 * c3 + 24.0 * c4 * s + 60.0 * c5 * s2
    return p, v, a, j


class Objective:
    """Cost and gradient of an :class:`ObjectiveProblem`; callable as ``f, g = obj(x)``.

    ``evaluations`` counts calls. Work arrays are allocated once, so one instance must not
    be used from two threads at the same time.
    """

    def __init__(self, problem: ObjectiveProblem):
        self.problem = problem
        M = problem.num_pieces
        self._band = np.zeros((6 * M, 2 * minco.BW + 1))
        self._c = np.zeros((6 * M, 3))
        self._lam = np.zeros((6 * M, 3))
        self._q = np.zeros((M - 1, 3))
        self._T = np.zeros(M)
        self._dT = np.zeros(M)
        self._gT = np.zeros(M)
        self._S = np.zeros(M)
        self._terms = np.zeros(len(TERM_NAMES))
        self._par = problem.params_vector()
        self._tmode = 0 if problem.time_map == "rational" else 1
        self._grid = problem.grid if problem.grid is not None else np.zeros((1, 1, 1))
        self.evaluations = 0

    def __call__(self, x):
        """(cost, gradient (n,)) at x (n,); cost is inf where the trajectory is undefined."""
        x = np.ascontiguousarray(x, dtype=float)
        g = np.empty(x.shape[0])
        pb = self.problem
        f = _nb_objective(x, pb.head, pb.tail, self._tmode, pb.t_lo, pb.t_hi, pb.delta, pb.dq, self._par,
                          self._grid, pb.origin, pb.resolution, pb.obstacles, pb.obstacle_tmax,
                          self._band, self._c, self._lam, self._q, self._T, self._dT, self._gT, self._S, g, self._terms)
        self.evaluations += 1
        return f, g

    def terms(self, x) -> dict:
        """The unweighted cost terms (TERM_NAMES) at x, e.g. ``static`` = J^s."""
        self(x)
        self.evaluations -= 1
        return dict(zip(TERM_NAMES, self._terms.tolist()))
