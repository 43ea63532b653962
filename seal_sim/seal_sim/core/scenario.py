"""Scenario files: schema, validating loader, shipped scenarios.

A scenario is a plain YAML mapping (not the ROS parameter layout); every key, unit and
default is documented in ``seal_sim/README.md`` and in the dataclasses below. The loader
rejects unknown keys, wrong types, NaN/Inf, out-of-range values and inconsistent scenes
(start or goal outside the map or inside an obstacle) with a ``ValueError`` naming the file
and the field.

Overrides (``load_scenario(path, overrides)``) are nested mappings or dotted keys merged over
the file before validation, e.g. ``{"wind.mean": [0, 5.0, 0], "wind.sigma2": 1.0, "seed": 3}``.
Keys used by the experiments: ``wind.mean`` (m/s, world), ``wind.sigma2`` (m^2/s^2),
``wind.tau`` (s), ``wind.model``, ``seed``, ``time_limit``, ``obstacles.random.seed``,
``obstacles.random.density``, ``start.position``, ``goals``, ``plant_overrides`` (a mapping of
plant fields, e.g. ``{"plant_overrides": {"noise.position": 0.01}}``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np
from seal_msgs_py.params import load_config, package_share, param

from .obstacles import BoxSpec, CylinderSpec, ObstacleArrays, ObstacleSet, generate_obstacles, pack, signed_distance
from .plant import PlantParams, load_plant_params
from .wind import WindConfig


@dataclass(kw_only=True)
class MapBounds:
    """The flight volume; leaving it is an ``out_of_bounds`` event."""

    min: list[float] = param(unit="m", length=3, lo=-1e4, hi=1e4, doc="lower corner (world ENU)")
    max: list[float] = param(unit="m", length=3, lo=-1e4, hi=1e4, doc="upper corner")

    def __post_init__(self):
        if any(a >= b for a, b in zip(self.min, self.max)):
            raise ValueError(f"map min {self.min} must be below max {self.max} on every axis")


@dataclass(kw_only=True)
class StartSpec:
    """Initial state (level attitude with the given yaw, zero body rates, hover thrust)."""

    position: list[float] = param(unit="m", length=3, lo=-1e4, hi=1e4, doc="initial position (world)")
    velocity: list[float] = param([0.0, 0.0, 0.0], unit="m/s", length=3, lo=-20.0, hi=20.0, doc="initial velocity (world)")
    yaw: float = param(0.0, unit="rad", lo=-6.2832, hi=6.2832, doc="initial heading")


RANDOMISED_PLANT_FIELDS = ("rate_response", "motor_tau", "mass_scale", "drag_scale", "hover_thrust_error")


@dataclass(kw_only=True)
class PlantRandomise:
    """Per-seed uniform ranges ``[lo, hi]`` of plant fields (None: the plant file's value); drawn by the Simulator."""

    rate_response: Optional[list[float]] = param(None, unit="s", length=2, gt=0.0, hi=1.0, doc="px4_pid rate response")  # noqa: UP045 (params.py reads typing.Optional)
    motor_tau: Optional[list[float]] = param(None, unit="s", length=2, gt=0.0, hi=1.0, doc="px4_pid rotor lag")  # noqa: UP045 (params.py reads typing.Optional)
    mass_scale: Optional[list[float]] = param(None, unit="", length=2, gt=0.0, hi=10.0, doc="plant mass factor")  # noqa: UP045 (params.py reads typing.Optional)
    drag_scale: Optional[list[float]] = param(None, unit="", length=2, lo=0.0, hi=10.0, doc="plant drag factor")  # noqa: UP045 (params.py reads typing.Optional)
    hover_thrust_error: Optional[list[float]] = param(None, unit="", length=2, gt=-0.5, lt=1.0, doc="hover thrust error")  # noqa: UP045 (params.py reads typing.Optional)

    def ranges(self) -> dict:
        """``{field: (lo, hi)}`` of the randomised fields."""
        return {k: tuple(getattr(self, k)) for k in RANDOMISED_PLANT_FIELDS if getattr(self, k) is not None}


@dataclass(kw_only=True)
class Scenario:
    """A simulation scene (see the module docstring and seal_sim/README.md)."""

    name: str = param("", doc="label")
    description: str = param("", doc="free text")
    seed: int = param(0, lo=0, hi=2**32 - 1, doc="run seed: turbulence and odometry noise")
    time_limit: float = param(60.0, unit="s", gt=0.0, hi=1e9, doc="episode ends with a time_limit event")
    dt: float = param(0.01, unit="s", lo=0.001, hi=0.1, doc="simulator tick (command hold) used by the node")
    map: MapBounds = param(doc="flight volume")
    vehicle: str = param("", doc="vehicle YAML (relative to this file; empty: seal_msgs_py's)")
    plant: str = param("", doc="plant YAML (relative to this file; empty: seal_sim/config/plant.yaml)")
    plant_overrides: dict = param({}, doc="plant fields overriding the plant file (nested or dotted keys)")
    plant_randomise: PlantRandomise = field(default_factory=PlantRandomise,
                                            metadata=dict(doc="per-seed uniform ranges of plant fields"))
    start: StartSpec = param(doc="initial state")
    goals: list[list[float]] = param([], unit="m", lo=-1e4, hi=1e4, doc="goal positions [[x, y, z], ...] visited in order")
    goal_tolerance: float = param(0.5, unit="m", gt=0.0, hi=10.0, doc="goal reached within this distance")
    obstacles: ObstacleSet = field(default_factory=ObstacleSet, metadata=dict(doc="static and moving obstacles"))
    wind: WindConfig = field(default_factory=WindConfig, metadata=dict(doc="wind field"))
    stop_on_collision: bool = param(True, doc="a collision ends the episode (and freezes the vehicle)")
    stop_at_goal: bool = param(True, doc="reaching the last goal ends the episode")
    start_clearance: float = param(0.1, unit="m", lo=0.0,
                                   hi=10.0, doc="start and goals must be this much farther than the vehicle radius from obstacles")

    def __post_init__(self):
        for i, g in enumerate(self.goals):
            if len(g) != 3 or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in g):
                raise ValueError(f"field 'goals[{i}]': expected [x, y, z] finite numbers, got {g!r}")
        # derived (set by load_scenario)
        self.source: str = "<dict>"
        self.plant_params: PlantParams | None = None
        self.static_boxes: list[BoxSpec] = list(self.obstacles.boxes)
        self.static_cylinders: list[CylinderSpec] = list(self.obstacles.cylinders)

    @property
    def bounds(self):
        return np.asarray(self.map.min, float), np.asarray(self.map.max, float)

    def arrays(self) -> ObstacleArrays:
        """All obstacles (listed + generated) packed for the compiled checks."""
        return pack(self.static_boxes, self.static_cylinders, self.obstacles.moving)


def scenario_dir() -> Path:
    return package_share("seal_sim") / "config" / "scenarios"


def scenario_path(name: str) -> Path:
    """Path of a scenario: an existing file path, or the name of a shipped one ("default" ->
    ``seal_sim/config/scenarios/default.yaml``). Raises ValueError listing the shipped ones."""
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return p
    cand = scenario_dir() / f"{p.stem if p.suffix else name}.yaml"
    if cand.is_file() and (p.parent == Path(".") or not p.suffix):
        return cand
    avail = sorted(q.stem for q in scenario_dir().glob("*.yaml"))
    raise ValueError(f"no scenario '{name}' (not a file; shipped scenarios: {', '.join(avail)})")


def _resolve(base: Path, s: str) -> Path | None:
    if not s:
        return None
    p = Path(s).expanduser()
    return p if p.is_absolute() else base / p


def vehicle_file(sc: Scenario) -> str:
    """The vehicle YAML a loaded scenario flies, as the flight stack's nodes take it (``vehicle_config``):
    the scenario's ``vehicle`` field resolved against the scenario file, "" for seal_msgs_py's
    ``vehicle.yaml``. (A plant file's own ``vehicle`` entry is the plant's, unknown to the flight stack.)"""
    p = _resolve(Path(sc.source).parent, sc.vehicle)
    return "" if p is None else str(p)


def load_scenario(path, overrides: dict | None = None) -> Scenario:
    """Load and validate a scenario (a path, or a shipped name like "default").

    overrides: nested or dotted keys merged over the file before validation, e.g.
    ``{"wind.mean": [0, 5.0, 0]}``, ``{"wind": {"sigma2": 1.0}}``, ``{"seed": 4}`` (see the module doc).
    The random obstacle generator runs here (deterministic for ``obstacles.random.seed``);
    its obstacles are added to ``static_boxes`` / ``static_cylinders``. The plant parameters
    are loaded into ``scenario.plant_params`` (nominal: the per-seed ``plant_randomise`` draw
    happens in the Simulator, :func:`randomised_plant_params`).
    """
    path = scenario_path(str(path))
    src = str(path)
    sc = load_config(Scenario, path, section=None, overrides=overrides)
    sc.source = src

    def err(fld, msg):
        return ValueError(f"{src}: field '{fld}': {msg}")

    base = path.parent
    try:
        sc.plant_params = load_plant_params(_resolve(base, sc.plant), _resolve(base, sc.vehicle),
                                            overrides=sc.plant_overrides or None)
    except ValueError as e:
        raise ValueError(f"{src}: plant/vehicle: {e}") from None
    for fld, (a, b) in sc.plant_randomise.ranges().items():
        if a > b:
            raise err(f"plant_randomise.{fld}", f"range [{a}, {b}] is empty (lo > hi)")
        for v in (a, b):
            try:
                load_plant_params(_resolve(base, sc.plant), _resolve(base, sc.vehicle),
                                  overrides={**(sc.plant_overrides or {}), fld: v}).vector()
            except ValueError as e:
                raise err(f"plant_randomise.{fld}", f"{v} gives an invalid plant: {e}") from None
    radius = sc.plant_params.vehicle.radius
    lo, hi = sc.bounds
    keep = [sc.start.position] + list(sc.goals)
    if sc.obstacles.random is not None:
        boxes, cyls = generate_obstacles(sc.obstacles.random, keep)
        sc.static_boxes += boxes
        sc.static_cylinders += cyls
    arr = sc.arrays()
    need = radius + sc.start_clearance
    checks: list[tuple[str, Any]] = [("start.position", sc.start.position)]
    checks += [(f"goals[{i}]", g) for i, g in enumerate(sc.goals)]
    for fld, p in checks:
        p = np.asarray(p, float)
        if np.any(p < lo) or np.any(p > hi):
            raise err(fld, f"{p.tolist()} is outside the map [{lo.tolist()}, {hi.tolist()}]")
        if p[2] < sc.plant_params.ground_z:
            raise err(fld, f"{p.tolist()} is below the ground (z = {sc.plant_params.ground_z})")
        d, kind, idx = signed_distance(p, arr, 0.0)
        if fld != "start.position" and kind == "moving_cylinder":
            # goals are checked against static obstacles only (moving ones pass by)
            static = ObstacleArrays(arr.boxes, arr.cylinders, np.zeros((0, 8)), np.zeros((0, 3)), [])
            d, kind, idx = signed_distance(p, static, 0.0)
        if d < need:
            raise err(fld, f"{p.tolist()} is {d:.3f} m from {kind} {idx} (needs > {need:.3f} m: radius + start_clearance)")
    return sc


def randomised_plant_params(sc: Scenario, seed: int) -> PlantParams:
    """The scenario's plant with each ``plant_randomise`` field drawn uniformly in its range from
    a stream of the run seed that is independent of the turbulence and noise streams
    (``SeedSequence(seed).spawn(3)[2]``): the same seed gives the same plant."""
    ranges = sc.plant_randomise.ranges()
    if not ranges:
        return sc.plant_params
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(3)[2])
    draw = {k: float(rng.uniform(a, b)) for k, (a, b) in ranges.items()}
    from seal_msgs_py.params import config_from_dict, to_dict

    return config_from_dict(PlantParams, {**to_dict(sc.plant_params), **draw}, f"{sc.source}: plant_randomise {draw}")
