"""bench_sim runs headless and reports its JSON keys (plant_hz, real_time_factor, steps_per_s); the scene plot is written."""
from __future__ import annotations

import bench_sim


def test_bench_sim_reports_the_issue_keys(tmp_path):
    out = bench_sim.run(seconds=0.5, repeats=1, cylinders=20, plot=str(tmp_path / "scene.png"))
    assert out["plant_hz"] == 500
    assert out["real_time_factor"] > 1 and out["steps_per_s"] > 100
    assert out["substeps_per_tick"] == 5 and out["n_obstacles"] >= 20
    assert (tmp_path / "scene.png").stat().st_size > 10_000
