"""Vehicle parameters and the nominal quadrotor model of the paper (eqs. 1-2), written once.

Nominal model (controller, observer, reachable set):

    p_dot     = v
    v_dot     = (R e3 T - R D R^T v + F) / m - g e3
    euler_dot = u_rates

* state ``x = [p (3, m, world ENU), v (3, m/s, world), euler (3, rad, ZYX phi theta psi)]`` (9,)
* input ``u = [T (N, collective thrust along body z), phi_dot, theta_dot, psi_dot (rad/s)]`` (4,)
* disturbance ``F`` (3,) [N, world]: the force not explained by thrust, gravity and rotor drag
* ``D = diag(drag)`` [N s/m] in the body frame (first-order rotor drag, ref. [19] of the paper).

The same expression serves numpy (:func:`nominal_dynamics`, batched over leading axes),
CasADi symbols (:func:`nominal_dynamics_casadi`) and the analytic Jacobians of the
reachable-set linearisation (:func:`nominal_jacobians`). :func:`flat_reference` is the
differential-flatness map from a trajectory (p, v, a, jerk, yaw) and the disturbance to
the nominal state and input, shared by the controller and the planner.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frames import euler_to_rot, hat, zyx_rotation_entries
from .params import load_config, package_config, param

GRAVITY = 9.81  #: [m/s^2]
NX, NU, NF = 9, 4, 3  #: nominal state, input and disturbance sizes


@dataclass(kw_only=True)
class VehicleParams:
    """Physical parameters of the quadrotor (``seal_msgs_py/config/vehicle.yaml``)."""

    mass: float = param(unit="kg", gt=0.0, doc="take-off mass")
    drag: list[float] = param(unit="N s/m", length=3, lo=0.0, doc="diagonal of the body-frame rotor-drag matrix D")
    thrust_min: float = param(unit="N", lo=0.0, doc="minimum collective thrust")
    thrust_max: float = param(unit="N", gt=0.0, doc="maximum collective thrust")
    body_rate_max: list[float] = param(unit="rad/s", length=3, gt=0.0, doc="body-rate limits |p|, |q|, |r| (FLU)")
    tilt_max: float = param(0.7, unit="rad", gt=0.0, lt=1.5, doc="largest roll/pitch the controller may command")
    arm_length: float = param(unit="m", gt=0.0, doc="motor arm length (centre to rotor axis)")
    radius: float = param(unit="m", gt=0.0, doc="radius of the sphere enclosing the vehicle (collision envelope)")
    hover_throttle: float = param(unit="", gt=0.0, lt=1.0,
                                  doc="normalised throttle 0..1 that hovers (PX4 MPC_THR_HOVER), for the bridge")
    gravity: float = param(GRAVITY, unit="m/s^2", gt=0.0, doc="gravitational acceleration")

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
    v = [x[..., 3], x[..., 4], x[..., 5]]
    e = [x[..., 6], x[..., 7], x[..., 8]]
    f = [force[..., 0], force[..., 1], force[..., 2]]
    acc = _acceleration(np.sin, np.cos, v, e, u[..., 0], f, vp.mass, vp.drag, vp.gravity)
    parts = v + acc + [u[..., 1], u[..., 2], u[..., 3]]
    return np.stack(np.broadcast_arrays(*parts), axis=-1)


def nominal_dynamics_casadi(vp: VehicleParams, name: str = "seal_nominal"):
    """CasADi ``Function(name, [x(9), u(4), F(3)], [x_dot(9)])`` of the nominal model (SX)."""
    import casadi as cs

    x, u, force = cs.SX.sym("x", NX), cs.SX.sym("u", NU), cs.SX.sym("F", NF)
    acc = _acceleration(cs.sin, cs.cos, [x[3], x[4], x[5]], [x[6], x[7], x[8]], u[0],
                        [force[0], force[1], force[2]], vp.mass, vp.drag, vp.gravity)
    xdot = cs.vertcat(x[3], x[4], x[5], *acc, u[1], u[2], u[3])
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
    v, e, T = x[..., 3:6], x[..., 6:9], u[..., 0]
    R = euler_to_rot(e)
    dR = rotation_derivatives(e)  # (..., 3 angles, 3, 3)
    D = vp.drag_matrix
    m = vp.mass
    A = np.zeros(batch + (NX, NX))
    A[..., 0:3, 3:6] = np.eye(3)
    RDRt = R @ D @ np.swapaxes(R, -1, -2)
    A[..., 3:6, 3:6] = -RDRt / m
    for k in range(3):
        dRk = dR[..., k, :, :]
        dRDRt = dRk @ D @ np.swapaxes(R, -1, -2) + R @ D @ np.swapaxes(dRk, -1, -2)
        A[..., 3:6, 6 + k] = (dRk[..., :, 2] * T[..., None] - np.einsum("...ij,...j->...i", dRDRt, v)) / m
    B = np.zeros(batch + (NX, NU))
    B[..., 3:6, 0] = R[..., :, 2] / m
    B[..., 6:9, 1:4] = np.eye(3)
    Dm = np.zeros(batch + (NX, NF))
    Dm[..., 3:6, :] = np.eye(3) / m
    return A, B, Dm


# --------------------------------------------------------------------------- differential flatness
def flat_reference(vel, acc, jerk, yaw, yaw_rate, force, force_rate, vp: VehicleParams, iterations: int = 6):
    """Nominal state and input that fly a trajectory under a disturbance (batched).

    vel, acc, jerk: (..., 3) world [m/s, m/s^2, m/s^3]; yaw, yaw_rate: (...) [rad, rad/s];
    force, force_rate: (..., 3) the disturbance estimate and its rate [N, N/s].

    The thrust vector is ``t = m (a + g e3) + R D R^T v - F`` (implicit in R through the drag
    term: solved by ``iterations`` fixed-point steps from the drag-free attitude; each step
    gains about a factor 10 for the default vehicle at 9 m/s, so 6 steps reach ~1e-6 m/s^2);
    ``T = |t|``, the body z axis is ``t / |t|``, roll and pitch follow from it and the yaw.
    Euler rates come from ``t_dot = m j + R D R^T a - F_dot`` (the drag term's attitude
    rate is neglected). Returns ``(euler (..., 3), u (..., 4))`` with
    ``u = [T, phi_dot, theta_dot, psi_dot]``; the position part of the state is the
    trajectory's own.
    """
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
    # z' = Rz(-psi) zb = [s_theta c_phi, -s_phi, c_theta c_phi]
    c, s = np.cos(yaw), np.sin(yaw)
    zx = c * zb[..., 0] + s * zb[..., 1]
    zy = -s * zb[..., 0] + c * zb[..., 1]
    zz = zb[..., 2]
    dzx = c * zb_dot[..., 0] + s * zb_dot[..., 1] + yaw_rate * zy
    dzy = -s * zb_dot[..., 0] + c * zb_dot[..., 1] - yaw_rate * zx
    dzz = zb_dot[..., 2]
    rho2 = np.maximum(zx * zx + zz * zz, 1e-12)
    rho = np.sqrt(rho2)
    theta_dot = (zz * dzx - zx * dzz) / rho2
    rho_dot = (zx * dzx + zz * dzz) / rho
    phi_dot = (-rho * dzy + zy * rho_dot) / np.maximum(zy * zy + rho2, 1e-12)
    u = np.stack(np.broadcast_arrays(tn, phi_dot, theta_dot, yaw_rate), axis=-1)
    return euler, u


def _euler_from_zb_yaw(zb, yaw):
    """Roll and pitch (with the given yaw) whose body z axis is ``zb`` (..., 3); returns (..., 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    zx = c * zb[..., 0] + s * zb[..., 1]
    zy = -s * zb[..., 0] + c * zb[..., 1]
    zz = zb[..., 2]
    phi = np.arctan2(-zy, np.sqrt(zx * zx + zz * zz))
    theta = np.arctan2(zx, zz)
    return np.stack(np.broadcast_arrays(phi, theta, yaw), axis=-1)
