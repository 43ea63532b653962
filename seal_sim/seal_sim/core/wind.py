"""Wind: a mean field (uniform plus box zones with smooth edges) and turbulence.

``velocity(p) = mean + sum_zones weight_z(p) * zone.velocity + turbulence``  [m/s, world ENU]

* **Zones** are axis-aligned boxes (a fan's jet, a gap between buildings) whose velocity is
  *added* to the uniform mean. With ``edge = e > 0`` the weight ramps smoothly (C1 smoothstep)
  from 0 at ``e/2`` outside each face to 1 at ``e/2`` inside it (0.5 on the face); the weights
  of the three axes multiply. ``edge = 0`` is a hard box.
* **Turbulence** is spatially uniform (one gust history for the whole map) and advanced in
  time by :meth:`WindField.step`. Each model is a :class:`Turbulence` subclass registered by
  name in :data:`TURBULENCE_MODELS` (``WindConfig.model`` accepts exactly those names; a new
  model is a class with the ``@register_turbulence`` decorator, held to the contract of
  ``tests/test_wind_models.py``). The shipped models:

  - ``gauss_markov``: per world axis the exactly discretised first-order Gauss-Markov
    process ``w[k+1] = a w[k] + sigma sqrt(1 - a^2) n[k]``, ``a = exp(-dt/tau)``; started
    from its stationary distribution, so ``Var w[k] = sigma^2`` at every step for any
    (even varying) dt. "Wind with variance 1 m^2/s^2" (paper) is ``sigma2: 1``.
  - ``dryden``: MIL-F-8785C forming filters driven by white noise, in the wind axes
    (u along the horizontal mean-wind direction, or world x if there is none; v = z x u;
    w = up)::

        H_u(s) ~ 1 / (1 + T_u s),   H_v,w(s) ~ (1 + sqrt(3) T s) / (1 + T s)^2,   T = L / V

    with the low-altitude scale lengths ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``
    (h in ft, clamped to the spec's 10..1000 ft) unless ``scale_lengths`` are given, and ``V``
    = ``dryden.airspeed``. The filters are discretised exactly (``A_d = expm(A dt)``, the
    process-noise covariance from Van Loan's method), the output gains scaled so that each
    axis' stationary variance is exactly ``sigma2`` — the correct discrete noise scaling at
    any dt — and the state starts from the stationary distribution.
  - ``none``: no turbulence.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
from numba import njit
from seal_msgs_py.params import param

FT = 0.3048  #: [m] per foot

#: turbulence models by name (``WindConfig.model``), filled by :func:`register_turbulence`
TURBULENCE_MODELS: dict[str, type[Turbulence]] = {}


def _per_axis(val, name: str, positive: bool, hi: float) -> list[float]:
    """A scalar or a 3-list of finite numbers in [0, hi] (> 0 if positive) -> 3-list (ValueError naming ``name``)."""
    vals = [val] * 3 if isinstance(val, (int, float)) and not isinstance(val, bool) else val
    if not isinstance(vals, (list, tuple)) or len(vals) != 3:
        raise ValueError(f"field '{name}': expected a number or a list of 3 numbers, got {val!r}")
    out = []
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not -math.inf < v < math.inf:  # (no float() of a huge int)
            raise ValueError(f"field '{name}': expected finite numbers, got {val!r}")
        if (positive and v <= 0) or v < 0 or v > hi:
            raise ValueError(f"field '{name}': values must be {'> 0' if positive else '>= 0'} and <= {hi:g}, got {val!r}")
        out.append(float(v))
    return out


@dataclass(kw_only=True)
class WindZone:
    """An axis-aligned box whose wind velocity adds to the uniform mean."""

    min: list[float] = param(unit="m", length=3, lo=-1e4, hi=1e4, doc="lower corner (world)")
    max: list[float] = param(unit="m", length=3, lo=-1e4, hi=1e4, doc="upper corner (world)")
    velocity: list[float] = param(unit="m/s", length=3, lo=-50.0, hi=50.0, doc="wind added inside the zone (world)")
    edge: float = param(0.0, unit="m", lo=0.0, hi=100.0, doc="width of the smooth transition across each face")
    name: str = param("", doc="label for markers and logs")

    def __post_init__(self):
        if any(a >= b for a, b in zip(self.min, self.max)):
            raise ValueError(f"zone min {self.min} must be below max {self.max} on every axis")


@dataclass(kw_only=True)
class DrydenConfig:
    """Parameters of the Dryden forming filters."""

    airspeed: float = param(5.0, unit="m/s", gt=0.0, hi=100.0, doc="V: speed through the frozen turbulence field (T = L / V)")
    altitude: float = param(3.0, unit="m", gt=0.0, hi=1e4, doc="height for the MIL-F-8785C low-altitude scale lengths")
    scale_lengths: list[float] = param([], unit="m", gt=0.0, hi=1e4, doc="explicit [L_u, L_v, L_w] (empty: from altitude)")

    def __post_init__(self):
        if self.scale_lengths and len(self.scale_lengths) != 3:
            raise ValueError(f"field 'scale_lengths': expected [] or 3 values, got {self.scale_lengths}")

    def lengths(self) -> np.ndarray:
        """Scale lengths [L_u, L_v, L_w] [m]."""
        if self.scale_lengths:
            return np.asarray(self.scale_lengths, float)
        h = min(max(self.altitude / FT, 10.0), 1000.0)
        luv = h / (0.177 + 0.000823 * h) ** 1.2
        return np.array([luv, luv, h]) * FT


@dataclass(kw_only=True)
class WindConfig:
    """Wind of a scenario (see the module docstring)."""

    mean: list[float] = param([0.0, 0.0, 0.0], unit="m/s", length=3, lo=-50.0, hi=50.0, doc="uniform mean wind (world)")
    model: str = param("gauss_markov", choices=TURBULENCE_MODELS.keys(), doc="turbulence model (a registered name)")
    sigma2: Any = param(0.0, unit="m^2/s^2", lo=0.0, hi=100.0,
                        doc="turbulence variance, one number or per axis (x y z; u v w for dryden)")
    tau: Any = param(1.0, unit="s", gt=0.0, hi=1000.0, doc="Gauss-Markov correlation time, one number or per axis")
    dryden: DrydenConfig = field(default_factory=DrydenConfig, metadata=dict(doc="Dryden filter parameters"))
    zones: list[WindZone] = param([], doc="wind zones (boxes)")

    def __post_init__(self):
        self.sigma2 = _per_axis(self.sigma2, "sigma2", positive=False, hi=100.0)
        self.tau = _per_axis(self.tau, "tau", positive=True, hi=1000.0)


def zone_array(zones: list[WindZone]) -> np.ndarray:
    """Zones as an array (nz, 10): [min xyz, max xyz, velocity xyz, edge]."""
    a = np.zeros((len(zones), 10))
    for i, z in enumerate(zones):
        a[i] = [*z.min, *z.max, *z.velocity, z.edge]
    return a


def zone_weights(points, zones: np.ndarray) -> np.ndarray:
    """Weights (N, nz) in [0, 1] of the zones (array from :func:`zone_array`) at points (N, 3)."""
    p = np.atleast_2d(np.asarray(points, float))
    d = np.minimum(p[:, None, :] - zones[None, :, 0:3], zones[None, :, 3:6] - p[:, None, :])  # inside distance
    e = zones[None, :, 9:10]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(e > 0, np.clip(d / np.where(e > 0, e, 1.0) + 0.5, 0.0, 1.0), (d >= 0).astype(float))
    s = u * u * (3.0 - 2.0 * u)
    return np.prod(s, axis=-1)


@njit(cache=True)
def _mean_at(p, mean, zones, out):
    """Compiled mean wind at one point p (3,) into out (3,) (same as mean + zone_weights @ velocities)."""
    out[0], out[1], out[2] = mean[0], mean[1], mean[2]
    for z in range(zones.shape[0]):
        w = 1.0
        e = zones[z, 9]
        for i in range(3):
            d = min(p[i] - zones[z, i], zones[z, 3 + i] - p[i])
            if e > 0.0:
                u = min(max(d / e + 0.5, 0.0), 1.0)
            else:
                u = 1.0 if d >= 0.0 else 0.0
            w *= u * u * (3.0 - 2.0 * u)
        if w > 0.0:
            out[0] += w * zones[z, 6]
            out[1] += w * zones[z, 7]
            out[2] += w * zones[z, 8]


@njit(cache=True)
def _gm_advance(x, a, b, block, k, mean, base):
    """One exact Gauss-Markov step in place with the normals block[k:k+3]; base = mean + x."""
    for i in range(3):
        x[i] = a[i] * x[i] + b[i] * block[k + i]
        base[i] = mean[i] + x[i]


class NormalStream:
    """Standard normals for one turbulence history, drawn in blocks (one generator call per ~1000 steps).

    :meth:`take` reserves ``n`` values and returns their offset in :attr:`block`; the blocks
    grow from 16 to 4096 steps' worth, so a short run draws little and a long one rarely.
    """

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.block = np.zeros(0)
        self._k = 0
        self._refills = 0

    def take(self, n: int) -> int:
        """Offset k of n fresh normals ``block[k:k + n]`` (valid until the next call)."""
        if self._k + n > self.block.size:
            self.block = self.rng.standard_normal(min(4096, 16 << self._refills) * n)  # small first, then big
            self._refills += 1
            self._k = 0
        k = self._k
        self._k += n
        return k


class Turbulence:
    """Template of a turbulence model: a zero-mean stationary random process, the same everywhere.

    A subclass sets ``name`` and implements the four methods below; ``turbulence`` (3,) [m/s,
    world] holds the current value after :meth:`reset` and every :meth:`step`. The contract
    (``tests/test_wind_models.py``, run over every registered model): the same seed gives the
    same series; every value is finite; the long-run mean is zero and the per-axis variance
    is ``diag(stationary_covariance())``; the state starts from the stationary distribution, so
    a reset restarts a statistically identical history; any dt > 0 is exact.
    """

    name: str = ""

    def __init__(self, config: WindConfig, wind_axes: np.ndarray):
        self.turbulence = np.zeros(3)

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the state from the stationary distribution with ``rng``."""
        raise NotImplementedError

    def step(self, dt: float, normals: NormalStream, mean: np.ndarray, base: np.ndarray) -> None:
        """Advance by dt [s] with normals from ``normals``; write ``base[:] = mean + turbulence``."""
        raise NotImplementedError

    def stationary_covariance(self) -> np.ndarray:
        """Covariance (3, 3) [m^2/s^2, world] of ``turbulence`` at any time."""
        raise NotImplementedError

    def time_scale(self) -> float:
        """The longest correlation time [s] of the process (sets how long a run averages)."""
        raise NotImplementedError


def register_turbulence(cls: type[Turbulence]) -> type[Turbulence]:
    """Class decorator: make ``cls`` a turbulence model selectable as ``WindConfig.model = cls.name``."""
    if not cls.name or cls.name in TURBULENCE_MODELS:
        raise ValueError(f"turbulence model name {cls.name!r} is empty or already registered")
    TURBULENCE_MODELS[cls.name] = cls
    return cls


@register_turbulence
class NoTurbulence(Turbulence):
    """``none``: no turbulence (also used for any model whose ``sigma2`` is zero on every axis)."""

    name = "none"

    def reset(self, rng):
        self.turbulence = np.zeros(3)

    def step(self, dt, normals, mean, base):
        pass

    def stationary_covariance(self):
        return np.zeros((3, 3))

    def time_scale(self):
        return 0.0


@register_turbulence
class GaussMarkov(Turbulence):
    """``gauss_markov``: per world axis ``w[k+1] = a w[k] + sigma sqrt(1 - a^2) n[k]``, ``a = exp(-dt/tau)``."""

    name = "gauss_markov"

    def __init__(self, config, wind_axes):
        super().__init__(config, wind_axes)
        self._sigma = np.sqrt(np.asarray(config.sigma2, float))
        self._tau = np.asarray(config.tau, float)
        self._ab: dict[float, tuple] = {}

    def reset(self, rng):
        self._x = self._sigma * rng.standard_normal(3)
        self.turbulence = self._x.copy()

    def step(self, dt, normals, mean, base):
        ab = self._ab.get(dt)
        if ab is None:
            a = np.exp(-dt / self._tau)
            ab = (a, self._sigma * np.sqrt(1.0 - a * a))
            if len(self._ab) < 64:
                self._ab[dt] = ab
        k = normals.take(3)
        # compiled: x = a x + b n; base = mean + x (one call instead of ~6 small numpy ops)
        _gm_advance(self._x, ab[0], ab[1], normals.block, k, mean, base)
        self.turbulence = self._x

    def stationary_covariance(self):
        return np.diag(self._sigma ** 2)

    def time_scale(self):
        return float(np.max(self._tau))


@register_turbulence
class Dryden(Turbulence):
    """``dryden``: exactly discretised MIL-F-8785C forming filters (5 states: u 1, v 2, w 2) in the wind axes."""

    name = "dryden"

    def __init__(self, config, wind_axes):
        super().__init__(config, wind_axes)
        self.wind_axes = wind_axes
        sigma2 = config.sigma2
        self.A = np.zeros((5, 5))
        self.C = np.zeros((3, 5))
        self.T = np.asarray(config.dryden.lengths()) / config.dryden.airspeed  #: [s] T_u, T_v, T_w
        Tu, Tv, Tw = self.T
        self.A[0, 0] = -1.0 / Tu
        self.C[0, 0] = 1.0
        for ax, T, s in ((1, Tv, 1), (2, Tw, 3)):
            self.A[s:s + 2, s:s + 2] = [[0.0, 1.0], [-1.0 / T**2, -2.0 / T]]
            self.C[ax, s:s + 2] = [1.0 / T**2, math.sqrt(3.0) / T]
        self.B = np.zeros((5, 5))
        self.B[0, 0] = self.B[2, 2] = self.B[4, 4] = 1.0
        P = scipy.linalg.solve_continuous_lyapunov(self.A, -self.B @ self.B.T)
        var = np.einsum("ij,jk,ik->i", self.C, P, self.C)
        self.C *= (np.sqrt(np.asarray(sigma2)) / np.sqrt(var))[:, None]
        self.P = P
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def reset(self, rng):
        L = np.linalg.cholesky(self.P + 1e-15 * np.eye(5))
        self._x = L @ rng.standard_normal(5)
        self.turbulence = self.wind_axes @ (self.C @ self._x)

    def step(self, dt, normals, mean, base):
        Ad, Ld = self.discrete(float(dt))
        k = normals.take(5)
        self._x = Ad @ self._x + Ld @ normals.block[k:k + 5]
        self.turbulence = self.wind_axes @ (self.C @ self._x)
        base[:] = mean + self.turbulence

    def stationary_covariance(self):
        uvw = np.einsum("ij,jk,ik->i", self.C, self.P, self.C)  # independent u, v, w
        return self.wind_axes @ np.diag(uvw) @ self.wind_axes.T

    def time_scale(self):
        return float(np.max(self.T))

    def discrete(self, dt: float):
        """(A_d, L_d) with x[k+1] = A_d x[k] + L_d n[k], n ~ N(0, I) (exact for any dt)."""
        hit = self._cache.get(dt)
        if hit is None:
            n = 5
            M = np.zeros((2 * n, 2 * n))
            M[:n, :n] = -self.A
            M[:n, n:] = self.B @ self.B.T
            M[n:, n:] = self.A.T
            E = scipy.linalg.expm(M * dt)
            Ad = E[n:, n:].T
            Qd = Ad @ E[:n, n:]
            Qd = 0.5 * (Qd + Qd.T)
            w, V = np.linalg.eigh(Qd)
            hit = (Ad, V * np.sqrt(np.clip(w, 0.0, None)))
            if len(self._cache) < 64:
                self._cache[dt] = hit
        return hit

    def psd_shape(self, omega) -> np.ndarray:
        """|C (j w I - A)^-1 B|^2 per axis (3, K): the one-sided PSD shape of the continuous filters."""
        omega = np.atleast_1d(np.asarray(omega, float))
        out = np.zeros((3, omega.size))
        for k, w in enumerate(omega):
            G = self.C @ np.linalg.solve(1j * w * np.eye(5) - self.A, self.B)
            out[:, k] = np.sum(np.abs(G) ** 2, axis=1)
        return out


class WindField:
    """Mean field plus turbulence; deterministic for the seed (see the module docstring)."""

    def __init__(self, config: WindConfig, seed: int = 0):
        self.config = config
        self.mean = np.asarray(config.mean, float)
        self.zones = zone_array(config.zones)
        self.model = config.model if np.any(np.asarray(config.sigma2, float) > 0) else "none"  #: model in use
        h = self.mean[:2]
        u = np.r_[h / np.linalg.norm(h), 0.0] if np.linalg.norm(h) > 1e-6 else np.array([1.0, 0.0, 0.0])
        self.wind_axes = np.column_stack([u, np.cross([0.0, 0.0, 1.0], u), [0.0, 0.0, 1.0]])  #: columns u v w (world)
        cls = TURBULENCE_MODELS.get(self.model)
        if cls is None:
            raise ValueError(f"unknown turbulence model {self.model!r} (registered: {sorted(TURBULENCE_MODELS)})")
        self.turbulence_model: Turbulence = cls(config, self.wind_axes)  #: the model instance
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Restart the turbulence from its stationary distribution (reseeded if seed is given)."""
        if seed is not None:
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self._normals = NormalStream(self.rng)
        self.t = 0.0
        self.turbulence_model.reset(self.rng)
        self._base = self.mean + self.turbulence_model.turbulence  # uniform part of the wind: mean + turbulence

    def step(self, dt: float) -> None:
        """Advance the turbulence by dt [s] (exact discretisation; any dt > 0)."""
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be finite and > 0, got {dt}")
        self.t += dt
        self.turbulence_model.step(dt, self._normals, self.mean, self._base)

    @property
    def turbulence(self) -> np.ndarray:
        """Current turbulence (3,) [m/s, world] (the same everywhere)."""
        return self.turbulence_model.turbulence.copy()

    def mean_velocity(self, p) -> np.ndarray:
        """Mean wind without turbulence at p (3,) -> (3,), or points (N, 3) -> (N, 3) [m/s, world]."""
        pts = np.asarray(p, float)
        if self.zones.shape[0] == 0:
            return np.broadcast_to(self.mean, pts.shape).copy()
        w = zone_weights(pts.reshape(-1, 3), self.zones)
        out = self.mean + w @ self.zones[:, 6:9]
        return out.reshape(pts.shape)

    def velocity(self, p) -> np.ndarray:
        """Current wind (3,) at position p (3,) [m/s, world]: mean field + turbulence."""
        p = np.asarray(p, dtype=float)
        if p.shape != (3,):
            raise ValueError(f"velocity() takes one position (3,), got shape {p.shape}; use mean_velocity for batches")
        out = np.empty(3)
        _mean_at(p, self._base, self.zones, out)
        return out

    def velocity_into(self, p: np.ndarray, out: np.ndarray) -> None:
        """Fast :meth:`velocity`: p float64 array whose first 3 entries are the position; writes out (3,)."""
        _mean_at(p, self._base, self.zones, out)

    def dryden_psd_shape(self, omega):
        """Two-sided PSD (3, K) [m^2/s^2 per rad/s] of the continuous u, v, w Dryden outputs at omega [rad/s].

        ``S(w) = |H(jw)|^2`` for unit-intensity white noise, so ``(1/2 pi) int S dw = sigma2`` per axis.
        None unless the model has a ``psd_shape`` (dryden).
        """
        shape = getattr(self.turbulence_model, "psd_shape", None)
        return None if shape is None else shape(omega)
