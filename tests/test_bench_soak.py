"""The soak benchmark's parts (the full run is a benchmark, not a test): the legs scenario, the
RSS slope and the process tree."""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))

import bench_soak  # noqa: E402
import live_graph  # noqa: E402


def test_soak_scenario_alternates_start_and_goal_and_loads(tmp_path):
    from seal_sim.core.scenario import load_scenario

    sc = load_scenario(bench_soak._soak_scenario(2.0, tmp_path))
    assert len(sc.goals) >= 2 * 60 / bench_soak.LEG_S
    assert sc.time_limit == pytest.approx(120.0)
    assert sc.arrays().moving.shape[0] == 0  # no moving column
    g = [tuple(x) for x in sc.goals]
    assert g[0] != g[1] and g[0] == g[2]


def test_rss_slope_ignores_the_start_up_and_fits_the_growth():
    samples = [(0.0, 100_000.0)] + [(60.0 * k, 200_000.0 + 1024.0 * 0.5 * k) for k in range(1, 8)]
    assert bench_soak._slope_mb_per_min(samples, skip_s=60.0) == pytest.approx(0.5)
    assert bench_soak._slope_mb_per_min(samples[:2], skip_s=60.0) is None


def test_process_tree_finds_this_process():
    tree = live_graph.process_tree(os.getpid())
    assert os.getpid() in tree
    assert live_graph.rss_kb(os.getpid()) > 0


def test_bad_options_are_value_errors():
    with pytest.raises(ValueError, match="--minutes"):
        bench_soak.run(minutes=0.0)
    with pytest.raises(ValueError, match="--sample-s"):
        bench_soak.run(minutes=1.0, sample_s=0.1)
