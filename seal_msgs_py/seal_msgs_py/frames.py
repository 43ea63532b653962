"""Frame and attitude conventions of SEAL-py (the one place they are written).

Conventions
-----------
* World frame ``world`` is ENU (x east, y north, z up); gravity is ``[0, 0, -9.81]``
  as an acceleration (the paper writes ``- g`` with ``g = [0, 0, 9.81]``).
* Body frame ``base_link`` is FLU (x forward, y left, z up); thrust acts along +z_body.
* Euler angles are ZYX: ``R = Rz(psi) @ Ry(theta) @ Rx(phi)``; ``R`` maps body vectors
  to world vectors (``v_world = R @ v_body``).
* Body rates relate to Euler-angle rates by ``w_body = W(phi, theta) @ euler_dot`` with
  ``W = [[1, 0, -s_theta], [0, c_phi, s_phi c_theta], [0, -s_phi, c_phi c_theta]]``.
* Quaternions are **ROS order (x, y, z, w)** everywhere they cross a boundary; they
  represent the same rotation as ``R`` (body -> world). Functions returning a
  quaternion return the representative with ``w >= 0``.
* PX4 uses NED (world) and FRD (body). ``x_ned = y_enu, y_ned = x_enu, z_ned = -z_enu``;
  FLU -> FRD flips the y and z components of body vectors (and of body rates).

Every function accepts a single item or a batch: leading axes are broadcast, the
trailing axes are the ones named in the docstring (``(..., 3)``, ``(..., 4)``,
``(..., 3, 3)``). All angles are in radians.
"""
from __future__ import annotations

import math

import numpy as np

#: Permutation that maps ENU vectors to NED vectors (and back: it is its own inverse).
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: Matrix that maps FLU body vectors to FRD body vectors (its own inverse).
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def _as3(x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape[-1:] != (3,):
        raise ValueError(f"expected trailing dimension 3, got shape {a.shape}")
    return a


def _as4(q) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.shape[-1:] != (4,):
        raise ValueError(f"expected a quaternion (x, y, z, w) with trailing dimension 4, got shape {a.shape}")
    return a


# --------------------------------------------------------------------------- Euler ZYX
def zyx_rotation_entries(sin, cos, phi, theta, psi):
    """The nine entries ``[[r00, r01, r02], [r10, ...], ...]`` of ``R = Rz(psi) Ry(theta) Rx(phi)``.

    ``sin``/``cos`` are the library's functions (numpy's, or casadi's for symbols), so
    numeric code and CasADi models share this one formula.
    """
    cr, sr = cos(phi), sin(phi)
    cp, sp = cos(theta), sin(theta)
    cy, sy = cos(psi), sin(psi)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def euler_to_rot(euler) -> np.ndarray:
    """Rotation matrix body->world from Euler ZYX angles.

    euler: (..., 3) ``[phi (roll), theta (pitch), psi (yaw)]`` [rad].
    Returns (..., 3, 3) ``R = Rz(psi) Ry(theta) Rx(phi)``.
    """
    e = _as3(euler)
    rows = zyx_rotation_entries(np.sin, np.cos, e[..., 0], e[..., 1], e[..., 2])
    return np.stack([np.stack(np.broadcast_arrays(*r), axis=-1) for r in rows], axis=-2)


def rot_to_euler(R) -> np.ndarray:
    """Euler ZYX angles (..., 3) ``[phi, theta, psi]`` from a rotation matrix (..., 3, 3).

    theta is in [-pi/2, pi/2]; at gimbal lock (|theta| = pi/2) roll is set to 0 and the
    whole rotation about z is put into psi.
    """
    R = np.asarray(R, dtype=float)
    sp = np.clip(-R[..., 2, 0], -1.0, 1.0)
    theta = np.arcsin(sp)
    phi = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    psi = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    lock = np.abs(sp) > 1.0 - 1e-12
    if np.any(lock):
        phi = np.where(lock, 0.0, phi)
        psi = np.where(lock, np.arctan2(-R[..., 0, 1], R[..., 1, 1]), psi)
    return np.stack([phi, theta, psi], axis=-1)


def euler_rates_matrix(phi, theta) -> np.ndarray:
    """The W matrix (..., 3, 3): ``w_body = W @ euler_dot`` (body rates FLU, rad/s)."""
    phi = np.asarray(phi, dtype=float)
    theta = np.asarray(theta, dtype=float)
    cr, sr, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    shape = np.broadcast(phi, theta).shape
    W = np.zeros(shape + (3, 3))
    W[..., 0, 0] = 1.0
    W[..., 0, 2] = -st
    W[..., 1, 1] = cr
    W[..., 1, 2] = sr * ct
    W[..., 2, 1] = -sr
    W[..., 2, 2] = cr * ct
    return W


def euler_rates_matrix_inv(phi, theta) -> np.ndarray:
    """Inverse of W (..., 3, 3): ``euler_dot = W^-1 @ w_body``. Singular at |theta| = pi/2."""
    phi = np.asarray(phi, dtype=float)
    theta = np.asarray(theta, dtype=float)
    cr, sr, ct, tt = np.cos(phi), np.sin(phi), np.cos(theta), np.tan(theta)
    if np.any(np.abs(ct) < 1e-9):
        raise ValueError("W is singular at pitch = +-pi/2 (gimbal lock)")
    shape = np.broadcast(phi, theta).shape
    Wi = np.zeros(shape + (3, 3))
    Wi[..., 0, 0] = 1.0
    Wi[..., 0, 1] = sr * tt
    Wi[..., 0, 2] = cr * tt
    Wi[..., 1, 1] = cr
    Wi[..., 1, 2] = -sr
    Wi[..., 2, 1] = sr / ct
    Wi[..., 2, 2] = cr / ct
    return Wi


def euler_rates_to_body_rates(euler, euler_dot) -> np.ndarray:
    """Body rates FLU (..., 3) [rad/s] from Euler angles and their rates (..., 3)."""
    e = _as3(euler)
    return np.einsum("...ij,...j->...i", euler_rates_matrix(e[..., 0], e[..., 1]), _as3(euler_dot))


def body_rates_to_euler_rates(euler, body_rates) -> np.ndarray:
    """Euler-angle rates (..., 3) [rad/s] from Euler angles and body rates FLU (..., 3)."""
    e = _as3(euler)
    return np.einsum("...ij,...j->...i", euler_rates_matrix_inv(e[..., 0], e[..., 1]), _as3(body_rates))


# --------------------------------------------------------------------------- quaternions
def quat_normalize(q) -> np.ndarray:
    """Unit quaternion (..., 4) (x, y, z, w) with w >= 0. Raises ValueError on a zero or non-finite q.

    A single quaternion takes a scalar fast path (every odometry message goes through here).
    """
    if type(q) is np.ndarray and q.shape == (4,):
        x, y, z, w = q.tolist()
        n = math.sqrt(x * x + y * y + z * z + w * w)
        if not math.isfinite(n) or n < 1e-12:
            raise ValueError("quaternion is zero or not finite")
        if w < 0.0:
            n = -n
        return np.array((x / n, y / n, z / n, w / n))
    q = _as4(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(n < 1e-12):
        raise ValueError("quaternion is zero or not finite")
    q = q / n
    return np.where(q[..., 3:4] < 0.0, -q, q)


def quat_to_rot(q) -> np.ndarray:
    """Rotation matrix (..., 3, 3) from a quaternion (..., 4) in ROS order (x, y, z, w)."""
    x, y, z, w = np.moveaxis(quat_normalize(q), -1, 0)
    R = np.empty(np.shape(x) + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def rot_to_quat(R) -> np.ndarray:
    """Quaternion (..., 4), ROS order (x, y, z, w), w >= 0, from a rotation matrix (..., 3, 3).

    Uses the numerically stable branch on the largest diagonal term (Shepperd's method).
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"expected (..., 3, 3) rotation matrices, got {R.shape}")
    flat = R.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, m in enumerate(flat):
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        if tr > 0.0:
            s = 2.0 * np.sqrt(tr + 1.0)
            out[i] = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            out[i] = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            out[i] = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            out[i] = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    return quat_normalize(out.reshape(R.shape[:-2] + (4,)))


def quat_multiply(q1, q2) -> np.ndarray:
    """Hamilton product ``q1 * q2`` (..., 4) in (x, y, z, w) order: rotate by q2, then by q1."""
    x1, y1, z1, w1 = np.moveaxis(_as4(q1), -1, 0)
    x2, y2, z2, w2 = np.moveaxis(_as4(q2), -1, 0)
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def quat_conjugate(q) -> np.ndarray:
    """Conjugate (inverse for unit q) of a quaternion (..., 4) in (x, y, z, w) order."""
    q = _as4(q)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_rotate(q, v) -> np.ndarray:
    """Rotate vectors (..., 3) by quaternions (..., 4): ``R(q) @ v``."""
    return np.einsum("...ij,...j->...i", quat_to_rot(q), _as3(v))


def euler_to_quat(euler) -> np.ndarray:
    """Quaternion (..., 4) (x, y, z, w) from Euler ZYX angles (..., 3) [rad]."""
    e = _as3(euler)
    hr, hp, hy = e[..., 0] / 2, e[..., 1] / 2, e[..., 2] / 2
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    q = np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )
    return quat_normalize(q)


def quat_to_euler(q) -> np.ndarray:
    """Euler ZYX angles (..., 3) ``[phi, theta, psi]`` from a quaternion (..., 4) (x, y, z, w).

    A single quaternion takes a scalar fast path (the controller calls this every tick).
    """
    if type(q) is np.ndarray and q.shape == (4,) or isinstance(q, (list, tuple)) and len(q) == 4:
        x, y, z, w = (float(c) for c in q)
        n = math.sqrt(x * x + y * y + z * z + w * w)
        if not math.isfinite(n) or n < 1e-12:
            raise ValueError("quaternion is zero or not finite")
        x, y, z, w = x / n, y / n, z / n, w / n
        r20 = 2 * (x * z - y * w)
        sp = min(1.0, max(-1.0, -r20))
        if abs(sp) > 1.0 - 1e-12:  # gimbal lock: same convention as rot_to_euler
            return rot_to_euler(quat_to_rot(np.array([x, y, z, w])))
        phi = math.atan2(2 * (y * z + x * w), 1 - 2 * (x * x + y * y))
        psi = math.atan2(2 * (x * y + z * w), 1 - 2 * (y * y + z * z))
        return np.array([phi, math.asin(sp), psi])
    return rot_to_euler(quat_to_rot(q))


def yaw_to_quat(psi) -> np.ndarray:
    """Quaternion (..., 4) (x, y, z, w) of a pure rotation by ``psi`` [rad] about world z."""
    psi = np.asarray(psi, dtype=float)
    z = np.zeros_like(psi)
    return np.stack([z, z, np.sin(psi / 2), np.cos(psi / 2)], axis=-1)


# --------------------------------------------------------------------------- ENU/NED, FLU/FRD
def enu_to_ned(v) -> np.ndarray:
    """World vector (..., 3) ENU -> NED (position, velocity, acceleration, force)."""
    v = _as3(v)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu(v) -> np.ndarray:
    """World vector (..., 3) NED -> ENU (the same permutation: it is an involution)."""
    return enu_to_ned(v)


def flu_to_frd(v) -> np.ndarray:
    """Body vector or body rates (..., 3) FLU -> FRD: ``(x, -y, -z)``, e.g. rates ``(p, -q, -r)``."""
    v = _as3(v)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def frd_to_flu(v) -> np.ndarray:
    """Body vector or body rates (..., 3) FRD -> FLU (the same flip: it is an involution)."""
    return flu_to_frd(v)


def rot_enu_flu_to_ned_frd(R) -> np.ndarray:
    """Attitude matrix body(FLU)->world(ENU) (..., 3, 3) -> body(FRD)->world(NED).

    An involution: the same call converts body(FRD)->world(NED) back to body(FLU)->world(ENU).
    """
    return ENU_TO_NED @ np.asarray(R, dtype=float) @ FLU_TO_FRD


def quat_enu_flu_to_ned_frd(q) -> np.ndarray:
    """Attitude quaternion (x, y, z, w) FLU->ENU -> FRD->NED (PX4's ``q`` is (w, x, y, z): reorder yourself)."""
    return rot_to_quat(rot_enu_flu_to_ned_frd(quat_to_rot(q)))


def quat_ned_frd_to_enu_flu(q) -> np.ndarray:
    """Attitude quaternion (x, y, z, w) FRD->NED -> FLU->ENU (an involution)."""
    return quat_enu_flu_to_ned_frd(q)


def hat(v) -> np.ndarray:
    """Skew-symmetric matrix (..., 3, 3) with ``hat(a) @ b = a x b``."""
    v = _as3(v)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S
