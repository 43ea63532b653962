"""The simulator: plant + wind + obstacles + events, deterministic for the scenario seed.

One :meth:`Simulator.step` (a tick, default 10 ms) holds the command and the wind at the
vehicle's position, runs the compiled plant tick (RK4 substeps at ``rate_hz``) which checks
the geometry exactly after every substep, advances the turbulence, records events and
returns the *measured* odometry (noise and latency from the plant parameters).

Events (dicts with ``type``, ``t`` [s], ``position`` [m] and ``details``), each stamped with the
plant substep where it happened (``position``: the centre at that substep for a collision, at
the end of the tick otherwise); events of one tick are applied in time order and nothing is
recorded after the episode ended:

* ``collision``: distance from the vehicle centre to an obstacle surface below the vehicle
  radius (``details.obstacle = {"kind": "box"|"cylinder"|"moving_cylinder", "index", "id"}``,
  ``distance`` = signed centre distance [m]); or with the ground (``kind: "ground"``): a
  ground contact faster than ``land_speed_max`` (a crash, ``impact_speed``), or flying with
  the centre lower than the radius above the ground while descending or moving sideways
  faster than ``land_speed_max`` (a slow landing is not a collision). With
  ``stop_on_collision`` the episode ends and the vehicle is frozen where it hit.
* ``goal_reached``: within ``goal_tolerance`` of the current goal (goals in order;
  ``details.index``); the last one ends the episode if ``stop_at_goal``.
* ``out_of_bounds``: the centre left the map box (ends the episode).
* ``time_limit``: ``t >= time_limit`` (ends the episode).

Seeds: the run seed (``seed`` argument or ``scenario.seed``) drives the turbulence, the
odometry noise and the ``plant_randomise`` draw (:attr:`Simulator.params`) through independent streams; the obstacle map depends only on
``obstacles.random.seed``, so trials with different run seeds fly the same map.
"""
from __future__ import annotations

import math

import numpy as np
from seal_msgs_py.types import Command, Obstacle, State

from . import obstacles as obs
from .odometry import OdometryModel
from .plant import (
    KIND_GROUND,
    KIND_MOVING,
    KIND_NAMES,
    R_CRASH_SPEED,
    R_CRASH_T,
    R_GOAL_DIST,
    R_GOAL_T,
    R_GROUND_MIN,
    R_HIT_DIST,
    R_HIT_INDEX,
    R_HIT_KIND,
    R_HIT_POS,
    R_HIT_T,
    R_MIN_DIST,
    R_OOB_T,
    S_P,
    S_V,
    S_Z,
    Plant,
)
from .scenario import Scenario, randomised_plant_params
from .wind import WindField


class Simulator:
    """Plant + wind + obstacles + events for one :class:`Scenario` (see the module docstring)."""

    def __init__(self, scenario: Scenario, seed: int | None = None):
        if scenario.plant_params is None:
            raise ValueError("scenario has no plant parameters: load it with load_scenario()")
        self.scenario = scenario
        self.seed = int(scenario.seed if seed is None else seed)
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        self.params = randomised_plant_params(scenario, self.seed)  #: the plant of this run (drawn per seed)
        self.radius = self.params.vehicle.radius
        self.plant = Plant(self.params, seed=self.seed)
        self.arrays = scenario.arrays()
        self._geometry = self.arrays.packed()
        lo, hi = scenario.bounds
        self._bounds = np.r_[lo, hi]
        self._goals = [np.asarray(g, float) for g in scenario.goals]
        self.reset()

    # ------------------------------------------------------------------ episode
    def reset(self) -> State:
        """Start the episode: the scenario's start state, fresh seeded turbulence and noise.

        Returns the measured odometry at t = 0.
        """
        sc = self.scenario
        ss = np.random.SeedSequence(self.seed)
        wind_ss, noise_ss = ss.spawn(2)
        self.wind = WindField(sc.wind, seed=int(wind_ss.generate_state(1)[0]))
        self.odometry = OdometryModel(self.params.noise, np.random.default_rng(noise_ss))
        start = State.from_euler(sc.start.position, sc.start.velocity, [0.0, 0.0, sc.start.yaw], t=0.0)
        self.plant.reset(start)
        self.events: list[dict] = []
        self.done = False
        self.frozen = False
        self.goal_index = 0
        self.min_distance = math.inf  #: [m] smallest centre-to-obstacle-surface distance so far
        self.min_ground_clearance = math.inf  #: [m] lowest centre height above the ground so far
        self._wind_now = self.wind.velocity(self.plant._x[S_P])
        self._measured = self.odometry.reset(self.plant._x, 0.0, sc.dt)
        self._check_instant()
        return self._measured

    def _check_instant(self):
        d, _, _ = obs.signed_distance(self.plant._x[S_P], self.arrays, 0.0)
        self.min_distance = min(self.min_distance, d)
        self.min_ground_clearance = min(self.min_ground_clearance, self.plant._x[S_Z] - self.params.ground_z)

    # ------------------------------------------------------------------ stepping
    def step(self, cmd: Command, dt: float = 0.01) -> State:
        """Advance ``dt`` with the command held; returns the measured odometry.

        RK4 substeps at the plant rate, the exact geometric checks after every substep, the wind
        and turbulence, the events of the tick (:attr:`events`). After a collision with
        ``stop_on_collision`` the vehicle stays frozen (time still advances).

        Parameters
        ----------
        cmd : Command
            Collective thrust [N] and body rates [rad/s, FLU], held over the tick (the plant's
            rate loop and lags act on it).
        dt : float, optional
            Length of the tick [s], in (0, 1].

        Returns
        -------
        State
            The measured odometry at the end of the tick (the plant's odometry noise and
            latency applied; :meth:`true_state` is the truth).

        Raises
        ------
        ValueError
            A non-finite command or a ``dt`` outside (0, 1] s, before anything changes.
        """
        if not 0.0 < dt <= 1.0:  # (NaN fails too; a huge dt would overflow the substep count)
            raise ValueError(f"dt must be in (0, 1] s, got {dt}")
        r = cmd.rates
        if not math.isfinite(cmd.thrust + r[0] + r[1] + r[2]):
            raise ValueError(f"command is not finite: thrust {cmd.thrust}, rates {cmd.rates}")
        p = self.plant
        t0 = p._t
        if self.frozen:
            p._t = round(p._t + dt, 9)
            res = None
        else:
            goal = self._goals[self.goal_index] if self.goal_index < len(self._goals) else None
            res = p.step_checked(cmd, self._wind_now, dt, self._geometry, self._bounds, goal, self.scenario.goal_tolerance,
                                 stop_on_hit=self.scenario.stop_on_collision)
        self.wind.step(dt)
        self.wind.velocity_into(p._x, self._wind_now)
        if res is not None:
            self._process(res, t0)
        if not self.done and p._t >= self.scenario.time_limit - 1e-9:
            self._event("time_limit", p._t, {"time_limit": self.scenario.time_limit})
            self.done = True
        self._measured = self.odometry.measure(p._x, p._t)
        return self._measured

    def _event(self, kind: str, t: float, details: dict, position=None):
        pos = self.plant._x[S_P] if position is None else position
        self.events.append({"type": kind, "t": round(float(t), 6), "position": [float(v) for v in pos], "details": details})

    def _process(self, res: np.ndarray, t0: float):
        sc = self.scenario
        x = self.plant._x
        if res[R_MIN_DIST] < self.min_distance:
            self.min_distance = float(res[R_MIN_DIST])
        if res[R_GROUND_MIN] < self.min_ground_clearance:
            self.min_ground_clearance = float(res[R_GROUND_MIN])
        cands = []  # (t, type, details, position): applied in time order, nothing after the episode ends
        if res[R_HIT_KIND] > 0:
            kind, idx = int(res[R_HIT_KIND]), int(res[R_HIT_INDEX])
            o = {"kind": KIND_NAMES[kind], "index": idx}
            if kind == KIND_MOVING:
                o["id"] = self.arrays.moving_ids[idx]
            cands.append((float(res[R_HIT_T]), "collision", {"obstacle": o, "distance": float(res[R_HIT_DIST]),
                                                             "speed": float(np.linalg.norm(x[S_V]))},
                          res[R_HIT_POS:R_HIT_POS + 3].copy()))
        if not math.isnan(res[R_CRASH_T]) and (not cands or res[R_CRASH_T] < cands[0][0]):
            cands = [(float(res[R_CRASH_T]), "collision", {"obstacle": {"kind": KIND_NAMES[KIND_GROUND], "index": -1},
                                                           "distance": 0.0, "impact_speed": float(res[R_CRASH_SPEED])}, None)]
        if not math.isnan(res[R_GOAL_T]):
            i = self.goal_index
            cands.append((float(res[R_GOAL_T]), "goal_reached", {"index": i, "goal": self._goals[i].tolist(),
                                                                "distance": float(res[R_GOAL_DIST])}, None))
        if not math.isnan(res[R_OOB_T]):
            cands.append((float(res[R_OOB_T]), "out_of_bounds",
                          {"min": self._bounds[:3].tolist(), "max": self._bounds[3:].tolist()}, None))
        for t, kind, details, pos in sorted(cands, key=lambda c: c[0]):
            if self.done:
                break
            self._event(kind, t, details, pos)
            if kind == "collision":
                if sc.stop_on_collision:
                    self.done = self.frozen = True
            elif kind == "goal_reached":
                self.goal_index += 1
                if self.goal_index >= len(self._goals) and sc.stop_at_goal:
                    self.done = True
            else:
                self.done = True

    # ------------------------------------------------------------------ views
    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def true_state(self) -> State:
        return self.plant.state

    @property
    def measured_state(self) -> State:
        """The odometry returned by the last step/reset."""
        return self._measured

    @property
    def wind_velocity(self) -> np.ndarray:
        """Wind (3,) [m/s, world] at the vehicle now (mean field + turbulence; the next tick's wind)."""
        return self._wind_now.copy()

    @property
    def disturbance_force(self) -> np.ndarray:
        """Force (3,) [N, world] the nominal model does not explain: ``aero_force + R D R^T v``.

        (The nominal model already contains ``-R D R^T v`` with the ground velocity v.)
        """
        x = self.plant._x
        R = self.plant.state.R
        return self.plant.aero_force + R @ np.diag(self.params.vehicle.drag) @ R.T @ x[S_V]

    @property
    def min_clearance(self) -> float:
        """Smallest gap [m] between the vehicle sphere and any obstacle so far: min distance - radius (< 0: collided)."""
        return self.min_distance - self.radius

    @property
    def success(self) -> bool:
        """All goals reached without a collision (the run's success criterion)."""
        return bool(self._goals) and self.goal_index >= len(self._goals) and not any(
            e["type"] == "collision" for e in self.events)

    @property
    def bounds(self):
        return self._bounds[:3].copy(), self._bounds[3:].copy()

    @property
    def goals(self) -> list[np.ndarray]:
        return [g.copy() for g in self._goals]

    @property
    def start(self) -> State:
        sc = self.scenario
        return State.from_euler(sc.start.position, sc.start.velocity, [0.0, 0.0, sc.start.yaw], t=0.0)

    def moving_obstacles(self, t: float | None = None) -> list[Obstacle]:
        """Moving cylinders with their position and velocity at t [s] (default: now)."""
        return obs.moving_obstacles(self.arrays, self.t if t is None else t)

    def occupancy(self, resolution: float, inflate: float = 0.0):
        """Static-obstacle voxel grid over the map bounds: ``(occ (nx, ny, nz) bool, origin (3,))``.

        ``origin`` is the min corner of voxel (0, 0, 0) (= the map's min corner); see
        :func:`seal_sim.core.obstacles.occupancy`.
        """
        lo, hi = self.bounds
        return obs.occupancy(self.arrays, lo, hi, resolution, inflate)

    def occupied_points(self, resolution: float) -> np.ndarray:
        """Centres (N, 3) [m] of the occupied voxels (what the node publishes on /seal/map/cloud)."""
        occ, origin = self.occupancy(resolution)
        return obs.voxel_centres(occ, origin, resolution)

    def summary(self) -> dict:
        """JSON-ready outcome of the episode so far."""
        return {"t": self.t, "done": self.done, "success": self.success, "goals_reached": self.goal_index,
                "min_clearance": self.min_clearance, "events": list(self.events)}
