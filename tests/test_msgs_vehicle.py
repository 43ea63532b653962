"""Vehicle parameters and the nominal model (seal_msgs_py.vehicle)."""
import numpy as np
import pytest
from seal_msgs_py.params import config_from_dict, to_dict
from seal_msgs_py.vehicle import (
    VehicleParams,
    flat_reference,
    load_vehicle,
    nominal_dynamics,
    nominal_dynamics_casadi,
    nominal_jacobians,
)

from seal_msgs_py import frames


@pytest.fixture(scope="module")
def vp():
    return load_vehicle()


def random_xu(rng, n):
    x = np.concatenate([rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 2,
                        rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(-3, 3, (n, 1))], axis=1)
    u = np.concatenate([rng.uniform(5, 25, (n, 1)), rng.normal(size=(n, 3))], axis=1)
    return x, u


def test_hover_is_equilibrium(vp):
    x = np.zeros(9)
    u = np.array([vp.hover_thrust, 0, 0, 0])
    assert np.allclose(nominal_dynamics(x, u, np.zeros(3), vp), 0.0)


def test_model_matches_equation(vp):
    rng = np.random.default_rng(0)
    x, u = random_xu(rng, 20)
    F = rng.normal(size=(20, 3))
    xd = nominal_dynamics(x, u, F, vp)
    for k in range(20):
        R = frames.euler_to_rot(x[k, 6:9])
        acc = (R @ [0, 0, u[k, 0]] - R @ vp.drag_matrix @ R.T @ x[k, 3:6] + F[k]) / vp.mass - [0, 0, vp.gravity]
        assert np.allclose(xd[k, 0:3], x[k, 3:6])
        assert np.allclose(xd[k, 3:6], acc)
        assert np.allclose(xd[k, 6:9], u[k, 1:4])


def test_casadi_and_numpy_agree(vp):
    f = nominal_dynamics_casadi(vp)
    rng = np.random.default_rng(1)
    x, u = random_xu(rng, 10)
    F = rng.normal(size=(10, 3))
    for k in range(10):
        assert np.allclose(np.asarray(f(x[k], u[k], F[k])).ravel(), nominal_dynamics(x[k], u[k], F[k], vp), atol=1e-12)


def test_jacobians_match_finite_differences_and_casadi(vp):
    import casadi as cs

    rng = np.random.default_rng(2)
    x, u = random_xu(rng, 10)
    F = rng.normal(size=3)
    A, B, Dm = nominal_jacobians(x, u, vp)
    xs, us, fs = cs.SX.sym("x", 9), cs.SX.sym("u", 4), cs.SX.sym("F", 3)
    f = nominal_dynamics_casadi(vp)(xs, us, fs)
    jac = cs.Function("j", [xs, us, fs], [cs.jacobian(f, xs), cs.jacobian(f, us), cs.jacobian(f, fs)])
    h = 1e-6
    for k in range(10):
        Ja, Jb, Jd = (np.asarray(m) for m in jac(x[k], u[k], F))
        assert np.allclose(A[k], Ja, atol=1e-10)
        assert np.allclose(B[k], Jb, atol=1e-10)
        assert np.allclose(Dm[k], Jd, atol=1e-12)
        fd = np.stack([(nominal_dynamics(x[k] + h * e, u[k], F, vp) - nominal_dynamics(x[k] - h * e, u[k], F, vp)) / (2 * h)
                       for e in np.eye(9)], axis=1)
        assert np.allclose(A[k], fd, atol=1e-6)


def test_flat_reference_reproduces_the_trajectory_acceleration(vp):
    """Feeding the flat state/input back into the nominal model gives the trajectory's a (and the rates its jerk)."""
    rng = np.random.default_rng(3)
    n = 30
    vel, acc, jerk = rng.normal(size=(n, 3)) * 2, rng.normal(size=(n, 3)) * 2, rng.normal(size=(n, 3))
    yaw, yaw_rate = rng.uniform(-3, 3, n), rng.normal(size=n) * 0.3
    F, Fd = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 0.5
    # isotropic drag so the fixed point is exact and the neglected drag-rotation term vanishes
    iso = config_from_dict(VehicleParams, {**to_dict(vp), "drag": [0.3, 0.3, 0.3]})
    euler, u = flat_reference(vel, acc, jerk, yaw, yaw_rate, F, Fd, iso)
    x = np.concatenate([np.zeros((n, 3)), vel, euler], axis=1)
    xd = nominal_dynamics(x, u, F, iso)
    assert np.allclose(xd[:, 3:6], acc, atol=1e-9)
    assert np.allclose(euler[:, 2], yaw)
    # Euler rates: finite difference of the flat attitude along a straight-line extrapolation
    h = 1e-6
    e_p, _ = flat_reference(vel + h * acc, acc + h * jerk, jerk, yaw + h * yaw_rate, yaw_rate, F + h * Fd, Fd, iso)
    e_m, _ = flat_reference(vel - h * acc, acc - h * jerk, jerk, yaw - h * yaw_rate, yaw_rate, F - h * Fd, Fd, iso)
    assert np.allclose(u[:, 1:4], (e_p - e_m) / (2 * h), atol=1e-5)


def test_flat_reference_anisotropic_drag_converges(vp):
    rng = np.random.default_rng(4)
    vel, acc = rng.normal(size=(20, 3)) * 3, rng.normal(size=(20, 3))
    euler, u = flat_reference(vel, acc, np.zeros((20, 3)), np.zeros(20), np.zeros(20), np.zeros((20, 3)), np.zeros((20, 3)), vp)
    x = np.concatenate([np.zeros((20, 3)), vel, euler], axis=1)
    assert np.allclose(nominal_dynamics(x, u, np.zeros(3), vp)[:, 3:6], acc, atol=1e-3)


def test_vehicle_validation(vp):
    d = to_dict(vp)
    with pytest.raises(ValueError, match="thrust_min"):
        config_from_dict(VehicleParams, {**d, "thrust_min": 40.0})
    with pytest.raises(ValueError, match="cannot lift"):
        config_from_dict(VehicleParams, {**d, "thrust_max": 10.0})
    with pytest.raises(ValueError, match="drag"):
        config_from_dict(VehicleParams, {**d, "drag": [0.1, 0.1]})
