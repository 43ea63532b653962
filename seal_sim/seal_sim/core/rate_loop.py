"""A PX4-style body-rate loop for the plant (``rate_loop: px4_pid``): PID -> X-quad mixer -> motor lag.

The first-order plant lets the body rates follow the command through ``rate_tau``. Real
vehicles close the rate loop on board: a PID on the gyro produces torques, a mixer turns
torques and collective thrust into four rotor thrusts (saturated), and the rotors reach
their thrust with a lag. This module holds that chain, compiled (numba) for the plant's
tick kernel, and the rule that derives the gains from a stated response.

Controller (per axis i in roll, pitch, yaw; body FLU; run once per plant substep, like PX4's
rate controller on every gyro sample)::

    e      = sat(w_sp) - w                                   [rad/s]
    I     += I_i e h,  |I| <= int_limit_i                    [rad/s^2]
    d      = LPF_fc((w - w_prev) / h)                        [rad/s^2] D on the measurement
    tau_i  = J_i (P_i e + I - D_i d + FF_i w_sp)             [N m]

Gains are in angular acceleration per rate error (``P`` [1/s], ``I`` [1/s^2], ``D`` [-],
``FF`` [1/s]) and multiplied by the inertia ``J`` of the vehicle YAML, i.e. PX4's normalised
gains times the axis' torque authority over its inertia: PX4's defaults ``MC_ROLLRATE_P = 0.15``,
``_I = 0.2``, ``_D = 0.003``, ``MC_RR_INT_LIM = 0.3`` on this vehicle (authority ~1.8 N m
over 0.012 kg m^2) are ``P ~ 22 1/s``, ``I/P ~ 1.3 1/s``, ``D ~ 0.45``, an integrator limit of
0.3 of the authority.

Gain design (:func:`design_axis`): with motor lag ``tau_m`` the loop ``tau_m s^2 + (1 + D) s + P``
is second order, ``w_n = sqrt(P / tau_m)``, ``zeta = (1 + D) / (2 sqrt(P tau_m))``. For a stated
``rate_response`` ``t_r`` (time of the first crossing of a commanded step) and overshoot
``OS``: ``zeta = -ln OS / sqrt(pi^2 + ln^2 OS)``, ``w_n = (pi - acos zeta) / (t_r sqrt(1 - zeta^2))``,
``P = w_n^2 tau_m``, ``D = 2 zeta w_n tau_m - 1``. When that ``D`` would be negative (fast
motors, slow requested response) ``D = 0`` and ``zeta`` is raised until ``t_r`` holds: the
loop is then better damped than requested. ``I = i_ratio P``. This continuous design ignores
the integrator, the D filter and the discrete controller, so :func:`design_gains` calibrates
its time scale on the discrete loop until the step really first crosses at ``t_r``. Yaw uses ``yaw_response_scale``
times the roll/pitch ``t_r`` (yaw authority is small on every quadrotor).

Mixer (:func:`mix`, PX4 quad-X order: 0 front-right, 1 rear-left, 2 front-left, 3 rear-right;
0 and 1 spin counter-clockwise seen from above): ``tau_x = d (-f0 + f1 + f2 - f3)``,
``tau_y = d (-f0 + f1 - f2 + f3)``, ``tau_z = c (-f0 - f1 + f2 + f3)``, ``d = arm / sqrt 2``,
``c`` the rotor's drag-torque coefficient [m]. Saturation keeps roll and pitch first (as
PX4's mixer does): the roll/pitch part is scaled down only if its spread exceeds the rotor
range, the collective is shifted to fit it (thrust is given up before attitude), and yaw gets
the largest fraction of its demand that still fits.

Motors: ``f_dot = (f_cmd - f) / motor_tau`` per rotor (thrust-level lag; the rotor-speed lag of
a real ESC + motor is 20-60 ms for 5-10" propellers).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

SX = (-1.0, 1.0, 1.0, -1.0)  #: roll-torque signs per rotor
SY = (-1.0, 1.0, -1.0, 1.0)  #: pitch-torque signs per rotor
SZ = (-1.0, -1.0, 1.0, 1.0)  #: yaw-torque signs per rotor (reaction torque of the spin direction)


def _omega_n(zeta: float, t_r: float) -> float:
    return (math.pi - math.acos(zeta)) / (t_r * math.sqrt(1.0 - zeta * zeta))


def design_axis(t_r: float, overshoot: float, motor_tau: float) -> tuple[float, float, float]:
    """``(P [1/s], D [-], zeta)`` of one axis for a first-crossing time ``t_r`` [s] and ``overshoot``
    (fraction, 0 < OS < 1) with motor lag ``motor_tau`` [s] (module docstring)."""
    if not (t_r > 0 and 0 < overshoot < 1 and motor_tau > 0):
        raise ValueError(f"design_axis: need t_r > 0, 0 < overshoot < 1, motor_tau > 0 (got {t_r}, {overshoot}, {motor_tau})")
    lo = math.log(overshoot)
    zeta = -lo / math.sqrt(math.pi ** 2 + lo * lo)
    wn = _omega_n(zeta, t_r)
    D = 2.0 * zeta * wn * motor_tau - 1.0
    if D < 0.0:  # raise zeta until 2 zeta w_n(zeta) tau_m = 1 (D = 0); the product grows with zeta
        a, b = zeta, 0.999
        if 2.0 * b * _omega_n(b, t_r) * motor_tau < 1.0:
            zeta = b
        else:
            for _ in range(60):
                m = 0.5 * (a + b)
                if 2.0 * m * _omega_n(m, t_r) * motor_tau < 1.0:
                    a = m
                else:
                    b = m
            zeta = 0.5 * (a + b)
        wn = _omega_n(zeta, t_r)
        D = max(2.0 * zeta * wn * motor_tau - 1.0, 0.0)
    return wn * wn * motor_tau, D, zeta


@njit(cache=True)
def step_response(P, I, D, motor_tau, cutoff, h, n, out):
    """Rates out (n,) [rad/s] of one axis after a unit rate step, sampled every controller period h [s]:
    the controller of :func:`pid_step` (no feed-forward, no integrator limit) with the rotor lag
    integrated exactly over each period (torque per inertia held, ``a_dot = (u - a) / motor_tau``)."""
    alpha = h / (h + 1.0 / (2.0 * math.pi * cutoff))
    e_h = math.exp(-h / motor_tau)
    w = a = ig = dflt = wprev = 0.0
    for k in range(n):
        e = 1.0 - w
        ig += I * e * h
        dflt += alpha * ((w - wprev) / h - dflt)
        wprev = w
        u = P * e + ig - D * dflt
        w += u * h + (a - u) * motor_tau * (1.0 - e_h)
        a = u + (a - u) * e_h
        out[k] = w


def first_crossing(P, I, D, motor_tau, cutoff, h, horizon: float = 1.5):
    """``(time [s] of the first crossing of 1, overshoot)`` of :func:`step_response` (crossing inf if none)."""
    n = int(horizon / h)
    w = np.empty(n)
    step_response(P, I, D, motor_tau, cutoff, h, n, w)
    above = np.nonzero(w >= 1.0)[0]
    return ((above[0] + 1) * h if above.size else math.inf), float(max(w.max() - 1.0, 0.0))


def design_gains(rate_response: float, overshoot: float, motor_tau: float, yaw_response_scale: float, i_ratio: float,
                 cutoff: float = 30.0, h: float = 0.002):
    """Per-axis gain arrays ``(P (3,), I (3,), D (3,))`` for roll, pitch, yaw.

    :func:`design_axis` gives the shape; its time scale is then calibrated (bisection on the
    design time) so the step response of the whole discrete loop -- with the integrator, the
    D-term low-pass at ``cutoff`` [Hz] and the controller period ``h`` [s] -- first crosses the
    setpoint at ``rate_response`` (yaw: ``yaw_response_scale`` times it), within 1 %.
    """
    P, D = np.zeros(3), np.zeros(3)
    for i, tr in enumerate((rate_response, rate_response, rate_response * yaw_response_scale)):
        lo, hi = 0.2 * tr, 5.0 * tr
        for _ in range(40):
            td = math.sqrt(lo * hi)
            p, d, _ = design_axis(td, overshoot, motor_tau)
            tc, _ = first_crossing(p, i_ratio * p, d, motor_tau, cutoff, h)
            if tc < tr:
                lo = td
            else:
                hi = td
            if hi / lo < 1.002:
                break
        P[i], D[i], _ = design_axis(math.sqrt(lo * hi), overshoot, motor_tau)
    return P, i_ratio * P, D


def torque_authority(inertia, arm_length: float, yaw_coeff: float, f_min: float, f_max: float, f_hover: float) -> np.ndarray:
    """Largest angular acceleration (3,) [rad/s^2] each axis gets at hover: ``4 d dF / J`` (yaw ``4 c dF / J``),
    ``dF = min(f_max - f_hover, f_hover - f_min)`` per rotor."""
    dF = max(min(f_max - f_hover, f_hover - f_min), 0.0)
    d = arm_length / math.sqrt(2.0)
    J = np.asarray(inertia, float)
    return np.array([4 * d * dF, 4 * d * dF, 4 * yaw_coeff * dF]) / J


@njit(cache=True)
def mix(T, tx, ty, tz, d, c, f_min, f_max, out):
    """Rotor thrusts out (4,) [N] for collective ``T`` [N] and torques ``tx, ty, tz`` [N m] (body FLU),
    saturated to ``[f_min, f_max]`` with roll/pitch priority over yaw (module docstring).
    ``d`` = arm / sqrt 2 [m], ``c`` = drag-torque coefficient [m]."""
    base = T / 4.0
    a, b, e = tx / (4.0 * d), ty / (4.0 * d), tz / (4.0 * c)
    rng = f_max - f_min
    lo, hi = 1e300, -1e300
    for i in range(4):
        r = a * SX[i] + b * SY[i]
        lo, hi = min(lo, r), max(hi, r)
    spread = hi - lo
    if spread > rng:  # roll/pitch alone exceed the rotor range: keep their ratio, shrink them
        k = rng / spread
        a, b, lo, hi = a * k, b * k, lo * k, hi * k
    # collective shift so the roll/pitch mix fits (thrust is given up before attitude)
    if base + lo < f_min:
        base = f_min - lo
    elif base + hi > f_max:
        base = f_max - hi
    s = 1.0  # largest share of the yaw demand that still fits
    for i in range(4):
        m = base + a * SX[i] + b * SY[i]
        y = e * SZ[i]
        if y > 0.0 and m + y > f_max:
            s = min(s, max(f_max - m, 0.0) / y)
        elif y < 0.0 and m + y < f_min:
            s = min(s, max(m - f_min, 0.0) / -y)
    for i in range(4):
        f = base + a * SX[i] + b * SY[i] + s * e * SZ[i]
        out[i] = min(max(f, f_min), f_max)


@njit(cache=True)
def body_torques(f, d, c):
    """Torques (tx, ty, tz) [N m, body FLU] of rotor thrusts f (4,)."""
    tx = d * (SX[0] * f[0] + SX[1] * f[1] + SX[2] * f[2] + SX[3] * f[3])
    ty = d * (SY[0] * f[0] + SY[1] * f[1] + SY[2] * f[2] + SY[3] * f[3])
    tz = c * (SZ[0] * f[0] + SZ[1] * f[1] + SZ[2] * f[2] + SZ[3] * f[3])
    return tx, ty, tz


@njit(cache=True)
def pid_step(w, w_sp, h, J, kp, ki, kd, kff, ilim, alpha, ctrl, tau):
    """One rate-controller update: torques tau (3,) [N m] from the measured rates w (3,) and the
    setpoint w_sp (3,) [rad/s]; h [s] the controller period; J, kp, ki, kd, kff, ilim (3,) each;
    alpha the D-term low-pass factor ``h / (h + 1 / (2 pi fc))``.
    ctrl (9,) controller state (in place): integrator (3) [rad/s^2], filtered angular
    acceleration (3) [rad/s^2], previous measured rates (3) [rad/s]."""
    for i in range(3):
        e = w_sp[i] - w[i]
        ig = ctrl[i] + ki[i] * e * h
        ctrl[i] = min(max(ig, -ilim[i]), ilim[i])
        raw = (w[i] - ctrl[6 + i]) / h
        ctrl[3 + i] += alpha * (raw - ctrl[3 + i])
        ctrl[6 + i] = w[i]
        tau[i] = J[i] * (kp[i] * e + ctrl[i] - kd[i] * ctrl[3 + i] + kff[i] * w_sp[i])
