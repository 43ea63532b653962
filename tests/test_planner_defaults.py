"""One home per setting: the FRS reads the tracking weights and the flatness iterations from the
controller's config, durations are seconds, and keys that moved say where they went."""
import numpy as np
import pytest
import yaml
from seal_controller.core.config import default_config_path, load_nmpc_config
from seal_msgs_py.vehicle import load_vehicle
from seal_planner.core.config import load_planner_config
from seal_planner.core.optimizer import Planner
from seal_planner.core.reachable_set import ReachableSet, load_tracking_model

VP = load_vehicle()


def _controller_yaml(tmp_path, edit):
    data = yaml.safe_load(default_config_path().read_text())
    edit(data["/controller_node"]["ros__parameters"]["nmpc"])
    path = tmp_path / "controller.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_frs_takes_the_controllers_weights_and_flatness_iterations():
    nmpc = load_nmpc_config()
    tm = load_tracking_model()
    w = tm.nmpc.weights
    assert (w.position, w.velocity, w.attitude, w.thrust, w.rates) == (
        nmpc.weights.position, nmpc.weights.velocity, nmpc.weights.attitude, nmpc.weights.thrust, nmpc.weights.rates)
    assert tm.nmpc.flatness_iterations == nmpc.flatness_iterations


def test_a_controller_file_with_other_weights_changes_the_frs(tmp_path):
    def stiffer(nmpc):
        nmpc["weights"]["position"] = [240.0, 240.0, 320.0]
        nmpc["flatness_iterations"] = 4

    path = _controller_yaml(tmp_path, stiffer)
    cfg = load_planner_config(overrides={"controller_config": str(path)})
    base = ReachableSet(cfg.frs_config(), VP, load_tracking_model())
    other = ReachableSet(cfg.frs_config(), VP, load_tracking_model(path))
    assert other.tracking.nmpc.flatness_iterations == 4
    assert not np.allclose(base.gain, other.gain)
    planner = Planner(cfg, VP)
    assert np.array_equal(planner.frs.gain, other.gain)


def test_a_controller_file_without_the_weights_is_an_error_not_a_copy(tmp_path):
    path = _controller_yaml(tmp_path, lambda nmpc: nmpc["weights"].pop("thrust"))
    with pytest.raises(ValueError, match=r"nmpc\.weights\.thrust.*missing"):
        load_tracking_model(path)
    path = _controller_yaml(tmp_path, lambda nmpc: nmpc["weights"].update(velocity=[1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="x and y weights must be equal"):
        load_tracking_model(path)


@pytest.mark.parametrize("over, match", [
    ({"astar": {"time_budget_ms": 100.0}}, r"astar\.time_budget_ms.*time_budget' in seconds"),
    ({"reachable_set": {"weight_position": [60.0, 60.0, 80.0]}}, r"reachable_set\.weight_position.*controller_config"),
])
def test_moved_keys_say_where_they_went(tmp_path, over, match):
    with pytest.raises(ValueError, match=match):
        load_planner_config(overrides=over)
    path = tmp_path / "planner.yaml"
    path.write_text(yaml.safe_dump({"/planner_node": {"ros__parameters": over}}))
    with pytest.raises(ValueError, match=match):
        load_planner_config(path)


def test_astar_budget_is_in_seconds():
    cfg = load_planner_config()
    assert cfg.astar.time_budget == pytest.approx(0.1) and cfg.time_budget == pytest.approx(0.08)


def test_the_shipped_planner_yaml_sets_what_the_dataclasses_default_to():
    """One value per setting: a planner built without the YAML (PlannerConfig()) is the shipped planner."""
    from seal_msgs_py.params import flatten, to_dict
    from seal_planner.core.config import PlannerConfig

    defaults, shipped = flatten(to_dict(PlannerConfig())), flatten(to_dict(load_planner_config()))
    assert {k: (v, shipped.get(k)) for k, v in defaults.items() if v != shipped.get(k)} == {}
