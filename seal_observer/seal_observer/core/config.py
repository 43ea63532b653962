"""Configuration of the GPIO disturbance observer (``seal_observer/config/observer.yaml``).

One flat dataclass serves the core (:class:`~seal_observer.core.gpio.Gpio`), the node
(``observer_node``: the ``*_timeout`` and ``vehicle_config`` fields) and the scripts. Load
it with :func:`load_observer_config`; every field is also a ROS parameter of the node
(``--ros-args -p bandwidth:=8.0``).
"""
from __future__ import annotations

from dataclasses import dataclass

from seal_msgs_py.params import load_config, package_config, param

NODE_NAME = "observer_node"


@dataclass(kw_only=True)
class ObserverConfig:
    """GPIO gains, sample handling, clamping, residual statistics and the bound rule.

    Units are SI; "per axis" means each world axis x, y, z separately.
    """

    # -- observer dynamics
    bandwidth: float = param(6.0, unit="rad/s", gt=0.0, hi=200.0,
                             doc="lambda: the error dynamics have a triple pole at -lambda "
                                 "(G1 = 3 lambda, G2 = 3 lambda^2 m, G3 = lambda^3 m)")
    input_hold: str = param("foh", choices=("foh", "zoh"),
                            doc="how the inputs (model acceleration, measured velocity) vary between two samples in the "
                                "exact discretisation: 'foh' linear (first-order hold), 'zoh' held at the earlier sample")
    initial_force: list[float] = param([0.0, 0.0, 0.0], unit="N", length=3,
                                       lo=-100.0, hi=100.0, doc="F_hat after a full reset (world)")
    # -- sample handling
    timeout: float = param(0.25, unit="s", gt=0.0,
                           hi=10.0, doc="a gap between two accepted samples longer than this re-initialises the velocity "
                               "estimate (the force estimate is kept, its rate zeroed, statistics cleared)")
    # -- clamping and divergence
    force_limit: float = param(15.0, unit="N", gt=0.0,
                               hi=1e9, doc="physical bound |F_hat_i|: the observer's force state is clamped to it "
                                   "(default ~ vehicle weight; a larger disturbance cannot be flown against)")
    force_rate_limit: float = param(200.0, unit="N/s", gt=0.0, hi=1e12, doc="clamp on |F_hat_dot_i|")
    innovation_limit: float = param(3.0, unit="m/s", gt=0.0,
                                    hi=1e9, doc="|v_meas_i - v_hat_i| above this for divergence_samples consecutive "
                                        "samples counts as divergence and resets the observer fully")
    divergence_samples: int = param(5, lo=1, hi=1000, doc="consecutive samples over innovation_limit that trigger a reset")
    # -- residual statistics
    stats_window: float = param(2.0, unit="s", gt=0.0, hi=60.0, doc="time window of the residual statistics")
    stats_max_samples: int = param(1024, lo=8, hi=1_000_000,
                                   doc="ring-buffer capacity of the statistics (the window shrinks if it holds more)")
    # -- bound rule (README "Bound rule")
    bound_floor: float = param(0.05, unit="N", lo=0.0, hi=100.0, doc="b_floor: smallest bound")
    bound_fraction: float = param(0.2, unit="", lo=0.0, hi=2.0,
                                  doc="fraction of |F_hat_i| added to the bound (change of the wind force along the "
                                      "plan and model error)")
    bound_sigma: float = param(3.0, unit="", lo=0.0, hi=10.0, doc="k_sigma: standard deviations of estimate noise in the bound")
    bound_cap: float = param(10.0, unit="N", gt=0.0, hi=1000.0, doc="largest bound")
    bound_warmup: float = param(2.0, unit="N", lo=0.0,
                                hi=1000.0, doc="lower limit of the bound until the estimate has settled after a reset")
    settle_tolerance: float = param(0.02, unit="", gt=0.0, lt=1.0,
                                    doc="the estimate counts as settled when a force step's error is below this "
                                        "fraction (settling time 7.89/lambda at 0.02)")
    # -- node only
    vehicle_config: str = param("", doc="vehicle YAML; empty = seal_msgs_py/config/vehicle.yaml")
    odom_timeout: float = param(0.2, unit="s", gt=0.0, hi=10.0, doc="node: odometry older than this is stale")
    cmd_timeout: float = param(0.2, unit="s", gt=0.0,
                               hi=10.0, doc="node: a command older than this is stale (no thrust known: no estimate)")
    status_period: float = param(0.1, unit="s", gt=0.0, hi=10.0, doc="node: period of the staleness check")

    def __post_init__(self):
        if self.bound_cap < self.bound_floor:
            raise ValueError(f"bound_cap ({self.bound_cap} N) must be >= bound_floor ({self.bound_floor} N)")
        if any(abs(f) > self.force_limit for f in self.initial_force):
            raise ValueError(f"initial_force {self.initial_force} exceeds force_limit {self.force_limit} N")


def default_config_path():
    """Path of the packaged ``observer.yaml``."""
    return package_config("seal_observer", "observer.yaml")


def load_observer_config(path=None, overrides: dict | None = None) -> ObserverConfig:
    """Load and validate :class:`ObserverConfig` from ``path`` (default: the packaged YAML)."""
    return load_config(ObserverConfig, path or default_config_path(), node_name=NODE_NAME, overrides=overrides)
