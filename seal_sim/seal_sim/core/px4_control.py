"""The endpoint's stand-in for PX4's own controllers, and the throttle mapping (no ROS).

Throttle mapping (the inverse of the bridge's, ``seal_controller/README_mavlink.md``)
-------------------------------------------------------------------------------------
PX4's multicopter controllers assume collective thrust proportional to normalised throttle and
that ``MPC_THR_HOVER`` hovers the vehicle, so a normalised thrust ``u`` in [0, 1] (the
``thrust`` of ``SET_ATTITUDE_TARGET``) produces::

    T = u * m g / MPC_THR_HOVER            [N]

(then saturated by the plant to ``[thrust_min, thrust_max]``). The bridge maps the other way,
``u = clamp(T * MPC_THR_HOVER / (m g), 0, 1)``.

Hold controller
---------------
What PX4 does in Hold / Position / Takeoff / Land (no RC sticks are simulated, so MANUAL and
POSCTL behave like a position hold): a cascaded controller, world ENU / body FLU::

    a_des = Kp (p_ref - p) + Kv (v_ref - v) + g e3      (|horizontal a| <= g tan(tilt_max))
    T     = m a_des . (R e3)
    R_des from z_des = a_des / |a_des| and the reference yaw
    w     = -K_att vee(R_des^T R - R^T R_des) / 2             (clipped to the body-rate limits)

The plant's own rate loop (first-order) then follows ``w``. It is deliberately simple: it lets
the endpoint hover, take off, hold and land like a PX4 vehicle does, nothing more.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from seal_msgs_py.params import param
from seal_msgs_py.types import Command, State
from seal_msgs_py.vehicle import VehicleParams

from seal_msgs_py import frames


def throttle_to_thrust(u: float, vp: VehicleParams, hover_throttle: float) -> float:
    """Collective thrust [N] from normalised throttle u (clipped to [0, 1]) via MPC_THR_HOVER."""
    if not np.isfinite(u):
        raise ValueError(f"normalised thrust is not finite: {u}")
    if not 0.0 < hover_throttle < 1.0:
        raise ValueError(f"hover throttle must be in (0, 1), got {hover_throttle}")
    return float(np.clip(u, 0.0, 1.0)) * vp.hover_thrust / hover_throttle


@dataclass(kw_only=True)
class HoldGains:
    """Gains of the hold controller (see the module doc)."""

    kp: float = param(2.5, unit="1/s^2", gt=0.0, hi=100.0, doc="position gain")
    kv: float = param(3.0, unit="1/s", gt=0.0, hi=100.0, doc="velocity gain")
    k_att: float = param(8.0, unit="1/s", gt=0.0, hi=100.0, doc="attitude gain (rad/s per rad)")
    v_max_xy: float = param(2.0, unit="m/s", gt=0.0, hi=30.0, doc="largest horizontal speed while holding/flying to a point")
    v_max_up: float = param(1.5, unit="m/s", gt=0.0, hi=30.0, doc="largest climb rate (take-off)")
    v_max_down: float = param(1.0, unit="m/s", gt=0.0, hi=30.0, doc="largest descent rate")


def _vee(S: np.ndarray) -> np.ndarray:
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def attitude_rates(R: np.ndarray, R_des: np.ndarray, k_att: float) -> np.ndarray:
    """Body rates (3,) [rad/s, FLU] that rotate R towards R_des (geometric attitude error)."""
    e = 0.5 * _vee(R_des.T @ R - R.T @ R_des)
    return -k_att * e


def desired_rotation(z_des: np.ndarray, yaw: float) -> np.ndarray:
    """Rotation (3, 3) body FLU -> world ENU with body z along z_des (unit) and heading yaw [rad]."""
    xc = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    y = np.cross(z_des, xc)
    n = np.linalg.norm(y)
    if n < 1e-6:  # z_des horizontal along the heading: keep any consistent frame
        y = np.cross(z_des, np.array([0.0, 0.0, 1.0]) if abs(z_des[2]) < 0.9 else np.array([1.0, 0.0, 0.0]))
        n = np.linalg.norm(y)
    y = y / n
    x = np.cross(y, z_des)
    return np.column_stack([x, y, z_des])


def hold_command(s: State, p_ref, v_ref, yaw_ref: float, vp: VehicleParams, gains: HoldGains,
                 t: float = 0.0) -> Command:
    """Thrust [N] + body rates [rad/s, FLU] that bring state s to (p_ref, v_ref, yaw_ref) (world ENU)."""
    p_ref, v_ref = np.asarray(p_ref, float), np.asarray(v_ref, float)
    v_cmd = v_ref + gains.kp / gains.kv * (p_ref - s.p)  # position error -> velocity demand (limited)
    vxy = np.linalg.norm(v_cmd[:2])
    if vxy > gains.v_max_xy:
        v_cmd[:2] *= gains.v_max_xy / vxy
    v_cmd[2] = np.clip(v_cmd[2], -gains.v_max_down, gains.v_max_up)
    a = gains.kv * (v_cmd - s.v) + np.array([0.0, 0.0, vp.gravity])
    a[2] = max(a[2], 0.2 * vp.gravity)
    a_xy_max = a[2] * np.tan(vp.tilt_max)
    axy = np.linalg.norm(a[:2])
    if axy > a_xy_max:
        a[:2] *= a_xy_max / axy
    R = s.R
    thrust = float(np.clip(vp.mass * a @ R[:, 2], vp.thrust_min, vp.thrust_max))
    z_des = a / np.linalg.norm(a)
    R_des = desired_rotation(z_des, yaw_ref)
    w = attitude_rates(R, R_des, gains.k_att)
    w = np.clip(w, -np.asarray(vp.body_rate_max), vp.body_rate_max)
    return Command(thrust=thrust, rates=w, t=t)


def attitude_command(s: State, q_des_flu_enu, thrust: float, vp: VehicleParams, gains: HoldGains,
                     rates_ff=(0.0, 0.0, 0.0), t: float = 0.0) -> Command:
    """Command tracking an attitude setpoint (quaternion (x, y, z, w), FLU->ENU) with feed-forward rates."""
    R_des = frames.quat_to_rot(q_des_flu_enu)
    w = attitude_rates(s.R, R_des, gains.k_att) + np.asarray(rates_ff, float)
    w = np.clip(w, -np.asarray(vp.body_rate_max), vp.body_rate_max)
    return Command(thrust=float(thrust), rates=w, t=t)
