"""What ``controller_node`` does each tick, without ROS: input freshness, hold, hover, NMPC.

Inputs carry their *receipt* time on the node clock (simulated time under the simulator);
:meth:`Supervisor.tick` decides the mode at time ``now`` [s]:

* ``no_odometry``: nothing received yet -> no command (there is nothing to control).
* ``stale_odometry``: the last odometry is older than ``odom_timeout`` -> level hover
  command (thrust ``m g``, zero body rates: the attitude is unknown) and a warning.
* ``hold``: odometry but no trajectory -> the NMPC holds the position (and yaw) where the
  vehicle was when holding began (a hold trajectory, kept until a trajectory arrives).
* ``track``: the NMPC tracks the last accepted trajectory (after its end it holds the end).
* ``error``: the NMPC rejected its inputs (ValueError) -> level hover from the last state.
* ``held``: the vehicle cannot act on commands (bridge mode: disarmed, on the ground, or in an
  autopilot mode such as AUTO.LAND; :mod:`seal_msgs_py.vehicle_status`) -> idle command
  (``thrust_min``, zero rates), no NMPC solve, no hold point kept. When the vehicle becomes
  active again (arming for take-off) the NMPC's warm start is dropped, so the first commands
  are computed afresh from the vehicle's state and not from a wound-up ground solution.
* ``takeoff``: active but not airborne yet (bridge mode, armed for take-off; airborne = PX4's
  land detector says in_air and the vehicle rose ``liftoff_height`` above the ground, see the
  bridge; a landed state PX4 has not reported yet counts as flying, never as a take-off)
  -> a vertical thrust ramp from ``0.6 m g`` up to
  ``1.2 m g`` over 1.5 s with levelling rates, no NMPC: on the ground the estimate's velocity
  drifts (0.2-0.3 m/s on PX4 SIH) and a position controller would tilt a vehicle that stands on
  its legs. Once airborne the NMPC tracks the take-off reference from the airborne state.

A disturbance estimate older than ``disturbance_timeout`` is dropped (the NMPC then runs
as the baseline, ``F = 0``), never reused forever. Trajectories are validated on arrival
(:meth:`on_trajectory`): wrong frame, NaN or non-increasing stamps raise ValueError and the
previous trajectory stays in force.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from seal_msgs_py.types import Command, Disturbance, State, Trajectory
from seal_msgs_py.vehicle import VehicleParams
from seal_msgs_py.vehicle_status import STALE_S, VehicleStatus, is_held

from .config import ControllerConfig
from .nmpc import Nmpc


class Mode(StrEnum):
    """The supervisor's modes (module docstring); a ``str``, so it compares equal to its name."""

    NO_ODOMETRY = "no_odometry"
    STALE_ODOMETRY = "stale_odometry"
    HOLD = "hold"
    TRACK = "track"
    ERROR = "error"
    HELD = "held"
    TAKEOFF = "takeoff"


@dataclass
class TickResult:
    """Outcome of one tick: the command (None = publish nothing), the mode and new warnings."""

    command: Command | None
    mode: Mode
    warnings: list[str] = field(default_factory=list)
    using_disturbance: bool = False


class Supervisor:
    """Mode logic around :class:`Nmpc` (module docstring)."""

    def __init__(self, cfg: ControllerConfig, vehicle: VehicleParams, nmpc: Nmpc | None = None):
        self.cfg = cfg
        self.nmpc = nmpc if nmpc is not None else Nmpc(cfg.nmpc, vehicle)
        self.vp = vehicle
        self.vehicle_status: VehicleStatus | None = None
        self.vehicle_status_rx = -1.0
        self._takeoff_t0: float | None = None
        self.state: State | None = None
        self.state_rx = -1.0
        self.trajectory: Trajectory | None = None
        self.hold: Trajectory | None = None
        self.disturbance: Disturbance | None = None
        self.disturbance_rx = -1.0
        self.mode = Mode.NO_ODOMETRY

    def on_odometry(self, state: State, now: float):
        state.check_finite()
        self.state, self.state_rx = state, now

    def measurement_time(self, stamp: float, now: float) -> float:
        """Time [s] of a tick triggered by odometry stamped ``stamp``: the stamp itself when it
        agrees with the node clock ``now`` to within ``odom_timeout`` (the command is computed
        for the state at the instant it was measured; ticks then sit on the odometry's grid
        whatever the order in which /clock and odometry arrive), else ``now`` (a source with
        a foreign time base is judged on the node clock alone)."""
        return float(stamp) if abs(now - stamp) <= self.cfg.odom_timeout else float(now)

    def on_trajectory(self, traj: Trajectory, frame_id: str):
        """Accept a trajectory in the configured frame (raises ValueError otherwise)."""
        if frame_id not in (self.cfg.trajectory_frame, ""):
            raise ValueError(f"trajectory frame '{frame_id}' is not '{self.cfg.trajectory_frame}'")
        if traj.frame_id not in (self.cfg.trajectory_frame, ""):
            raise ValueError(f"trajectory frame '{traj.frame_id}' is not '{self.cfg.trajectory_frame}'")
        self.trajectory = traj
        self.hold = None

    def on_vehicle_status(self, status: VehicleStatus, now: float):
        """The bridge's armed / landed / active state (receipt time ``now`` on the node clock)."""
        self.vehicle_status, self.vehicle_status_rx = status, now

    def on_disturbance(self, dist: Disturbance, now: float):
        dist.check_finite()
        self.disturbance, self.disturbance_rx = dist, now

    def tick(self, now: float) -> TickResult:
        warnings = []
        if self.state is None:
            return self._result(None, Mode.NO_ODOMETRY, warnings)
        if now - self.state_rx > self.cfg.odom_timeout:
            return self._result(self.nmpc.hover_command(None, now), Mode.STALE_ODOMETRY, warnings,
                                f"odometry is {now - self.state_rx:.3f} s old (> {self.cfg.odom_timeout} s): level hover")
        if is_held(self.vehicle_status, self.vehicle_status_rx, now):
            self.hold = None
            self._takeoff_t0 = None
            vs = self.vehicle_status
            why = f"vehicle not active ({'armed' if vs.armed else 'disarmed'}, {vs.landed_state}, {vs.mode or 'mode ?'})"
            return self._result(Command(thrust=float(self.vp.thrust_min), rates=np.zeros(3), t=now), Mode.HELD, warnings,
                                f"{why}: idle command, NMPC held")
        vs = self.vehicle_status
        if (vs is not None and now - self.vehicle_status_rx <= STALE_S and not vs.airborne
                and vs.landed_state in ("on_ground", "takeoff", "in_air")):  # "undefined" (e.g. a respawned bridge): flying
            if self._takeoff_t0 is None:  # the ramp starts when the vehicle becomes active (a stale-odometry tick keeps it)
                self._takeoff_t0 = now
            ramp = min(1.0, max(0.0, (now - self._takeoff_t0) / 1.5))
            cmd = self.nmpc.hover_command(self.state, now)
            thrust = float(min(max((0.6 + 0.6 * ramp) * self.vp.hover_thrust, self.vp.thrust_min), self.vp.thrust_max))
            return self._result(Command(thrust=thrust, rates=cmd.rates, t=now), Mode.TAKEOFF, warnings,
                                "vehicle active on the ground: take-off thrust ramp until PX4 reports in_air")
        if self.mode in (Mode.HELD, Mode.TAKEOFF):
            self.nmpc.reset()  # the vehicle became active / left the ground: no warm start from before
            self.hold = None
            warnings.append("vehicle airborne and active: NMPC running")
        dist = self.disturbance
        if dist is not None and now - self.disturbance_rx > self.cfg.disturbance_timeout:
            warnings.append(f"disturbance estimate is {now - self.disturbance_rx:.3f} s old: dropped (baseline NMPC)")
            self.disturbance = dist = None
        traj, mode = self.trajectory, Mode.TRACK
        if traj is None:
            if self.hold is None:
                e = self.state.euler
                self.hold = Trajectory.hold(self.state.p, now, yaw=float(e[2]))
            traj, mode = self.hold, Mode.HOLD
        try:
            cmd = self.nmpc.solve(self.state, traj, now, dist)
        except ValueError as err:
            return self._result(self.nmpc.hover_command(self.state, now), Mode.ERROR, warnings, f"NMPC input rejected: {err}")
        st = self.nmpc.last_stats.get("status")
        if st != "ok" and self.nmpc.last_stats.get("failures") == 1:
            warnings.append(f"NMPC solver failed ({self.nmpc.last_stats.get('solver_status')}): {st}")
        res = self._result(cmd, mode, warnings)
        res.using_disturbance = dist is not None
        return res

    def _result(self, cmd, mode, warnings, mode_warning: str | None = None) -> TickResult:
        if mode_warning is not None and mode != self.mode:
            warnings.append(mode_warning)
        if mode in (Mode.TRACK, Mode.HOLD) and self.mode in (Mode.STALE_ODOMETRY, Mode.ERROR):
            warnings.append(f"inputs fresh again: {mode}")
        self.mode = mode
        return TickResult(cmd, mode, warnings)
