"""The simulator's lost-command failsafe (seal_sim.core.command_hold): like PX4 after losing
offboard setpoints it levels and holds, then lands, instead of keeping the last tilt."""
import math

import numpy as np
import pytest
from seal_msgs_py.types import Command
from seal_sim.core.command_hold import CommandHold
from seal_sim.core.scenario import load_scenario
from seal_sim.core.simulator import Simulator


def _sim(wind_y: float):
    sc = load_scenario("figure8", overrides={"wind.mean": [0.0, wind_y, 0.0], "time_limit": 60.0})
    return Simulator(sc, seed=3)


@pytest.mark.parametrize("wind_y", [0.0, 4.0])
def test_lost_commands_after_a_tilted_command_level_hold_then_land(wind_y):
    sim = _sim(wind_y)
    vp, pp = sim.params.vehicle, sim.params
    hold = CommandHold(vp.hover_thrust, timeout=0.1, vehicle=vp, hold_s=4.0, land_speed=0.7, ground_z=pp.ground_z)
    s = sim.measured_state
    # the last command before the controller dies: hover thrust plus a hard roll rate for 0.3 s
    last = Command(thrust=vp.hover_thrust * 1.1, rates=[1.5, 0.0, 0.0])
    for _ in range(30):
        last_t = sim.t
        hold.update(last, last_t)
        cmd, _ = hold.select(sim.t, s)
        s = sim.step(cmd, 0.01)
    tilt0 = math.degrees(math.acos(np.clip(sim.true_state.R[2, 2], -1, 1)))
    assert tilt0 > 15.0  # the vehicle is tilted when the commands stop
    p_lost = sim.true_state.p.copy()
    warned, tilts, dist = [], [], []
    t_lost = sim.t
    while sim.t - t_lost < 4.0:  # the last command stays in force for the 0.1 s timeout, then the hold
        cmd, warn = hold.select(sim.t, s)
        warned += [warn] if warn else []
        assert hold.phase == ("" if sim.t - last_t <= 0.1 + 1e-9 else "hold")
        s = sim.step(cmd, 0.01)
        tr = sim.true_state
        tilts.append(math.degrees(math.acos(np.clip(tr.R[2, 2], -1, 1))))
        dist.append(np.linalg.norm(tr.p - p_lost))
    assert len(warned) == 1 and "failsafe" in warned[0]
    assert max(tilts[100:]) < 25.0, "not levelled within 1 s"
    assert max(dist) < 1.5, f"did not brake near where it was lost: {max(dist):.2f} m away"
    anchor = hold._hold_p
    assert anchor is not None and np.linalg.norm(sim.true_state.p - anchor) < 0.4, "does not hold where it stopped"
    for _ in range(1200):  # then it lands and idles
        cmd, _ = hold.select(sim.t, s)
        s = sim.step(cmd, 0.01)
        if hold.phase == "landed":
            break
    assert hold.phase == "landed", f"not landed: z = {sim.true_state.p[2]:.2f} m"
    assert not sim.plant.crashed
    assert np.linalg.norm(sim.true_state.p[:2] - anchor[:2]) < 0.6
    cmd, _ = hold.select(sim.t, s)
    assert cmd.thrust == vp.thrust_min and not np.any(cmd.rates)
    # a command again ends the failsafe at once
    hold.update(Command(thrust=vp.hover_thrust), sim.t)
    cmd, _ = hold.select(sim.t, s)
    assert hold.phase == "" and cmd.thrust == vp.hover_thrust


def test_without_vehicle_parameters_the_bare_hover_fallback_remains():
    h = CommandHold(14.7, timeout=0.1)
    cmd, warn = h.select(1.0)
    assert cmd.thrust == 14.7 and not np.any(cmd.rates) and "hover-level" in warn


def test_failsafe_parameters_are_checked():
    with pytest.raises(ValueError, match="hold time"):
        CommandHold(14.7, 0.1, hold_s=-1.0)
    with pytest.raises(ValueError, match="land speed"):
        CommandHold(14.7, 0.1, land_speed=float("nan"))
