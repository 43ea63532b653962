"""Limited-memory BFGS for smooth (or piecewise-C^2) unconstrained problems: the LBFGS-Lite algorithm.

A numpy implementation, written from the algorithm's description (Liu & Nocedal's L-BFGS
with the engineering choices of LBFGS-Lite, the optimiser used by the paper):

* two-loop recursion over the last ``mem_size`` correction pairs ``(s, y)``, initial
  inverse Hessian scaled by ``s.y / y.y`` of the newest pair;
* cautious update (Li & Fukushima 2001): a pair is stored only if
  ``s.y > cautious_factor * |s|^2 * |g_prev|``; otherwise the pair is skipped and the
  direction comes from the pairs already stored (LBFGS-Lite falls back to ``-g`` in that case;
  keeping the memory is the common "skip update" rule and wastes fewer evaluations);
* the Lewis-Overton line search for the weak Wolfe conditions (Armijo with ``f_dec_coeff``,
  curvature with ``s_curv_coeff``): double the step until bracketed, then bisect. A trial
  point whose cost is not finite counts as an Armijo failure (the step is halved) instead of
  aborting the solve, so cost functions may return ``inf`` where they are undefined;
* the first step has length 1 (``step = 1 / |d|``), later ones start at ``step = 1``; an
  optional ``step_bound(x, d)`` callback gives the largest admissible step;
* stopping tests: gradient ``|g|_inf / max(1, |x|_inf) < g_epsilon`` (CONVERGENCE), relative
  decrease over ``past`` iterations ``(f_{k-past} - f_k) / max(1, |f_k|) < delta`` (STOP),
  ``max_iterations``, a wall-clock budget ``time_budget`` [s] and a cancel hook
  ``callback(x, f, g, k) -> bool`` (True cancels).

The per-iteration vector work (pair update and two-loop recursion) is one small
``@njit(cache=True)`` kernel, :func:`_nb_update_direction`; ``two_loop_reference`` in
``tests/reference/planner.py`` is the plain numpy version the tests compare it with. Everything else is numpy.

Return codes keep LBFGS-Lite's names and values; ``LBFGS_TIMEOUT`` (3) is an addition. The
result always holds the best accepted point: on a line-search failure the solver returns
the last accepted iterate, never the failed trial.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

LBFGS_CONVERGENCE = 0
LBFGS_STOP = 1
LBFGS_CANCELED = 2
LBFGS_TIMEOUT = 3  #: addition: the wall-clock budget ran out
LBFGSERR_UNKNOWNERROR = -1024
LBFGSERR_INVALID_N = -1023
LBFGSERR_INVALID_MEMSIZE = -1022
LBFGSERR_INVALID_GEPSILON = -1021
LBFGSERR_INVALID_TESTPERIOD = -1020
LBFGSERR_INVALID_DELTA = -1019
LBFGSERR_INVALID_MINSTEP = -1018
LBFGSERR_INVALID_MAXSTEP = -1017
LBFGSERR_INVALID_FDECCOEFF = -1016
LBFGSERR_INVALID_SCURVCOEFF = -1015
LBFGSERR_INVALID_MACHINEPREC = -1014
LBFGSERR_INVALID_MAXLINESEARCH = -1013
LBFGSERR_INVALID_FUNCVAL = -1012
LBFGSERR_MINIMUMSTEP = -1011
LBFGSERR_MAXIMUMSTEP = -1010
LBFGSERR_MAXIMUMLINESEARCH = -1009
LBFGSERR_MAXIMUMITERATION = -1008
LBFGSERR_WIDTHTOOSMALL = -1007
LBFGSERR_INVALIDPARAMETERS = -1006
LBFGSERR_INCREASEGRADIENT = -1005

_NAMES = {v: k for k, v in dict(globals()).items() if k.startswith("LBFGS") and isinstance(v, int)}

_MESSAGES = {
    LBFGS_CONVERGENCE: "success: reached the gradient convergence criterion",
    LBFGS_STOP: "success: met the relative-decrease stopping criterion",
    LBFGS_CANCELED: "the iteration was cancelled by the callback",
    LBFGS_TIMEOUT: "the wall-clock budget ran out",
    LBFGSERR_UNKNOWNERROR: "unknown error",
    LBFGSERR_INVALID_N: "invalid number of variables",
    LBFGSERR_INVALID_MEMSIZE: "invalid mem_size",
    LBFGSERR_INVALID_GEPSILON: "invalid g_epsilon",
    LBFGSERR_INVALID_TESTPERIOD: "invalid past",
    LBFGSERR_INVALID_DELTA: "invalid delta",
    LBFGSERR_INVALID_MINSTEP: "invalid min_step",
    LBFGSERR_INVALID_MAXSTEP: "invalid max_step",
    LBFGSERR_INVALID_FDECCOEFF: "invalid f_dec_coeff",
    LBFGSERR_INVALID_SCURVCOEFF: "invalid s_curv_coeff",
    LBFGSERR_INVALID_MACHINEPREC: "invalid machine_prec",
    LBFGSERR_INVALID_MAXLINESEARCH: "invalid max_linesearch",
    LBFGSERR_INVALID_FUNCVAL: "the cost or gradient is not finite at the initial point",
    LBFGSERR_MINIMUMSTEP: "the line-search step became smaller than min_step",
    LBFGSERR_MAXIMUMSTEP: "the line-search step became larger than max_step",
    LBFGSERR_MAXIMUMLINESEARCH: "the line search reached max_linesearch evaluations",
    LBFGSERR_MAXIMUMITERATION: "reached max_iterations",
    LBFGSERR_WIDTHTOOSMALL: "the line-search bracket became narrower than machine precision",
    LBFGSERR_INVALIDPARAMETERS: "a logic error (negative line-search step)",
    LBFGSERR_INCREASEGRADIENT: "the search direction does not decrease the cost",
}


def status_name(code: int) -> str:
    """Symbolic name of a return code, e.g. ``"LBFGS_CONVERGENCE"``."""
    return _NAMES.get(code, f"LBFGS_CODE_{code}")


def status_message(code: int) -> str:
    return _MESSAGES.get(code, "unknown return code")


@dataclass
class LbfgsParams:
    """Solver settings (defaults of LBFGS-Lite; ``max_iterations = 0`` means no limit)."""

    mem_size: int = 8
    g_epsilon: float = 1.0e-5
    past: int = 3
    delta: float = 1.0e-6
    max_iterations: int = 0
    max_linesearch: int = 64
    min_step: float = 1.0e-20
    max_step: float = 1.0e20
    f_dec_coeff: float = 1.0e-4
    s_curv_coeff: float = 0.9
    cautious_factor: float = 1.0e-6
    machine_prec: float = 1.0e-16
    time_budget: float = math.inf  #: [s] wall clock for the whole solve

    def check(self, n: int) -> int:
        """0 if valid, else the LBFGSERR_INVALID_* code."""
        if n <= 0:
            return LBFGSERR_INVALID_N
        if self.mem_size <= 0:
            return LBFGSERR_INVALID_MEMSIZE
        if not self.g_epsilon >= 0.0:
            return LBFGSERR_INVALID_GEPSILON
        if self.past < 0:
            return LBFGSERR_INVALID_TESTPERIOD
        if not self.delta >= 0.0:
            return LBFGSERR_INVALID_DELTA
        if not self.min_step >= 0.0:
            return LBFGSERR_INVALID_MINSTEP
        if not self.max_step >= self.min_step:
            return LBFGSERR_INVALID_MAXSTEP
        if not (0.0 < self.f_dec_coeff < 1.0):
            return LBFGSERR_INVALID_FDECCOEFF
        if not (self.f_dec_coeff < self.s_curv_coeff < 1.0):
            return LBFGSERR_INVALID_SCURVCOEFF
        if not self.machine_prec > 0.0:
            return LBFGSERR_INVALID_MACHINEPREC
        if self.max_linesearch <= 0:
            return LBFGSERR_INVALID_MAXLINESEARCH
        if self.max_iterations < 0 or not self.time_budget > 0.0:
            return LBFGSERR_INVALIDPARAMETERS
        return 0


@dataclass
class LbfgsResult:
    """x (n,) best accepted point; f its cost; g its gradient; status code; iterations; evaluations."""

    x: np.ndarray
    f: float
    g: np.ndarray
    status: int
    iterations: int
    evaluations: int

    @property
    def success(self) -> bool:
        """True for CONVERGENCE and STOP (a converged solve)."""
        return self.status in (LBFGS_CONVERGENCE, LBFGS_STOP)

    @property
    def status_name(self) -> str:
        return status_name(self.status)

    @property
    def message(self) -> str:
        return status_message(self.status)


@njit(cache=True)
def _nb_update_direction(x, xp, g, gp, S, Y, YS, alpha, state, cautious_factor, d):
    """Store the pair (x - xp, g - gp) if it passes the cautious test, then d = -H g (two-loop).

    S, Y (m, n) pair memory; YS (m,); alpha (m,) work; state float array
    [end, bound, ys_last, yy_last] updated in place. Returns True if the pair was stored.
    """
    m, n = S.shape
    end = int(state[0])
    bound = int(state[1])
    ys = 0.0
    yy = 0.0
    ss = 0.0
    gpn = 0.0
    for i in range(n):
        si = x[i] - xp[i]
        yi = g[i] - gp[i]
        ys += yi * si
        yy += yi * yi
        ss += si * si
        gpn += gp[i] * gp[i]
    stored = ys > cautious_factor * ss * np.sqrt(gpn)
    if stored:
        for i in range(n):
            S[end, i] = x[i] - xp[i]
            Y[end, i] = g[i] - gp[i]
        YS[end] = ys
        state[2] = ys
        state[3] = yy
        bound = min(bound + 1, m)
        end = (end + 1) % m
        state[0] = end
        state[1] = bound
    for i in range(n):
        d[i] = -g[i]
    if bound > 0:
        j = end
        for _ in range(bound):
            j = (j - 1) % m
            a = 0.0
            for i in range(n):
                a += S[j, i] * d[i]
            a /= YS[j]
            alpha[j] = a
            for i in range(n):
                d[i] -= a * Y[j, i]
        scale = state[2] / state[3]
        for i in range(n):
            d[i] *= scale
        for _ in range(bound):
            b = 0.0
            for i in range(n):
                b += Y[j, i] * d[i]
            b = alpha[j] - b / YS[j]
            for i in range(n):
                d[i] += b * S[j, i]
            j = (j + 1) % m
    return stored


def _line_search(fun, x, f, g, step, d, xp, gp, step_min, step_max, prm: LbfgsParams, deadline):
    """Lewis-Overton weak-Wolfe line search from xp along d.

    Returns (code, x, f, g, step): code 0 when the weak Wolfe conditions hold at (x, f, g),
    else an LBFGSERR_* code or LBFGS_TIMEOUT; then (x, f, g) is the last trial that satisfied
    the Armijo condition, or the inputs if none did.
    """
    dginit = float(gp @ d)
    if dginit > 0.0:
        return LBFGSERR_INCREASEGRADIENT, x, f, g, step
    if step <= 0.0:
        return LBFGSERR_INVALIDPARAMETERS, x, f, g, step
    finit = f
    dgtest = prm.f_dec_coeff * dginit
    dstest = prm.s_curv_coeff * dginit
    mu, nu = 0.0, step_max
    brackt = touched = False
    count = 0
    while True:
        xt = xp + step * d
        ft, gt = fun(xt)
        ft = float(ft)
        gt = np.asarray(gt, dtype=float)
        count += 1
        dg = float(gt @ d)  # NaN/Inf anywhere in the gradient makes dg non-finite
        if not (math.isfinite(ft) and math.isfinite(dg)) or ft > finit + step * dgtest:
            nu = step
            brackt = True
        else:
            x, f, g = xt, ft, gt
            if dg < dstest:
                mu = step
            else:
                return 0, x, f, g, step
        if count >= prm.max_linesearch:
            return LBFGSERR_MAXIMUMLINESEARCH, x, f, g, step
        if brackt and (nu - mu) < prm.machine_prec * nu:
            return LBFGSERR_WIDTHTOOSMALL, x, f, g, step
        if deadline is not None and time.perf_counter() > deadline:
            return LBFGS_TIMEOUT, x, f, g, step
        step = 0.5 * (mu + nu) if brackt else 2.0 * step
        if step < step_min:
            return LBFGSERR_MINIMUMSTEP, x, f, g, step
        if step > step_max:
            if touched:
                return LBFGSERR_MAXIMUMSTEP, x, f, g, step
            touched = True
            step = step_max


class _Counted:
    """``fun`` counting its evaluations."""

    def __init__(self, fun):
        self.fun, self.evals = fun, 0

    def __call__(self, x):
        self.evals += 1
        return self.fun(x)


def _stop_code(prm: LbfgsParams, x, f: float, g, k: int, pf, deadline) -> int | None:
    """The stop tests after accepted iteration k, in order: gradient, relative decrease over ``past``
    iterations (``pf`` holds their costs; updated here), iteration count, deadline. None: go on."""
    gnorm = float(np.max(np.abs(g)))
    xnorm = float(np.max(np.abs(x)))
    if gnorm / max(1.0, xnorm) < prm.g_epsilon:
        return LBFGS_CONVERGENCE
    if prm.past > 0:
        if k >= prm.past:
            rate = (pf[k % prm.past] - f) / max(1.0, abs(f))
            if rate < prm.delta:
                return LBFGS_STOP
        pf[k % prm.past] = f
    if prm.max_iterations and k >= prm.max_iterations:
        return LBFGSERR_MAXIMUMITERATION
    if deadline is not None and time.perf_counter() > deadline:
        return LBFGS_TIMEOUT
    return None


def minimize(fun, x0, params: LbfgsParams | None = None, callback=None, step_bound=None) -> LbfgsResult:
    """Minimise ``fun`` from ``x0`` with L-BFGS.

    fun(x (n,)) -> (f float, g (n,)); callback(x, f, g, k) -> bool, called after each
    accepted iteration k (True cancels: LBFGS_CANCELED); step_bound(x, d) -> float, the
    largest step along d (optional). Returns an :class:`LbfgsResult` whose x is the best
    accepted point (for the error codes too).
    """
    prm = params or LbfgsParams()
    x = np.array(x0, dtype=float).reshape(-1)
    n = x.shape[0]
    code = prm.check(n)
    if code:
        return LbfgsResult(x, math.nan, np.full(n, math.nan), code, 0, 0)
    deadline = None if math.isinf(prm.time_budget) else time.perf_counter() + prm.time_budget
    counted = _Counted(fun)
    f, g = counted(x)
    f = float(f)
    g = np.array(g, dtype=float).reshape(-1)
    if not (math.isfinite(f) and np.all(np.isfinite(g))):
        return LbfgsResult(x, f, g, LBFGSERR_INVALID_FUNCVAL, 0, counted.evals)
    m = prm.mem_size
    S, Y = np.zeros((m, n)), np.zeros((m, n))
    YS, alpha = np.zeros(m), np.zeros(m)
    pf = np.zeros(max(prm.past, 1))
    if prm.past > 0:
        pf[0] = f
    state = np.zeros(4)  # end, bound, ys_last, yy_last
    d = -g
    gnorm = float(np.max(np.abs(g)))
    xnorm = float(np.max(np.abs(x)))
    if gnorm / max(1.0, xnorm) <= prm.g_epsilon:
        return LbfgsResult(x, f, g, LBFGS_CONVERGENCE, 0, counted.evals)
    step = 1.0 / float(np.linalg.norm(d))
    k = 1
    while True:
        xp, gp, fp = x, g, f
        step_min, step_max = prm.min_step, prm.max_step
        if step_bound is not None:
            step_max = min(step_max, float(step_bound(x, d)))
            if step >= step_max:
                step = 0.5 * step_max
        ls, x, f, g, step = _line_search(counted, x, f, g, step, d, xp, gp, step_min, step_max, prm, deadline)
        if ls != 0:
            # keep the best point: the line search may have found an Armijo point before failing
            if not (f <= fp):
                x, f, g = xp, fp, gp
            return LbfgsResult(x, f, g, ls, k if f < fp else k - 1, counted.evals)
        if callback is not None and callback(x, f, g, k):
            return LbfgsResult(x, f, g, LBFGS_CANCELED, k, counted.evals)
        stop = _stop_code(prm, x, f, g, k, pf, deadline)
        if stop is not None:
            return LbfgsResult(x, f, g, stop, k, counted.evals)
        k += 1
        _nb_update_direction(x, xp, g, gp, S, Y, YS, alpha, state, prm.cautious_factor, d)
        step = 1.0
