"""Configuration of the NMPC and of ``controller_node`` (``seal_controller/config/controller.yaml``).

The YAML is in the ROS 2 layout under ``/controller_node: ros__parameters:``; the NMPC's
own settings are the nested ``nmpc`` mapping. Vehicle limits (thrust, body rates, tilt)
come from the shared vehicle YAML (``seal_msgs_py.vehicle.load_vehicle``), never from here.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from seal_msgs_py.params import load_config, package_config, param

NODE_NAME = "controller_node"


@dataclass(kw_only=True)
class NmpcWeights:
    """Diagonal weights of eq. 25: ``G_p`` (state), ``G_u`` (input), ``G_N = terminal_scale * G_p``."""

    position: list[float] = param([60.0, 60.0, 80.0], unit="1/m^2", length=3, lo=0.0, hi=1e4, doc="G_p position block")
    velocity: list[float] = param([6.0, 6.0, 8.0], unit="s^2/m^2", length=3, lo=0.0, hi=1e4, doc="G_p velocity block")
    attitude: list[float] = param([1.0, 1.0, 2.0], unit="1/rad^2", length=3, lo=0.0, hi=1e4, doc="G_p Euler angles phi theta psi")
    thrust: float = param(0.02, unit="1/N^2", gt=0.0, hi=1e4, doc="G_u collective thrust")
    rates: list[float] = param([0.4, 0.4, 0.4], unit="s^2/rad^2", length=3, gt=0.0, hi=1e4,
                               doc="G_u rate inputs: body-rate commands (model rate_lag) or Euler-angle rates (euler_rates)")
    body_rates: list[float] = param([0.05, 0.05, 0.05], unit="s^2/rad^2", length=3, lo=0.0, hi=1e4,
                                    doc="G_p body-rate states (model rate_lag only)")
    terminal_scale: float = param(4.0, unit="", lo=0.0, hi=1e3, doc="G_N = terminal_scale * G_p")

    def state_diag(self, rate_states: bool = False) -> list[float]:
        """Diagonal of G_p in state order p, v, euler (9,), then the body rates (12,) if ``rate_states``."""
        return [*self.position, *self.velocity, *self.attitude] + (list(self.body_rates) if rate_states else [])

    def input_diag(self) -> list[float]:
        """Diagonal of G_u (4,) in input order T, then the three rate inputs."""
        return [self.thrust, *self.rates]


@dataclass(kw_only=True)
class NmpcConfig:
    """NMPC transcription and solver settings."""

    horizon_steps: int = param(20, lo=2, hi=200, doc="number of shooting intervals N")
    dt: float = param(0.05, unit="s", gt=0.0, hi=0.5, doc="shooting interval")
    model: str = param("rate_lag", choices=("rate_lag", "euler_rates"),
                       doc="rate_lag: body rates as states lagging the commanded rates (vehicle rate_time_constant); "
                           "euler_rates: the paper's model, Euler rates as instantaneous inputs")
    integrator: str = param("rk4", choices=("rk4", "euler"), doc="discretisation of each shooting interval")
    substeps: int = param(1, lo=1, hi=20, doc="integrator steps per shooting interval (rk4 + rate_lag: at least dt / (2 tau))")
    codegen: str = param("none", choices=("none", "jit", "cached"),
                         doc="none: CasADi's VM; jit: CasADi JIT-compiles the NLP functions per construction; "
                             "cached: generated C compiled once with gcc and cached on disk (ocp.py)")
    solver: str = param("rti", choices=("rti", "rti_sqpmethod", "sqp", "ipopt"),
                        doc="rti: one Gauss-Newton SQP iteration per call (hpipm); rti_sqpmethod: the same step "
                            "run by CasADi sqpmethod (slower); sqp/ipopt: converged solves")
    hpipm_mode: str = param("speed_abs", choices=("speed_abs", "speed", "balance", "robust"), doc="hpipm IPM preset")
    hpipm_tol: float = param(0.0, unit="", lo=0.0, hi=1e-2,
                             doc="hpipm residual tolerances res_g_max, res_b_max, res_d_max, res_m_max (0 = the preset's)")
    hpipm_iter_max: int = param(30, lo=1, hi=500, doc="IPM iterations per QP")
    sqp_max_iter: int = param(50, lo=1, hi=1000, doc="SQP iterations of the converged 'sqp' solver")
    rate_bounds: str = param("euler_box", choices=("euler_box", "body_exact"),
                             doc="euler_box: Euler-rate box implied by the body-rate limits; body_exact: W(x) euler_dot bounded")
    reference_refresh: float = param(0.1, unit="s", lo=0.0, hi=1.0,
                                     doc="largest age of the cached flatness reference (0 = recompute every call)")
    flatness_iterations: int = param(2, lo=0, hi=10,
                                     doc="fixed-point iterations of flat_reference's drag term (2: 1e-6 rad from converged)")
    reference_force_tol: float = param(0.3, unit="N", gt=0.0,
                                       hi=100.0, doc="recompute the flatness reference when F_hat moved more than this")
    force_max: list[float] = param([15.0, 15.0, 15.0], unit="N", length=3, gt=0.0,
                                   hi=100.0, doc="per-axis clip of the predicted disturbance force")
    force_rate_horizon: float = param(0.5, unit="s", lo=0.0, hi=10.0, doc="longest time F_hat_dot is extrapolated over")
    gap_tol: float = param(1.0, unit="", gt=0.0,
                           hi=100.0, doc="largest dynamics residual (m, m/s, rad mixed) of an accepted step; above it the QP counts as failed")
    fallback_ticks: int = param(10, lo=0, hi=1000, doc="ticks of shifted previous solution after a failure, then hover")
    level_gain: float = param(2.0, unit="1/s", lo=0.0, hi=20.0, doc="roll/pitch -> body-rate gain of the level hover command")
    weights: NmpcWeights = field(default_factory=NmpcWeights)

    @property
    def horizon(self) -> float:
        """Prediction horizon N*dt [s]."""
        return self.horizon_steps * self.dt


@dataclass(kw_only=True)
class Se3Config:
    """Gains of the geometric SE(3) tracker (``seal_controller.core.se3``)."""

    position_gain: list[float] = param([6.0, 6.0, 8.0], unit="1/s^2", length=3, lo=0.0, hi=1000.0, doc="K_p: acceleration per m of error")
    velocity_gain: list[float] = param([4.0, 4.0, 5.0], unit="1/s", length=3, lo=0.0, hi=1000.0, doc="K_v: acceleration per m/s of error")
    attitude_gain: list[float] = param([8.0, 8.0, 3.0], unit="1/s", length=3, lo=0.0, hi=1000.0, doc="K_R: body rate per rad of attitude error")


@dataclass(kw_only=True)
class ControllerConfig:
    """Everything under ``/controller_node: ros__parameters:``."""

    tracker: str = param("nmpc", choices=("nmpc", "se3"),
                         doc="nmpc: disturbance-aware NMPC; se3: geometric SE(3) tracker (no disturbance estimate)")
    rate_hz: float = param(100.0, unit="Hz", gt=0.0, hi=1000.0, doc="command rate")
    odom_timeout: float = param(0.1, unit="s", gt=0.0, hi=10.0, doc="odometry older than this -> level hover")
    disturbance_timeout: float = param(0.2, unit="s", gt=0.0, hi=10.0, doc="disturbance older than this is dropped")
    trajectory_frame: str = param("world", doc="frame id trajectories must be expressed in")
    horizon_viz_every: int = param(5, lo=0, hi=1000, doc="publish the predicted horizon every n-th tick while it has subscribers (0: never)")
    nmpc: NmpcConfig = field(default_factory=NmpcConfig)
    se3: Se3Config = field(default_factory=Se3Config)


def default_config_path():
    """``seal_controller/config/controller.yaml`` (installed or source tree)."""
    return package_config("seal_controller", "controller.yaml")


def load_controller_config(path=None, overrides: dict | None = None) -> ControllerConfig:
    """Load and validate the whole ``controller_node`` section (ValueError names the field)."""
    return load_config(ControllerConfig, path or default_config_path(), node_name=NODE_NAME, overrides=overrides)


def load_nmpc_config(path=None, overrides: dict | None = None) -> NmpcConfig:
    """The ``nmpc`` part of the controller YAML; ``overrides`` are relative to ``nmpc`` (dotted keys ok)."""
    over = {f"nmpc.{k}": v for k, v in (overrides or {}).items()}
    return load_controller_config(path, over).nmpc
