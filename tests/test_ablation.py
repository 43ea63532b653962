"""The quick NMPC ablation runs end to end and the observer lowers the tracking error in every condition."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_quick_ablation_observer_lowers_error(tmp_path, capsys):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "seal_experiment.py"), "ablation", "--quick", "--json",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert [c["wind_mps"] for c in res["conditions"]] == [1.5, 3.0, 5.0]
    for c in res["conditions"]:
        w, wo = c["with_observer"], c["without_observer"]
        assert 0.0 <= w["min_m"] <= w["avg_m"] <= w["max_m"]
        assert w["avg_m"] < wo["avg_m"], c
        assert c["reduction_pct"] > 22.9  # the paper's average reduction
    assert res["conditions"][-1]["with_observer"]["avg_m"] <= 0.10
    assert res["avg_reduction_pct"] > 22.9
    assert "[ablation" in r.stderr  # progress
    assert "reduction" in r.stdout  # the table
    for name in ("fig4_xy.png", "fig5_box.png", "ablation.json"):
        assert (tmp_path / name).stat().st_size > 1000
    # an interrupted experiment resumes from the cached runs (here: all of them) with the same result
    assert len(list((tmp_path / "runs").glob("*.npz"))) == 6
    from experiment_ablation import run

    again = run(quick=True, out=str(tmp_path), plot=False)
    assert "resumed" in capsys.readouterr().err
    assert again["avg_reduction_pct"] == pytest.approx(res["avg_reduction_pct"])
