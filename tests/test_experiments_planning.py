"""Headless closed loop (one scenario), the Table I experiment (three methods) in quick mode, resume and Ray."""
import json

import pytest

pytestmark = pytest.mark.slow


def test_run_one_scenario_headless(tmp_path, capsys):
    import experiment_run
    from cli import dispatch

    dispatch("x", {"run": "experiment_run"}, ["run", "default", "--json", "--plot", str(tmp_path / "f.png")])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for k in ("success", "collision", "reached_goal", "time_s", "min_clearance_m", "tracking_err_avg_m",
              "tracking_err_max_m", "frs_coverage", "replans"):
        assert k in out
    assert out["success"] and out["reached_goal"] and not out["collision"]
    assert out["min_clearance_m"] > 0.0 and out["tracking_err_avg_m"] < 0.2
    assert 0.0 <= out["frs_coverage"] <= 1.0
    assert (tmp_path / "f.png").stat().st_size > 10_000
    assert experiment_run.KEYS


def test_quick_planning_experiment_and_resume(tmp_path, monkeypatch):
    import experiment_planning as ep

    s = ep.run(quick=True, out=str(tmp_path), no_plot=True)
    assert s["trials_per_condition"] == 2 and len(s["conditions"]) == 1
    assert s["plant"]["rate_loop"] == "px4_pid"
    c = s["conditions"][0]
    assert c["wind_mps"] == 6.5 and c["sigma2"] == 1.0
    methods = ("seal", "paper_baseline", "fixed_clearance_nmpc")
    for m in methods:
        for k in ("success_rate", "collision_rate", "frs_coverage", "min_clearance_m_p5", "tracking_err_avg_m",
                  "zero_bound_plans", "time_s_avg", "speed_mps_avg", "timeouts"):
            assert k in c[m]
        assert c[m]["trials"] == 2
        assert 0.0 <= c[m]["success_rate"] <= 1.0 and 0.0 <= c[m]["collision_rate"] <= 1.0
    # the observer's bound reaches every plan SEAL makes after it settled
    assert c["seal"]["zero_bound_plans"] == 0 and c["seal"]["plans_after_settled"] > 0
    assert c["paper_baseline"]["zero_bound_plans"] is None  # no observer at all
    assert c["seal"]["success_rate"] == 1.0
    # the fixed-clearance planner assumes zero tracking error: only the FRS planner's radius can cover it
    assert c["seal"]["frs_coverage"] > c["fixed_clearance_nmpc"]["frs_coverage"]
    # the SE3 tracker without a disturbance estimate tracks far worse in 6.5 m/s wind than the NMPC + observer
    assert c["paper_baseline"]["tracking_err_avg_m"] > 3 * c["seal"]["tracking_err_avg_m"]
    lines = (tmp_path / "planning_trials.jsonl").read_text().splitlines()
    assert len(lines) == 6
    assert {json.loads(x)["method"] for x in lines} == set(methods)

    # resume: nothing runs again
    def boom(spec):
        raise AssertionError(f"trial {spec} ran again instead of being resumed")

    monkeypatch.setattr(ep, "run_trial", boom)
    s2 = ep.run(quick=True, out=str(tmp_path), no_plot=True)
    assert s2 == s
    # a subset of methods flies only those; the others are reported from the records already there
    assert ep.run(quick=True, out=str(tmp_path), no_plot=True, methods=("seal",)) == s
    with pytest.raises(ValueError, match="methods"):
        ep.run(quick=True, out=str(tmp_path), no_plot=True, methods=("ego_planner",))
    # an interrupted run: drop one record (and leave a torn line): exactly that trial runs again
    (tmp_path / "planning_trials.jsonl").write_text("\n".join(lines[:5]) + '\n{"scenario": "forest_w')
    ran = []
    monkeypatch.setattr(ep, "run_trial", lambda spec: ran.append(spec) or json.loads(lines[5]))
    ep.run(quick=True, out=str(tmp_path), no_plot=True)
    assert len(ran) == 1


def test_planning_trials_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray")
    import experiment_planning as ep

    s = ep.run(trials=1, winds=(3.5,), out=str(tmp_path), backend="ray", jobs=2, no_plot=True)
    c = s["conditions"][0]
    assert all(c[m]["trials"] == 1 for m in ep.METHODS)
    recs = [json.loads(x) for x in (tmp_path / "planning_trials.jsonl").read_text().splitlines()]
    assert {r["method"] for r in recs} == set(ep.METHODS)
