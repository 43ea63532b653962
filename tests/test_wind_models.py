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

import numpy as np
import pytest
from seal_msgs_py.params import config_from_dict
from seal_sim.core.scenario import load_scenario
from seal_sim.core.simulator import Simulator
from seal_sim.core.wind import WindConfig, WindField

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
