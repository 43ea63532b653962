"""Planner configuration: ``seal_planner/config/planner.yaml`` (ROS layout, node ``planner_node``).

One dataclass for the whole planner node: the optimiser (clearances, limits, weights,
seeding, solver budget, the post-optimisation check), the nested front-end (``astar``),
reachable-set (``reachable_set``) and replanning (``replan``) sections, and the node's
inputs (map box, timeouts, rates). SI units throughout.

``frs`` and ``delta`` are the planner's own switches: the reachable set is built with
``reachable_set.enabled = frs`` and ``reachable_set.delta = delta`` whatever those two nested
fields say (one source of truth: the FRS samples *are* the constraint samples), so the baseline
is simply ``frs: false``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from seal_msgs_py.params import load_config, package_config, param

from .kinodynamic_astar import AstarConfig
from .minco import TIME_MAPS
from .reachable_set import FrsConfig
from .replan import ReplanConfig

MAX_MAP_CELLS = 20_000_000  # largest ESDF (map box / map_resolution^3) a planner config may ask for


@dataclass(kw_only=True)
class PlannerConfig:
    """SEAL planner parameters (see the module docstring and ``seal_planner/README.md``)."""

    # ---- constraint sampling, clearances, limits (paper eqs. 12-23)
    delta: float = param(0.1, unit="s", gt=0.0, hi=1.0, doc="constraint/FRS sample period")
    d_s: float = param(0.3, unit="m", lo=0.0, hi=5.0, doc="static clearance beyond the FRS radius (d_a = d_q + d_s)")
    d_c: float = param(0.5, unit="m", lo=0.0, hi=5.0, doc="dynamic clearance beyond the FRS radius (d_r = d_q + d_c)")
    frs: bool = param(True, doc="adaptive FRS clearance; false = fixed r_ego (+ d_s / d_c): the baseline")
    v_max: float = param(3.0, unit="m/s", gt=0.0, hi=30.0, doc="speed limit")
    a_max: float = param(4.0, unit="m/s^2", gt=0.0, hi=50.0, doc="acceleration limit")
    # ---- cost weights (eq. 11)
    rho: float = param(40.0, unit="1/s", lo=0.0, hi=1e6, doc="weight of the total duration (cost per second)")
    lambda_s: float = param(1.0e5, lo=0.0, hi=1e9, doc="static-obstacle penalty weight")
    lambda_d: float = param(1.0e5, lo=0.0, hi=1e9, doc="dynamic-obstacle penalty weight")
    lambda_f: float = param(1.0e4, lo=0.0, hi=1e9, doc="feasibility (v, a limits) penalty weight")
    prediction_horizon: float = param(4.0, unit="s", gt=0.0,
                                      hi=60.0, doc="moving obstacles are predicted (constant velocity) this long after their stamp")
    dynamic_front_end: bool = param(True, doc="the front end keeps clear of the moving obstacles' predictions "
                                    "(time-indexed check); false: static map only")
    max_disturbance_force: float = param(20.0, unit="N", gt=0.0, hi=1e4,
                                         doc="plausibility limit per axis of the force estimate (clipped beyond, reported)")
    max_disturbance_bound: float = param(10.0, unit="N", gt=0.0, hi=1e4,
                                         doc="plausibility limit per axis of the estimate's bound (clipped beyond, reported)")
    max_initial_error: float = param(1.0, unit="m | m/s", gt=0.0, hi=10.0,
                                     doc="cap of the tracking error a plan's FRS starts from (Planner.plan initial_error)")
    # ---- seeding from the front end
    segment_length: float = param(1.5, unit="m", gt=0.1, hi=100.0, doc="arc length of the front-end path per MINCO piece")
    max_pieces: int = param(40, gt=0, hi=1000, doc="at most this many pieces (longer paths get longer pieces)")
    min_piece_duration: float = param(0.05, unit="s", gt=0.0, hi=10.0, doc="lower bound of a piece duration")
    time_map: str = param("bounded", choices=list(TIME_MAPS),
                          doc="duration variables: 'bounded' (T in [lo, hi] per piece) or 'rational' (T > 0)")
    time_lower_ratio: float = param(0.3, gt=0.0, lt=1.0, doc="bounded map: lo = ratio * seed duration")
    time_upper_ratio: float = param(3.0, gt=1.0, hi=100.0, doc="bounded map: hi = ratio * seed duration")
    # ---- L-BFGS
    mem_size: int = param(16, gt=0, hi=256, doc="L-BFGS memory")
    max_iterations: int = param(300, gt=0, hi=100000, doc="L-BFGS iterations per optimisation round")
    g_epsilon: float = param(1.0e-5, lo=0.0, hi=1.0, doc="gradient stop |g|_inf / max(1, |x|_inf)")
    past: int = param(3, lo=0, hi=1000, doc="iterations of the relative-decrease stop test (0 = off)")
    rel_decrease: float = param(1.0e-3, lo=0.0, hi=1.0, doc="stop when the cost fell by less than this fraction over `past` iterations")
    time_budget: float = param(0.08, unit="s", gt=0.0, hi=10.0, doc="wall-clock budget of all optimisation rounds of one plan")
    deterministic: bool = param(False, doc="no wall-clock budgets (A* stops on max_expansions, L-BFGS on max_iterations): "
                                "the same result on any machine; lockstep runs set it, the live node keeps the wall-clock "
                                "budgets")
    # ---- FRS rounds, retries, the final check
    frs_tolerance: float = param(0.05, unit="m", gt=0.0,
                                 hi=10.0, doc="re-optimise once if the FRS radius of the optimised trajectory moved by more")
    max_retries: int = param(1, lo=0, hi=20, doc="re-optimisations with heavier penalties when the check fails")
    retry_weight_gain: float = param(10.0, gt=1.0, hi=1000.0, doc="penalty weights are multiplied by this on a retry")
    check_dt: float = param(0.01, unit="s", gt=0.0, hi=1.0, doc="sample period of the post-optimisation check")
    clearance_tolerance: float = param(0.1, unit="m", lo=0.0,
                                       hi=10.0, doc="the check accepts clearances down to the required value minus this")
    limit_tolerance: float = param(0.1, lo=0.0, hi=10.0, doc="the check accepts |v|, |a| up to (1 + this) times the limits")
    # ---- nested sections
    astar: AstarConfig = field(default_factory=AstarConfig)
    reachable_set: FrsConfig = field(default_factory=FrsConfig)
    replan: ReplanConfig = field(default_factory=ReplanConfig)
    # ---- node inputs
    map_min: list[float] = param([0.0, -8.0, 0.0], unit="m", length=3, lo=-1e4, hi=1e4, doc="map box min corner (ESDF from /seal/map/cloud)")
    map_max: list[float] = param([30.0, 8.0, 4.0], unit="m", length=3, lo=-1e4, hi=1e4, doc="map box max corner")
    map_resolution: float = param(0.1, unit="m", lo=0.02, hi=2.0, doc="ESDF voxel size")
    update_rate: float = param(20.0, unit="Hz", gt=0.0, hi=200.0, doc="state-machine timer rate")
    odom_timeout: float = param(0.5, unit="s", gt=0.0, hi=10.0, doc="older odometry: no planning")
    obstacle_timeout: float = param(1.0, unit="s", gt=0.0, hi=10.0, doc="extrapolate moving obstacles at most this long")
    disturbance_timeout: float = param(1.0, unit="s", gt=0.0, hi=10.0, doc="older disturbance estimates are dropped")
    goal_min_interval: float = param(0.2, unit="s", lo=0.0, hi=60.0,
                                     doc="goal-rate limit: at most one new goal per this interval, the newest waiting one "
                                     "wins (core.planner_loop)")
    vehicle_config: str = param("", doc="vehicle YAML; empty = seal_msgs_py/config/vehicle.yaml")
    controller_config: str = param("", doc="the tracking controller's YAML, whose NMPC weights and flatness iterations the "
                                   "FRS models the tracking loop with; empty = seal_controller/config/controller.yaml")
    publish_viz: bool = param(True, doc="publish RViz/Foxglove markers")

    def __post_init__(self):
        if any(hi <= lo for lo, hi in zip(self.map_min, self.map_max)):
            raise ValueError(f"map_max {self.map_max} must exceed map_min {self.map_min} on every axis")
        if self.check_dt > self.delta:
            raise ValueError(f"check_dt ({self.check_dt} s) must not exceed delta ({self.delta} s)")
        cells = math.prod(math.ceil((hi - lo) / self.map_resolution) for lo, hi in zip(self.map_min, self.map_max))
        if cells > MAX_MAP_CELLS:
            raise ValueError(f"map box / map_resolution gives {cells:.3g} ESDF cells, more than {MAX_MAP_CELLS:.0e} "
                             "(coarser map_resolution or a smaller map box)")

    def frs_config(self) -> FrsConfig:
        """The reachable-set config actually used: ``enabled = frs``, ``delta = delta``."""
        return dataclasses.replace(self.reachable_set, enabled=self.frs, delta=self.delta)


def load_planner_config(path=None, overrides: dict | None = None) -> PlannerConfig:
    """Load ``PlannerConfig`` from ``path`` (default: the package's ``planner.yaml``), section ``planner_node``.

    overrides: nested or dotted keys merged over the file (e.g. ``{"frs": False}``).
    """
    return load_config(PlannerConfig, path or package_config("seal_planner", "planner.yaml"),
                       node_name="planner_node", overrides=overrides)
