"""scripts/bench_observer.py: run() headless and the seal_bench.py dispatcher's JSON last line."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_bench_run_headless(tmp_path):
    import bench_observer

    res = bench_observer.run(samples=300, jitter=0.1, plot=str(tmp_path / "b.png"))
    assert {"update_us_p50", "update_us_p99"} <= set(res)
    assert 0 < res["update_us_p50"] <= res["update_us_p99"]
    assert (tmp_path / "b.png").stat().st_size > 1000


def test_bench_cli_prints_json_last_line():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "seal_bench.py"), "observer", "--json", "--samples", "200",
                          "--plot", ""], capture_output=True, text=True, timeout=300, check=True).stdout
    res = json.loads(out.strip().splitlines()[-1])
    assert res["update_us_p50"] > 0 and res["update_us_p99"] >= res["update_us_p50"]
