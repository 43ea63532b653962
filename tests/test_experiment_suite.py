"""The scenario suite: every scene has an expectation, the classification rules, and the quick
suite (every scene x SEAL / baseline, seed 0, lockstep) gives what each scene expects."""
import json

import experiment_suite as es
import pytest


def test_every_scene_has_an_expectation_and_loads_or_is_a_load_error():
    from seal_sim.core.scenario import load_scenario

    exp = es.load_expected()
    assert len(exp) >= 12
    for name, e in exp.items():
        if e["expect"] == "load_error":
            with pytest.raises(ValueError, match=name):
                load_scenario(es.SUITE_DIR / f"{name}.yaml")
        else:
            assert load_scenario(es.SUITE_DIR / f"{name}.yaml").goals


def test_classify():
    base = {"success": False, "collision": False, "time_s": 1.0, "reason": "no_path"}
    clean = {"expect": "fail_clean", "reason": "no_path", "max_time_s": 2.0}
    assert es.classify(base, clean) == ("fail_clean", True)
    assert es.classify({**base, "time_s": 3.0}, clean) == ("fail_clean", False)  # too slow to give up
    assert es.classify({**base, "collision": True}, clean) == ("collision", False)
    assert es.classify({**base, "reason": "time_limit (emergency stop ...)"}, {"expect": "success"}) == ("timeout", False)
    assert es.classify({**base, "success": True, "reason": "goal_reached"}, {"expect": "success"}) == ("success", True)
    assert es.classify({**base, "load_error": "bad"}, {"expect": "load_error"}) == ("load_error", True)


@pytest.mark.slow
def test_quick_suite_is_as_expected(tmp_path):
    s = es.run(quick=True, jobs=2, out=str(tmp_path))
    n = len(es.load_expected())
    assert s["scenes"] == n and s["runs"] == 2 * n
    assert s["as_expected"] == s["runs"], (tmp_path / "suite_runs.jsonl").read_text()
    assert s["collisions"] == 0
    assert s["seal_success_feasible"] == 1.0 and s["baseline_success_feasible"] == 1.0
    assert s["seal_time_ratio_to_baseline_p50"] <= 1.3
    assert (tmp_path / "suite.png").stat().st_size > 10_000
    runs = json.loads((tmp_path / "suite.json").read_text())["runs"]
    unreachable = [r for r in runs if r["scene"] == "unreachable"]
    assert all(r["reason"] == "no_path" and r["time_s"] <= 2.0 for r in unreachable)
