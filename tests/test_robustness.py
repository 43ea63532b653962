"""The quick robustness experiment (scripts/experiment_robustness.py): SEAL never diverges; JSONL resume; summary keys."""
from __future__ import annotations

import json

import pytest


@pytest.mark.slow
def test_quick_robustness_seal_does_not_diverge(tmp_path):
    import experiment_robustness as er

    s = er.run(quick=True, out=str(tmp_path), no_plot=False)
    assert set(s) == {"cells", "seal", "se3", "seal_no_observer", "seal_better_than_se3_windy_cells", "windy_cells"}
    assert s["cells"] == 4 and s["windy_cells"] == 2
    for ctrl in ("seal", "se3", "seal_no_observer"):
        assert set(s[ctrl]) == {"diverged", "avg_err_m_max_at_5", "avg_err_m_at_0_max"}
    assert s["seal"]["diverged"] == 0
    assert s["seal"]["avg_err_m_max_at_5"] < 0.05
    assert s["seal_better_than_se3_windy_cells"] == 2
    lines = (tmp_path / "robustness_runs.jsonl").read_text().splitlines()
    assert len(lines) == 12 and all(json.loads(x)["plant"] in er.QUICK_PLANTS for x in lines)
    assert (tmp_path / "robustness.png").stat().st_size > 10_000
    # a rerun resumes: nothing flies again, the same summary
    assert er.run(quick=True, out=str(tmp_path), no_plot=True) == s
    assert len((tmp_path / "robustness_runs.jsonl").read_text().splitlines()) == 12


def test_plant_grid_and_bad_plant_names(tmp_path):
    import experiment_robustness as er

    grid = er.plant_grid()
    assert len(grid) == 13 and grid["first_order"] == {}
    assert grid["px4_r150_m50"] == {"rate_loop": "px4_pid", "rate_response": 0.15, "motor_tau": 0.05}
    assert grid["px4_r100_m50_mass_scale_0.8"]["mass_scale"] == 0.8
    with pytest.raises(ValueError, match="unknown plant"):
        er.run(plants="first_order,warp_drive", out=str(tmp_path))
