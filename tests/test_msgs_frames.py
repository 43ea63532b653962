"""Frame and attitude conventions (seal_msgs_py.frames)."""
import numpy as np
import pytest

from seal_msgs_py import frames


def random_euler(rng, n):
    return np.stack([rng.uniform(-1.4, 1.4, n), rng.uniform(-1.4, 1.4, n), rng.uniform(-np.pi, np.pi, n)], axis=1)


def test_euler_rot_roundtrip_and_orthonormal():
    rng = np.random.default_rng(0)
    e = random_euler(rng, 200)
    R = frames.euler_to_rot(e)
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(frames.rot_to_euler(R), e, atol=1e-10)


def test_euler_is_zyx_composition():
    phi, theta, psi = 0.3, -0.4, 1.1
    Rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
    Ry = np.array([[np.cos(theta), 0, np.sin(theta)], [0, 1, 0], [-np.sin(theta), 0, np.cos(theta)]])
    Rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
    assert np.allclose(frames.euler_to_rot([phi, theta, psi]), Rz @ Ry @ Rx)


def test_quaternion_roundtrips_and_sign():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(300, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    qn = frames.quat_normalize(q)
    assert np.all(qn[:, 3] >= 0)
    # q and -q are the same rotation
    assert np.allclose(frames.quat_to_rot(q), frames.quat_to_rot(-q))
    R = frames.quat_to_rot(q)
    assert np.allclose(frames.rot_to_quat(R), qn, atol=1e-10)
    e = frames.quat_to_euler(q)
    assert np.allclose(frames.euler_to_rot(e), R, atol=1e-10)
    assert np.allclose(frames.euler_to_quat(e), qn, atol=1e-10)


def test_quat_order_is_ros_xyzw():
    # 90 deg about z: (x, y, z, w) = (0, 0, sin 45, cos 45)
    q = np.array([0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)])
    assert np.allclose(frames.quat_rotate(q, [1, 0, 0]), [0, 1, 0])
    assert np.allclose(frames.yaw_to_quat(np.pi / 2), q)


def test_quat_multiply_composes_rotations():
    rng = np.random.default_rng(2)
    q1, q2 = frames.quat_normalize(rng.normal(size=4)), frames.quat_normalize(rng.normal(size=4))
    assert np.allclose(frames.quat_to_rot(frames.quat_multiply(q1, q2)), frames.quat_to_rot(q1) @ frames.quat_to_rot(q2))
    assert np.allclose(frames.quat_to_rot(frames.quat_multiply(q1, frames.quat_conjugate(q1))), np.eye(3))


def test_bad_quaternion_rejected():
    with pytest.raises(ValueError):
        frames.quat_normalize([0, 0, 0, 0])
    with pytest.raises(ValueError):
        frames.quat_normalize([np.nan, 0, 0, 1])
    with pytest.raises(ValueError):
        frames.quat_to_rot([1, 2, 3])


def test_W_matches_finite_differences_of_R():
    """w_body^ = R^T dR/dt for R(euler(t)) with euler_dot known: compare with W @ euler_dot."""
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(50):
        e = random_euler(rng, 1)[0]
        ed = rng.normal(size=3)
        dR = (frames.euler_to_rot(e + h * ed) - frames.euler_to_rot(e - h * ed)) / (2 * h)
        S = frames.euler_to_rot(e).T @ dR
        w_fd = np.array([S[2, 1], S[0, 2], S[1, 0]])
        assert np.allclose(frames.euler_rates_to_body_rates(e, ed), w_fd, atol=1e-7)
        Wm = frames.euler_rates_matrix(e[0], e[1])
        assert np.allclose(frames.euler_rates_matrix_inv(e[0], e[1]) @ Wm, np.eye(3), atol=1e-10)
        assert np.allclose(frames.body_rates_to_euler_rates(e, Wm @ ed), ed, atol=1e-9)


def test_W_singular_at_gimbal_lock():
    with pytest.raises(ValueError):
        frames.euler_rates_matrix_inv(0.0, np.pi / 2)


def test_enu_ned_hand_worked():
    # east 1, north 2, up 3  ->  north 2, east 1, down -3
    assert np.allclose(frames.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert np.allclose(frames.ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    # body: forward 1, left 2, up 3 -> forward 1, right -2, down -3
    assert np.allclose(frames.flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    # rates p, q, r (FLU) -> p, -q, -r (FRD)
    assert np.allclose(frames.flu_to_frd([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])
    assert np.allclose(frames.frd_to_flu(frames.flu_to_frd([4.0, 5.0, 6.0])), [4.0, 5.0, 6.0])


def test_attitude_enu_flu_to_ned_frd_hand_worked():
    # level vehicle facing east (ENU yaw 0) -> NED: nose east = yaw +90 deg about down
    q_ned = frames.quat_enu_flu_to_ned_frd([0.0, 0.0, 0.0, 1.0])
    e_ned = frames.quat_to_euler(q_ned)
    assert np.allclose(e_ned, [0.0, 0.0, np.pi / 2], atol=1e-12)
    # facing north in ENU (yaw +90) -> NED yaw 0
    e2 = frames.quat_to_euler(frames.quat_enu_flu_to_ned_frd(frames.yaw_to_quat(np.pi / 2)))
    assert np.allclose(e2, [0.0, 0.0, 0.0], atol=1e-12)
    # a body vector maps consistently through both conventions
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = frames.quat_normalize(rng.normal(size=4))
        vb = rng.normal(size=3)
        w_enu = frames.quat_rotate(q, vb)
        w_ned = frames.quat_rotate(frames.quat_enu_flu_to_ned_frd(q), frames.flu_to_frd(vb))
        assert np.allclose(frames.enu_to_ned(w_enu), w_ned)
        assert np.allclose(frames.quat_ned_frd_to_enu_flu(frames.quat_enu_flu_to_ned_frd(q)), q)


def test_positive_roll_tilts_thrust_toward_minus_y():
    # FLU roll right-wing-down (phi > 0) rotates body z toward -y in ENU
    zb = frames.euler_to_rot([0.2, 0.0, 0.0])[:, 2]
    assert zb[1] < 0 and zb[2] > 0


def test_quat_to_euler_scalar_fast_path_matches_batched():
    rng = np.random.default_rng(5)
    q = rng.normal(size=(200, 4))
    batched = frames.quat_to_euler(q)
    for k in range(200):
        assert np.allclose(frames.quat_to_euler(q[k]), batched[k], atol=1e-12)
        assert np.allclose(frames.quat_to_euler(list(q[k])), batched[k], atol=1e-12)
    lock = frames.euler_to_quat([0.0, np.pi / 2, 0.3])
    assert np.allclose(frames.euler_to_rot(frames.quat_to_euler(lock)), frames.quat_to_rot(lock), atol=1e-6)
    with pytest.raises(ValueError):
        frames.quat_to_euler([0.0, 0.0, 0.0, 0.0])
