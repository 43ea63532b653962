"""Vehicle parameters and the nominal quadrotor model of the paper (eqs. 1-2), written once.

Nominal model (controller, observer, reachable set):

    p_dot     = v
    v_dot     = (R e3 T - R D R^T v + F) / m - g e3
    euler_dot = u_rates

* state ``x = [p (3, m, world ENU), v (3, m/s, world), euler (3, rad, ZYX phi theta psi)]`` (9,)
* input ``u = [T (N, collective thrust along body z), phi_dot, theta_dot, psi_dot (rad/s)]`` (4,)
* disturbance ``F`` (3,) [N, world]: the force not explained by thrust, gravity and rotor drag
* ``D = diag(drag)`` [N s/m] in the body frame (first-order rotor drag, ref. [19] of the paper).

Rate-lag model (the NMPC's default prediction model): the body rates become states that follow
the commanded body rates through the vehicle's rate loop, a first-order lag with
``rate_time_constant`` ``tau_w`` (a real rate loop is not instantaneous), after a dead time
``rate_delay`` (telemetry, transport, the autopilot's filters; the NMPC predicts across it)::

    p_dot = v,  v_dot as above,  euler_dot = W(phi, theta)^-1 w,  w_dot = (w_cmd - w) / tau_w

* state ``x = [p, v, euler, w (3, rad/s, body FLU)]`` (12,), input ``u = [T, w_cmd (3, rad/s FLU)]`` (4,)
  (:func:`rate_lag_dynamics`, :func:`rate_lag_dynamics_casadi`).

The same expression serves numpy (:func:`nominal_dynamics`, batched over leading axes),
CasADi symbols (:func:`nominal_dynamics_casadi`) and the analytic Jacobians of the
reachable-set linearisation (:func:`nominal_jacobians`). :func:`flat_reference` is the
differential-flatness map from a trajectory (p, v, a, jerk, yaw) and the disturbance to
the nominal state and input, shared by the controller and the planner. It runs as a numba
``@njit(cache=True)`` kernel (:func:`_nb_flat_reference`, one loop over the samples: the
vectorised numpy version spent ~0.3-1 ms per call on temporaries); the numpy version stays
as :func:`_flat_reference_numpy` (``backend="numpy"``), the reference the tests compare the
kernel with. Its elementwise formulas (:func:`_yaw_frame`, :func:`_roll_pitch`,
:func:`_roll_pitch_rates`) are written once and compiled for the kernel; the rotation and
drag products have scalar twins (:func:`_nb_rotation`, :func:`_nb_drag`) next to them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .frames import euler_to_rot, hat, zyx_rotation_entries
from .params import load_config, package_config, param

GRAVITY = 9.81  #: [m/s^2]
NX, NU, NF = 9, 4, 3  #: nominal state, input and disturbance sizes
NX_RATE = 12  #: state size of the rate-lag model (p, v, euler, body rates)

# Layout of the state x (nominal: NX, rate-lag: NX_RATE) and of the input u (NU): index with these,
# e.g. ``x[..., X_V]``, ``u[U_T]``, so every module that reads or builds x or u agrees on one layout.
X_P = slice(0, 3)  #: position [m, world ENU]
X_V = slice(3, 6)  #: velocity [m/s, world]
X_EULER = slice(6, 9)  #: ZYX Euler angles phi, theta, psi [rad]
X_YAW = 8  #: psi [rad], the last Euler angle
X_W = slice(9, 12)  #: body rates [rad/s, FLU] (rate-lag model only)
U_T = 0  #: collective thrust [N]
U_RATES = slice(1, 4)  #: Euler-angle rates (nominal model) or body-rate commands (rate-lag model) [rad/s]


def _idx(s: slice) -> range:
    """The indices of a layout slice (for component-wise formulas)."""
    return range(s.start, s.stop)


@dataclass(kw_only=True)
class VehicleParams:
    """Physical parameters of the quadrotor (``seal_msgs_py/config/vehicle.yaml``)."""

    mass: float = param(unit="kg", gt=0.0, hi=100.0, doc="take-off mass")
    drag: list[float] = param(unit="N s/m", length=3, lo=0.0, hi=100.0, doc="diagonal of the body-frame rotor-drag matrix D")
    thrust_min: float = param(unit="N", lo=0.0, hi=1e4, doc="minimum collective thrust")
    thrust_max: float = param(unit="N", gt=0.0, hi=1e4, doc="maximum collective thrust")
    body_rate_max: list[float] = param(unit="rad/s", length=3, gt=0.0, hi=50.0, doc="body-rate limits |p|, |q|, |r| (FLU)")
    tilt_max: float = param(0.7, unit="rad", gt=0.0, lt=1.5, doc="largest roll/pitch the controller may command")
    arm_length: float = param(unit="m", gt=0.0, hi=5.0, doc="motor arm length (centre to rotor axis)")
    radius: float = param(unit="m", gt=0.0, hi=5.0, doc="radius of the sphere enclosing the vehicle (collision envelope)")
    hover_throttle: float = param(unit="", gt=0.0, lt=1.0,
                                  doc="normalised throttle 0..1 that hovers (PX4 MPC_THR_HOVER), for the bridge")
    inertia: list[float] = param([0.012, 0.012, 0.022], unit="kg m^2", length=3, gt=0.0,
                                 hi=10.0, doc="principal moments of inertia Jxx, Jyy, Jzz (body FLU)")
    rate_time_constant: float = param(0.045, unit="s", gt=0.0, hi=0.5,
                                      doc="first-order time constant of the body-rate response to a rate command (the rate loop)")
    rate_delay: float = param(0.0, unit="s", lo=0.0, hi=0.2,
                              doc="dead time from a command's stamp (the odometry it was computed from) to the body rates "
                                  "starting to follow it: telemetry + transport + the autopilot's rate loop; the NMPC "
                                  "predicts the state over it with the commands already sent (0: no compensation)")
    gravity: float = param(GRAVITY, unit="m/s^2", gt=0.0, hi=30.0, doc="gravitational acceleration")

    def __post_init__(self):
        if self.thrust_min >= self.thrust_max:
            raise ValueError(f"thrust_min ({self.thrust_min} N) must be below thrust_max ({self.thrust_max} N)")
        if self.thrust_max <= self.hover_thrust:
            raise ValueError(f"thrust_max ({self.thrust_max} N) cannot lift mass*gravity ({self.hover_thrust:.3f} N)")

    @property
    def hover_thrust(self) -> float:
        """Collective thrust that balances gravity [N]."""
        return self.mass * self.gravity

    @property
    def drag_matrix(self) -> np.ndarray:
        """Body-frame drag matrix D (3, 3) [N s/m]."""
        return np.diag(self.drag)


def vehicle_file(name_or_path: str | None) -> str:
    """Path of a vehicle YAML: a shipped name (``default``, ``px4_sih``: ``seal_msgs_py/config/vehicle[_NAME].yaml``)
    or a file path (returned absolute). Raises ValueError for a name that is neither."""
    from pathlib import Path

    if not name_or_path or name_or_path == "default":
        return str(package_config("seal_msgs_py", "vehicle.yaml"))
    p = Path(name_or_path).expanduser()
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ValueError(f"vehicle file {str(p)!r} does not exist")
        return str(p.resolve())
    shipped = Path(package_config("seal_msgs_py", "vehicle.yaml")).parent / f"vehicle_{name_or_path}.yaml"
    if not shipped.is_file():
        names = sorted(q.stem[len("vehicle_"):] for q in shipped.parent.glob("vehicle_*.yaml"))
        raise ValueError(f"unknown vehicle {name_or_path!r}: a YAML file or one of default, {', '.join(names)}")
    return str(shipped)


def load_vehicle(path=None) -> VehicleParams:
    """Load the vehicle YAML (default: the one shipped in ``seal_msgs_py/config``)."""
    return load_config(VehicleParams, path or package_config("seal_msgs_py", "vehicle.yaml"))


# --------------------------------------------------------------------------- one formula, two libraries
def _acceleration(sin, cos, v, euler, thrust, force, mass, drag, gravity):
    """v_dot components (list of 3) in terms of scalars/arrays; shared by numpy and CasADi."""
    R = zyx_rotation_entries(sin, cos, euler[0], euler[1], euler[2])
    vb = [R[0][j] * v[0] + R[1][j] * v[1] + R[2][j] * v[2] for j in range(3)]  # R^T v
    db = [drag[j] * vb[j] for j in range(3)]  # D R^T v
    acc = []
    for i in range(3):
        drag_w = R[i][0] * db[0] + R[i][1] * db[1] + R[i][2] * db[2]
        acc.append((R[i][2] * thrust - drag_w + force[i]) / mass)
    acc[2] = acc[2] - gravity
    return acc


def nominal_dynamics(x, u, force, vp: VehicleParams) -> np.ndarray:
    """x_dot (..., 9) of the nominal model; x (..., 9), u (..., 4), force (..., 3) [N, world]."""
    x, u, force = np.asarray(x, float), np.asarray(u, float), np.asarray(force, float)
    v = [x[..., i] for i in _idx(X_V)]
    e = [x[..., i] for i in _idx(X_EULER)]
    f = [force[..., 0], force[..., 1], force[..., 2]]
    acc = _acceleration(np.sin, np.cos, v, e, u[..., U_T], f, vp.mass, vp.drag, vp.gravity)
    parts = v + acc + [u[..., i] for i in _idx(U_RATES)]
    return np.stack(np.broadcast_arrays(*parts), axis=-1)


def nominal_dynamics_casadi(vp: VehicleParams, name: str = "seal_nominal"):
    """CasADi ``Function(name, [x(9), u(4), F(3)], [x_dot(9)])`` of the nominal model (SX)."""
    import casadi as cs

    x, u, force = cs.SX.sym("x", NX), cs.SX.sym("u", NU), cs.SX.sym("F", NF)
    v = [x[i] for i in _idx(X_V)]
    acc = _acceleration(cs.sin, cs.cos, v, [x[i] for i in _idx(X_EULER)], u[U_T],
                        [force[0], force[1], force[2]], vp.mass, vp.drag, vp.gravity)
    xdot = cs.vertcat(*v, *acc, *[u[i] for i in _idx(U_RATES)])
    return cs.Function(name, [x, u, force], [xdot], ["x", "u", "F"], ["x_dot"])


def _euler_kinematics(sin, cos, euler, w):
    """Euler-angle rates (list of 3) ``W(phi, theta)^-1 w`` from body rates w (FLU); numpy or CasADi scalars."""
    sr, cr, st, ct = sin(euler[0]), cos(euler[0]), sin(euler[1]), cos(euler[1])
    a = sr * w[1] + cr * w[2]
    return [w[0] + st / ct * a, cr * w[1] - sr * w[2], a / ct]


def rate_lag_dynamics(x, u, force, vp: VehicleParams) -> np.ndarray:
    """x_dot (..., 12) of the rate-lag model; x (..., 12) p v euler w, u (..., 4) T w_cmd, force (..., 3) [N, world]."""
    x, u, force = np.asarray(x, float), np.asarray(u, float), np.asarray(force, float)
    v = [x[..., i] for i in _idx(X_V)]
    e = [x[..., i] for i in _idx(X_EULER)]
    w = [x[..., i] for i in _idx(X_W)]
    f = [force[..., 0], force[..., 1], force[..., 2]]
    acc = _acceleration(np.sin, np.cos, v, e, u[..., U_T], f, vp.mass, vp.drag, vp.gravity)
    tau = vp.rate_time_constant
    w_cmd = [u[..., i] for i in _idx(U_RATES)]
    parts = v + acc + _euler_kinematics(np.sin, np.cos, e, w) + [(w_cmd[i] - w[i]) / tau for i in range(3)]
    return np.stack(np.broadcast_arrays(*parts), axis=-1)


def rate_lag_dynamics_casadi(vp: VehicleParams, name: str = "seal_rate_lag"):
    """CasADi ``Function(name, [x(12), u(4), F(3)], [x_dot(12)])`` of the rate-lag model (SX)."""
    import casadi as cs

    x, u, force = cs.SX.sym("x", NX_RATE), cs.SX.sym("u", NU), cs.SX.sym("F", NF)
    v = [x[i] for i in _idx(X_V)]
    e = [x[i] for i in _idx(X_EULER)]
    w = [x[i] for i in _idx(X_W)]
    acc = _acceleration(cs.sin, cs.cos, v, e, u[U_T], [force[0], force[1], force[2]], vp.mass, vp.drag,
                        vp.gravity)
    tau = vp.rate_time_constant
    w_cmd = [u[i] for i in _idx(U_RATES)]
    xdot = cs.vertcat(*v, *acc, *_euler_kinematics(cs.sin, cs.cos, e, w),
                      *[(w_cmd[i] - w[i]) / tau for i in range(3)])
    return cs.Function(name, [x, u, force], [xdot], ["x", "u", "F"], ["x_dot"])


def rotation_derivatives(euler) -> np.ndarray:
    """dR/d(phi, theta, psi) as (..., 3, 3, 3) (last-but-two axis = angle) for ZYX Euler angles."""
    e = np.asarray(euler, float)
    R = euler_to_rot(e)
    ex, ey, ez = np.eye(3)
    Rz = euler_to_rot(np.stack([np.zeros_like(e[..., 0]), np.zeros_like(e[..., 0]), e[..., 2]], -1))
    Ry = euler_to_rot(np.stack([np.zeros_like(e[..., 0]), e[..., 1], np.zeros_like(e[..., 0])], -1))
    Rx = euler_to_rot(np.stack([e[..., 0], np.zeros_like(e[..., 0]), np.zeros_like(e[..., 0])], -1))
    d_phi = R @ hat(ex)
    d_theta = Rz @ Ry @ hat(ey) @ Rx
    d_psi = hat(ez) @ R
    return np.stack([d_phi, d_theta, d_psi], axis=-3)


def nominal_jacobians(x, u, vp: VehicleParams):
    """Analytic Jacobians of the nominal model at (x, u) (batched over leading axes).

    Returns ``A = df/dx (..., 9, 9)``, ``B = df/du (..., 9, 4)``, ``Dm = df/dF (..., 9, 3)``.
    (They do not depend on F: the disturbance enters additively.)
    """
    x, u = np.asarray(x, float), np.asarray(u, float)
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    v, e, T = x[..., X_V], x[..., X_EULER], u[..., U_T]
    R = euler_to_rot(e)
    dR = rotation_derivatives(e)  # (..., 3 angles, 3, 3)
    D = vp.drag_matrix
    m = vp.mass
    A = np.zeros(batch + (NX, NX))
    A[..., X_P, X_V] = np.eye(3)
    RDRt = R @ D @ np.swapaxes(R, -1, -2)
    A[..., X_V, X_V] = -RDRt / m
    for k in range(3):
        dRk = dR[..., k, :, :]
        dRDRt = dRk @ D @ np.swapaxes(R, -1, -2) + R @ D @ np.swapaxes(dRk, -1, -2)
        A[..., X_V, X_EULER.start + k] = (dRk[..., :, 2] * T[..., None] - np.einsum("...ij,...j->...i", dRDRt, v)) / m
    B = np.zeros(batch + (NX, NU))
    B[..., X_V, U_T] = R[..., :, 2] / m
    B[..., X_EULER, U_RATES] = np.eye(3)
    Dm = np.zeros(batch + (NX, NF))
    Dm[..., X_V, :] = np.eye(3) / m
    return A, B, Dm


# --------------------------------------------------------------------------- differential flatness
def flat_reference(vel, acc, jerk, yaw, yaw_rate, force, force_rate, vp: VehicleParams, iterations: int,
                   backend: str = "numba"):
    """Nominal state and input that fly a trajectory under a disturbance (batched).

    vel, acc, jerk: (..., 3) world [m/s, m/s^2, m/s^3]; yaw, yaw_rate: (...) [rad, rad/s];
    force, force_rate: (..., 3) the disturbance estimate and its rate [N, N/s]. Leading axes
    broadcast against each other (e.g. one ``force`` (3,) for a batch of samples).

    The thrust vector is ``t = m (a + g e3) + R D R^T v - F`` (implicit in R through the drag
    term: solved by ``iterations`` fixed-point steps from the drag-free attitude; each step
    gains about a factor 10 for the default vehicle at 9 m/s, so 6 steps reach ~1e-6 m/s^2; no
    default: the controller's ``nmpc.flatness_iterations`` is the one setting, the planner's FRS
    reads the same one);
    ``T = |t|``, the body z axis is ``t / |t|``, roll and pitch follow from it and the yaw.
    Euler rates come from ``t_dot = m j + R D R^T a - F_dot`` (the drag term's attitude
    rate is neglected). Returns ``(euler (..., 3), u (..., 4))`` with
    ``u = [T, phi_dot, theta_dot, psi_dot]``; the position part of the state is the
    trajectory's own. Free fall (``t = 0``) gives zero roll and pitch (the norm is clamped at 1e-9 N).

    ``backend="numba"`` (default) runs the compiled per-sample kernel :func:`_nb_flat_reference`
    (measured ~10 us per call for one sample, ~30 us for the NMPC's 113-sample grid; the numpy
    version costs 0.3-0.9 ms, mostly temporaries); ``backend="numpy"`` is the vectorised
    reference :func:`_flat_reference_numpy` the tests compare it with (equal to ~1e-12 relative).
    """
    if backend == "numpy":
        return _flat_reference_numpy(vel, acc, jerk, yaw, yaw_rate, force, force_rate, vp, iterations)
    if backend != "numba":
        raise ValueError(f"flat_reference: backend must be 'numba' or 'numpy', got {backend!r}")
    vel, acc, jerk = np.asarray(vel, float), np.asarray(acc, float), np.asarray(jerk, float)
    force, force_rate = np.asarray(force, float), np.asarray(force_rate, float)
    yaw, yaw_rate = np.asarray(yaw, float), np.asarray(yaw_rate, float)
    v3, s1 = (3,), ()
    if vel.shape[-1:] != v3 or acc.shape[-1:] != v3 or jerk.shape[-1:] != v3 or force.shape[-1:] != v3 or force_rate.shape[-1:] != v3:
        # odd shapes: the reference broadcasts (or rejects) them
        return _flat_reference_numpy(vel, acc, jerk, yaw, yaw_rate, force, force_rate, vp, iterations)
    leads = (vel.shape[:-1], acc.shape[:-1], yaw.shape, force.shape[:-1], jerk.shape[:-1], yaw_rate.shape, force_rate.shape[:-1])
    batch = leads[0]
    if any(lead != batch and lead for lead in leads):  # beyond "the batch or one item" (np.broadcast_shapes is slow)
        batch = np.broadcast_shapes(*leads[:4])
        if np.broadcast_shapes(batch, *leads[4:]) != batch:
            # the reference's euler covers the first four inputs' batch only: leave that corner to it
            return _flat_reference_numpy(vel, acc, jerk, yaw, yaw_rate, force, force_rate, vp, iterations)
    n = math.prod(batch)
    euler = np.empty(batch + (3,))
    u = np.empty(batch + (NU,))
    d = vp.drag
    _nb_flat_reference(_rows(vel, leads[0], batch, n, v3), _rows(acc, leads[1], batch, n, v3), _rows(jerk, leads[4], batch, n, v3),
                       _rows(yaw, leads[2], batch, n, s1), _rows(yaw_rate, leads[5], batch, n, s1),
                       _rows(force, leads[3], batch, n, v3), _rows(force_rate, leads[6], batch, n, v3),
                       float(vp.mass), float(vp.gravity), float(d[0]), float(d[1]), float(d[2]), int(iterations),
                       euler.reshape(n, 3), u.reshape(n, NU))
    return euler, u


def _rows(a: np.ndarray, lead: tuple, batch: tuple, n: int, trail: tuple) -> np.ndarray:
    """``a`` (lead + trail), ``lead`` broadcastable to ``batch``, as C-contiguous rows ``(n or 1,) + trail`` for the kernel.

    One item for the whole batch stays one row (the kernel reuses row 0); a partial broadcast
    is expanded (a copy). ``trail`` is ``(3,)`` for vectors, ``()`` for yaw and yaw rate.
    """
    if lead == batch:
        r = a if len(lead) == 1 else a.reshape((n,) + trail)
    elif math.prod(lead) == 1:
        r = a.reshape((1,) + trail)
    else:
        r = np.broadcast_to(a, batch + trail).reshape((n,) + trail)
    return r if r.flags.c_contiguous else np.ascontiguousarray(r)


def _flat_reference_numpy(vel, acc, jerk, yaw, yaw_rate, force, force_rate, vp: VehicleParams, iterations: int):
    """Vectorised numpy reference of :func:`flat_reference` (same arguments and results; 0.3-0.9 ms per call)."""
    vel, acc, jerk = (np.asarray(a, float) for a in (vel, acc, jerk))
    force, force_rate = np.asarray(force, float), np.asarray(force_rate, float)
    yaw, yaw_rate = np.asarray(yaw, float), np.asarray(yaw_rate, float)
    batch = np.broadcast_shapes(vel.shape[:-1], acc.shape[:-1], yaw.shape, force.shape[:-1])
    g = np.array([0.0, 0.0, vp.gravity])
    D = vp.drag_matrix
    base = vp.mass * (acc + g) - force
    t = np.broadcast_to(base, batch + (3,)).copy()
    euler = np.zeros(batch + (3,))
    for it in range(iterations + 1):
        zb = t / np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-9)
        euler = _euler_from_zb_yaw(zb, yaw)
        if it == iterations:
            break
        R = euler_to_rot(euler)
        t = base + np.einsum("...ij,...j->...i", R @ D @ np.swapaxes(R, -1, -2), vel)
    R = euler_to_rot(euler)
    tn = np.linalg.norm(t, axis=-1)
    zb = t / np.maximum(tn, 1e-9)[..., None]
    t_dot = vp.mass * jerk + np.einsum("...ij,...j->...i", R @ D @ np.swapaxes(R, -1, -2), acc) - force_rate
    zb_dot = (t_dot - zb * np.sum(zb * t_dot, axis=-1, keepdims=True)) / np.maximum(tn, 1e-9)[..., None]
    c, s = np.cos(yaw), np.sin(yaw)
    zx, zy = _yaw_frame(c, s, zb[..., 0], zb[..., 1])
    zz = zb[..., 2]
    dzx, dzy = _yaw_frame(c, s, zb_dot[..., 0], zb_dot[..., 1])
    phi_dot, theta_dot = _roll_pitch_rates(zx, zy, zz, dzx + yaw_rate * zy, dzy - yaw_rate * zx, zb_dot[..., 2])
    u = np.stack(np.broadcast_arrays(tn, phi_dot, theta_dot, yaw_rate), axis=-1)
    return euler, u


def _euler_from_zb_yaw(zb, yaw):
    """Roll and pitch (with the given yaw) whose body z axis is ``zb`` (..., 3); returns (..., 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    zx, zy = _yaw_frame(c, s, zb[..., 0], zb[..., 1])
    phi, theta = _roll_pitch(zx, zy, zb[..., 2])
    return np.stack(np.broadcast_arrays(phi, theta, yaw), axis=-1)


# Elementwise formulas of the flatness map, written once: numpy calls them on arrays (the
# reference above), the kernel below on floats through their compiled twins ``_nb_*``.
def _yaw_frame(c, s, x, y):
    """World x, y components rotated into the yaw frame, ``Rz(-psi) [x, y]``; ``c, s = cos, sin(psi)``."""
    return c * x + s * y, -s * x + c * y


def _roll_pitch(zx, zy, zz):
    """Roll and pitch [rad] whose body z axis, in the yaw frame, is ``z' = Rz(-psi) zb = [s_theta c_phi, -s_phi, c_theta c_phi]``
    (any positive scale)."""
    return np.arctan2(-zy, np.sqrt(zx * zx + zz * zz)), np.arctan2(zx, zz)


def _roll_pitch_rates(zx, zy, zz, dzx, dzy, dzz):
    """Roll and pitch rates [rad/s] from the yaw-frame body z axis ``z'`` (unit) and its rate ``dz'`` [1/s]."""
    rho2 = np.maximum(zx * zx + zz * zz, 1e-12)
    rho = np.sqrt(rho2)
    theta_dot = (zz * dzx - zx * dzz) / rho2
    rho_dot = (zx * dzx + zz * dzz) / rho
    phi_dot = (-rho * dzy + zy * rho_dot) / np.maximum(zy * zy + rho2, 1e-12)
    return phi_dot, theta_dot


_nb_yaw_frame = njit(cache=True, error_model="numpy")(_yaw_frame)
_nb_roll_pitch = njit(cache=True, error_model="numpy")(_roll_pitch)
_nb_roll_pitch_rates = njit(cache=True, error_model="numpy")(_roll_pitch_rates)


@njit(cache=True, error_model="numpy")
def _nb_tilt_cos_sin(zx, zy, zz):
    """``cos, sin`` of the roll and of the pitch of :func:`_roll_pitch` (same arguments), without the
    inverse and forward trigonometry where the angles are defined by the axis:
    ``cos, sin(theta) = (zz, zx) / |(zx, zz)|`` and ``cos, sin(phi) = (|(zx, zz)|, -zy) / |z'|``."""
    rho = np.sqrt(zx * zx + zz * zz)
    if rho > 0.0:
        cp, sp = zz / rho, zx / rho
    else:  # pitch undefined by the axis: the reference's atan2 convention
        theta = np.arctan2(zx, zz)
        cp, sp = np.cos(theta), np.sin(theta)
    nz = np.sqrt(rho * rho + zy * zy)
    if nz > 0.0:
        cr, sr = rho / nz, -zy / nz
    else:
        phi = np.arctan2(-zy, rho)
        cr, sr = np.cos(phi), np.sin(phi)
    return cr, sr, cp, sp


@njit(cache=True, error_model="numpy")
def _nb_rotation(cr, sr, cp, sp, cy, sy):
    """Entries ``(r00, r01, r02, r10, ..., r22)`` of ``R = Rz(psi) Ry(theta) Rx(phi)`` (body -> world) from the
    cosines and sines of roll, pitch and yaw: the scalar compiled twin of
    :func:`seal_msgs_py.frames.zyx_rotation_entries` (a test checks they agree)."""
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


@njit(cache=True, error_model="numpy")
def _nb_drag(R, d0, d1, d2, x, y, z):
    """``R D R^T w`` (3 floats, world) for ``R`` from :func:`_nb_rotation`, ``D = diag(d0, d1, d2)``, ``w = (x, y, z)``
    (the drag term of :func:`_acceleration` up to the sign and ``1/m``, evaluated the same way: ``R (D (R^T w))``)."""
    b0 = d0 * (R[0] * x + R[3] * y + R[6] * z)
    b1 = d1 * (R[1] * x + R[4] * y + R[7] * z)
    b2 = d2 * (R[2] * x + R[5] * y + R[8] * z)
    return R[0] * b0 + R[1] * b1 + R[2] * b2, R[3] * b0 + R[4] * b1 + R[5] * b2, R[6] * b0 + R[7] * b1 + R[8] * b2


@njit(cache=True, error_model="numpy")
def _nb_flat_reference(vel, acc, jerk, yaw, yaw_rate, force, force_rate, mass, gravity, d0, d1, d2, iterations, euler, u):
    """Compiled :func:`flat_reference` over ``n`` samples into ``euler`` (n, 3) [rad] and ``u`` (n, 4).

    vel, acc, jerk, force, force_rate: (n or 1, 3); yaw, yaw_rate: (n or 1,) (one row: the same for
    every sample); mass [kg], gravity [m/s^2], drag diagonal d0..d2 [N s/m]. The steps of
    :func:`_flat_reference_numpy` per sample; only the rotation inside the fixed point is built from
    the body axis (:func:`_nb_tilt_cos_sin`) instead of through the angles, and ``R D R^T v`` is
    associated differently, so the two agree to rounding.
    """
    n = euler.shape[0]
    sv, sa, sj = vel.shape[0] > 1, acc.shape[0] > 1, jerk.shape[0] > 1
    sy, syr, sf, sfr = yaw.shape[0] > 1, yaw_rate.shape[0] > 1, force.shape[0] > 1, force_rate.shape[0] > 1
    for i in range(n):
        iv, ia, ij, iy, iyr, i_f, ifr = i * sv, i * sa, i * sj, i * sy, i * syr, i * sf, i * sfr
        vx, vy, vz = vel[iv, 0], vel[iv, 1], vel[iv, 2]
        ax, ay, az = acc[ia, 0], acc[ia, 1], acc[ia, 2]
        bx = mass * (ax + 0.0) - force[i_f, 0]  # m (a + g e3) - F as the reference adds it
        by = mass * (ay + 0.0) - force[i_f, 1]
        bz = mass * (az + gravity) - force[i_f, 2]
        psi = yaw[iy]
        c, s = np.cos(psi), np.sin(psi)
        tx, ty, tz = bx, by, bz
        for _ in range(iterations):  # fixed point t = base + R(t) D R(t)^T v; the attitude does not depend on |t|
            zx, zy = _nb_yaw_frame(c, s, tx, ty)
            R = _nb_rotation(*_nb_tilt_cos_sin(zx, zy, tz), c, s)
            wx, wy, wz = _nb_drag(R, d0, d1, d2, vx, vy, vz)
            tx, ty, tz = bx + wx, by + wy, bz + wz
        tn = np.sqrt(tx * tx + ty * ty + tz * tz)
        nt = np.maximum(tn, 1e-9)
        zbx, zby, zbz = tx / nt, ty / nt, tz / nt
        zx, zy = _nb_yaw_frame(c, s, zbx, zby)
        if iterations >= 0:
            phi, theta = _nb_roll_pitch(zx, zy, zbz)
            psi_e = psi
            R = _nb_rotation(*_nb_tilt_cos_sin(zx, zy, zbz), c, s)
        else:  # no step at all: the reference leaves the attitude at zero
            phi, theta, psi_e = 0.0, 0.0, 0.0
            R = _nb_rotation(1.0, 0.0, 1.0, 0.0, 1.0, 0.0)
        wx, wy, wz = _nb_drag(R, d0, d1, d2, ax, ay, az)
        tdx = mass * jerk[ij, 0] + wx - force_rate[ifr, 0]
        tdy = mass * jerk[ij, 1] + wy - force_rate[ifr, 1]
        tdz = mass * jerk[ij, 2] + wz - force_rate[ifr, 2]
        proj = zbx * tdx + zby * tdy + zbz * tdz
        zdx, zdy, zdz = (tdx - zbx * proj) / nt, (tdy - zby * proj) / nt, (tdz - zbz * proj) / nt
        dzx, dzy = _nb_yaw_frame(c, s, zdx, zdy)
        wr = yaw_rate[iyr]
        phi_dot, theta_dot = _nb_roll_pitch_rates(zx, zy, zbz, dzx + wr * zy, dzy - wr * zx, zdz)
        euler[i, 0], euler[i, 1], euler[i, 2] = phi, theta, psi_e
        u[i, 0], u[i, 1], u[i, 2], u[i, 3] = tn, phi_dot, theta_dot, wr
