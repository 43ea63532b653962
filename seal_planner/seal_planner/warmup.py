"""Compile / load seal_planner's numba kernels (ESDF, A*, MINCO objective, L-BFGS, FRS).

Registered as the ``seal_planner`` entry point of ``seal_py.warmup`` (see
``seal_msgs_py.warmup``): a planner (its constructor runs each optimiser kernel once) plans on
a small map built from a point cloud, as ``planner_node`` does on its first goal.
"""
from __future__ import annotations

import numpy as np
from seal_msgs_py.types import Disturbance, Obstacle


def warm_up() -> None:
    from .core.esdf import Esdf
    from .core.minco import solve_coeffs
    from .core.optimizer import Planner

    head = np.array([[0.0, 0.0, 1.0], [0.0] * 3, [0.0] * 3])
    tail = np.array([[2.0, 0.0, 1.0], [0.0] * 3, [0.0] * 3])
    solve_coeffs(np.array([[1.0, 0.0, 1.0]]), np.array([1.0, 1.0]), head, tail)  # the optimiser calls it from Python too
    planner = Planner()
    wall = np.array([[2.0, y, z] for y in np.arange(0.0, 1.2, 0.1) for z in np.arange(0.0, 2.0, 0.1)])
    esdf = Esdf.from_points(wall, [0.0, 0.0, 0.0], [4.0, 2.0, 2.0], 0.1)
    start = np.array([[0.5, 1.0, 1.0], [0.0] * 3, [0.0] * 3])
    mover = Obstacle(id=1, position=[3.0, 0.2, 1.0], velocity=[0.0, 0.4, 0.0], radius=0.2, height=2.0)
    planner.plan(start, np.array([3.5, 1.0, 1.0]), 0.0, esdf, obstacles=[mover],
                 disturbance=Disturbance(force=np.array([0.5, 0.0, 0.0]), bound=np.full(3, 0.3)))
