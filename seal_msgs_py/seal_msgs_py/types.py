"""Plain data types exchanged between the SEAL-py packages (no ROS).

Frames: world = ENU (``world``), body = FLU (``base_link``). Quaternions are ROS order
``(x, y, z, w)``, body -> world. Times are absolute seconds on the node clock (simulated
time under the simulator). Arrays are float64 numpy arrays of the stated shapes; the
constructors convert and check shapes, :meth:`check_finite` rejects NaN/Inf with a
``ValueError`` that names the field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from . import frames
from .trajectory import Trajectory

__all__ = ["State", "Command", "Disturbance", "Obstacle", "Trajectory"]


def _vec(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} elements, got shape {np.shape(x)}")
    return a.copy()


class _Checked:
    def check_finite(self):
        """Raise ValueError naming the first field that holds NaN or Inf; returns self."""
        for f in fields(self):
            val = getattr(self, f.name)
            if isinstance(val, np.ndarray):
                ok = bool(np.isfinite(val).all())
            elif isinstance(val, (float, int)) and not isinstance(val, bool):
                ok = math.isfinite(val)
            else:
                continue
            if not ok:
                raise ValueError(f"{type(self).__name__}.{f.name} is not finite: {val}")
        return self

    def is_finite(self) -> bool:
        try:
            self.check_finite()
        except ValueError:
            return False
        return True


@dataclass
class State(_Checked):
    """Vehicle state.

    p (3,) [m] position, world ENU; v (3,) [m/s] velocity, world ENU;
    q (4,) attitude quaternion (x, y, z, w), body FLU -> world ENU (normalised on construction);
    w (3,) [rad/s] body rates, FLU; t [s] time stamp.
    """

    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    w: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t: float = 0.0

    def __post_init__(self):
        self.p = _vec(self.p, 3, "State.p")
        self.v = _vec(self.v, 3, "State.v")
        q = _vec(self.q, 4, "State.q")
        # normalised (w >= 0) when finite; a NaN quaternion is kept for check_finite to report
        self.q = frames.quat_normalize(q) if np.all(np.isfinite(q)) and np.linalg.norm(q) > 1e-12 else q
        self.w = _vec(self.w, 3, "State.w")
        self.t = float(self.t)

    @property
    def R(self) -> np.ndarray:
        """Rotation matrix (3, 3) body -> world."""
        return frames.quat_to_rot(self.q)

    @property
    def euler(self) -> np.ndarray:
        """Euler ZYX angles (3,) [phi, theta, psi] [rad]."""
        return frames.quat_to_euler(self.q)

    @property
    def v_body(self) -> np.ndarray:
        """Velocity in the body frame FLU (3,) [m/s]."""
        return self.R.T @ self.v

    @classmethod
    def from_euler(cls, p, v, euler, w=(0.0, 0.0, 0.0), t: float = 0.0) -> State:
        return cls(p=p, v=v, q=frames.euler_to_quat(euler), w=w, t=t)


@dataclass
class Command(_Checked):
    """Low-level command: collective thrust [N] along body +z and body rates (3,) [rad/s, FLU]; t [s]."""

    thrust: float = 0.0
    rates: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t: float = 0.0

    def __post_init__(self):
        self.thrust = float(self.thrust)
        self.rates = _vec(self.rates, 3, "Command.rates")
        self.t = float(self.t)


@dataclass
class Disturbance(_Checked):
    """Disturbance-force estimate (the observer's output).

    force (3,) [N] estimated F_hat, world ENU; force_rate (3,) [N/s] its rate F_hat_dot;
    bound (3,) [N] per-axis bound b_bar on the uncompensated disturbance (what the
    reachable set uses); t [s] stamp. The bound must be finite and >= 0 (a NaN bound would
    silently disable every comparison made with it); NaN in force or rate is kept for
    :meth:`check_finite` to report, as for the other types.
    """

    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    force_rate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bound: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t: float = 0.0

    def __post_init__(self):
        self.force = _vec(self.force, 3, "Disturbance.force")
        self.force_rate = _vec(self.force_rate, 3, "Disturbance.force_rate")
        self.bound = _vec(self.bound, 3, "Disturbance.bound")
        self.t = float(self.t)
        if not np.all(self.bound >= 0) or not np.all(np.isfinite(self.bound)):
            raise ValueError(f"Disturbance.bound must be finite and >= 0, got {self.bound}")


@dataclass
class Obstacle(_Checked):
    """A vertical cylinder obstacle (static when velocity is zero).

    id: integer id, stable over time; position (3,) [m] centre of the cylinder, world ENU
    (it spans ``position.z +- height/2``); velocity (3,) [m/s] world; radius [m];
    height [m]; t [s] time at which position was measured.
    """

    id: int = 0
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius: float = 0.5
    height: float = 2.0
    t: float = 0.0

    def __post_init__(self):
        self.id = int(self.id)
        self.position = _vec(self.position, 3, "Obstacle.position")
        self.velocity = _vec(self.velocity, 3, "Obstacle.velocity")
        self.radius = float(self.radius)
        self.height = float(self.height)
        self.t = float(self.t)
        if not (self.radius > 0 and self.height > 0):
            raise ValueError("Obstacle.radius and Obstacle.height must be > 0")

    def predict(self, t) -> np.ndarray:
        """Constant-velocity prediction of the centre at absolute time(s) t: (3,) or (K, 3) [m]."""
        dt = np.asarray(t, float) - self.t
        return self.position + np.multiply.outer(dt, self.velocity)
