"""``seal_bench.py all``: which benchmarks it runs, how it judges their targets and what it writes
(the benchmarks themselves run in their own tests and in ``BENCHMARKS.md``)."""

import json

import bench_all
import pytest
import seal_bench


def fake_runner(results: dict):
    def runner(name, args, timeout_s):
        res = results.get(name)
        row = {
            "command": f"python scripts/seal_bench.py {name} --json {' '.join(args)}".strip(),
            "exit_code": 0 if res is not None else 1,
            "wall_s": 1.0,
            "load_avg_before": [1.0, 1.0, 1.0],
            "load_avg_after": [3.0, 2.0, 1.0],
            "result": res,
        }
        if res is None:
            row.update(
                error="exit code 1, no JSON object on the last stdout line", stderr_tail=["boom"]
            )
        return row

    return runner


def test_all_covers_every_benchmark_but_px4_and_each_has_options_text_and_targets():
    names = [n for n in seal_bench.BENCHMARKS if n != "all"]
    assert sorted(bench_all.chosen()) == sorted(n for n in names if n != "px4")
    assert "px4" in bench_all.chosen(with_px4=True)
    for n in names:
        assert n in bench_all.OPTIONS and n in bench_all.MEASURES and n in bench_all.TARGETS, n
    assert bench_all.chosen(only="planner, sim") == ["sim", "planner"]
    with pytest.raises(ValueError, match="--only"):
        bench_all.chosen(only="nope")


def test_targets_are_judged_against_the_values():
    row = {"result": {"solve_ms_p50": 0.5, "solve_ms_p99": 2.5}}
    verdicts = {t["key"]: t["verdict"] for t in bench_all.judge("nmpc", row)}
    assert verdicts["solve_ms_p50"] == "met"
    assert verdicts["solve_ms_p99"] == "not met"
    assert verdicts["speedup_p50"].startswith("not judged")  # key missing
    faults = {"cases": 3, "passed": 2, "collisions": 0, "nan_commands": 0, "summaries_written": 3}
    verdicts = [t["verdict"] for t in bench_all.judge("faults", {"result": faults})]
    assert verdicts[:4] == ["not met", "met", "met", "met"]
    assert verdicts[4].startswith("not judged")  # no per-case results
    soak = {"deaths": 0, "rss_growth_mb_per_min_max": 0.05, "dropped_ticks": 0}
    busy = {"result": soak, "load_avg_before": [5.0, 5, 5], "load_avg_after": [1.0, 1, 1]}
    calm = {"result": soak, "load_avg_before": [1.5, 1, 1], "load_avg_after": [1.0, 1, 1]}
    assert bench_all.judge("soak", busy)[2]["verdict"].startswith("not judged: holds at load <= 2")
    assert bench_all.judge("soak", calm)[2]["verdict"] == "met"
    assert all(
        t["verdict"].startswith("not judged") for t in bench_all.judge("graph", {"result": None})
    )


def test_report_and_markdown(tmp_path):
    results = {
        "sim": {"real_time_factor": 150.0, "plant_hz": 500.0},
        "observer": {"update_us_p50": 5.0, "update_us_p99": 12.0},
        "planner": None,
    }
    out = tmp_path / "B.md"
    rep = bench_all.run(
        quick=True, only="sim,observer,planner", markdown=str(out), runner=fake_runner(results)
    )
    assert list(rep["benchmarks"]) == ["sim", "observer", "planner"]
    assert rep["benchmarks"]["sim"]["targets"][0]["verdict"] == "not met"
    assert rep["markdown"] == str(out)
    json.dumps(rep)  # the --json line
    md = out.read_text()
    assert md.startswith("# Benchmarks")
    for text in (
        "* Date:",
        "* Machine:",
        "logical CPUs",
        "* Load average",
        "* Commit:",
        "## `sim`",
        "python scripts/seal_bench.py sim --json --seconds 20",
        "real-time factor >= 200",
        "`real_time_factor` = 150",
        "not met",
        '"update_us_p99": 12.0',
        "No target",
        "before 1 / 1 / 1, after 3 / 2 / 1",
        "**Failed**",
        "boom",
        "## `px4`",
        "seal_bench.py px4 --json",
        "max tilt < 35 deg",
    ):
        assert text in md, text
    assert rep["machine"]["logical_cpus"] >= 1
    assert "cpu_model" in rep["machine"]


def test_run_one_runs_a_benchmark_process_and_reports_bad_input():
    ok = bench_all.run_one("observer", ["--plot", "", "--samples", "20"], timeout_s=300.0)
    assert ok["exit_code"] == 0 and ok["result"]["samples"] == 20
    assert ok["command"] == "python scripts/seal_bench.py observer --json --plot '' --samples 20"
    assert len(ok["load_avg_before"]) == 3
    bad = bench_all.run_one("observer", ["--plot", "", "--samples", "1"], timeout_s=300.0)
    assert bad["exit_code"] == 2 and bad["result"] is None
    assert any("samples must be >= 10" in line for line in bad["stderr_tail"])


def test_bad_timeout_is_a_value_error():
    with pytest.raises(ValueError, match="--timeout-s"):
        bench_all.run(only="sim", timeout_s=0.0, runner=fake_runner({}))


def test_update_keeps_the_sections_not_run_and_replaces_the_ones_run(tmp_path):
    out = tmp_path / "B.md"
    first = {"sim": {"real_time_factor": 300.0}, "observer": {"update_us_p50": 5.0}}
    bench_all.run(only="sim,observer", markdown=str(out), runner=fake_runner(first))
    report = bench_all.read_report(out)
    assert list(report["benchmarks"]) == ["sim", "observer"]
    assert report["benchmarks"]["sim"]["result"]["real_time_factor"] == 300.0
    px4 = {
        "flights": 5,
        "succeeded": 5,
        "landed_disarmed": 5,
        "tracking_err_avg_m": 0.2,
        "cmd_rate_hz_p50": 98.0,
        "commands_at_limit_pct": 0.0,
        "max_tilt_deg": 30.0,
    }
    again = {"observer": {"update_us_p50": 7.0}, "px4": px4}
    bench_all.run(only="observer,px4", markdown=str(out), update=True, runner=fake_runner(again))
    md = out.read_text()
    report = bench_all.read_report(out)
    assert list(report["benchmarks"]) == ["sim", "observer", "px4"]  # ORDER, not run order
    assert report["benchmarks"]["sim"]["result"]["real_time_factor"] == 300.0  # kept
    assert report["benchmarks"]["observer"]["result"]["update_us_p50"] == 7.0  # replaced
    assert report["merged_from"]
    assert "sections not run then are kept" in md
    assert "`tracking_err_avg_m` = 0.2 | not met" in md
    assert "Not part of this run" not in md  # px4 ran: its how-to is replaced by the numbers
    # without --update the file holds only what ran
    bench_all.run(only="observer", markdown=str(out), runner=fake_runner(again))
    assert list(bench_all.read_report(out)["benchmarks"]) == ["observer"]


def test_read_report_of_a_file_without_one():
    from pathlib import Path

    assert bench_all.read_report(Path("/nonexistent/B.md")) is None
    assert bench_all.read_report(Path(__file__)) is None


def test_faults_target_every_fault_injected_and_rerender(tmp_path):
    faults = {
        "cases": 2,
        "passed": 2,
        "collisions": 0,
        "nan_commands": 0,
        "summaries_written": 2,
        "results": {
            "a": {"injected": "SIGKILL x"},
            "b": {"injected": "not injected (the flight never started)"},
        },
    }
    last = bench_all.judge("faults", {"result": faults})[-1]
    assert last["verdict"] == "not met" and last["value"] == "1 of 2 (not: b)"
    out = tmp_path / "B.md"
    bench_all.run(only="faults", markdown=str(out), runner=fake_runner({"faults": faults}))
    report = bench_all.read_report(out)
    report["benchmarks"]["faults"]["targets"] = []  # as written before a target existed
    out.write_text(bench_all.to_markdown(report))
    assert "1 of 2 (not: b)" not in out.read_text()
    again = bench_all.run(markdown=str(out), render=True)
    assert again["benchmarks"]["faults"]["targets"][-1]["verdict"] == "not met"
    assert "1 of 2 (not: b)" in out.read_text()
    with pytest.raises(ValueError, match="no embedded report"):
        bench_all.run(markdown=str(tmp_path / "none.md"), render=True)
