"""The simulated quadrotor plant: deliberately *not* the nominal model of the controller.

Model (world ENU, body FLU, SI units)
-------------------------------------
State (18,) ``x = [p (3) m, v (3) m/s, q (4) (x, y, z, w) body->world, w (3) rad/s FLU, T (1) N,
f (4) N rotor thrusts]``::

    p_dot = v
    v_dot = (R e3 T + F_aero) / m - g e3
    F_aero = -R D R^T v_a - c_q |v_a| v_a,      v_a = v - v_wind   (airspeed; wind acts through it)
    q_dot = 1/2 q (x) [w, 0]                    (quaternion kinematics, renormalised every substep)

Rate loop, by ``rate_loop``:

* ``first_order``: ``w_dot = (sat(w_cmd) - w) / rate_tau``, ``T_dot = (sat(T_cmd) - T) / thrust_tau``
  (the rotor states stay unused);
* ``px4_pid``: a PX4-style rate PID on the true rates produces torques, an X-quad mixer with
  rotor-thrust saturation (roll/pitch before yaw) the rotor thrust commands, and the rotors
  follow with ``f_dot = (f_cmd - f) / motor_tau``; ``J w_dot = tau(f) - w x J w`` with the
  inertia of the vehicle YAML, ``T = sum f`` (:mod:`.rate_loop`; the controller runs once per
  RK4 substep and holds its output over it).

Vehicle variations for robustness studies (plant only; the flight stack keeps the nominal
values): ``mass_scale`` and ``drag_scale`` multiply the mass and both drag terms,
``hover_thrust_error`` ``e`` makes the plant produce ``T_cmd / (1 + e)`` (the vehicle needs
``1 + e`` times the nominal hover thrust command, like a wrong ``MPC_THR_HOVER``).

``D = diag(vehicle.drag)`` is the linear rotor drag of the nominal model, ``c_q`` (``quad_drag``)
the quadratic parasitic drag the nominal model does not know. Commands are saturated to
``[thrust_min, thrust_max]`` and ``|w_i| <= body_rate_max_i``; so the actual thrust and rates
stay inside the limits too (first-order lags are convex combinations).

Ground contact: the ground is the plane ``z = ground_z`` for the vehicle centre. Reaching it with
speed ``<= land_speed_max`` and tilt ``<= land_tilt_max`` is a landing (the vehicle rests, velocity
zero, until the thrust lifts it); anything faster is a crash (:attr:`Plant.crashed`, the impact
speed in :attr:`Plant.impact_speed`); the vehicle then also rests on the ground.

Integration: fixed-step classical RK4 at ``rate_hz`` (>= 500 Hz); :meth:`Plant.step` splits
``dt`` into ``ceil(dt * rate_hz)`` equal substeps with the command and the wind held.

Why numba
---------
The simulator must run >= 200x real time (plant + wind + collision checks) so experiments with
hundreds of flights stay short. A numpy implementation per RK4 substep costs ~15 us of
interpreter and small-array overhead per call (about 12x real time measured for this model);
a CasADi Function per tick still pays ~100 us of call overhead. A numba ``@njit(cache=True)``
tick that runs all substeps, the ground contact and the exact geometric collision checks in
one compiled call costs a few microseconds and compiles once (cached on disk afterwards), so
the Python work per 10 ms tick is one call plus the wind update and the odometry model.
:func:`plant_rhs_numpy` is the plain numpy reference the tests compare the kernel against.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit
from seal_msgs_py.params import config_from_dict, merge, package_config, param, read_yaml, ros_parameters_section, to_dict, unflatten
from seal_msgs_py.types import Command, State
from seal_msgs_py.vehicle import U_RATES, U_T, VehicleParams

from . import rate_loop as rl

NX = 18  #: plant state size (p, v, q, w, T, 4 rotor thrusts)
# Layout of the plant state vector (the simulator's own, quaternion attitude; the compiled kernels
# index the same positions): index with these in Python code, e.g. ``x[S_V]``.
S_P = slice(0, 3)  #: position [m, world ENU]
S_V = slice(3, 6)  #: velocity [m/s, world]
S_Q = slice(6, 10)  #: attitude quaternion (x, y, z, w), body -> world
S_W = slice(10, 13)  #: body rates [rad/s, FLU]
S_T = 13  #: actual collective thrust [N]
S_ROTORS = slice(14, 18)  #: actual rotor thrusts [N] (px4_pid)
S_Z = 2  #: height (the position's z)
NCTRL = 13  #: rate-controller state: integrator (3), filtered angular acceleration (3), previous rates (3), rotor commands (4)

# indices into the parameter vector of the kernel
_P_MASS, _P_G, _P_D, _P_CQ, _P_RTAU, _P_TTAU, _P_TMIN, _P_TMAX, _P_WMAX = 0, 1, 2, 5, 6, 7, 8, 9, 10
_P_LANDV, _P_LANDTILT, _P_GROUND, _P_RADIUS = 13, 14, 15, 16
_P_MODE, _P_J, _P_MTAU, _P_ARMD, _P_CYAW = 17, 18, 21, 22, 23
_P_KP, _P_KI, _P_KD, _P_KFF, _P_ILIM, _P_DCUT, _P_TGAIN = 24, 27, 30, 33, 36, 39, 40
NPRM = 41
RATE_LOOPS = ("first_order", "px4_pid")

# result slots of the tick kernel (see tick())
R_MIN_DIST, R_MIN_KIND, R_MIN_INDEX = 0, 1, 2
R_HIT_KIND, R_HIT_INDEX, R_HIT_T, R_HIT_DIST = 3, 4, 5, 6
R_GROUND_MIN, R_CRASH_T, R_CRASH_SPEED = 7, 8, 9
R_OOB_T, R_GOAL_T, R_GOAL_DIST = 10, 11, 12
R_NONFINITE = 13  # 1.0: the step produced NaN/Inf and was undone
R_HIT_POS = 14  # 3 slots: the vehicle centre at the first collision
NRES = 17
KIND_NONE, KIND_BOX, KIND_CYLINDER, KIND_MOVING, KIND_GROUND = 0, 1, 2, 3, 4
KIND_NAMES = {KIND_BOX: "box", KIND_CYLINDER: "cylinder", KIND_MOVING: "moving_cylinder", KIND_GROUND: "ground"}


@dataclass(kw_only=True)
class OdometryNoise:
    """White Gaussian noise on the measured odometry (standard deviations) and its latency."""

    position: float = param(0.0, unit="m", lo=0.0, hi=10.0, doc="position noise std per axis")
    velocity: float = param(0.0, unit="m/s", lo=0.0, hi=10.0, doc="velocity noise std per axis (world)")
    attitude: float = param(0.0, unit="rad", lo=0.0, hi=1.0, doc="attitude noise std per axis (small body rotation)")
    rates: float = param(0.0, unit="rad/s", lo=0.0, hi=10.0, doc="body-rate noise std per axis")
    latency: float = param(0.0, unit="s", lo=0.0, hi=1.0, doc="age of the measured odometry (rounded down to whole ticks)")


@dataclass(kw_only=True)
class PlantParams:
    """Vehicle parameters (``seal_msgs_py/config/vehicle.yaml``) plus the plant-only terms (``plant.yaml``)."""

    vehicle: VehicleParams = param(doc="the shared vehicle parameters")
    quad_drag: float = param(0.03, unit="N s^2/m^2", lo=0.0, hi=10.0, doc="quadratic parasitic drag c_q (F = -c_q |v_a| v_a)")
    rate_tau: float = param(0.03, unit="s", gt=0.0, hi=1.0, doc="body-rate response time constant")
    thrust_tau: float = param(0.02, unit="s", gt=0.0, hi=1.0, doc="thrust lag time constant")
    rate_hz: float = param(500.0, unit="Hz", lo=500.0, hi=20000.0, doc="RK4 substep rate")
    rate_loop: str = param("first_order", choices=RATE_LOOPS,
                           doc="first_order: rates follow the command through rate_tau; px4_pid: rate PID + mixer + motor lag")
    rate_response: float = param(0.1, unit="s", gt=0.0, hi=1.0,
                                 doc="px4_pid: time of the first crossing of a commanded roll/pitch rate step")
    rate_overshoot: float = param(0.2, unit="", gt=0.0, lt=1.0, doc="px4_pid: overshoot of that step (fraction)")
    yaw_response_scale: float = param(2.0, unit="", gt=0.0, hi=10.0, doc="px4_pid: yaw rate_response = this x roll/pitch")
    rate_i_ratio: float = param(1.3, unit="1/s", lo=0.0, hi=100.0, doc="px4_pid: I gain / P gain (PX4 default 0.2 / 0.15)")
    rate_int_limit: float = param(0.3, unit="", lo=0.0, hi=1.0,
                                  doc="px4_pid: integrator limit as a fraction of the axis' torque authority (PX4 MC_RR_INT_LIM)")
    rate_ff: list[float] = param([0.0, 0.0, 0.0], unit="1/s", length=3, lo=0.0,
                                 hi=10.0, doc="px4_pid: rate feed-forward (angular acceleration per rad/s of setpoint; PX4 default 0)")
    dgyro_cutoff: float = param(30.0, unit="Hz", gt=0.0, hi=1000.0, doc="px4_pid: low-pass of the D term's angular acceleration (PX4 IMU_DGYRO_CUTOFF)")
    motor_tau: float = param(0.03, unit="s", gt=0.0, hi=1.0, doc="px4_pid: rotor thrust lag")
    yaw_moment_coeff: float = param(0.016, unit="m", gt=0.0, hi=1.0, doc="px4_pid: rotor drag torque per newton of thrust")
    mass_scale: float = param(1.0, unit="", gt=0.0, hi=10.0, doc="plant mass = this x the vehicle's (the flight stack keeps the nominal)")
    drag_scale: float = param(1.0, unit="", lo=0.0, hi=10.0, doc="plant rotor and quadratic drag = this x the nominal")
    hover_thrust_error: float = param(0.0, unit="", gt=-0.5, lt=1.0,
                                      doc="the plant produces T_cmd / (1 + e): hover needs (1 + e) x the nominal thrust")
    land_speed_max: float = param(0.5, unit="m/s", lo=0.0, hi=10.0, doc="ground contact slower than this is a landing, faster a crash")
    land_tilt_max: float = param(0.35, unit="rad", gt=0.0, lt=1.6, doc="largest tilt at which ground contact is a landing")
    ground_z: float = param(0.0, unit="m", lo=-1e6, hi=1e4,
                           doc="height of the ground plane (vehicle centre rests there; -1e6: no ground)")
    noise: OdometryNoise = field(default_factory=OdometryNoise, metadata=dict(doc="odometry noise and latency"))

    def __post_init__(self):
        h = 1.0 / self.rate_hz
        for name in ("rate_tau", "thrust_tau", "motor_tau"):
            if getattr(self, name) < 0.4 * h:
                raise ValueError(f"{name} ({getattr(self, name)} s) is too short for RK4 substeps of {h} s (need >= {0.4 * h} s)")

    @property
    def mass(self) -> float:
        """Plant mass [kg] (vehicle mass x mass_scale)."""
        return self.vehicle.mass * self.mass_scale

    @property
    def hover_thrust(self) -> float:
        """Actual collective thrust [N] that balances the plant's weight."""
        return self.mass * self.vehicle.gravity

    def rate_gains(self):
        """px4_pid gains ``(P (3,) 1/s, I (3,) 1/s^2, D (3,), FF (3,) 1/s, integrator limit (3,) rad/s^2)``."""
        vp = self.vehicle
        P, Ik, D = rl.design_gains(self.rate_response, self.rate_overshoot, self.motor_tau, self.yaw_response_scale,
                                   self.rate_i_ratio, self.dgyro_cutoff, 1.0 / self.rate_hz)
        auth = rl.torque_authority(vp.inertia, vp.arm_length, self.yaw_moment_coeff, vp.thrust_min / 4, vp.thrust_max / 4,
                                   self.hover_thrust / 4)
        return P, Ik, D, np.asarray(self.rate_ff, float), self.rate_int_limit * auth

    def vector(self) -> np.ndarray:
        """Parameter vector (NPRM,) of the compiled kernel."""
        vp = self.vehicle
        prm = np.zeros(NPRM)
        prm[_P_MASS], prm[_P_G] = self.mass, vp.gravity
        prm[_P_D:_P_D + 3] = np.asarray(vp.drag, float) * self.drag_scale
        prm[_P_CQ], prm[_P_RTAU], prm[_P_TTAU] = self.quad_drag * self.drag_scale, self.rate_tau, self.thrust_tau
        prm[_P_TMIN], prm[_P_TMAX] = vp.thrust_min, vp.thrust_max
        prm[_P_WMAX:_P_WMAX + 3] = vp.body_rate_max
        prm[_P_LANDV], prm[_P_LANDTILT], prm[_P_GROUND] = self.land_speed_max, self.land_tilt_max, self.ground_z
        prm[_P_RADIUS] = vp.radius
        prm[_P_MODE] = float(RATE_LOOPS.index(self.rate_loop))
        prm[_P_J:_P_J + 3] = vp.inertia
        prm[_P_MTAU], prm[_P_ARMD], prm[_P_CYAW] = self.motor_tau, vp.arm_length / math.sqrt(2.0), self.yaw_moment_coeff
        for off, g in zip((_P_KP, _P_KI, _P_KD, _P_KFF, _P_ILIM), self.rate_gains()):
            prm[off:off + 3] = g
        prm[_P_DCUT] = self.dgyro_cutoff
        prm[_P_TGAIN] = 1.0 / (1.0 + self.hover_thrust_error)
        return prm


def _vehicle_dict(path) -> dict:
    return ros_parameters_section(read_yaml(path), str(path))


def load_plant_params(path=None, vehicle_path=None, overrides: dict | None = None) -> PlantParams:
    """Load :class:`PlantParams`.

    path: plant YAML (ROS layout, one section, e.g. ``/**: ros__parameters: {quad_drag: ...}``);
    default ``seal_sim/config/plant.yaml``. Its optional ``vehicle`` key is either a path to a
    vehicle YAML (relative to the plant file) or a mapping of vehicle fields overriding it.
    vehicle_path: the vehicle YAML (default: the plant file's ``vehicle`` path, else
    ``seal_msgs_py/config/vehicle.yaml``).
    overrides: nested or dotted keys merged last (e.g. ``{"quad_drag": 0.0, "vehicle.mass": 2.0}``).
    Raises ValueError naming the file and field on any bad value.
    """
    path = Path(path) if path is not None else package_config("seal_sim", "plant.yaml")
    data = dict(ros_parameters_section(read_yaml(path), str(path)))
    veh = data.pop("vehicle", None)
    if isinstance(veh, str):  # the plant file names a vehicle file; an explicit vehicle_path wins
        if vehicle_path is None:
            vehicle_path = Path(veh) if Path(veh).is_absolute() else path.parent / veh
        veh = None
    vpath = vehicle_path or package_config("seal_msgs_py", "vehicle.yaml")
    vdict = _vehicle_dict(vpath)
    if veh is not None:
        if not isinstance(veh, dict):
            raise ValueError(f"{path}: field 'vehicle': expected a path or a mapping, got {veh!r}")
        vdict = merge(vdict, veh)
    data["vehicle"] = vdict
    if overrides:
        data = merge(data, unflatten(overrides))
    return config_from_dict(PlantParams, data, f"{path} (+ {vpath})")


def plant_params_from(vehicle: VehicleParams, **extra) -> PlantParams:
    """PlantParams from a VehicleParams object and plant-only keyword overrides (validated)."""
    return config_from_dict(PlantParams, {"vehicle": to_dict(vehicle), **extra}, "<plant_params_from>")


# --------------------------------------------------------------------------- compiled model
@njit(cache=True)
def _aero_xyz(x, wind, prm):
    """Aerodynamic force components (fx, fy, fz) [N, world]: -R D R^T v_a - c_q |v_a| v_a, v_a = v - wind."""
    qx, qy, qz, qw = x[6], x[7], x[8], x[9]
    # rotation matrix body -> world
    r00 = 1 - 2 * (qy * qy + qz * qz)
    r01 = 2 * (qx * qy - qz * qw)
    r02 = 2 * (qx * qz + qy * qw)
    r10 = 2 * (qx * qy + qz * qw)
    r11 = 1 - 2 * (qx * qx + qz * qz)
    r12 = 2 * (qy * qz - qx * qw)
    r20 = 2 * (qx * qz - qy * qw)
    r21 = 2 * (qy * qz + qx * qw)
    r22 = 1 - 2 * (qx * qx + qy * qy)
    ax, ay, az = x[3] - wind[0], x[4] - wind[1], x[5] - wind[2]
    bx = prm[2] * (r00 * ax + r10 * ay + r20 * az)
    by = prm[3] * (r01 * ax + r11 * ay + r21 * az)
    bz = prm[4] * (r02 * ax + r12 * ay + r22 * az)
    sp = math.sqrt(ax * ax + ay * ay + az * az) * prm[5]
    return (-(r00 * bx + r01 * by + r02 * bz) - sp * ax,
            -(r10 * bx + r11 * by + r12 * bz) - sp * ay,
            -(r20 * bx + r21 * by + r22 * bz) - sp * az)


@njit(cache=True)
def _rhs(x, Tc, wc, wind, prm, out, fcmd):
    """Plant derivative into out (18,); x (18,), Tc [N] and wc (3,) already saturated, wind (3,);
    fcmd (4,) rotor thrust commands [N] (px4_pid; unused by first_order)."""
    qx, qy, qz, qw = x[6], x[7], x[8], x[9]
    # thrust direction: the body z axis, third column of R (body -> world)
    r02 = 2 * (qx * qz + qy * qw)
    r12 = 2 * (qy * qz - qx * qw)
    r22 = 1 - 2 * (qx * qx + qy * qy)
    fx, fy, fz = _aero_xyz(x, wind, prm)
    T = x[13]
    m = prm[0]
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3] = (r02 * T + fx) / m
    out[4] = (r12 * T + fy) / m
    out[5] = (r22 * T + fz) / m - prm[1]
    p, q, r = x[10], x[11], x[12]
    out[6] = 0.5 * (qw * p + qy * r - qz * q)
    out[7] = 0.5 * (qw * q + qz * p - qx * r)
    out[8] = 0.5 * (qw * r + qx * q - qy * p)
    out[9] = -0.5 * (qx * p + qy * q + qz * r)
    if prm[_P_MODE] == 0.0:
        out[10] = (wc[0] - p) / prm[6]
        out[11] = (wc[1] - q) / prm[6]
        out[12] = (wc[2] - r) / prm[6]
        out[13] = (Tc - T) / prm[7]
        for i in range(14, NX):
            out[i] = 0.0
        return
    tx, ty, tz = rl.body_torques(x[14:18], prm[_P_ARMD], prm[_P_CYAW])
    jx, jy, jz = prm[_P_J], prm[_P_J + 1], prm[_P_J + 2]
    out[10] = (tx - (q * jz * r - r * jy * q)) / jx  # J w_dot = tau - w x J w
    out[11] = (ty - (r * jx * p - p * jz * r)) / jy
    out[12] = (tz - (p * jy * q - q * jx * p)) / jz
    tot = 0.0
    for i in range(4):
        fd = (fcmd[i] - x[14 + i]) / prm[_P_MTAU]
        out[14 + i] = fd
        tot += fd
    out[13] = tot


@njit(cache=True)
def aero_force(x, wind, prm, out):
    """Aerodynamic force (3,) [N, world] on the body at state x with air velocity wind (3,)."""
    out[0], out[1], out[2] = _aero_xyz(x, wind, prm)


@njit(cache=True)
def _rk4(x, Tc, wc, wind, h, prm, k1, k2, k3, k4, xt, fcmd):
    _rhs(x, Tc, wc, wind, prm, k1, fcmd)
    for i in range(NX):
        xt[i] = x[i] + 0.5 * h * k1[i]
    _rhs(xt, Tc, wc, wind, prm, k2, fcmd)
    for i in range(NX):
        xt[i] = x[i] + 0.5 * h * k2[i]
    _rhs(xt, Tc, wc, wind, prm, k3, fcmd)
    for i in range(NX):
        xt[i] = x[i] + h * k3[i]
    _rhs(xt, Tc, wc, wind, prm, k4, fcmd)
    for i in range(NX):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    for i in range(6, 10):
        x[i] /= n


@njit(cache=True)
def sd_box(px, py, pz, b):
    """Signed distance [m] from a point to the axis-aligned box b = [xmin, ymin, zmin, xmax, ymax, zmax]."""
    dx = max(b[0] - px, px - b[3])
    dy = max(b[1] - py, py - b[4])
    dz = max(b[2] - pz, pz - b[5])
    ox, oy, oz = max(dx, 0.0), max(dy, 0.0), max(dz, 0.0)
    return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(dx, max(dy, dz)), 0.0)


@njit(cache=True)
def sd_cylinder(px, py, pz, cx, cy, r, zlo, zhi):
    """Signed distance [m] from a point to the vertical solid cylinder (axis (cx, cy), radius r, z in [zlo, zhi])."""
    dr = math.hypot(px - cx, py - cy) - r
    dz = max(zlo - pz, pz - zhi)
    return min(max(dr, dz), 0.0) + math.hypot(max(dr, 0.0), max(dz, 0.0))


@njit(cache=True)
def moving_position(k, t, mov, wp, out):
    """Centre (x, y) and velocity (vx, vy) of moving cylinder k at time t into out (4,).

    mov[k] = [radius, zlo, zhi, speed, s0, first waypoint row, n waypoints, path length];
    wp (N, 3) = [x, y, cumulative arc length]. Back and forth (ping-pong) along the polyline
    at constant speed, starting at arc length s0 at t = 0.
    """
    first, n, L, speed = int(mov[k, 5]), int(mov[k, 6]), mov[k, 7], mov[k, 3]
    if n < 2 or L <= 0.0 or speed <= 0.0:
        out[0], out[1], out[2], out[3] = wp[first, 0], wp[first, 1], 0.0, 0.0
        return
    s = (mov[k, 4] + speed * t) % (2.0 * L)
    sign = 1.0
    if s > L:
        s = 2.0 * L - s
        sign = -1.0
    j = first
    while j < first + n - 2 and wp[j + 1, 2] < s:
        j += 1
    seg = wp[j + 1, 2] - wp[j, 2]
    a = (s - wp[j, 2]) / seg if seg > 0 else 0.0
    ex, ey = wp[j + 1, 0] - wp[j, 0], wp[j + 1, 1] - wp[j, 1]
    out[0] = wp[j, 0] + a * ex
    out[1] = wp[j, 1] + a * ey
    out[2] = sign * speed * ex / seg if seg > 0 else 0.0
    out[3] = sign * speed * ey / seg if seg > 0 else 0.0


@njit(cache=True)
def clearance(px, py, pz, t, boxes, cyls, mov, wp, tmp):
    """(min signed distance [m], kind, index) from a point at time t to all obstacles (not the ground)."""
    best, kind, idx = np.inf, 0, -1
    for i in range(boxes.shape[0]):
        d = sd_box(px, py, pz, boxes[i])
        if d < best:
            best, kind, idx = d, 1, i
    for i in range(cyls.shape[0]):
        d = sd_cylinder(px, py, pz, cyls[i, 0], cyls[i, 1], cyls[i, 2], cyls[i, 3], cyls[i, 4])
        if d < best:
            best, kind, idx = d, 2, i
    for i in range(mov.shape[0]):
        moving_position(i, t, mov, wp, tmp)
        d = sd_cylinder(px, py, pz, tmp[0], tmp[1], mov[i, 0], mov[i, 1], mov[i, 2])
        if d < best:
            best, kind, idx = d, 3, i
    return best, kind, idx


@njit(cache=True)
def rate_controller(x, wc, Tc, h, prm, ctrl, tau):
    """px4_pid: the rate PID on the rates x[10:13] and the mixer; rotor commands into ctrl[9:13]."""
    alpha = h / (h + 1.0 / (2.0 * math.pi * prm[_P_DCUT]))
    rl.pid_step(x[10:13], wc, h, prm[_P_J:_P_J + 3], prm[_P_KP:_P_KP + 3], prm[_P_KI:_P_KI + 3], prm[_P_KD:_P_KD + 3],
                prm[_P_KFF:_P_KFF + 3], prm[_P_ILIM:_P_ILIM + 3], alpha, ctrl, tau)
    rl.mix(Tc, tau[0], tau[1], tau[2], prm[_P_ARMD], prm[_P_CYAW], 0.25 * prm[_P_TMIN], 0.25 * prm[_P_TMAX], ctrl[9:13])


@njit(cache=True)
def tick(x, flags, cmd, wind, t0, dt, nsub, prm, boxes, cyls, mov, wp, bounds, goal, goal_tol, res, work, stop_on_hit, ctrl):
    """Advance the plant by dt [s] in nsub RK4 substeps and check the geometry after each substep.

    x (14,) state (in place); flags (2,) [landed, crashed] as 0.0/1.0 (in place); cmd (4,) [T N, p q r rad/s FLU];
    wind (3,) air velocity [m/s world] held over dt; t0 [s] time at the start; prm (NPRM,);
    boxes (nb, 6); cyls (nc, 5) [cx, cy, r, zlo, zhi]; mov (nm, 8), wp (N, 3) (see moving_position);
    bounds (6,) [min xyz, max xyz] or empty to skip; goal (3,), goal_tol [m] (< 0: no goal);
    res (NRES,) results (overwritten): minimum obstacle distance of the tick and where, the first
    collision [kind, index, t, distance] (obstacle distance < radius, or the centre lower than the
    radius above the ground while not landed and descending or moving sideways faster than
    land_speed_max: kind 4 "ground"), the minimum ground clearance, the
    crash time/speed, the first out-of-bounds time and the first goal-reached time (NaN: none).
    work (6, NX) scratch. stop_on_hit > 0: end the tick at the substep of the first collision
    (the state stays where it hit). ctrl (NCTRL,) the px4_pid controller state (in place).
    """
    Tc = min(max(cmd[0] * prm[_P_TGAIN], prm[_P_TMIN]), prm[_P_TMAX])
    wc = work[5, 0:3]
    for i in range(3):
        wc[i] = min(max(cmd[1 + i], -prm[_P_WMAX + i]), prm[_P_WMAX + i])
    h = dt / nsub
    radius = prm[_P_RADIUS]
    gz = prm[_P_GROUND]
    res[R_MIN_DIST], res[R_MIN_KIND], res[R_MIN_INDEX] = np.inf, 0.0, -1.0
    res[R_HIT_KIND], res[R_HIT_INDEX], res[R_HIT_T], res[R_HIT_DIST] = 0.0, -1.0, np.nan, np.nan
    res[R_GROUND_MIN], res[R_CRASH_T], res[R_CRASH_SPEED] = np.inf, np.nan, np.nan
    res[R_OOB_T], res[R_GOAL_T], res[R_GOAL_DIST] = np.nan, np.nan, np.inf
    res[R_HIT_POS], res[R_HIT_POS + 1], res[R_HIT_POS + 2] = np.nan, np.nan, np.nan
    tmp = work[5, 4:8]
    tau = work[5, 8:11]
    pid = prm[_P_MODE] == 1.0
    for s in range(nsub):
        if pid:
            rate_controller(x, wc, Tc, h, prm, ctrl, tau)
        _rk4(x, Tc, wc, wind, h, prm, work[0], work[1], work[2], work[3], work[4], ctrl[9:13])
        t = t0 + (s + 1) * h
        # ground contact
        if x[2] <= gz:
            if flags[0] == 0.0:
                speed = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
                tilt_cos = 1 - 2 * (x[6] * x[6] + x[7] * x[7])  # R[2, 2]
                if speed > prm[_P_LANDV] or tilt_cos < math.cos(prm[_P_LANDTILT]):
                    flags[1] = 1.0
                    if math.isnan(res[R_CRASH_T]):
                        res[R_CRASH_T], res[R_CRASH_SPEED] = t, speed
                flags[0] = 1.0
            x[2] = gz
            x[3], x[4], x[5] = 0.0, 0.0, 0.0
        elif flags[0] == 1.0 and x[2] > gz + 1e-6:
            flags[0] = 0.0  # lifted off
        px, py, pz = x[0], x[1], x[2]
        g_cl = pz - gz
        if g_cl < res[R_GROUND_MIN]:
            res[R_GROUND_MIN] = g_cl
        if res[R_HIT_KIND] == 0.0 and flags[0] == 0.0 and g_cl < radius:
            # near the ground: a collision unless it is a slow, gentle approach (a landing)
            if x[5] < -prm[_P_LANDV] or math.hypot(x[3], x[4]) > prm[_P_LANDV]:
                res[R_HIT_KIND], res[R_HIT_INDEX], res[R_HIT_T], res[R_HIT_DIST] = 4.0, -1.0, t, g_cl
        d, kind, idx = clearance(px, py, pz, t, boxes, cyls, mov, wp, tmp)
        if d < res[R_MIN_DIST]:
            res[R_MIN_DIST], res[R_MIN_KIND], res[R_MIN_INDEX] = d, kind, idx
        if d < radius and res[R_HIT_KIND] == 0.0:
            res[R_HIT_KIND], res[R_HIT_INDEX], res[R_HIT_T], res[R_HIT_DIST] = kind, idx, t, d
        if bounds.shape[0] == 6 and math.isnan(res[R_OOB_T]):
            if (px < bounds[0] or py < bounds[1] or pz < bounds[2] or px > bounds[3] or py > bounds[4] or pz > bounds[5]):
                res[R_OOB_T] = t
        if goal_tol >= 0.0:
            gd = math.sqrt((px - goal[0]) ** 2 + (py - goal[1]) ** 2 + (pz - goal[2]) ** 2)
            if gd < res[R_GOAL_DIST]:
                res[R_GOAL_DIST] = gd
            if gd <= goal_tol and math.isnan(res[R_GOAL_T]):
                res[R_GOAL_T] = t
        if res[R_HIT_KIND] != 0.0 and math.isnan(res[R_HIT_POS]):
            res[R_HIT_POS], res[R_HIT_POS + 1], res[R_HIT_POS + 2] = px, py, pz
            if stop_on_hit > 0.0:
                break


# layout of the single float buffer a Plant hands to the kernel (numba's dispatch costs
# ~0.5 us per argument, so the per-tick call takes two arrays instead of seventeen)
B_X = 0
B_CMD = B_X + NX
B_WIND = B_CMD + 4
B_PRM = B_WIND + 3
B_RES = B_PRM + NPRM
B_AERO = B_RES + NRES
B_BOUNDS = B_AERO + 3
B_GOAL = B_BOUNDS + 6
B_T0, B_DT, B_NSUB, B_GOALTOL, B_HASBOUNDS = B_GOAL + 3, B_GOAL + 4, B_GOAL + 5, B_GOAL + 6, B_GOAL + 7
B_FLAGS = B_GOAL + 8
B_STOPHIT = B_FLAGS + 2
B_CTRL = B_STOPHIT + 1
B_WORK = B_CTRL + NCTRL
NBUF = B_WORK + 7 * NX


def pack_geometry(boxes, cyls, mov, wp) -> np.ndarray:
    """One flat array ``[nb, nc, nm, nw, boxes (nb*6), cyls (nc*5), mov (nm*8), wp (nw*3)]`` for :func:`tick_packed`."""
    parts = [np.asarray(a, float).reshape(-1, k) for a, k in ((boxes, 6), (cyls, 5), (mov, 8), (wp, 3))]
    head = np.array([p.shape[0] for p in parts], float)
    return np.ascontiguousarray(np.concatenate([head] + [p.ravel() for p in parts]))


EMPTY_GEOMETRY = pack_geometry(np.zeros((0, 6)), np.zeros((0, 5)), np.zeros((0, 8)), np.zeros((0, 3)))


@njit(cache=True)
def tick_packed(buf, geo):
    """:func:`tick` on the Plant buffer layout (B_* offsets) and packed geometry; also updates the aero force."""
    nb, nc, nm, nw = int(geo[0]), int(geo[1]), int(geo[2]), int(geo[3])
    o = 4
    boxes = geo[o:o + nb * 6].reshape((nb, 6))
    o += nb * 6
    cyls = geo[o:o + nc * 5].reshape((nc, 5))
    o += nc * 5
    mov = geo[o:o + nm * 8].reshape((nm, 8))
    o += nm * 8
    wp = geo[o:o + nw * 3].reshape((nw, 3))
    x = buf[B_X:B_X + NX]
    wind = buf[B_WIND:B_WIND + 3]
    prm = buf[B_PRM:B_PRM + NPRM]
    nbounds = 6 if buf[B_HASBOUNDS] > 0 else 0
    work = buf[B_WORK:B_WORK + 7 * NX].reshape((7, NX))
    flags = buf[B_FLAGS:B_FLAGS + 2]
    backup = work[6]
    backup[0:NX] = x
    ctrl = buf[B_CTRL:B_CTRL + NCTRL]
    cbak = np.empty(NCTRL)
    cbak[:] = ctrl
    f0, f1 = flags[0], flags[1]
    res = buf[B_RES:B_RES + NRES]
    tick(x, flags, buf[B_CMD:B_CMD + 4], wind, buf[B_T0], buf[B_DT], int(buf[B_NSUB]), prm,
         boxes, cyls, mov, wp, buf[B_BOUNDS:B_BOUNDS + nbounds], buf[B_GOAL:B_GOAL + 3], buf[B_GOALTOL],
         res, work[0:6], buf[B_STOPHIT], ctrl)
    total = 0.0
    for i in range(NX):
        total += x[i]
    res[R_NONFINITE] = 0.0
    if not math.isfinite(total):  # undo: the caller gets an error and the state before the step
        x[0:NX] = backup[0:NX]
        ctrl[:] = cbak
        flags[0], flags[1] = f0, f1
        res[R_NONFINITE] = 1.0
    aero_force(x, wind, prm, buf[B_AERO:B_AERO + 3])


# --------------------------------------------------------------------------- numpy reference
def plant_rhs_numpy(x, cmd, wind, params: PlantParams) -> np.ndarray:
    """Reference derivative of the ``first_order`` plant in plain numpy (tests compare the kernel with it).

    x (14,) or (18,) (the rotor states of an 18-vector get zero derivatives); returns the same length."""
    from seal_msgs_py.frames import quat_multiply, quat_to_rot

    if params.rate_loop != "first_order":
        raise ValueError("plant_rhs_numpy is the reference of the first_order rate loop")
    vp = params.vehicle
    x = np.asarray(x, float)
    T_c = np.clip(cmd[U_T] / (1.0 + params.hover_thrust_error), vp.thrust_min, vp.thrust_max)
    w_c = np.clip(np.asarray(cmd[U_RATES], float), -np.asarray(vp.body_rate_max), vp.body_rate_max)
    q = x[S_Q] / np.linalg.norm(x[S_Q])
    R = quat_to_rot(q)
    va = x[S_V] - np.asarray(wind, float)
    ds = params.drag_scale
    F = -R @ np.diag(np.asarray(vp.drag) * ds) @ R.T @ va - ds * params.quad_drag * np.linalg.norm(va) * va
    acc = (R[:, 2] * x[S_T] + F) / params.mass - np.array([0.0, 0.0, vp.gravity])
    qdot = 0.5 * quat_multiply(x[S_Q], np.r_[x[S_W], 0.0])
    return np.concatenate([x[S_V], acc, qdot, (w_c - x[S_W]) / params.rate_tau, [(T_c - x[S_T]) / params.thrust_tau],
                           np.zeros(x.shape[0] - 14)])


def state_to_vector(state: State, thrust: float) -> np.ndarray:
    """Plant state vector (18,) from a :class:`State` and the current actual thrust [N] (shared equally by the rotors)."""
    state.check_finite()
    from seal_msgs_py.frames import quat_normalize

    return np.concatenate([state.p, state.v, quat_normalize(state.q), state.w, [float(thrust)], np.full(4, 0.25 * float(thrust))])


def fast_state(x: np.ndarray, t: float) -> State:
    """:class:`State` from a plant vector (14,) without the constructor's re-validation.

    Only for vectors the kernel produced (finite, unit quaternion by construction); the
    quaternion is returned with w >= 0 like ``State`` does. About 1 us instead of ~10 us.
    """
    s = object.__new__(State)
    y = x[0:S_W.stop].copy()  # one copy; the fields are disjoint views of it
    if y[S_Q.stop - 1] < 0.0:
        y[S_Q] *= -1.0
    s.p, s.v, s.q, s.w, s.t = y[S_P], y[S_V], y[S_Q], y[S_W], float(t)
    return s


class Plant:
    """Rigid-body quadrotor with quaternion attitude, air-relative linear + quadratic drag,
    a first-order or PX4-style rate loop, thrust/motor lag, saturation and ground contact (see the module doc).

    Deterministic: the plant itself has no randomness (``seed`` is kept for API symmetry and
    seeds nothing here; noise lives in the simulator's odometry model).
    """

    def __init__(self, params: PlantParams, seed: int = 0):
        self.params = params
        self.seed = int(seed)
        self._buf = np.zeros(NBUF)
        b = self._buf
        self._prm = b[B_PRM:B_PRM + NPRM]
        self._prm[:] = params.vector()
        self._x = b[B_X:B_X + NX]
        self._flags = b[B_FLAGS:B_FLAGS + 2]
        self._cmd = b[B_CMD:B_CMD + 4]
        self._wind = b[B_WIND:B_WIND + 3]
        self._res = b[B_RES:B_RES + NRES]
        self._ctrl = b[B_CTRL:B_CTRL + NCTRL]
        self._aero = b[B_AERO:B_AERO + 3]
        self._t = 0.0
        self._nsub: dict[float, int] = {}
        self._bounds_src = self._goal_src = None
        self.reset(State(p=[0.0, 0.0, 1.0]))

    # ------------------------------------------------------------------ state
    def reset(self, state: State, thrust: float | None = None) -> None:
        """Set the true state; the actual thrust starts at ``thrust`` (default: the plant's hover thrust,
        ``mass_scale m g``); the rate controller starts with an empty integrator."""
        vp = self.params.vehicle
        T = self.params.hover_thrust if thrust is None else float(thrust)
        self._x[:] = state_to_vector(state, np.clip(T, vp.thrust_min, vp.thrust_max))
        self._t = state.t
        self._ctrl[:] = 0.0
        self._ctrl[6:9] = self._x[S_W]
        self._ctrl[9:13] = self._x[S_ROTORS]
        self._flags[:] = 0
        if self._x[S_Z] <= self.params.ground_z:
            self._x[S_Z] = self.params.ground_z
            self._flags[0] = 1
        self._wind[:] = 0.0
        aero_force(self._x, self._wind, self._prm, self._aero)

    @property
    def state(self) -> State:
        """True state (copy) at :attr:`t`."""
        return fast_state(self._x, self._t)

    @property
    def x(self) -> np.ndarray:
        """Copy of the full plant state vector (18,) [p, v, q(x,y,z,w), w, T, rotor thrusts (4)]."""
        return self._x.copy()

    @property
    def t(self) -> float:
        return self._t

    @property
    def thrust(self) -> float:
        """Actual (lagged, saturated) collective thrust [N]."""
        return float(self._x[S_T])

    @property
    def rotor_thrusts(self) -> np.ndarray:
        """Actual rotor thrusts (4,) [N] (px4_pid; first_order leaves them at their start value)."""
        return self._x[S_ROTORS].copy()

    @property
    def aero_force(self) -> np.ndarray:
        """Aerodynamic force [N, world] on the body at the end of the last step (with that step's wind)."""
        return self._aero.copy()

    @property
    def landed(self) -> bool:
        return bool(self._flags[0])

    @property
    def crashed(self) -> bool:
        """True once the vehicle hit the ground faster than ``land_speed_max`` (or too tilted)."""
        return bool(self._flags[1])

    @property
    def impact_speed(self) -> float:
        """Speed [m/s] of the last crash reported by :meth:`step_checked` (NaN if none)."""
        return float(self._res[R_CRASH_SPEED])

    def substeps(self, dt: float) -> int:
        """Number of RK4 substeps for a step of dt [s]: ceil(dt * rate_hz)."""
        n = self._nsub.get(dt)
        if n is None:
            n = max(1, int(math.ceil(dt * self.params.rate_hz - 1e-9)))
            if len(self._nsub) < 64:
                self._nsub[dt] = n
        return n

    # ------------------------------------------------------------------ stepping
    def _load(self, cmd: Command, wind, dt: float):
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be finite and > 0, got {dt}")
        c = self._cmd
        c[U_T] = cmd.thrust
        c[U_RATES] = cmd.rates
        if not math.isfinite(c[0] + c[1] + c[2] + c[3]):
            raise ValueError(f"command is not finite: thrust {cmd.thrust}, rates {cmd.rates}")
        w = wind if isinstance(wind, np.ndarray) and wind.dtype == np.float64 else np.asarray(wind, dtype=float)
        if w.shape != (3,) or not math.isfinite(w[0] + w[1] + w[2]):
            raise ValueError(f"wind must be a finite (3,) vector, got {wind!r}")
        self._wind[:] = w

    def step(self, cmd: Command, wind, dt: float) -> None:
        """Integrate dt [s] with the command and the air velocity wind (3,) [m/s, world] held."""
        self.step_checked(cmd, wind, dt)

    def step_checked(self, cmd: Command, wind, dt: float, geometry: np.ndarray = EMPTY_GEOMETRY,
                     bounds=None, goal=None, goal_tol: float = -1.0, stop_on_hit: bool = False) -> np.ndarray:
        """:meth:`step` plus the geometric checks of :func:`tick` after every substep.

        geometry: :func:`pack_geometry` of the obstacles; bounds (6,) [min xyz, max xyz] or None;
        goal (3,) and goal_tol [m] or None; stop_on_hit: stay at the substep of the first
        collision (the step still counts as dt). Returns the result vector
        (R_* slots; a view the next step overwrites)."""
        self._load(cmd, wind, dt)
        b = self._buf
        b[B_T0], b[B_DT], b[B_NSUB], b[B_STOPHIT] = self._t, dt, self.substeps(dt), 1.0 if stop_on_hit else 0.0
        if bounds is None:
            b[B_HASBOUNDS] = 0.0
        else:
            b[B_HASBOUNDS] = 1.0
            if bounds is not self._bounds_src:  # copy only when the caller hands a new array
                b[B_BOUNDS:B_BOUNDS + 6] = bounds
                self._bounds_src = bounds
        if goal is None:
            b[B_GOALTOL] = -1.0
        else:
            if goal is not self._goal_src:
                b[B_GOAL:B_GOAL + 3] = goal
                self._goal_src = goal
            b[B_GOALTOL] = goal_tol
        tick_packed(b, geometry)
        if self._res[R_NONFINITE]:
            raise FloatingPointError(f"plant state would become non-finite at t = {self._t} s (step undone)")
        self._t = round(self._t + dt, 9)  # whole nanoseconds: no drift of the clock over long runs
        return self._res
