"""The NMPC benchmark runs headless and prints its JSON keys (timing targets are checked in the benchmark, not here)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_bench_nmpc_quick_json():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "seal_bench.py"), "nmpc", "--quick", "--peer-ticks", "30", "--json"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("solver", "horizon", "dt", "solve_ms_p50", "solve_ms_p99", "solve_ms_max", "peer", "speedup_p50"):
        assert key in res, key
    assert res["horizon"] == 20 and res["dt"] == pytest.approx(0.05)
    assert {"name", "solve_ms_p50", "solve_ms_p99"} <= set(res["peer"])
    assert res["samples"] >= 900 and res["status_counts"] == {"ok": res["samples"] + 5}
    assert 0.0 < res["solve_ms_p50"] <= res["solve_ms_p99"] <= res["solve_ms_max"]
    # the peer solves the same problem: it flies the same path (identical tracking error to 1 mm)
    assert res["peer"]["tracking_avg_m_first_ticks"] == pytest.approx(res["peer"]["rti_tracking_avg_m_same_ticks"], abs=1e-3)
    assert res["speedup_p50"] > 2.0  # RTI vs full IPOPT solves: a large margin even on a loaded machine
