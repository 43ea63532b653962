"""Vehicle parameters and the nominal model (seal_msgs_py.vehicle)."""
import numpy as np
import pytest
from seal_msgs_py.params import config_from_dict, to_dict
from seal_msgs_py.vehicle import (
    GRAVITY,
    VehicleParams,
    _nb_rotation,
    _nb_tilt_cos_sin,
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


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_flat_reference_reproduces_the_trajectory_acceleration(vp, backend):
    """Feeding the flat state/input back into the nominal model gives the trajectory's a (and the rates its jerk)."""
    rng = np.random.default_rng(3)
    n = 30
    vel, acc, jerk = rng.normal(size=(n, 3)) * 2, rng.normal(size=(n, 3)) * 2, rng.normal(size=(n, 3))
    yaw, yaw_rate = rng.uniform(-3, 3, n), rng.normal(size=n) * 0.3
    F, Fd = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 0.5
    # isotropic drag so the fixed point is exact and the neglected drag-rotation term vanishes
    iso = config_from_dict(VehicleParams, {**to_dict(vp), "drag": [0.3, 0.3, 0.3]})
    euler, u = flat_reference(vel, acc, jerk, yaw, yaw_rate, F, Fd, iso, iterations=6, backend=backend)
    x = np.concatenate([np.zeros((n, 3)), vel, euler], axis=1)
    xd = nominal_dynamics(x, u, F, iso)
    assert np.allclose(xd[:, 3:6], acc, atol=1e-9)
    assert np.allclose(euler[:, 2], yaw)
    # Euler rates: finite difference of the flat attitude along a straight-line extrapolation
    h = 1e-6
    e_p, _ = flat_reference(vel + h * acc, acc + h * jerk, jerk, yaw + h * yaw_rate, yaw_rate, F + h * Fd, Fd, iso, iterations=6, backend=backend)
    e_m, _ = flat_reference(vel - h * acc, acc - h * jerk, jerk, yaw - h * yaw_rate, yaw_rate, F - h * Fd, Fd, iso, iterations=6, backend=backend)
    assert np.allclose(u[:, 1:4], (e_p - e_m) / (2 * h), atol=1e-5)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_flat_reference_anisotropic_drag_converges(vp, backend):
    rng = np.random.default_rng(4)
    vel, acc = rng.normal(size=(20, 3)) * 3, rng.normal(size=(20, 3))
    z3 = np.zeros((20, 3))
    euler, u = flat_reference(vel, acc, z3, np.zeros(20), np.zeros(20), z3, z3, vp, iterations=6, backend=backend)
    x = np.concatenate([np.zeros((20, 3)), vel, euler], axis=1)
    assert np.allclose(nominal_dynamics(x, u, np.zeros(3), vp)[:, 3:6], acc, atol=1e-3)


def _assert_backends_agree(vp, *args, iterations=6):
    """The compiled kernel and the numpy reference give the same shapes and values (to rounding)."""
    e_ref, u_ref = flat_reference(*args, vp, iterations=iterations, backend="numpy")
    e, u = flat_reference(*args, vp, iterations=iterations)
    assert e.shape == e_ref.shape and u.shape == u_ref.shape
    np.testing.assert_allclose(e, e_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(u, u_ref, rtol=1e-12, atol=1e-12)
    return e, u


@pytest.mark.parametrize("iterations", [-1, 0, 1, 2, 3, 6])
def test_flat_reference_kernel_matches_numpy_on_random_inputs(vp, iterations):
    rng = np.random.default_rng(10 + iterations)
    n = 300
    args = (rng.normal(size=(n, 3)) * 4, rng.normal(size=(n, 3)) * 4, rng.normal(size=(n, 3)) * 2, rng.uniform(-20, 20, n),
            rng.normal(size=n), rng.normal(size=(n, 3)) * 3, rng.normal(size=(n, 3)))
    _assert_backends_agree(vp, *args, iterations=iterations)


def test_flat_reference_kernel_matches_numpy_near_free_fall(vp):
    """Thrust direction zero or tiny: t = m (a + g) - F vanishes (vel = 0, so the drag term is exactly zero too)."""
    rng = np.random.default_rng(11)
    n = 40
    acc = np.tile([0.0, 0.0, -GRAVITY], (n, 1))
    acc[n // 2:] += rng.normal(size=(n - n // 2, 3)) * np.logspace(-14, -6, n - n // 2)[:, None]
    acc[3] = [0.0, 1e-3, -GRAVITY]  # thrust exactly along the yaw frame's y axis: pitch undefined by the axis
    acc[4] = [-0.0, 0.0, -GRAVITY]
    jerk, yaw, yaw_rate = rng.normal(size=(n, 3)), rng.uniform(-4, 4, n), rng.normal(size=n)
    yaw[3] = 0.0
    z = np.zeros((n, 3))
    e, u = _assert_backends_agree(vp, z, acc, jerk, yaw, yaw_rate, z, rng.normal(size=(n, 3)))
    assert np.all(e[:3, 0:2] == 0.0) and np.all(u[:3, 0] == 0.0)  # free fall: zero roll, pitch and thrust
    assert e[3, 0] == pytest.approx(-np.pi / 2) and e[3, 1] == 0.0
    # free fall with a disturbance cancelling gravity exactly, and with drag acting (vel != 0)
    F = np.tile([0.0, 0.0, vp.hover_thrust], (n, 1))
    _assert_backends_agree(vp, rng.normal(size=(n, 3)), np.zeros((n, 3)), jerk, yaw, yaw_rate, F, z)


def test_flat_reference_kernel_matches_numpy_yaw_wrap(vp):
    yaw = np.array([np.pi, -np.pi, np.nextafter(np.pi, 0.0), 3 * np.pi, -7 * np.pi / 2, 100.0, -1e3, 2 * np.pi, 0.0])
    n = yaw.shape[0]
    rng = np.random.default_rng(12)
    e, _ = _assert_backends_agree(vp, rng.normal(size=(n, 3)) * 3, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), yaw,
                                  rng.normal(size=n), rng.normal(size=(n, 3)), np.zeros((n, 3)))
    assert np.array_equal(e[:, 2], yaw)  # the yaw passes through unwrapped


def test_flat_reference_kernel_shapes_and_broadcasting(vp):
    rng = np.random.default_rng(13)
    v, a, j, f, fd = (rng.normal(size=3) for _ in range(5))
    e, u = _assert_backends_agree(vp, v, a, j, 0.4, -0.2, f, fd, iterations=2)  # single sample
    assert e.shape == (3,) and u.shape == (4,)
    K = 17
    V, A, J = rng.normal(size=(K, 3)), rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
    _assert_backends_agree(vp, V, A, J, rng.normal(size=K), 0.1, f, np.zeros(3))  # one force for the batch (FRS)
    _assert_backends_agree(vp, V, A, J, 0.3, rng.normal(size=K), np.broadcast_to(f, (K, 3)), np.zeros((K, 3)))
    _assert_backends_agree(vp, V[:1], A, J, rng.normal(size=(1,)), 0.0, f[None], fd)  # (1, 3) leads
    _assert_backends_agree(vp, V[::2], A[::2], J[::2], np.ones(9), 0.0, f, fd)  # strided input
    _assert_backends_agree(vp, np.asfortranarray(V), A, J.T.copy().T, rng.normal(size=K), 0.0, f, fd)
    B = (2, 5)
    e, u = _assert_backends_agree(vp, rng.normal(size=B + (3,)), rng.normal(size=(5, 3)), rng.normal(size=B + (3,)),
                                  rng.normal(size=B), rng.normal(size=(1, 5)), f, fd)
    assert e.shape == B + (3,) and u.shape == B + (4,)
    e, u = _assert_backends_agree(vp, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), f, fd)
    assert e.shape == (0, 3) and u.shape == (0, 4)
    # jerk with a larger batch than the attitude's inputs: the reference's shapes (euler (3,), u (K, 4))
    e, u = _assert_backends_agree(vp, v, a, J, 0.0, 0.0, f, fd)
    assert e.shape == (3,) and u.shape == (K, 4)
    # lists and integers are accepted like arrays
    _assert_backends_agree(vp, [1, 0, 0], [0, 0, 0], [0, 0, 1], 0, 0, [0, 0, 0], [0, 0, 0])


def test_flat_reference_kernel_propagates_nan_and_checks_backend(vp):
    rng = np.random.default_rng(14)
    V = rng.normal(size=(4, 3))
    V[1, 0] = np.nan
    e, u = flat_reference(V, rng.normal(size=(4, 3)), np.zeros((4, 3)), np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3), vp, iterations=6)
    e_ref, u_ref = flat_reference(V, rng.normal(size=(4, 3)), np.zeros((4, 3)), np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3), vp,
                                  iterations=6, backend="numpy")
    assert np.array_equal(np.isnan(e), np.isnan(e_ref)) and np.array_equal(np.isnan(u), np.isnan(u_ref))
    assert np.all(np.isfinite(e[[0, 2, 3]])) and np.isnan(e[1, 0])
    with pytest.raises(ValueError, match="backend"):
        flat_reference(V, V, V, np.zeros(4), np.zeros(4), V, V, vp, iterations=6, backend="casadi")


def test_compiled_rotation_matches_frames():
    rng = np.random.default_rng(15)
    e = np.concatenate([rng.uniform(-1.5, 1.5, (50, 2)), rng.uniform(-7, 7, (50, 1))], axis=1)
    for phi, theta, psi in e:
        R = np.array(_nb_rotation(np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi))).reshape(3, 3)
        np.testing.assert_allclose(R, frames.euler_to_rot([phi, theta, psi]), rtol=0, atol=1e-15)
        zb = R[:, 2] * rng.uniform(1e-3, 1e3)  # the body z axis, any scale: cos, sin of roll and pitch back
        zx, zy = np.cos(psi) * zb[0] + np.sin(psi) * zb[1], -np.sin(psi) * zb[0] + np.cos(psi) * zb[1]
        np.testing.assert_allclose(_nb_tilt_cos_sin(zx, zy, zb[2]), [np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)],
                                   rtol=0, atol=1e-13)


def test_vehicle_validation(vp):
    d = to_dict(vp)
    with pytest.raises(ValueError, match="thrust_min"):
        config_from_dict(VehicleParams, {**d, "thrust_min": 40.0})
    with pytest.raises(ValueError, match="cannot lift"):
        config_from_dict(VehicleParams, {**d, "thrust_max": 10.0})
    with pytest.raises(ValueError, match="drag"):
        config_from_dict(VehicleParams, {**d, "drag": [0.1, 0.1]})
