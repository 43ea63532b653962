"""Geometric SE(3) tracking controller (Lee, Leok, McClamroch 2010), body-rate output: the NMPC's peer.

It is what a PX4-style position controller does (the paper's baseline flew one): no model
of the disturbance, no prediction. ``Se3Tracker.solve(state, reference, t, disturbance)``
has the NMPC's signature; ``disturbance`` is accepted and ignored (no disturbance estimate).

Per call, at time ``t`` [s] with the reference p, v, a, jerk, yaw, yaw rate (world ENU)::

    e_p = p - p_ref,  e_v = v - v_ref
    a_cmd = a_ref - K_p e_p - K_v e_v                              (PD + feed-forward acceleration)
    f = m (a_cmd + g e3) + R D R^T v_ref                          (thrust vector [N]; rotor drag of the
                                                                   nominal model as a feed-forward)
    b3d = f / |f| (tilt clipped to tilt_max),  T = f . R e3         (thrust along the desired body z,
                                                                   projected on the actual one)
    b1c = [cos psi_ref, sin psi_ref, 0],  b2d = b3d x b1c / |..|,  b1d = b2d x b3d,  R_d = [b1d b2d b3d]
    e_R = 1/2 vee(R_d^T R - R^T R_d)                               (attitude error, body)
    W_d = [-h . b2d, h . b1d, psi_dot_ref (b3d . e3)],  h = m/|f| (j_ref - (b3d . j_ref) b3d)
    w_cmd = R^T R_d W_d - K_R e_R                                  (body-rate command [rad/s, FLU])

``T`` is clipped to ``[thrust_min, thrust_max]`` and ``w_cmd`` to ``body_rate_max`` (vehicle YAML).
Gains (``ControllerConfig.se3``): ``K_p`` [1/s^2], ``K_v`` [1/s], ``K_R`` [1/s] diagonal.
Non-finite inputs raise ValueError (like the NMPC); ``last_prediction`` is None (no horizon).
"""
from __future__ import annotations

import math
import time

import numpy as np
from seal_msgs_py.types import Command, Disturbance, State, Trajectory
from seal_msgs_py.vehicle import VehicleParams

from .config import Se3Config


class Se3Tracker:
    """Geometric tracker with the :class:`~seal_controller.core.nmpc.Nmpc` interface (module docstring)."""

    def __init__(self, config: Se3Config, vehicle: VehicleParams, level_gain: float):
        """config: the gains (``ControllerConfig.se3``); level_gain [1/s]: the level-hover gain
        (``nmpc.level_gain``, shared with the NMPC's fallback); :func:`make_tracker` passes both."""
        self.cfg = config
        self.vp = vehicle
        self.kp = np.asarray(self.cfg.position_gain, float)
        self.kv = np.asarray(self.cfg.velocity_gain, float)
        self.kr = np.asarray(self.cfg.attitude_gain, float)
        self.level_gain = float(level_gain)
        self._rate_max = np.asarray(self.vp.body_rate_max, float)
        self._D = self.vp.drag_matrix
        self.last_stats: dict = {"status": "ok", "failures": 0, "solver_status": "se3", "solve_ms": float("nan")}
        self.last_prediction = None

    def reset(self):
        """Nothing to forget (stateless); kept for the tracker interface."""

    def solve(self, state: State, reference: Trajectory, t: float, disturbance: Disturbance | None = None) -> Command:
        """Body-rate command at ``t`` [s] from the measured ``state`` (``disturbance`` is ignored)."""
        tic = time.perf_counter()
        if not math.isfinite(t):
            raise ValueError(f"Se3Tracker.solve: time {t} is not finite")
        state.check_finite()
        vp = self.vp
        (p_r, v_r, a_r, j_r), (psi, psi_dot) = reference.sample(float(t), (0, 1, 2, 3), (0, 1))
        R = state.R
        a_cmd = a_r - self.kp * (state.p - p_r) - self.kv * (state.v - v_r)
        f = vp.mass * (a_cmd + np.array([0.0, 0.0, vp.gravity])) + R @ self._D @ R.T @ v_r
        f = self._limit_tilt(f)
        fn = float(np.linalg.norm(f))
        b3 = f / fn
        b1c = np.array([math.cos(psi), math.sin(psi), 0.0])
        b2 = np.cross(b3, b1c)
        n2 = float(np.linalg.norm(b2))
        b2 = b2 / n2 if n2 > 1e-9 else np.cross(b3, np.array([1.0, 0.0, 0.0])) / max(np.linalg.norm(np.cross(b3, [1.0, 0, 0])), 1e-9)
        b1 = np.cross(b2, b3)
        Rd = np.column_stack([b1, b2, b3])
        E = Rd.T @ R - R.T @ Rd
        e_R = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
        h = vp.mass / fn * (j_r - float(b3 @ j_r) * b3)
        W_d = np.array([-float(h @ b2), float(h @ b1), float(psi_dot) * b3[2]])
        rates = R.T @ Rd @ W_d - self.kr * e_R
        rates = np.clip(rates, -self._rate_max, self._rate_max)
        thrust = min(max(float(f @ R[:, 2]), vp.thrust_min), vp.thrust_max)
        if not math.isfinite(thrust + float(rates.sum())):
            cmd, status = self.hover_command(state, t), "fallback_hover"
        else:
            cmd, status = Command(thrust=thrust, rates=rates, t=t), "ok"
        self.last_stats = {"status": status, "failures": 0 if status == "ok" else 1, "solver_status": "se3",
                           "solve_ms": (time.perf_counter() - tic) * 1e3, "iterations": 0}
        return cmd

    def _limit_tilt(self, f: np.ndarray) -> np.ndarray:
        """Thrust vector with its angle from vertical limited to ``tilt_max`` (vertical part kept, at least 0.1 m g)."""
        fz = max(float(f[2]), 0.1 * self.vp.hover_thrust)
        fh = f[:2]
        lim = fz * math.tan(self.vp.tilt_max)
        nh = float(np.linalg.norm(fh))
        if nh > lim:
            fh = fh * (lim / nh)
        return np.array([fh[0], fh[1], fz])

    def hover_command(self, state: State | None = None, t: float = 0.0) -> Command:
        """Level hover: thrust ``m g``, body rates ``-level_gain [phi, theta, 0]`` (zero without a state)."""
        rates = np.zeros(3)
        if state is not None and state.is_finite():
            rates[:2] = -self.level_gain * state.euler[:2]
            rates = np.clip(rates, -self._rate_max, self._rate_max)
        return Command(thrust=float(np.clip(self.vp.hover_thrust, self.vp.thrust_min, self.vp.thrust_max)), rates=rates, t=t)


def make_tracker(cfg, vehicle: VehicleParams):
    """The tracker ``cfg.tracker`` names (``ControllerConfig``): ``nmpc`` -> :class:`Nmpc`, ``se3`` -> :class:`Se3Tracker`."""
    if cfg.tracker == "se3":
        return Se3Tracker(cfg.se3, vehicle, level_gain=cfg.nmpc.level_gain)
    if cfg.tracker == "nmpc":
        from .nmpc import Nmpc

        return Nmpc(cfg.nmpc, vehicle)
    raise ValueError(f"unknown tracker {cfg.tracker!r} (nmpc, se3)")
