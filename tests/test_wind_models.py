"""Turbulence models behind one protocol: golden samples and the contract every registered model keeps.

* Golden: the wind of shipped scenarios (and of the default scenario's simulator with seed 0) gives
  exactly the samples recorded before the models became classes (sha256 of the float64 bytes of
  turbulence and point velocities over a mixed-dt run, resets included).
* Contract (parametrised over :data:`seal_sim.core.wind.TURBULENCE_MODELS`): the same seed gives
  the same series, another seed another one; every sample is finite; over a long run the mean is
  zero and the per-axis variance is the model's documented stationary variance (``sigma2``; 0 for
  ``none``) within a tolerance from the effective sample size; ``reset()`` restarts the same
  series, ``reset(seed)`` reseeds it; a bad dt is refused.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from seal_msgs_py.params import config_from_dict
from seal_sim.core.scenario import load_scenario
from seal_sim.core.simulator import Simulator
from seal_sim.core.wind import TURBULENCE_MODELS, Turbulence, WindConfig, WindField, register_turbulence

DTS = [0.01] * 3000 + [0.002, 0.25, 0.01, 0.05] * 50


def _golden_samples(field: WindField, seed: int) -> np.ndarray:
    out = [field.turbulence, field.velocity(np.array([12.0, -2.0, 1.2]))]
    for k, dt in enumerate(DTS):
        field.step(dt)
        out += [field.turbulence, field.velocity(np.array([0.01 * k, -2.0, 1.2]))]
    field.reset()
    out.append(field.turbulence)
    field.reset(seed=seed + 1)
    out.append(field.turbulence)
    return np.concatenate(out)


def _digest(x: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(x, dtype=np.float64).tobytes()).hexdigest()


GOLDEN = {  # recorded with the string-dispatch WindField (numpy 2.4.6)
    "default": "87891c58b14262d67c1a2bcc3d107ef75f783172db377e73f9d039ef99693d39",
    "forest_wind": "dfd69009818c1a8fbeaf7dac2310bdc62b142d9ecd3b32055194c7ce09402b1c",
    "none": "a7741d93dc61354de7f3edb637884b7c6f754364fcc0ad9840968f66f013640b",
    "zero_sigma": "a43fb85339508d5aceb928e5214ac185f9d73dac72f31d7b297a26079c12a030",
}


def _golden_config(name: str) -> WindConfig:
    if name in ("default", "forest_wind"):
        return load_scenario(name).wind
    if name == "none":
        return config_from_dict(WindConfig, {"model": "none", "sigma2": 1.0, "mean": [1.0, 0.0, 0.0]})
    return config_from_dict(WindConfig, {"sigma2": 0.0, "mean": [0.0, 2.0, 0.0]})


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_samples_are_bit_identical(name):
    assert _digest(_golden_samples(WindField(_golden_config(name), seed=0), 0)) == GOLDEN[name]


def test_default_scenario_simulator_wind_seed0_is_bit_identical():
    sim = Simulator(load_scenario("default"), seed=0)
    x = _golden_samples(sim.wind, sim.wind.seed)
    assert _digest(x) == "897d00c7d0df93aeaf2de969fa379e2bcd6776b44e8ea8e6a63e2832736c5bb7"


DRYDEN = [-0.22536221357274036, -0.05619741598267605, 0.3020654567203391, 1.3278019643181795, 0.7040903833036891,
          1.456508047816661, -0.22536221357274036, 0.17200138540996854, 0.576829014043906, 0.07256368888956916]


def test_dryden_golden_samples():
    """Dryden goes through LAPACK (expm, eigh, Cholesky): compared to 1e-12, not bit for bit."""
    cfg = config_from_dict(WindConfig, {"model": "dryden", "sigma2": [1.0, 0.5, 0.3], "mean": [3.0, 1.0, 0.0]})
    x = _golden_samples(WindField(cfg, seed=0), 0)
    np.testing.assert_allclose(x[[5, 6, 7, 600, 6001, 12000, -4, -3, -2, -1]], DRYDEN, rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------------------- contract

def _config(model: str) -> WindConfig:
    """Turbulence of every kind a model reads, correlation times ~0.5 s, a mean wind off the axes."""
    return config_from_dict(WindConfig, {"model": model, "mean": [2.0, 1.0, 0.0], "sigma2": [0.8, 0.3, 0.5],
                                         "tau": [0.5, 0.3, 0.4],
                                         "dryden": {"airspeed": 5.0, "scale_lengths": [2.5, 2.0, 1.5]}})


def _run(field: WindField, dts) -> np.ndarray:
    out = np.empty((len(dts), 3))
    for k, dt in enumerate(dts):
        field.step(dt)
        out[k] = field.turbulence
    return out


MIXED = [0.01, 0.003, 0.2, 0.05] * 100


@pytest.mark.parametrize("model", sorted(TURBULENCE_MODELS))
def test_contract_reproducible_per_seed_and_finite(model):
    a, b, c = (WindField(_config(model), seed=s) for s in (3, 3, 4))
    assert isinstance(a.turbulence_model, TURBULENCE_MODELS[model]) and a.model == model
    xa, xb, xc = _run(a, MIXED), _run(b, MIXED), _run(c, MIXED)
    np.testing.assert_array_equal(xa, xb)
    assert np.all(np.isfinite(xa)) and np.all(np.isfinite(xc))
    cov = a.turbulence_model.stationary_covariance()
    assert cov.shape == (3, 3) and np.allclose(cov, cov.T)
    if np.trace(cov) > 0:
        assert not np.array_equal(xa, xc)
    else:
        assert np.all(xa == 0) and np.all(xc == 0)
    np.testing.assert_array_equal(a.velocity(np.zeros(3)), a.mean + a.turbulence)  # no zones: mean + turbulence


@pytest.mark.parametrize("model", sorted(TURBULENCE_MODELS))
def test_contract_long_run_mean_and_variance(model):
    f = WindField(_config(model), seed=1)
    cov = f.turbulence_model.stationary_covariance()
    dt, n = 0.05, 40000
    x = _run(f, [dt] * n)
    if np.trace(cov) == 0:
        assert np.all(x == 0)
        return
    ess = n * dt / (2.0 * f.turbulence_model.time_scale())  # effective sample size of a correlated series
    sd = np.sqrt(np.diag(cov))
    assert np.all(np.abs(x.mean(0)) < 5 * sd / math.sqrt(ess)), x.mean(0)
    tol = 5 * math.sqrt(2 / ess)
    np.testing.assert_allclose(np.diag(np.cov(x.T)), np.diag(cov), rtol=tol)
    np.testing.assert_allclose(np.cov(x.T), cov, atol=tol * np.max(np.diag(cov)))


@pytest.mark.parametrize("model", sorted(TURBULENCE_MODELS))
def test_contract_reset_semantics(model):
    f = WindField(_config(model), seed=7)
    first = _run(f, MIXED)
    f.reset()  # same seed: the same history again
    np.testing.assert_array_equal(_run(f, MIXED), first)
    f.reset(seed=9)  # reseeded: the history of a fresh field with that seed
    np.testing.assert_array_equal(_run(f, MIXED), _run(WindField(_config(model), seed=9), MIXED))
    assert f.seed == 9 and f.t == pytest.approx(sum(MIXED))
    # started from the stationary law: across seeds the value at t = 0 already has the stationary covariance
    cov = f.turbulence_model.stationary_covariance()
    w = np.empty((1500, 3))
    for s in range(w.shape[0]):
        f.reset(seed=s)
        w[s] = f.turbulence
    if np.trace(cov) == 0:
        assert np.all(w == 0)
    else:
        np.testing.assert_allclose(np.diag(np.cov(w.T)), np.diag(cov), rtol=5 * math.sqrt(2 / w.shape[0]))
    for bad in (0.0, -0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt"):
            f.step(bad)


def test_registry_is_what_the_scenario_loader_accepts(monkeypatch):
    """A model registered by name is selectable from a scenario; an unregistered name is a field error."""

    class Sine(Turbulence):
        """A test model: a deterministic sine of amplitude 1 on world x (not held to the contract)."""

        name = "test_sine"

        def reset(self, rng):
            self.t = 0.0
            self.turbulence = np.zeros(3)

        def step(self, dt, normals, mean, base):
            self.t += dt
            self.turbulence = np.array([math.sin(self.t), 0.0, 0.0])
            base[:] = mean + self.turbulence

        def stationary_covariance(self):
            return np.diag([0.5, 0.0, 0.0])

        def time_scale(self):
            return 1.0

    with pytest.raises(ValueError, match="wind.model.*not one of"):
        load_scenario("default", {"wind.model": "test_sine"})
    monkeypatch.setitem(TURBULENCE_MODELS, "test_sine", Sine)
    sim = Simulator(load_scenario("default", {"wind.model": "test_sine", "wind.sigma2": 1.0}), seed=0)
    assert isinstance(sim.wind.turbulence_model, Sine)
    sim.wind.step(0.5)
    assert sim.wind.turbulence[0] == pytest.approx(math.sin(0.5))
    with pytest.raises(ValueError, match="already registered"):
        register_turbulence(Sine)
    assert set(TURBULENCE_MODELS) >= {"none", "gauss_markov", "dryden"}
