"""The launcher gives one vehicle file to every node of the flight stack (``--vehicle``)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest
from seal_msgs_py.vehicle import load_vehicle, vehicle_file
from seal_sim.core.scenario import load_scenario, scenario_path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import seal_launch  # noqa: E402

FLIGHT_STACK = ("observer", "controller", "planner")


def vehicle_args(cmds):
    out = {}
    for name, argv in cmds.items():
        vals = [a.split(":=", 1)[1] for a in argv if a.startswith("vehicle_config:=")]
        out[name] = vals[-1] if vals else None
    return out


@pytest.mark.parametrize("bridge", [None, "udpin:127.0.0.1:14540"])
def test_every_flight_stack_node_gets_the_same_vehicle_file(bridge):
    path = str(scenario_path("default"))
    sc = load_scenario(path)
    cmds = seal_launch.node_commands(path, sc, 1.0, True, bridge, vehicle="px4_sih")
    got = vehicle_args(cmds)
    want = vehicle_file("px4_sih")
    for node in FLIGHT_STACK + (("bridge",) if bridge else ()):
        assert got[node] == want, (node, got)
    if not bridge:
        assert got["sim"] is None  # the plant keeps the scenario's own parameters
    vp = load_vehicle(want)
    assert vp.mass == pytest.approx(1.0) and vp.rate_delay >= 0.0
    # no --vehicle and a scenario without one: the nodes' default (no parameter at all)
    assert all(v is None for v in vehicle_args(seal_launch.node_commands(path, sc, 1.0, True, bridge)).values())


def test_unknown_vehicle_name_is_a_clear_error():
    path = str(scenario_path("default"))
    with pytest.raises(ValueError, match="unknown vehicle 'nope'.*px4_sih"):
        seal_launch.node_commands(path, load_scenario(path), 1.0, True, None, vehicle="nope")
    with pytest.raises(ValueError, match="does not exist"):
        vehicle_file("/nonexistent/v.yaml")


def test_node_params_go_to_that_node_only():
    path = str(scenario_path("default"))
    sc = load_scenario(path)
    cmds = seal_launch.node_commands(path, sc, 1.0, True, None, node_params=["controller:nmpc.force_rate_horizon:=0.2"])
    assert cmds["controller"][-2:] == ["-p", "nmpc.force_rate_horizon:=0.2"]
    assert not any("force_rate_horizon" in a for n, argv in cmds.items() if n != "controller" for a in argv)
    for bad, msg in (("bridge:url:=x", "no node 'bridge'"), ("controller", "NODE:NAME:=VALUE"), ("controller:x=1", "NODE")):
        with pytest.raises(ValueError, match=msg):
            seal_launch.node_commands(path, sc, 1.0, True, None, node_params=[bad])
