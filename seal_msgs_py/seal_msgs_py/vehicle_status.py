"""Whether the vehicle can act on commands: the bridge's armed / landed state for the controller and the observer.

In bridge mode the vehicle (PX4) may be disarmed, sitting on the ground, landing in AUTO.LAND or flying
in offboard. Only in the last case does a command move it; in every other case a closed loop winds up
(the observer reads the commanded thrust as applied and the NMPC integrates a position error the vehicle
cannot remove). ``mavlink_bridge_node`` therefore publishes :class:`VehicleStatus` on
:data:`TOPIC` (``std_msgs/String`` holding the JSON of :meth:`VehicleStatus.to_json`, reliable, on every
change and at 5 Hz), and ``controller_node`` holds (idle command, no NMPC) while ``active`` is false;
``observer_node`` holds (no integration) until the vehicle is also ``airborne``: during the first
tenths of a second of a take-off the ground still carries part of the weight, which the observer
would read as a downward wind force and hand to the NMPC as a reason for more thrust.

Rules for subscribers (:func:`is_held`): no status ever received (simulator mode, or a bridge that has not
spoken yet) or a status older than :data:`STALE_S` -> not held (a vehicle whose state is unknown is treated
as airborne: holding the controller of a flying vehicle is the dangerous mistake); a fresh status with
``active`` false -> held.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

from seal_msgs_py import topics

TOPIC = topics.VEHICLE_STATUS
STALE_S = 2.0  # [s] a status older than this is ignored (the vehicle's state is unknown: not held)
LANDED_STATES = ("undefined", "on_ground", "in_air", "takeoff", "landing")


@dataclass(frozen=True)
class VehicleStatus:
    """armed: motors armed; landed_state: PX4's EXTENDED_SYS_STATE name (one of :data:`LANDED_STATES`);
    active: the vehicle executes the controller's commands now (armed, in offboard, airborne or taking off);
    airborne: PX4's land detector says the vehicle is off the ground (landed state in_air or landing);
    mode: the autopilot's mode name (e.g. ``OFFBOARD``, ``AUTO.LAND``); t: time [s] of the status (node clock)."""

    armed: bool
    landed_state: str
    active: bool
    airborne: bool = False
    mode: str = ""
    t: float = 0.0

    def __post_init__(self):
        if self.landed_state not in LANDED_STATES:
            raise ValueError(f"landed_state must be one of {LANDED_STATES}, got {self.landed_state!r}")
        if not math.isfinite(self.t):
            raise ValueError(f"vehicle status time is not finite: {self.t}")

    def to_json(self) -> str:
        return json.dumps({"armed": bool(self.armed), "landed_state": self.landed_state, "active": bool(self.active),
                           "airborne": bool(self.airborne), "mode": str(self.mode), "t": float(self.t)})

    @classmethod
    def from_json(cls, text: str) -> VehicleStatus:
        """Parse :meth:`to_json` output; ValueError on anything else (not JSON, not an object, wrong types)."""
        try:
            d = json.loads(text)
        except (TypeError, ValueError) as e:
            raise ValueError(f"vehicle status is not JSON: {e}") from None
        if not isinstance(d, dict):
            raise ValueError("vehicle status must be a JSON object")
        for k, typ in (("armed", bool), ("active", bool), ("landed_state", str)):
            if not isinstance(d.get(k), typ):
                raise ValueError(f"vehicle status field {k!r} must be a {typ.__name__}")
        t = d.get("t", 0.0)
        if isinstance(t, bool) or not isinstance(t, (int, float)):
            raise ValueError("vehicle status field 't' must be a number")
        airborne = d.get("airborne", False)
        if not isinstance(airborne, bool):
            raise ValueError("vehicle status field 'airborne' must be a bool")
        return cls(armed=d["armed"], landed_state=d["landed_state"], active=d["active"], airborne=airborne,
                   mode=str(d.get("mode", "")), t=float(t))


def is_held(status: VehicleStatus | None, status_rx: float, now: float, need_airborne: bool = False) -> bool:
    """True when the controller (observer: ``need_airborne``) must hold: a fresh status (received within
    :data:`STALE_S` before ``now``, receipt time on the subscriber's clock) that says the vehicle is not
    active (or, with ``need_airborne``, not active and airborne)."""
    if status is None or now - status_rx > STALE_S:
        return False
    return not status.active or (need_airborne and not status.airborne)
