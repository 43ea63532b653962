"""Ground truth of PX4's SIH simulator for the bridge-mode referee (no ROS).

PX4 SITL with SIH (``sihsim_quadx``) streams ``HIL_STATE_QUATERNION`` at 25 Hz on its display link
(PX4 UDP port 19450+N sends to 19410+N for instance N): the simulated vehicle's true attitude,
geodetic position (lat/lon 1e-7 deg, alt mm) and NED velocity (cm/s), independent of PX4's
estimator. :class:`SihTruth` listens there and gives world ENU samples: the first sample (the vehicle
standing on the ground before take-off) is placed at ``start_ground`` (the scenario's start on the
ground, the same point the bridge's ``world_offset`` names), later ones by their local tangent-plane
displacement from it (flat earth: metres, not degrees, over a few hundred metres).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from seal_msgs_py.mavlink_link import MavlinkLink

from seal_msgs_py import frames

EARTH_RADIUS_M = 6_371_000.0


@dataclass(frozen=True)
class TruthSample:
    """One true state: t [s, the caller's clock at receipt], p (3,) [m, world ENU], v (3,) [m/s, ENU],
    q (4,) body FLU -> ENU (x y z w), tilt [deg] (angle between body z and world z)."""

    t: float
    p: np.ndarray
    v: np.ndarray
    q: np.ndarray
    tilt_deg: float


def tilt_deg(q_xyzw) -> float:
    """Tilt [deg] of attitude q (body -> world, x y z w): the angle between body z and world z."""
    R = frames.quat_to_rot(np.asarray(q_xyzw, float))
    return float(math.degrees(math.acos(min(1.0, max(-1.0, float(R[2, 2]))))))


def sih_truth_url(bridge_url: str) -> str | None:
    """The display-link URL of the SIH instance whose offboard link is ``bridge_url``
    (``udpin:127.0.0.1:14540+N`` -> ``udpin:127.0.0.1:19410+N``), or None for any other URL."""
    kind, _, rest = bridge_url.partition(":")
    host, _, port = rest.rpartition(":")
    if kind != "udpin" or not port.isdigit() or not 14540 <= int(port) <= 14549:
        return None
    return f"udpin:{host}:{19410 + int(port) - 14540}"


class SihTruth:
    """Listens to SIH's HIL_STATE_QUATERNION on ``url`` (``udpin:127.0.0.1:19410+N``); :meth:`poll` -> samples."""

    def __init__(self, url: str, start_ground, system_id: int = 254, component_id: int = 190):
        self.link = MavlinkLink(url, system_id, component_id)
        self.start_ground = np.asarray(start_ground, float).reshape(3)
        self._ref: tuple[float, float, float] | None = None  # lat [rad], lon [rad], alt [m] of the first sample
        self.samples = 0
        self.last_t = -math.inf

    def open(self) -> None:
        self.link.open()

    def close(self) -> None:
        self.link.close()

    def poll(self, now: float) -> list[TruthSample]:
        out = []
        for m in self.link.poll():
            if m.get_type() != "HIL_STATE_QUATERNION":
                continue
            s = self.convert(m, now)
            if s is not None:
                out.append(s)
        return out

    def convert(self, m, now: float) -> TruthSample | None:
        """World ENU sample of one HIL_STATE_QUATERNION (None if it is not finite or not a unit quaternion)."""
        lat, lon, alt = math.radians(m.lat * 1e-7), math.radians(m.lon * 1e-7), m.alt * 1e-3
        q_wxyz = np.asarray(m.attitude_quaternion, float)
        v_ned = np.array([m.vx, m.vy, m.vz], float) * 0.01
        if not (np.all(np.isfinite(q_wxyz)) and math.isfinite(lat + lon + alt)) or abs(np.linalg.norm(q_wxyz) - 1) > 0.05:
            return None
        if self._ref is None:
            self._ref = (lat, lon, alt)
        lat0, lon0, alt0 = self._ref
        d_enu = np.array([(lon - lon0) * EARTH_RADIUS_M * math.cos(lat0), (lat - lat0) * EARTH_RADIUS_M, alt - alt0])
        q = frames.quat_ned_frd_to_enu_flu(np.r_[q_wxyz[1:], q_wxyz[0]])
        self.samples += 1
        self.last_t = now
        return TruthSample(t=float(now), p=self.start_ground + d_enu, v=frames.ned_to_enu(v_ned), q=q, tilt_deg=tilt_deg(q))
