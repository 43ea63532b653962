"""Issue 7: headless closed loop (one scenario), the Table I experiment in quick mode, resume and Ray."""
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
    c = s["conditions"][0]
    assert c["wind_mps"] == 6.5 and c["sigma2"] == 1.0
    for m in ("seal", "baseline"):
        for k in ("success_rate", "collisions", "timeouts", "min_clearance_m_p5", "tracking_err_avg_m", "frs_coverage"):
            assert k in c[m]
        assert c[m]["trials"] == 2
    assert c["seal"]["success_rate"] >= c["baseline"]["success_rate"]
    lines = (tmp_path / "planning_trials.jsonl").read_text().splitlines()
    assert len(lines) == 4

    # resume: nothing runs again
    def boom(spec):
        raise AssertionError(f"trial {spec} ran again instead of being resumed")

    monkeypatch.setattr(ep, "run_trial", boom)
    s2 = ep.run(quick=True, out=str(tmp_path), no_plot=True)
    assert s2 == s
    # an interrupted run: drop one record (and leave a torn line): exactly that trial runs again
    (tmp_path / "planning_trials.jsonl").write_text("\n".join(lines[:3]) + '\n{"scenario": "forest_w')
    ran = []
    monkeypatch.setattr(ep, "run_trial", lambda spec: ran.append(spec) or json.loads(lines[3]))
    ep.run(quick=True, out=str(tmp_path), no_plot=True)
    assert len(ran) == 1


def test_planning_trials_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray")
    import experiment_planning as ep

    s = ep.run(trials=1, winds=(3.5,), out=str(tmp_path), backend="ray", jobs=2, no_plot=True)
    c = s["conditions"][0]
    assert c["seal"]["trials"] == 1 and c["baseline"]["trials"] == 1
    recs = [json.loads(x) for x in (tmp_path / "planning_trials.jsonl").read_text().splitlines()]
    assert {r["method"] for r in recs} == {"seal", "baseline"}
