"""Parameters of ``sim_node`` (``seal_sim/config/sim_node.yaml``; each is also a ROS parameter)."""
from __future__ import annotations

from dataclasses import dataclass

from seal_msgs_py.params import param


@dataclass(kw_only=True)
class SimNodeConfig:
    scenario: str = param("default", doc="scenario name (shipped) or path to a scenario YAML")
    overrides: str = param("", doc='JSON mapping of scenario overrides, e.g. {"wind.mean": [0, 5.0, 0]}')
    seed: int = param(-1, lo=-1, hi=2**32 - 1, doc="run seed (-1: the scenario's)")
    real_time_factor: float = param(1.0, gt=0.0, hi=1000.0, doc="simulated seconds per wall second")
    odom_rate: float = param(100.0, unit="Hz", gt=0.0, hi=1000.0, doc="odometry publish rate (simulated time)")
    obstacles_rate: float = param(20.0, unit="Hz", gt=0.0, hi=1000.0, doc="/seal/obstacles publish rate")
    markers_rate: float = param(5.0, unit="Hz", gt=0.0, hi=100.0, doc="marker publish rate")
    map_resolution: float = param(0.1, unit="m", lo=0.02, hi=5.0, doc="voxel size of /seal/map/cloud")
    cmd_timeout: float = param(0.1, unit="s", gt=0.0, hi=10.0, doc="older commands are lost -> PX4-like failsafe (level, hold, land)")
    failsafe_hold_s: float = param(15.0, unit="s", lo=0.0, hi=600.0, doc="lost commands: hold the position this long, then land")
    failsafe_land_speed: float = param(0.7, unit="m/s", gt=0.0, hi=5.0, doc="lost commands: descent rate of the failsafe landing")
    publish_viz: bool = param(True, doc="publish the obstacle and wind-zone markers on /seal/viz/*")
    publish_truth: bool = param(True, doc="also publish the true odometry, wind and disturbance force (/seal/sim/*)")
    max_steps_per_callback: int = param(200, gt=0, hi=100_000, doc="catch-up limit per wall timer callback")
