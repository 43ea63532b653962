"""Compile / load seal_sim's numba kernels (plant RK4 and checks, wind) before a node needs them.

Registered as the ``seal_sim`` entry point of ``seal_py.warmup`` (see ``seal_msgs_py.warmup``):
steps every shipped scenario's simulator and the bare plant a few ticks, which calls each
kernel with the argument types ``sim_node`` and ``px4_endpoint`` use.
"""
from __future__ import annotations

import numpy as np
from seal_msgs_py.types import Command


def warm_up() -> None:
    from .core.plant import Plant, load_plant_params
    from .core.scenario import load_scenario, scenario_dir
    from .core.simulator import Simulator

    for path in sorted(scenario_dir().glob("*.yaml")):
        sim = Simulator(load_scenario(path))
        hover = Command(thrust=sim.params.vehicle.hover_thrust)
        for _ in range(3):
            sim.step(hover, sim.scenario.dt)
    pp = load_plant_params()
    plant = Plant(pp, seed=0)
    for _ in range(3):
        plant.step(Command(thrust=pp.vehicle.hover_thrust, rates=np.zeros(3)), np.zeros(3), 0.01)
