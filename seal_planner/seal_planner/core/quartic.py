"""Real roots of a depressed quartic in closed form (Ferrari), Newton-polished: the kinodynamic A*
heuristic's optimal time (``dJ/dT = 0`` is such a quartic, :mod:`seal_planner.core.astar_heuristic`).

:func:`_quartic_real_roots` is the compiled kernel the search calls; :func:`quartic_real_roots` its
Python entry point (sorted roots).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _cubic_largest_real_root(b, c, d):
    """Largest real root of x^3 + b x^2 + c x + d (Cardano / trigonometric form)."""
    p = c - b * b / 3.0
    q = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d
    shift = -b / 3.0
    disc = q * q / 4.0 + p * p * p / 27.0
    if disc > 0.0:
        s = math.sqrt(disc)
        u = -q / 2.0 + s
        w = -q / 2.0 - s
        return math.copysign(abs(u) ** (1.0 / 3.0), u) + math.copysign(abs(w) ** (1.0 / 3.0), w) + shift
    if p == 0.0:
        return shift
    r = 2.0 * math.sqrt(-p / 3.0)
    arg = min(1.0, max(-1.0, 3.0 * q / (p * r)))
    return r * math.cos(math.acos(arg) / 3.0) + shift  # k = 0 is the largest of the three


@njit(cache=True)
def _newton_quartic(x, p, q, r):
    for _ in range(4):
        f = ((x * x + p) * x + q) * x + r
        df = (4.0 * x * x + 2.0 * p) * x + q
        if df == 0.0:
            break
        x -= f / df
    return x


@njit(cache=True)
def _quadratic_pair(b, c):
    """Real roots of x^2 + b x + c: (ok, x1, x2)."""
    disc = b * b - 4.0 * c
    if disc < 0.0:
        return False, math.nan, math.nan
    sd = math.sqrt(disc)
    return True, (-b + sd) / 2.0, (-b - sd) / 2.0


@njit(cache=True)
def _quartic_real_roots(p, q, r):
    """Real roots of the depressed quartic x^4 + p x^2 + q x + r (Ferrari), Newton-polished.

    Returns ``(n, x0, x1, x2, x3)``: the count and the roots, the first ``n`` valid (the rest NaN).
    """
    x0 = x1 = x2 = x3 = math.nan
    n = 0
    scale = max(1.0, abs(p), math.sqrt(abs(r)))
    if abs(q) <= 1e-14 * scale * math.sqrt(scale):
        # biquadratic: y^2 + p y + r = 0, x = +-sqrt(y)
        ok, y1, y2 = _quadratic_pair(p, r)
        if ok:
            if y1 >= 0.0:
                x0, x1 = math.sqrt(y1), -math.sqrt(y1)
                n = 2
            if y2 >= 0.0:
                if n == 0:
                    x0, x1 = math.sqrt(y2), -math.sqrt(y2)
                else:
                    x2, x3 = math.sqrt(y2), -math.sqrt(y2)
                n += 2
    else:
        # the resolvent cubic m^3 + p m^2 + (p^2/4 - r) m - q^2/8 = 0 has a root m > 0 (q != 0)
        c1 = p * p / 4.0 - r
        c0 = -q * q / 8.0
        m = _cubic_largest_real_root(p, c1, c0)
        for _ in range(3):  # polish m
            fm = ((m + p) * m + c1) * m + c0
            dfm = (3.0 * m + 2.0 * p) * m + c1
            if dfm != 0.0:
                m -= fm / dfm
        if m > 0.0:
            s2m = math.sqrt(2.0 * m)
            # x^2 +- s2m x + (p/2 + m -+ q / (2 s2m)) = 0
            ok1, a1, a2 = _quadratic_pair(s2m, p / 2.0 + m - q / (2.0 * s2m))
            ok2, b1, b2 = _quadratic_pair(-s2m, p / 2.0 + m + q / (2.0 * s2m))
            if ok1:
                x0, x1 = a1, a2
                n = 2
            if ok2:
                if n == 0:
                    x0, x1 = b1, b2
                else:
                    x2, x3 = b1, b2
                n += 2
    if n >= 2:
        x0 = _newton_quartic(x0, p, q, r)
        x1 = _newton_quartic(x1, p, q, r)
    if n >= 4:
        x2 = _newton_quartic(x2, p, q, r)
        x3 = _newton_quartic(x3, p, q, r)
    return n, x0, x1, x2, x3


def quartic_real_roots(p: float, q: float, r: float) -> np.ndarray:
    """Real roots (sorted) of ``x^4 + p x^2 + q x + r`` by the closed form used in the heuristic."""
    res = _quartic_real_roots(float(p), float(q), float(r))
    return np.sort(np.array(res[1:1 + res[0]], dtype=float))
