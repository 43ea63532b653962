"""Forward reachable set (FRS) of the tracking error under a bounded disturbance (paper eqs. 3-8).

Per constraint sample ``k`` (spaced ``delta`` [s] from the trajectory start) the error
``e = x - x_ref`` (9,) = [position (m), velocity (m/s), ZYX Euler angles (rad)] obeys the linear
system ``e_dot = Phi^k e + D w`` (eq. 3) with ``|w_i| <= b_bar_i`` [N] per world axis, and the set
of reachable errors is bounded by the ellipsoid ``{e : e^T Q^-1 e <= 1}`` (shape matrix ``Q``).

Linearisation
    The nominal state and input at each sample come from differential flatness
    (:func:`seal_msgs_py.vehicle.flat_reference`) of the planned velocity, acceleration, jerk
    and yaw *with the disturbance estimate* ``F_hat = disturbance.force`` included (the wind
    tilts the vehicle and changes the thrust); ``F_hat`` is taken constant over the plan
    (its rate is not extrapolated) and the yaw rate is the finite difference of the sampled yaw;
    the drag term's fixed point takes the controller's ``nmpc.flatness_iterations``, so the
    linearisation point is the reference the NMPC itself tracks. ``A, B, D`` are :func:`seal_msgs_py.vehicle.nominal_jacobians` there.

Closed-loop surrogate of the NMPC: ``Phi^k = A^k + B^k K^k``
    ``K`` is the continuous-time LQR gain (``scipy.linalg.solve_continuous_are``) of the hover
    linearisation with the NMPC's diagonal stage weights on position, velocity, Euler angles and
    the input ``u = [T, phi_dot, theta_dot, psi_dot]``, read from the controller's own YAML
    (:class:`TrackingModel`, :func:`load_tracking_model`: the weights have one home). It is computed once;
    at a sample with yaw ``psi`` it is rotated, ``K^k = K_0 diag(Rz(psi), Rz(psi), I)^T``, which is
    the exact LQR gain of hover at that yaw (the hover model and the weights are invariant under
    a yaw rotation, hence equal x and y weights). ``A^k, B^k`` are the full linearisation at the
    sample (tilt, thrust, drag, wind), so the closed loop sees the wind; solving a Riccati
    equation per sample would cost ~0.2 ms each and is not done.

Per-channel sets (eq. 5, resolved as below)
    ``X_i = int_0^delta e^{-Phi s} N_i e^{-Phi^T s} ds`` with ``N_i = delta b_bar_i^2 D_i D_i^T``
    (the solution of ``Phi X + X Phi^T = N_i - e^{-Phi delta} N_i e^{-Phi^T delta}``), and
    ``Q_i = X_i + epsilon delta^2 I``. ``D_i = e_{3+i} / m``, so ``N_i`` has rank one and
    ``X_i = delta b_bar_i^2 / m^2 int y y^T ds`` with ``y(s) = e^{-Phi s} e_{3+i}``: the integral is
    evaluated by 6-point Gauss-Legendre quadrature (relative error < 1e-8 for ``|Phi delta|_1 <= 8``
    on the planner's closed loops, checked against a Van Loan block exponential in the tests), ``y`` by its Taylor series in
    ``s`` and ``e^{Phi delta}`` by a Taylor series with scaling and squaring, all in one ``@njit``
    kernel. A stiffer step (``|Phi delta|_1 > 8``: a long ``delta`` or aggressive weights) falls back
    to Van Loan's exact block exponential per channel (slower, 18 x 18). A channel with
    ``b_bar_i = 0`` has no disturbance and is left out (its ``epsilon`` term too), so a zero bound
    with ``q0 = 0`` gives exactly ``r_ego``.

Combination and propagation
    Channels are summed with the trace-optimal Minkowski sum (eq. 4) into ``Q_d^k``; the error
    ellipsoid propagates as ``Q(k+1) = e^{Phi^k delta} (Q(k) ⊕ Q_d^k) e^{Phi^k,T delta}`` (eqs. 6-8,
    ``Q_0^k`` read as the previous error ellipsoid), with ``Q1 ⊕ Q2 = (1 + b/a) Q1 + (1 + a/b) Q2``,
    ``a = sqrt(tr Q1)``, ``b = sqrt(tr Q2)`` (eq. 7; an empty operand drops out).
    ``Q(0) = q0^2 I`` is the initial error (a ball of radius ``q0`` in the mixed units above).
    Sample ``k`` is at time ``k delta``, so ``radii[0]`` is the initial error only, unless:

    * ``lead`` [s] > 0 (``radii(lead=...)``): the initial error was measured that long before
      sample 0 (the planner measures the tracking error when it is asked and its trajectory
      starts ``replan.latency`` later); the ball is first propagated over ``lead`` with the
      same step (eqs. 4-8 with ``delta`` replaced by ``lead``, ``Phi^0``).
    * ``window`` (``radii(window=True)``, the planner's ``sample_window``): sample ``k`` stands
      for the times within ``delta/2`` of it (a control tick is judged against its nearest
      sample, and the constraint points are ``delta`` apart), so its radius is the largest of
      the set at ``k delta`` and the sets half a step before and after it. The half-step sets
      are branches (one step of ``delta/2`` from the sample before / this sample); the samples
      themselves are propagated with full steps as without the window, so the eq. 7 sums are not
      compounded more often.

What the wind does
    The margin grows with the wind mainly through ``b_bar`` (the observer scales it with
    ``|F_hat|``). At a fixed bound, ``F_hat`` still changes the set through the linearisation:
    an updraft unloads the rotors (less thrust, slower position correction: a larger set), a
    downdraft or a horizontal wind raises the thrust and shrinks it slightly (tested).

Radius
    ``d_q^k = sqrt(lambda_max(Q_pp^k)) + r_ego`` [m] with ``Q_pp`` the position block (eq. 17 for a
    spherical vehicle envelope of radius ``vehicle.radius``). The planner treats ``d_q^k`` as
    constant within one optimisation (it depends on the trajectory only through the flat
    states) and recomputes it between optimisation rounds / replans.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit
from scipy.linalg import solve_continuous_are
from seal_msgs_py.params import config_from_dict, package_config, param, read_yaml, ros_parameters_section
from seal_msgs_py.types import Disturbance
from seal_msgs_py.vehicle import NU, NX, U_T, X_EULER, X_P, X_V, VehicleParams, flat_reference, nominal_jacobians

__all__ = ["FrsConfig", "ReachableSet", "TrackingModel", "channel_shapes", "hover_lqr_gain", "load_tracking_model",
           "propagate_frs"]


@dataclass(kw_only=True)
class FrsConfig:
    """Forward-reachable-set parameters (``reachable_set`` section of the planner YAML).

    The closed loop's LQR weights and the flatness iterations are not set here: they are the
    tracking controller's own (:class:`TrackingModel`, read from the controller's YAML).
    """

    MOVED_KEYS: ClassVar[dict[str, str]] = {
        k: "the FRS takes the tracking weights from the controller's config (planner 'controller_config', "
           "its nmpc.weights)" for k in ("weight_position", "weight_velocity", "weight_euler", "weight_input")}

    enabled: bool = param(True, doc="compute the FRS; false = fixed radius r_ego (the baseline planner)")
    delta: float = param(0.1, unit="s", gt=0.0, hi=1.0, doc="sample period of the constraint points and of the FRS")
    epsilon: float = param(1e-4, unit="(state unit)^2/s^2", lo=0.0,
                           hi=1.0, doc="conservativeness: epsilon delta^2 I added to each active channel's shape (eq. 5)")
    q0: float = param(0.0, unit="m | m/s | rad", lo=0.0, hi=10.0, doc="radius of the initial error ball Q(0) = q0^2 I")
    sample_window: bool = param(True, doc="the planner's radius of sample k bounds the set within delta/2 of it "
                                "(ReachableSet.radii(window=True)): a control tick is judged against its nearest sample")


@dataclass(kw_only=True)
class TrackingWeights:
    """The NMPC's diagonal stage weights the LQR surrogate uses (``nmpc.weights`` of the controller YAML)."""

    position: list[float] = param(unit="1/m^2", length=3, gt=0.0, hi=1e4, doc="G_p position block (x = y required)")
    velocity: list[float] = param(unit="s^2/m^2", length=3, gt=0.0, hi=1e4, doc="G_p velocity block (x = y required)")
    attitude: list[float] = param(unit="1/rad^2", length=3, gt=0.0, hi=1e4, doc="G_p Euler angles phi theta psi")
    thrust: float = param(unit="1/N^2", gt=0.0, hi=1e4, doc="G_u collective thrust")
    rates: list[float] = param(unit="s^2/rad^2", length=3, gt=0.0, hi=1e4, doc="G_u rate inputs (here: Euler rates)")

    def __post_init__(self):
        for name in ("position", "velocity"):
            w = getattr(self, name)
            if w[0] != w[1]:
                raise ValueError(f"{name}: x and y weights must be equal (the FRS's yaw-rotated hover gain needs it), got {w}")


@dataclass(kw_only=True)
class TrackingNmpc:
    """The part of the controller's ``nmpc`` section the FRS models the tracking loop with."""

    weights: TrackingWeights
    flatness_iterations: int = param(lo=0, hi=10, doc="fixed-point iterations of flat_reference's drag term")


@dataclass(kw_only=True)
class TrackingModel:
    """What the FRS copies from the tracking controller: its stage weights (the LQR surrogate closes the
    loop about as tightly as the NMPC does) and its flatness iterations (the linearisation point is the
    controller's own reference). Read from the controller's YAML by :func:`load_tracking_model`; the
    controller validates the rest of that file."""

    nmpc: TrackingNmpc


def load_tracking_model(path=None) -> TrackingModel:
    """The :class:`TrackingModel` in the controller YAML ``path`` (default: ``seal_controller/config/controller.yaml``).

    Only the keys the model declares are read (the controller checks its own file); a missing one
    is a ``ValueError`` naming the file and the field (the FRS never falls back to a copy of them).
    """
    path = path or package_config("seal_controller", "controller.yaml")
    sec = ros_parameters_section(read_yaml(path), str(path), "controller_node")
    nmpc = sec.get("nmpc") if isinstance(sec.get("nmpc"), dict) else {}
    weights = nmpc.get("weights") if isinstance(nmpc.get("weights"), dict) else {}
    keep = {f.name for f in dataclasses.fields(TrackingWeights)}
    data = {"nmpc": {"weights": {k: v for k, v in weights.items() if k in keep}}}
    if "flatness_iterations" in nmpc:
        data["nmpc"]["flatness_iterations"] = nmpc["flatness_iterations"]
    return config_from_dict(TrackingModel, data, f"{path} (controller_node, as the planner's FRS reads it)")


def hover_lqr_gain(tracking: TrackingModel, vehicle: VehicleParams) -> np.ndarray:
    """LQR gain K (4, 9) of the hover linearisation at yaw 0: ``u - u_ref = K e``, ``Phi = A + B K`` Hurwitz."""
    x = np.zeros(NX)
    u = np.zeros(NU)
    u[U_T] = vehicle.hover_thrust
    A, B, _ = nominal_jacobians(x, u, vehicle)
    w = tracking.nmpc.weights
    Qw = np.diag(np.concatenate([w.position, w.velocity, w.attitude]))
    Rw = np.diag([w.thrust, *w.rates])
    P = solve_continuous_are(A, B, Qw, Rw)
    K = -np.linalg.solve(Rw, B.T @ P)
    if not np.all(np.linalg.eigvals(A + B @ K).real < 0):
        raise ValueError("FRS: the hover LQR closed loop is not stable; check the controller's nmpc.weights")
    return K


# --------------------------------------------------------------------------- compiled kernel
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(6)
_GL_NODES = np.ascontiguousarray((_GL_NODES + 1.0) / 2.0)  # on [0, 1]
_GL_WEIGHTS = np.ascontiguousarray(_GL_WEIGHTS / 2.0)


@njit(cache=True)
def _matmul(A, B, out):
    """out = A @ B for small dense matrices (no allocation; out must not alias A or B)."""
    n, m = A.shape
    p = B.shape[1]
    for i in range(n):
        for j in range(p):
            s = 0.0
            for k in range(m):
                s += A[i, k] * B[k, j]
            out[i, j] = s


@njit(cache=True)
def _expm_into(M, out, work1, work2):
    """out = exp(M) (n, n): Taylor series of degree 12 after scaling |M|_1 <= 0.5 (error < 3e-14), then squaring."""
    n = M.shape[0]
    norm = 0.0
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += abs(M[i, j])
        norm = max(norm, s)
    sq = 0
    while norm > 0.5:
        norm *= 0.5
        sq += 1
    scale = 0.5 ** sq
    # Horner: E = I + A (I + A/2 (I + A/3 (...)))
    for i in range(n):
        for j in range(n):
            work1[i, j] = 1.0 if i == j else 0.0
    for k in range(12, 0, -1):
        _matmul(M, work1, work2)
        c = scale / k
        for i in range(n):
            for j in range(n):
                work1[i, j] = work2[i, j] * c + (1.0 if i == j else 0.0)
    for _ in range(sq):
        _matmul(work1, work1, work2)
        work1[:, :] = work2
    out[:, :] = work1


@njit(cache=True)
def _trace(Q):
    s = 0.0
    for i in range(Q.shape[0]):
        s += Q[i, i]
    return s


@njit(cache=True)
def _channel_shapes_into(Phi, dcols, bound, delta, epsilon, nodes, weights, Q, E, work1, work2, U, Y):
    """Kernel of :func:`channel_shapes` writing into preallocated Q (3, n, n), E (n, n)."""
    n = Phi.shape[0]
    M = Phi * delta
    _expm_into(M, E, work1, work2)
    Q[:, :, :] = 0.0
    active = False
    for i in range(3):
        if bound[i] > 0.0:
            active = True
    if not active:
        return
    nn = nodes.shape[0]
    mnorm = 0.0
    for q in range(n):
        col = 0.0
        for r in range(n):
            col += abs(M[r, q])
        mnorm = max(mnorm, col)
    if mnorm > 8.0:
        # a stiff step (|Phi delta|_1 > 8): quadrature and series lose accuracy; use Van Loan's exact
        # block exponential per channel, X = F22^T F12 of exp([[Phi, N], [0, -Phi^T]] delta)
        C = np.zeros((2 * n, 2 * n))
        F = np.zeros((2 * n, 2 * n))
        W1 = np.zeros((2 * n, 2 * n))
        W2 = np.zeros((2 * n, 2 * n))
        for i in range(3):
            if bound[i] <= 0.0:
                continue
            C[:, :] = 0.0
            for r in range(n):
                for q in range(n):
                    C[r, q] = M[r, q]
                    C[n + r, n + q] = -M[q, r]
                    C[r, n + q] = delta * delta * bound[i] * bound[i] * dcols[r, i] * dcols[q, i]
            _expm_into(C, F, W1, W2)
            for r in range(n):
                for q in range(n):
                    acc = 0.0
                    for t in range(n):
                        acc += F[n + t, n + r] * F[t, n + q]
                    Q[i, r, q] = acc
            for r in range(n):  # symmetrise, add the epsilon term
                for q in range(r + 1, n):
                    v = 0.5 * (Q[i, r, q] + Q[i, q, r])
                    Q[i, r, q] = v
                    Q[i, q, r] = v
                Q[i, r, r] += epsilon * delta * delta
        return
    # y(x delta) = e^{-Phi x delta} D = sum_k x^k U_k with U_k = (-M)^k D / k!  (Taylor in x on [0, 1])
    Y[:, :, :] = 0.0
    U[:, :] = dcols
    for j in range(nn):
        Y[j, :, :] = U
    unorm0 = 0.0
    for r in range(n):
        for c in range(3):
            unorm0 = max(unorm0, abs(U[r, c]))
    xpow = np.ones(nn)
    k = 0
    while k < 80:
        k += 1
        unorm = 0.0
        for r in range(n):
            for c in range(3):
                s = 0.0
                for q in range(n):
                    s -= M[r, q] * U[q, c]
                work1[r, c] = s / k
        for r in range(n):
            for c in range(3):
                U[r, c] = work1[r, c]
                unorm = max(unorm, abs(U[r, c]))
        for j in range(nn):
            xpow[j] *= nodes[j]  # nodes[j] ** k
            xk = xpow[j]
            for r in range(n):
                for c in range(3):
                    Y[j, r, c] += xk * U[r, c]
        if unorm <= 1e-17 * unorm0:
            break
    for j in range(nn):
        for i in range(3):
            if bound[i] <= 0.0:
                continue
            cw = weights[j] * delta * delta * bound[i] * bound[i]  # quadrature weight * delta * (delta b^2 of N_i)
            for r in range(n):
                yr = Y[j, r, i] * cw
                for q in range(n):
                    Q[i, r, q] += yr * Y[j, q, i]
    for i in range(3):
        if bound[i] > 0.0:
            for r in range(n):
                Q[i, r, r] += epsilon * delta * delta


def channel_shapes(Phi, dcols, bound, delta, epsilon, nodes=None, weights=None):
    """Per-channel shapes Q_i (3, n, n) = X_i + epsilon delta^2 I and E = e^{Phi delta} (n, n) for one sample.

    Phi (n, n); dcols (n, 3) the disturbance columns D_i; bound (3,) b_bar_i [N]. A channel with
    a zero bound gets a zero matrix.
    """
    Phi = np.ascontiguousarray(Phi, dtype=float)
    n = Phi.shape[0]
    nodes = _GL_NODES if nodes is None else nodes
    weights = _GL_WEIGHTS if weights is None else weights
    Q, E = np.zeros((3, n, n)), np.zeros((n, n))
    _channel_shapes_into(Phi, np.ascontiguousarray(dcols, dtype=float), np.asarray(bound, float), float(delta),
                         float(epsilon), nodes, weights, Q, E, np.empty((n, n)), np.empty((n, n)),
                         np.empty((n, 3)), np.empty((nodes.shape[0], n, 3)))
    return Q, E


@njit(cache=True)
def _step_into(Qe, Phi, dcols, bound, h, epsilon, nodes, weights, out, Qc, E, Qd, S, T, work1, work2, U, Y):
    """out = e^{Phi h} (Qe ⊕ Q_d(h)) e^{Phi^T h}: one step of eqs. 4-8 of length h [s] from the shape Qe (symmetrised).

    ``out`` may alias ``Qe`` (it is read before it is written)."""
    n = Phi.shape[0]
    _channel_shapes_into(Phi, dcols, bound, h, epsilon, nodes, weights, Qc, E, work1, work2, U, Y)
    # eq. 4: trace-optimal Minkowski sum over the channels (channels without disturbance drop out)
    ssum = 0.0
    for i in range(3):
        ssum += math.sqrt(max(_trace(Qc[i]), 0.0))
    Qd[:, :] = 0.0
    if ssum > 0.0:
        for i in range(3):
            ti = math.sqrt(max(_trace(Qc[i]), 0.0))
            if ti > 0.0:
                Qd += Qc[i] * (ssum / ti)
    # eq. 7: previous error (+) this step's disturbance set; an empty operand drops out
    a = math.sqrt(max(_trace(Qe), 0.0))
    b = math.sqrt(max(_trace(Qd), 0.0))
    if a <= 0.0:
        S[:, :] = Qd
    elif b <= 0.0:
        S[:, :] = Qe
    else:
        S[:, :] = (1.0 + b / a) * Qe + (1.0 + a / b) * Qd
    # eq. 8: E S E^T (symmetrised)
    _matmul(E, S, T)
    for i in range(n):
        for j in range(n):
            s = 0.0
            for q in range(n):
                s += T[i, q] * E[j, q]
            work1[i, j] = s
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (work1[i, j] + work1[j, i])


@njit(cache=True)
def _propagate(Phi, dcols, bound, delta, epsilon, q0, lead, half, nodes, weights, out_shapes, out_full, out_half):
    """Kernel of :func:`propagate_frs` and :meth:`ReachableSet.radii`.

    lead [s] > 0: the initial ball ``q0^2 I`` is the error ``lead`` seconds before sample 0 and is
    propagated over it (one step of length ``lead`` with ``Phi[0]``). half: also fill
    out_half (K, 3, 3) with the position block of the set half a step after each sample,
    ``e^{Phi^k delta/2} (Q(k) ⊕ Q_d^k(delta/2)) e^{Phi^k,T delta/2}`` (a branch: the samples
    themselves are propagated with full steps, as without it).
    """
    K = Phi.shape[0]
    n = Phi.shape[1]
    Qe = np.eye(n) * (q0 * q0)
    Qc = np.zeros((3, n, n))
    E = np.zeros((n, n))
    Qd = np.zeros((n, n))
    S = np.zeros((n, n))
    T = np.zeros((n, n))
    H = np.zeros((n, n))
    work1 = np.zeros((n, n))
    work2 = np.zeros((n, n))
    U = np.zeros((n, 3))
    Y = np.zeros((nodes.shape[0], n, 3))
    if lead > 0.0 and K > 0:
        _step_into(Qe, Phi[0], dcols, bound, lead, epsilon, nodes, weights, Qe, Qc, E, Qd, S, T, work1, work2, U, Y)
    for k in range(K):
        out_full[k] = Qe
        out_shapes[k] = Qe[:3, :3]  # the position block (X_P of the state layout)
        if half:
            _step_into(Qe, Phi[k], dcols, bound, 0.5 * delta, epsilon, nodes, weights, H, Qc, E, Qd, S, T, work1, work2,
                       U, Y)
            out_half[k] = H[:3, :3]
        if k == K - 1:
            break
        _step_into(Qe, Phi[k], dcols, bound, delta, epsilon, nodes, weights, Qe, Qc, E, Qd, S, T, work1, work2, U, Y)


@njit(cache=True)
def propagate_frs(Phi, dcols, bound, delta, epsilon, q0, nodes, weights, out_shapes, out_full):
    """Propagate the error ellipsoid over the K samples of Phi (K, n, n).

    Fills out_full (K, n, n) with Q(k delta) and out_shapes (K, 3, 3) with its position block.
    """
    _propagate(Phi, dcols, bound, delta, epsilon, q0, 0.0, False, nodes, weights, out_shapes, out_full,
               np.zeros((1, 3, 3)))


# --------------------------------------------------------------------------- public class
class ReachableSet:
    """FRS radii along a trajectory; see the module docstring for the model and its assumptions."""

    def __init__(self, config: FrsConfig, vehicle: VehicleParams, tracking: TrackingModel):
        self.config = config
        self.vehicle = vehicle
        self.tracking = tracking
        self.gain = hover_lqr_gain(tracking, vehicle)  # (4, 9) at yaw 0
        self.last_shapes = np.zeros((0, 3, 3))  #: position blocks Q_pp^k of the last call [m^2]
        self.last_full = np.zeros((0, NX, NX))  #: full error shapes Q^k of the last call
        self._dcols = np.zeros((NX, 3))
        self._dcols[X_V, :] = np.eye(3) / vehicle.mass

    # ------------------------------------------------------------------ pieces (also for tests)
    def gains(self, yaw) -> np.ndarray:
        """Yaw-rotated hover gains K^k (K, 4, 9)."""
        yaw = np.asarray(yaw, float)
        c, s = np.cos(yaw), np.sin(yaw)
        T = np.zeros(yaw.shape + (NX, NX))
        Rz = np.zeros(yaw.shape + (3, 3))
        Rz[..., 0, 0], Rz[..., 0, 1], Rz[..., 1, 0], Rz[..., 1, 1], Rz[..., 2, 2] = c, -s, s, c, 1.0
        T[..., X_P, X_P] = Rz
        T[..., X_V, X_V] = Rz
        T[..., X_EULER, X_EULER] = np.eye(3)
        return self.gain @ np.swapaxes(T, -1, -2)

    def closed_loop(self, vel, acc, jerk, yaw, disturbance: Disturbance, _checked: bool = False):
        """Linearise along the samples: returns (Phi (K, 9, 9), D (9, 3)). Inputs as in :meth:`radii`."""
        if not _checked:
            vel, acc, jerk, yaw = self._check(vel, acc, jerk, yaw, disturbance)
        Kn = yaw.shape[0]
        delta = self.config.delta
        yaw_u = np.unwrap(yaw)
        yaw_rate = np.gradient(yaw_u, delta) if Kn > 1 else np.zeros(Kn)
        force = np.broadcast_to(disturbance.force, (Kn, 3))
        euler, u = flat_reference(vel, acc, jerk, yaw_u, yaw_rate, force, np.zeros((Kn, 3)), self.vehicle,
                                  iterations=self.tracking.nmpc.flatness_iterations)
        x = np.zeros((Kn, NX))
        x[:, X_V] = vel
        x[:, X_EULER] = euler
        A, B, _ = nominal_jacobians(x, u, self.vehicle)
        Phi = A + B @ self.gains(euler[:, 2])
        return np.ascontiguousarray(Phi), self._dcols.copy()

    def _check(self, vel, acc, jerk, yaw, disturbance):
        arrs = [np.asarray(a, float) for a in (vel, acc, jerk)]
        yaw = np.asarray(yaw, float).reshape(-1)
        Kn = yaw.shape[0]
        for name, a in zip(("vel", "acc", "jerk"), arrs):
            if a.shape != (Kn, 3):
                raise ValueError(f"ReachableSet: {name} must have shape (K={Kn}, 3), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"ReachableSet: {name} is not finite")
        if not np.all(np.isfinite(yaw)):
            raise ValueError("ReachableSet: yaw is not finite")
        if not isinstance(disturbance, Disturbance):
            raise ValueError(f"ReachableSet: disturbance must be a Disturbance, got {type(disturbance).__name__}")
        disturbance.check_finite()
        return arrs[0], arrs[1], arrs[2], yaw

    # ------------------------------------------------------------------ main entry
    def radii(self, vel, acc, jerk, yaw, disturbance: Disturbance, q0: float | None = None, lead: float = 0.0,
              window: bool = False) -> np.ndarray:
        """FRS radius d_q^k [m] (K,) including ``vehicle.radius``, one per sample at ``k delta``.

        vel, acc, jerk: (K, 3) world [m/s, m/s^2, m/s^3] of the planned trajectory at the samples;
        yaw: (K,) [rad]; disturbance: ``force`` (F_hat, used in the linearisation) and ``bound``
        (b_bar, the FRS input) [N]; q0: radius of the initial error ball ``Q(0) = q0^2 I`` for this
        call (the tracking error the vehicle already has when the trajectory starts; never below
        the configured ``q0``). lead [s] >= 0: that error was measured ``lead`` before sample 0
        (the planner's latency): the ball is propagated over it first, so ``radii[0]`` includes
        what the disturbance can add meanwhile. window: the radius of sample k bounds the set over
        the half-steps around it, ``max(d_q(k delta - delta/2), d_q(k delta), d_q(k delta + delta/2))``
        (``d_q(k delta + delta/2)`` from sample k with a half step; sample 0's window starts at the
        sample): the tick a sample stands for is anywhere within ``delta/2`` of it. Disabled ->
        ``vehicle.radius`` everywhere. Raises ValueError on bad shapes or non-finite input.
        """
        vel, acc, jerk, yaw = self._check(vel, acc, jerk, yaw, disturbance)
        if q0 is not None and not (math.isfinite(q0) and q0 >= 0.0):
            raise ValueError(f"ReachableSet: q0 must be finite and >= 0, got {q0}")
        if not (math.isfinite(lead) and 0.0 <= lead <= 10.0):
            raise ValueError(f"ReachableSet: lead must be in [0, 10] s, got {lead}")
        Kn = yaw.shape[0]
        r_ego = self.vehicle.radius
        if Kn == 0:
            self.last_shapes = np.zeros((0, 3, 3))
            self.last_full = np.zeros((0, NX, NX))
            return np.zeros(0)
        cfg = self.config
        if not cfg.enabled:
            self.last_shapes = np.zeros((Kn, 3, 3))
            self.last_full = np.zeros((Kn, NX, NX))
            return np.full(Kn, r_ego)
        Phi, dcols = self.closed_loop(vel, acc, jerk, yaw, disturbance, _checked=True)
        shapes = np.empty((Kn, 3, 3))
        full = np.empty((Kn, NX, NX))
        half = np.zeros((Kn if window else 1, 3, 3))
        bound = np.ascontiguousarray(disturbance.bound, dtype=float)
        q_init = cfg.q0 if q0 is None else max(cfg.q0, float(q0))
        _propagate(Phi, dcols, bound, cfg.delta, cfg.epsilon, q_init, float(lead), bool(window), _GL_NODES, _GL_WEIGHTS,
                   shapes, full, half)
        self.last_shapes = shapes
        self.last_full = full
        lam = np.linalg.eigvalsh(shapes)[:, -1]
        if window:
            lam_h = np.linalg.eigvalsh(half)[:, -1]  # half a step after each sample
            lam = np.maximum(lam, lam_h)
            lam[1:] = np.maximum(lam[1:], lam_h[:-1])  # half a step before each sample but the first
        radii = np.sqrt(np.maximum(lam, 0.0)) + r_ego
        if not np.all(np.isfinite(radii)):
            raise ValueError("ReachableSet: non-finite radius (unstable linearisation?)")
        return radii
