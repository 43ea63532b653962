"""Command watchdog of the simulator node: a lost command starts a PX4-like failsafe.

A command is *lost* when the newest one is older than ``timeout`` [s] of simulated time. What
the plant gets then depends on what the watchdog knows:

* with the vehicle parameters (``vehicle``; what ``sim_node`` passes) it behaves as PX4 does
  after losing offboard setpoints and switching to its failsafe (``COM_OBL_RC_ACT`` = Hold,
  then Land): **level, brake and hold** (the hold controller of :mod:`.px4_control` on the
  measured state: the attitude error is corrected first; the vehicle brakes to a stop with a
  zero velocity demand and then holds the position where it stopped, as PX4's Hold does, against
  the wind) for ``hold_s`` seconds (default 15 s: long enough for a respawned controller, which
  needs 5-10 s to start, to take over in the air), then
  **land** straight down at ``land_speed``, slowing to 0.3 m/s for the last metre (as PX4 does
  below ``MPC_LAND_ALT2``; the plant counts a touch-down faster than its ``land_speed_max``,
  0.5 m/s by default, as a crash) and, once on the ground (within 5 cm of ``ground_z``, slower
  than 0.3 m/s), idle (minimum thrust, zero rates: disarmed). Keeping the last tilt with
  hover thrust, as a bare fallback does, accelerates the vehicle into whatever is beside it.
* without them (unit use) it gives ``Command(thrust=hover_thrust, rates=0)``.

A command that arrives again ends the failsafe at once (the simulator has no flight modes; a
respawned controller takes over). The warning is raised once per episode (after
:meth:`reset`); :attr:`lost_count` counts the ticks flown on the failsafe and :attr:`phase`
says which part of it is active ("" while commands flow, "hold", "land", "landed").

Before the first command of an episode (:attr:`started` False) ``sim_node`` does not run the
plant at all: the vehicle is held at its start pose (a test stand) and the scenario clock
waits, so a flight stack that needs a minute to start (first-run compilation) finds the
scenario as it was defined instead of a vehicle that drifted into the ground.
"""
from __future__ import annotations

import math

import numpy as np
from seal_msgs_py.types import Command, State
from seal_msgs_py.vehicle import VehicleParams

from .px4_control import HoldGains, hold_command

#: [m], [m/s] "on the ground" for the landing phase
_LANDED_HEIGHT, _LANDED_SPEED = 0.05, 0.3
#: [m], [m/s] below this height above the ground the landing slows to this speed
_SLOW_HEIGHT, _SLOW_SPEED = 1.0, 0.3


class CommandHold:
    """The command for the plant: the newest one, or the failsafe's (module docstring).

    hover_thrust [N]; timeout [s] simulated; vehicle: the nominal parameters the failsafe's
    hold controller uses (None: bare hover fallback); hold_s [s] hold before landing;
    land_speed [m/s] descent rate; ground_z [m] ground height (world ENU).
    """

    def __init__(self, hover_thrust: float, timeout: float = 0.1, vehicle: VehicleParams | None = None,
                 hold_s: float = 15.0, land_speed: float = 0.7, ground_z: float = 0.0, gains: HoldGains | None = None):
        if not (timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"cmd_timeout must be finite and > 0, got {timeout}")
        if not (hold_s >= 0 and math.isfinite(hold_s)):
            raise ValueError(f"failsafe hold time must be finite and >= 0, got {hold_s}")
        if not (land_speed > 0 and math.isfinite(land_speed)):
            raise ValueError(f"failsafe land speed must be finite and > 0, got {land_speed}")
        self.hover = Command(thrust=float(hover_thrust))
        self.timeout = float(timeout)
        self.vehicle = vehicle
        self.hold_s, self.land_speed, self.ground_z = float(hold_s), float(land_speed), float(ground_z)
        self.gains = gains or HoldGains(v_max_down=float(land_speed))
        self.reset()

    def reset(self) -> None:
        """New episode: forget the last command and re-arm the warning."""
        self._cmd: Command | None = None
        self._t = -math.inf
        self._warned = False
        self._lost_at: float | None = None
        self._hold_p: np.ndarray | None = None
        self._hold_yaw = 0.0
        self.phase = ""
        self.lost_count = 0  #: ticks flown on the fallback in this episode

    @property
    def started(self) -> bool:
        """True once a command has arrived in this episode."""
        return self._cmd is not None

    def update(self, cmd: Command, t: float) -> None:
        """A command received at simulated time t [s] (must be finite: check before)."""
        self._cmd = cmd
        self._t = float(t)

    def select(self, t: float, state: State | None = None) -> tuple[Command, str | None]:
        """The command for the plant at time t [s], and a warning text the first time it is lost in this episode.

        state: the measured vehicle state (what PX4's estimator would have); needed for the
        failsafe (without it, or without ``vehicle``, the bare hover fallback is used).
        """
        if self._cmd is not None and t - self._t <= self.timeout + 1e-9:
            self._lost_at, self.phase = None, ""
            return self._cmd, None
        self.lost_count += 1
        failsafe = self.vehicle is not None and state is not None
        if failsafe and self._lost_at is None:
            self._lost_at = float(t)
            self._hold_p = None  # anchored once the vehicle has braked
            self._hold_yaw = float(state.euler[2])
        cmd = self._failsafe(t, state) if failsafe else self.hover
        if self._warned:
            return cmd, None
        self._warned = True
        why = "no command received yet" if self._cmd is None else f"last command is {t - self._t:.3f} s old"
        what = (f"PX4-like failsafe: level and hold position for {self.hold_s:g} s, then land at {self.land_speed:g} m/s"
                if failsafe else f"hover-level thrust {self.hover.thrust:.2f} N and zero rates")
        return cmd, f"command lost ({why}, timeout {self.timeout} s simulated): {what} (warned once per episode)"

    def _failsafe(self, t: float, s: State) -> Command:
        vp = self.vehicle
        if self._hold_p is None and np.linalg.norm(s.v) < _LANDED_SPEED:
            self._hold_p = np.array(s.p, dtype=float)
        if t - self._lost_at < self.hold_s or self._hold_p is None:
            self.phase = "hold"
            p_ref = s.p if self._hold_p is None else self._hold_p  # braking: a velocity demand of zero only
            return hold_command(s, p_ref, np.zeros(3), self._hold_yaw, vp, self.gains, t=t)
        height = s.p[2] - self.ground_z
        if height < _LANDED_HEIGHT and np.linalg.norm(s.v) < _LANDED_SPEED:
            self.phase = "landed"
            return Command(thrust=float(vp.thrust_min), t=t)
        self.phase = "land"
        v_down = self.land_speed if height > _SLOW_HEIGHT else min(self.land_speed, _SLOW_SPEED)
        target = np.array([self._hold_p[0], self._hold_p[1], s.p[2]])  # xy held, z by the descent rate
        return hold_command(s, target, np.array([0.0, 0.0, -v_down]), self._hold_yaw, vp, self.gains, t=t)
