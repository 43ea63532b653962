"""seal_sim wind: zones, exact Gauss-Markov statistics for two dt, Dryden discretisation and PSD shape."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch
from seal_msgs_py.params import config_from_dict
from seal_sim.core.wind import WindConfig, WindField, WindZone, _mean_at, zone_array, zone_weights


def _series(field: WindField, dt: float, n: int) -> np.ndarray:
    out = np.empty((n, 3))
    for k in range(n):
        field.step(dt)
        out[k] = field.turbulence
    return out


@pytest.mark.parametrize("dt", [0.01, 0.25])
def test_gauss_markov_mean_variance_and_correlation(dt):
    sigma2 = np.array([1.0, 0.25, 2.0])
    tau = 0.2
    f = WindField(WindConfig(sigma2=sigma2.tolist(), tau=tau), seed=11)
    n = 60000 if dt < 0.1 else 20000
    x = _series(f, dt, n)
    a = math.exp(-dt / tau)
    ess = n * (1 - a) / (1 + a)  # effective sample size of an AR(1) series
    assert np.all(np.abs(x.mean(0)) < 4 * np.sqrt(sigma2 / ess))
    np.testing.assert_allclose(x.var(0), sigma2, rtol=5 * math.sqrt(2 / ess))
    lag1 = np.array([np.corrcoef(x[:-1, i], x[1:, i])[0, 1] for i in range(3)])
    np.testing.assert_allclose(lag1, a, atol=0.03)


def test_gauss_markov_variance_holds_at_the_first_step():
    """Started from the stationary law: across seeds, Var w = sigma^2 already after one step of any dt."""
    f = WindField(WindConfig(sigma2=1.0, tau=1.0))
    for dt in (0.01, 0.5):
        w = np.empty((2000, 3))
        for s in range(2000):
            f.reset(seed=s)
            f.step(dt)
            w[s] = f.turbulence
        np.testing.assert_allclose(w.var(0), 1.0, rtol=0.13)


def test_dryden_discretisation_preserves_the_stationary_covariance():
    cfg = config_from_dict(WindConfig, {"model": "dryden", "sigma2": [1.0, 0.5, 0.3], "mean": [3.0, 0.0, 0.0]})
    f = WindField(cfg, seed=0)
    d = f.turbulence_model
    np.testing.assert_allclose(np.einsum("ij,jk,ik->i", d.C, d.P, d.C), [1.0, 0.5, 0.3], rtol=1e-10)
    for dt in (0.002, 0.01, 0.3):
        Ad, Ld = d.discrete(dt)
        np.testing.assert_allclose(Ad @ d.P @ Ad.T + Ld @ Ld.T, d.P, atol=1e-10)


def test_dryden_scale_lengths_follow_mil_f_8785c():
    cfg = config_from_dict(WindConfig, {"model": "dryden", "dryden": {"altitude": 100 * 0.3048}})
    h = 100.0
    L = cfg.dryden.lengths() / 0.3048
    np.testing.assert_allclose(L, [h / (0.177 + 0.000823 * h) ** 1.2] * 2 + [h])
    low = config_from_dict(WindConfig, {"model": "dryden", "dryden": {"altitude": 0.5}}).dryden.lengths()
    assert low[2] == pytest.approx(10 * 0.3048)  # clamped to the spec's 10 ft


def test_dryden_psd_shape():
    dt, sigma2 = 0.05, 1.0
    cfg = config_from_dict(WindConfig, {"model": "dryden", "sigma2": sigma2,
                                        "dryden": {"airspeed": 5.0, "scale_lengths": [10.0, 10.0, 10.0]}})
    f = WindField(cfg, seed=5)
    x = _series(f, dt, 2 ** 16)
    uvw = x @ f.wind_axes  # world -> wind axes (orthonormal columns)
    np.testing.assert_allclose(uvw.var(0), sigma2, rtol=0.25)
    freqs, G = welch(uvw.T, fs=1 / dt, nperseg=1024)
    S = f.dryden_psd_shape(2 * np.pi * freqs)  # two-sided, per rad/s
    band = (freqs > 0.03) & (freqs < 1.5)
    for i in range(3):
        ratio = G[i, band] / (2 * S[i, band])  # one-sided per Hz = 2 S(2 pi f)
        assert np.median(ratio) == pytest.approx(1.0, rel=0.15), f"axis {i}"
    # the shapes differ: at w = 1/T the first-order u filter is down to 1/2, the v/w filters are back at 1
    T = 2.0
    w0 = 1.0 / T
    Sw = f.dryden_psd_shape(np.array([1e-4, w0]))
    assert Sw[0, 1] / Sw[0, 0] == pytest.approx(0.5, rel=1e-3)
    assert Sw[1, 1] / Sw[1, 0] == pytest.approx(1.0, rel=1e-3)


def test_zones_smooth_edges_and_compiled_matches_numpy():
    zone = WindZone(min=[0, 0, 0], max=[4, 2, 3], velocity=[0, -3, 0], edge=1.0)
    cfg = WindConfig(mean=[1.0, 0.0, 0.0], zones=[zone])
    f = WindField(cfg)
    np.testing.assert_allclose(f.velocity([2, 1, 1.5]), [1, -3, 0])
    np.testing.assert_allclose(f.velocity([2, 2.0, 1.5]), [1, -1.5, 0])  # on the face: half
    np.testing.assert_allclose(f.velocity([2, 2.5, 1.5]), [1, 0, 0])  # edge/2 outside: none
    rng = np.random.default_rng(0)
    zones = zone_array([zone, WindZone(min=[1, -1, 0], max=[6, 1, 2], velocity=[2, 1, 0.5], edge=0.0)])
    out = np.zeros(3)
    for p in rng.uniform(-1, 7, size=(300, 3)):
        _mean_at(p, np.array([1.0, 0.0, 0.0]), zones, out)
        np.testing.assert_allclose(out, [1.0, 0, 0] + zone_weights(p, zones)[0] @ zones[:, 6:9], atol=1e-12)


def test_no_turbulence_and_determinism():
    assert np.all(WindField(WindConfig(sigma2=0.0)).turbulence == 0)
    a, b = WindField(WindConfig(sigma2=1.0), seed=4), WindField(WindConfig(sigma2=1.0), seed=4)
    np.testing.assert_array_equal(_series(a, 0.01, 100), _series(b, 0.01, 100))


def test_wind_config_validation():
    with pytest.raises(ValueError, match="sigma2"):
        config_from_dict(WindConfig, {"sigma2": [1.0, 2.0]})
    with pytest.raises(ValueError, match="tau"):
        config_from_dict(WindConfig, {"tau": 0.0})
    with pytest.raises(ValueError, match="model"):
        config_from_dict(WindConfig, {"model": "von_karman"})
    with pytest.raises(ValueError, match="zones"):
        config_from_dict(WindConfig, {"zones": [{"min": [0, 0, 0], "max": [1, 1], "velocity": [0, 0, 0]}]})
    with pytest.raises(ValueError, match="dt"):
        WindField(WindConfig()).step(-1.0)
