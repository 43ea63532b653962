"""Bad input gets a clear ValueError naming the file and field (never a traceback, a hang or a
silently accepted nonsense value): the loader, the scenario schema, the CLI, node parameters
and the core entry points."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from seal_msgs_py.params import MAX_FILE_BYTES, read_yaml
from seal_msgs_py.types import Disturbance, State, Trajectory
from seal_sim.core.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def write(tmp_path, text, name="cfg.yaml", mode="w"):
    p = tmp_path / name
    (p.write_bytes if mode == "wb" else p.write_text)(text)
    return p


# ------------------------------------------------------------------ the YAML loader
def test_invalid_utf8_names_the_file(tmp_path):
    p = write(tmp_path, b"name: \xff\xfe\n", mode="wb")
    with pytest.raises(ValueError, match=r"cfg\.yaml: not UTF-8 text \(byte 6"):
        read_yaml(p)


def test_deep_nesting_is_refused_with_the_file_name(tmp_path):
    p = write(tmp_path, "a: " + "[" * 20000 + "]" * 20000 + "\n")
    with pytest.raises(ValueError, match=r"cfg\.yaml: malformed YAML: nested deeper than 64"):
        read_yaml(p)
    p = write(tmp_path, "a:\n" + "".join("  " * (i + 1) + f"k{i}:\n" for i in range(80)) + "  " * 82 + "v: 1\n", "block.yaml")
    with pytest.raises(ValueError, match="nested deeper"):
        read_yaml(p)


def test_duplicate_keys_are_refused(tmp_path):
    p = write(tmp_path, "seed: 1\ntime_limit: 5.0\nseed: 2\n")
    with pytest.raises(ValueError, match=r"line 3, column 1: duplicate key 'seed' \(first on line 1\)"):
        read_yaml(p)
    with pytest.raises(ValueError, match="duplicate key 'x'"):
        read_yaml(write(tmp_path, "a:\n  b: {x: 1, x: 2}\n", "nested.yaml"))
    # a YAML merge key may be overridden (that is what '<<' is for)
    assert read_yaml(write(tmp_path, "base: &b {x: 1, y: 2}\nc:\n  <<: *b\n  x: 3\n", "merge.yaml"))["c"] == {"x": 3, "y": 2}


def test_error_messages_are_one_line(tmp_path):
    with pytest.raises(ValueError) as e:
        read_yaml(write(tmp_path, "a: [1, 2\n"))
    assert "\n" not in str(e.value) and "malformed YAML: line 2" in str(e.value)


def test_non_regular_files_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "plant.yaml"
    os.mkfifo(fifo)  # opening it for reading would block until a writer appears
    with pytest.raises(ValueError, match="plant.yaml: not a regular file"):
        read_yaml(fifo)
    with pytest.raises(ValueError, match="/dev/zero: not a regular file"):
        read_yaml("/dev/zero")
    with pytest.raises(ValueError, match="not a regular file"):
        read_yaml(tmp_path)
    with pytest.raises(ValueError, match="cannot read"):
        read_yaml(tmp_path / "missing.yaml")


def test_file_size_is_bounded(tmp_path):
    p = write(tmp_path, "a: 1\n" + "#" * (MAX_FILE_BYTES + 10) + "\n")
    with pytest.raises(ValueError, match="larger than the limit"):
        read_yaml(p)


def test_scenario_vehicle_dev_zero_and_plant_fifo(tmp_path):
    fifo = tmp_path / "plant_fifo.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"plant/vehicle: /dev/zero: not a regular file"):
        load_scenario("default", overrides={"vehicle": "/dev/zero"})
    with pytest.raises(ValueError, match=r"plant/vehicle: .*plant_fifo.yaml: not a regular file"):
        load_scenario("default", overrides={"plant": str(fifo)})


@pytest.mark.parametrize("over, match", [
    ({"seed": 10 ** 400}, r"field 'seed': 10000000000000000000\.\.\.\(401 characters\) is above the maximum"),
    ({"time_limit": 10 ** 400}, r"field 'time_limit': 10000.*\(401 characters\) s is above the maximum"),
    ({"goal_tolerance": 1e300}, r"field 'goal_tolerance': 1e\+300 m is above the maximum"),
    ({"obstacles.random": {"region_min": [1, -5], "region_max": [20, 5], "density": 1e308}},
     r"field 'obstacles.random.density': .*above the maximum 10.0"),
    ({"obstacles.random": {"region_min": [1, -5], "region_max": [20, 5], "max_tries": 1e12}},
     r"field 'obstacles.random.max_tries': .*beyond the largest|above the maximum"),
    ({"dt": 1e-9}, r"field 'dt': 1e-09 s is below the minimum 0.001 s"),
    ({"obstacles.moving": [{"waypoints": [[5, -2], [5, 2]], "speed": 1e308, "radius": 0.3}]},
     r"field 'obstacles.moving\[0\].speed': .*above the maximum 50.0 m/s|beyond"),
    ({"obstacles.moving": [{"waypoints": [[5, -2], [5, 2]], "speed": 1.0, "radius": 0.3, "phase": 1e308}]},
     r"field 'obstacles.moving\[0\].phase'"),
    ({"wind.mean": [0.0, 1e308, 0.0]}, r"field 'wind.mean\[1\]'"),
    ({"wind.sigma2": 1e300}, r"field 'sigma2': values must be >= 0 and <= 100"),
    ({"wind.sigma2": 10 ** 400}, r"field 'sigma2'"),
    ({"start.velocity": [1e308, 0.0, 0.0]}, r"field 'start.velocity\[0\]'"),
    ({"goals": [[1e308, 0.0, 1.0]]}, r"field 'goals\[0\]\[0\]'"),
    ({"map.max": [1e7, 10.0, 4.0]}, r"field 'map.max\[0\]'"),
])
def test_scenario_nonsense_is_rejected(over, match):
    with pytest.raises(ValueError, match=match) as e:
        load_scenario("default", overrides=over)
    assert "default.yaml" in str(e.value)


def test_overrides_must_be_a_mapping():
    with pytest.raises(ValueError, match=r"overrides: expected a mapping of field -> value, got list \[1\]"):
        load_scenario("default", overrides=[1])


def test_planner_node_parameter_upper_bounds():
    from seal_planner.core.config import load_planner_config

    with pytest.raises(ValueError, match=r"field 'update_rate': 1000000000.0 Hz is (above the maximum|beyond)"):
        load_planner_config(overrides={"update_rate": 1e9})
    with pytest.raises(ValueError, match=r"field 'map_resolution': 1e-05 m is below the minimum 0.02 m"):
        load_planner_config(overrides={"map_resolution": 1e-5})
    with pytest.raises(ValueError, match=r"ESDF cells"):  # fine voxels on a big box
        load_planner_config(overrides={"map_resolution": 0.02, "map_max": [300.0, 8.0, 4.0]})


def test_infinite_values_stay_allowed_where_documented(tmp_path):
    from seal_planner.core.config import load_planner_config

    assert load_planner_config(overrides={"astar.horizon": float("inf")}).astar.horizon == float("inf")
    with pytest.raises(ValueError, match="above the maximum"):
        load_planner_config(overrides={"astar.horizon": 5000.0})


def test_every_numeric_config_field_has_a_documented_range():
    """House rule: every numeric field made with param() states a lower and an upper bound."""
    import dataclasses
    import importlib
    import typing

    modules = [p.relative_to(ROOT).with_suffix("") for p in ROOT.glob("seal_*/seal_*/**/*.py")]
    missing = []
    for m in modules:
        name = ".".join(m.parts[1:])
        src = (ROOT / m).with_suffix(".py").read_text()
        if "param(" not in src or "_node" in m.name:
            continue
        mod = importlib.import_module(name)
        for cls in vars(mod).values():
            if not (isinstance(cls, type) and dataclasses.is_dataclass(cls) and cls.__module__ == name):
                continue
            hints = typing.get_type_hints(cls)
            for f in dataclasses.fields(cls):
                if "unit" not in f.metadata:  # not made with param()
                    continue
                tp = hints[f.name]
                while typing.get_origin(tp) in (list, tuple, typing.Union):
                    tp = [a for a in typing.get_args(tp) if a is not type(None)][0]
                if tp not in (int, float):
                    continue
                md = f.metadata
                if md.get("lo") is None and md.get("gt") is None or md.get("hi") is None and md.get("lt") is None:
                    missing.append(f"{name}.{cls.__name__}.{f.name}")
    assert not missing, "numeric config fields without a lower and an upper bound:\n" + "\n".join(missing)


# ------------------------------------------------------------------ the experiment CLI
def run_cli(*args):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "seal_experiment.py"), *args], capture_output=True,
                          text=True, timeout=600)


def test_cli_rejected_scenario_is_one_line_and_exit_2(tmp_path):
    p = write(tmp_path, "name: x\nname: y\n", "dup.yaml")
    r = run_cli("run", str(p), "--json")
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines == [f"seal_experiment.py run: error: {p}: malformed YAML: line 2, column 1: duplicate key 'name' "
                     "(first on line 1)"], r.stderr
    assert r.stdout == ""


@pytest.mark.slow
def test_cli_empty_goal_list_is_a_field_error():
    r = run_cli("run", "default", "--overrides", json.dumps({"goals": []}))
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "IndexError" not in r.stderr
    assert "default.yaml: field 'goals': a closed-loop flight needs at least one goal" in r.stderr


def test_cli_bad_overrides_json():
    r = run_cli("run", "default", "--overrides", "[1]")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--overrides: expected a JSON mapping of field -> value, got list [1]" in r.stderr
    r = run_cli("run", "default", "--overrides", "{wind: 1}")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "--overrides: not JSON" in r.stderr


def test_parse_overrides_names_its_source():
    from seal_msgs_py.params import parse_overrides

    assert parse_overrides("", "x") is None
    assert parse_overrides('{"wind.mean": [0, 5, 0]}', "x") == {"wind.mean": [0, 5, 0]}
    with pytest.raises(ValueError, match=r"^parameter 'overrides': expected a JSON mapping .* got list \[1\]"):
        parse_overrides("[1]", "parameter 'overrides'")
    with pytest.raises(ValueError, match=r"^parameter 'overrides': not JSON"):
        parse_overrides("{", "parameter 'overrides'")


@pytest.mark.ros
def test_sim_node_overrides_not_a_mapping_is_one_line(ros_env, capfd):
    from seal_msgs_py.node_runner import run_node
    from seal_sim.sim_node import SimNode

    assert run_node(SimNode, "sim_node", args=["--ros-args", "-p", "overrides:='[1]'"]) == 2
    err = capfd.readouterr().err
    assert "sim_node: parameter 'overrides': expected a JSON mapping" in err and "Traceback" not in err


# ------------------------------------------------------------------ core entry points
def test_trajectory_sample_rejects_nan_and_non_numbers():
    tr = Trajectory.hold([0.0, 0.0, 1.0], 0.0)
    for bad in (float("nan"), [0.0, float("nan")], None, "soon"):
        with pytest.raises(ValueError, match="Trajectory.sample: t must be"):
            tr.sample(bad)
    with pytest.raises(ValueError):
        tr.position(float("nan"))
    assert np.allclose(tr.position(0.5), [0.0, 0.0, 1.0])


def test_disturbance_bound_must_be_finite():
    for bad in ([float("nan"), 0.0, 0.0], [float("inf")] * 3, [-1.0, 0.0, 0.0]):
        with pytest.raises(ValueError, match="Disturbance.bound must be finite and >= 0"):
            Disturbance(bound=bad)
    assert Disturbance(bound=[0.1, 0.2, 0.3]).bound[2] == 0.3


def test_gpio_update_rejects_non_numbers():
    from seal_msgs_py.vehicle import load_vehicle
    from seal_observer.core.config import load_observer_config
    from seal_observer.core.gpio import Gpio

    g = Gpio(load_observer_config(), load_vehicle())
    for kw in ({"thrust": None}, {"t": None}, {"v": "fast"}, {"R": [[1, 0], [0, 1]]}, {"thrust": "x"}):
        args = {"t": 0.01, "v": np.zeros(3), "R": np.eye(3), "thrust": 14.7, **kw}
        with pytest.raises(ValueError, match="Gpio.update"):
            g.update(**args)
    g.update(0.01, np.zeros(3), np.eye(3), 14.7)
    assert np.all(np.isfinite(g.disturbance().force))


def test_nmpc_solve_rejects_wrong_argument_types():
    from seal_controller.core.nmpc import Nmpc, load_nmpc_config
    from seal_msgs_py.vehicle import load_vehicle

    nmpc = Nmpc(load_nmpc_config(), load_vehicle())
    s = State(p=[0.0, 0.0, 1.0])
    tr = Trajectory.hold(s.p, 0.0)
    for args in ((s, None, 0.0), (None, tr, 0.0), (s, tr, None), (s, tr, float("nan")), (s, tr, 0.0, "wind")):
        with pytest.raises(ValueError, match="Nmpc.solve"):
            nmpc.solve(*args)


# ------------------------------------------------------------------ node parameters (in-process node)
@pytest.mark.ros
@pytest.mark.parametrize("arg, match", [
    ("odom_timeout:=1", r"field 'odom_timeout': wrong type: .*INTEGER.*DOUBLE.* \(a float needs a decimal point"),
    ("odom_timeout:=abc", r"field 'odom_timeout': wrong type: .*STRING"),
    ("bound_cap:=[1.0]", r"field 'bound_cap': wrong type"),
    ("odom_tiemout:=0.5", r"unknown parameter odom_tiemout \(declared: .*odom_timeout"),
    ("odom_timeout:=1e9", r"field 'odom_timeout': .*beyond the largest accepted magnitude|above the maximum"),
    ("initial_force:=[1.0, 2.0]", r"field 'initial_force': expected a list of 3"),
])
def test_observer_node_bad_parameters_one_line_exit_2(ros_env, capfd, arg, match):
    import re

    from seal_msgs_py.node_runner import run_node
    from seal_observer.observer_node import ObserverNode

    code = run_node(ObserverNode, "observer_node", args=["--ros-args", "-p", arg])
    err = capfd.readouterr().err
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("observer_node:")]
    assert len(lines) == 1 and re.search(match, lines[0]), err
    assert "Traceback" not in err


# ------------------------------------------------------------------ the launcher's options
@pytest.mark.parametrize("argv, match", [
    (["--real-time-factor", "nan"], "--real-time-factor must be > 0"),
    (["--real-time-factor", "0"], "--real-time-factor must be > 0"),
    (["--real-time-factor", "-1"], "--real-time-factor must be > 0"),
    (["--domain-id", "500"], r"--domain-id must be in 0\.\.232, got 500"),
    (["--startup-timeout", "inf"], "--startup-timeout must be"),
])
def test_launcher_rejects_bad_options_before_starting(tmp_path, capsys, argv, match):
    import re

    import seal_launch

    code = seal_launch.main(["default", "--out", str(tmp_path / "runs"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and re.search(match, err), err
    assert not (tmp_path / "runs").exists()  # nothing was started or created


def test_launcher_out_must_be_a_folder(tmp_path, capsys):
    import seal_launch

    f = write(tmp_path, "not a folder", "file.txt")
    assert seal_launch.main(["default", "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err and f.read_text() == "not a folder"


def test_launcher_bad_ros_domain_id_env(tmp_path, capsys, monkeypatch):
    import seal_launch

    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    assert seal_launch.main(["default", "--out", str(tmp_path / "runs")]) == 2
    assert "$ROS_DOMAIN_ID must be an integer" in capsys.readouterr().err


@pytest.mark.parametrize("opt", [["--duration", "nan"], ["--duration", "-1"], ["--duration", "inf"], ["--time-origin", "nan"]])
def test_px4_endpoint_rejects_non_finite_duration(capsys, opt):
    from seal_sim.px4_endpoint import main

    assert main([*opt, "--quiet"]) == 2
    assert "px4_endpoint: --" in capsys.readouterr().err


def test_random_obstacle_generation_is_bounded_in_count_and_time():
    """The largest accepted request finishes (tries are vector tests against all placed obstacles)."""
    import time

    from seal_sim.core.obstacles import RandomObstacles, generate_obstacles

    with pytest.raises(ValueError, match="asks for 2e\\+05 obstacles, more than 20000"):
        RandomObstacles(region_min=[0, 0], region_max=[1000, 1000], density=0.2)
    spec = RandomObstacles(region_min=[0, 0], region_max=[60, 60], density=2.0, max_tries=20_000)  # far too full: every try is made
    t = time.process_time()
    boxes, cyls = generate_obstacles(spec)
    assert 0 < len(boxes) + len(cyls) < 7200
    assert time.process_time() - t < 60.0  # CPU time, generous (the version with a Python loop per try took minutes)
