"""seal_sim scenarios: shipped files load, overrides, malformed files give clear errors."""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from seal_sim.core.obstacles import signed_distance
from seal_sim.core.scenario import load_scenario, scenario_path


@pytest.mark.parametrize("name", ["default", "forest_wind", "figure8"])
def test_shipped_scenarios_load_with_free_start_and_goals(name):
    sc = load_scenario(name)
    assert scenario_path(name).name == f"{name}.yaml"
    arr = sc.arrays()
    r = sc.plant_params.vehicle.radius
    assert signed_distance(sc.start.position, arr, 0.0)[0] > r
    for g in sc.goals:
        assert signed_distance(g, arr, 0.0)[0] > r


def test_default_scene_content():
    sc = load_scenario("default")
    assert len(sc.obstacles.moving) == 1 and len(sc.wind.zones) == 1
    zone = sc.wind.zones[0]
    assert zone.velocity[1] < 0  # pushes toward the -y obstacles
    dist = np.linalg.norm(np.subtract(sc.goals[-1], sc.start.position))
    assert 15.0 < dist < 40.0  # a 2 m/s-class flight of ~10-20 s


def test_forest_wind_covers_the_map_along_y_and_overrides():
    sc = load_scenario("forest_wind")
    assert sc.wind.mean[0] == 0 and sc.wind.mean[1] > 0 and not sc.wind.zones
    assert len(sc.static_boxes) >= 3 and len(sc.static_cylinders) >= 5
    sc2 = load_scenario("forest_wind", {"wind.mean": [0, 6.5, 0], "seed": 9})
    assert sc2.wind.mean == [0, 6.5, 0] and sc2.seed == 9
    assert [b.min for b in sc2.static_boxes] == [b.min for b in sc.static_boxes]  # same map
    sc3 = load_scenario("forest_wind", {"obstacles.random.seed": 2})
    assert [c.center for c in sc3.static_cylinders] != [c.center for c in sc.static_cylinders]
    sc4 = load_scenario("figure8", {"wind": {"mean": [0, 5.0, 0], "sigma2": 1.0}})
    assert sc4.wind.mean == [0, 5.0, 0] and sc4.wind.sigma2 == [1.0, 1.0, 1.0]


BASE = {"map": {"min": [0, 0, 0], "max": [10, 10, 4]}, "start": {"position": [1, 1, 1]}, "goals": [[9, 9, 1]]}


def _write(tmp_path, data, text=None):
    p = tmp_path / "s.yaml"
    p.write_text(text if text is not None else yaml.safe_dump(data))
    return p


def _merge(extra):
    d = yaml.safe_load(yaml.safe_dump(BASE))
    d.update(extra)
    return d


@pytest.mark.parametrize("extra, match", [
    ({"bogus": 1}, "bogus"),
    ({"time_limit": -1.0}, "time_limit"),
    ({"time_limit": float("nan")}, "time_limit"),
    ({"seed": 1.5}, "seed"),
    ({"wind": {"mean": [0, 1]}}, "wind.mean"),
    ({"wind": {"sigma2": "big"}}, "sigma2"),
    ({"wind": {"model": "vonkarman"}}, "model"),
    ({"goals": [[9, 9]]}, "goals"),
    ({"goals": [[20, 5, 1]]}, "goals\\[0\\].*outside the map"),
    ({"start": {"position": [5, 5, 1]}, "obstacles": {"boxes": [{"min": [4, 4, 0], "max": [6, 6, 3]}]}}, "start.position.*box"),
    ({"obstacles": {"cylinders": [{"center": [9, 9], "radius": 0.5}]}}, "goals\\[0\\].*cylinder"),
    ({"obstacles": {"cylinders": [{"center": [9, 9], "radius": -0.5}]}}, "radius"),
    ({"obstacles": {"moving": [{"waypoints": [[1, 1]], "speed": 1.0, "radius": 0.3}]}}, "waypoints"),
    ({"map": {"min": [0, 0, 0], "max": [10, -1, 4]}}, "map"),
    ({"plant_overrides": {"rate_hz": 10.0}}, "rate_hz"),
    ({"vehicle": "missing_vehicle.yaml"}, "missing_vehicle"),
])
def test_malformed_scenarios_name_the_problem(tmp_path, extra, match):
    with pytest.raises(ValueError, match=match):
        load_scenario(_write(tmp_path, _merge(extra)))


def test_missing_required_and_malformed_yaml(tmp_path):
    with pytest.raises(ValueError, match="map.*missing"):
        load_scenario(_write(tmp_path, {"start": {"position": [1, 1, 1]}}))
    with pytest.raises(ValueError, match="malformed YAML"):
        load_scenario(_write(tmp_path, None, text="map: {min: [0, 0, 0]\n  bad"))
    with pytest.raises(ValueError, match="no scenario 'nope'.*default"):
        load_scenario("nope")


def test_minimal_scenario_defaults(tmp_path):
    sc = load_scenario(_write(tmp_path, BASE))
    assert sc.time_limit == 60.0 and sc.goal_tolerance == 0.5 and sc.wind.model == "gauss_markov"
    assert sc.wind.sigma2 == [0.0, 0.0, 0.0] and sc.stop_on_collision
