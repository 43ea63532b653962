"""ConsistentVelocity: the slow part of a reported velocity follows the reported position."""
import numpy as np
import pytest
from seal_controller.core.velocity_consistency import ConsistentVelocity


def _flight(seed, n=600, dt=0.01, bias=(0.3, -0.25, 0.0)):
    """A curved path p(t) with its true velocity, and a reported velocity = truth + bias + noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    p = np.stack([3.0 * t, 0.5 * np.sin(1.3 * t), 1.2 + 0.1 * np.cos(0.7 * t)], 1)
    v = np.stack([np.full_like(t, 3.0), 0.65 * np.cos(1.3 * t), -0.07 * np.sin(0.7 * t)], 1)
    return t, p, v, v + np.asarray(bias) + 0.02 * rng.standard_normal(v.shape)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_removes_a_constant_velocity_bias(seed):
    t, p, v_true, v_rep = _flight(seed)
    f = ConsistentVelocity(0.5)
    out = np.array([f.update(ti, pi, vi) for ti, pi, vi in zip(t, p, v_rep)])
    late = t > 3.0  # six time constants
    assert np.abs((v_rep - v_true)[late].mean(0)).max() > 0.2
    assert np.abs((out - v_true)[late].mean(0)).max() < 0.02
    np.testing.assert_allclose(f.bias, [-0.3, 0.25, 0.0], atol=0.03)


def test_consistent_velocity_passes_unchanged_and_tau_zero_is_off():
    t, p, v_true, _ = _flight(0, bias=(0.0, 0.0, 0.0))
    f = ConsistentVelocity(0.5)
    out = np.array([f.update(ti, pi, vi) for ti, pi, vi in zip(t, p, v_true)])
    assert np.abs(out - v_true).max() < 0.02  # finite differences of a smooth path
    off = ConsistentVelocity(0.0)
    v0 = v_true[0]
    assert off.update(0.0, p[0], v0) is v0


def test_jump_gap_and_time_reversal_restart_duplicate_stamp_passes():
    t, p, _, v_rep = _flight(0)
    f = ConsistentVelocity(0.5)
    for i in range(300):
        f.update(t[i], p[i], v_rep[i])
    b = f.bias.copy()
    assert np.linalg.norm(b) > 0.1
    np.testing.assert_allclose(f.update(t[299], p[299], v_rep[299]), v_rep[299] + b)  # same stamp again
    assert f.resets == 0
    f.update(t[300], p[300] + np.array([5.0, 0.0, 0.0]), v_rep[300])  # an estimator reset: 500 m/s implied
    assert f.resets == 1 and not f.bias.any()
    f.update(t[300] + 1.0, p[300], v_rep[300])  # a 1 s gap
    assert f.resets == 2
    f.update(t[100], p[100], v_rep[100])  # time went back
    assert f.resets == 3 and not f.bias.any()


def test_bias_is_clipped_and_bad_arguments_raise():
    f = ConsistentVelocity(0.1, b_max=0.2)
    for i in range(200):
        f.update(i * 0.01, np.array([0.02 * i, 0.0, 0.0]), np.zeros(3))  # reported 0 m/s, moving at 2 m/s
    assert f.bias[0] == pytest.approx(0.2)
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            ConsistentVelocity(bad)
