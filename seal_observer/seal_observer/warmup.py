"""Compile / load seal_observer's numba kernels (GPIO propagation, residual statistics).

Registered as the ``seal_observer`` entry point of ``seal_py.warmup`` (see
``seal_msgs_py.warmup``): a few updates of a default observer, every kernel with the argument
types ``observer_node`` uses.
"""
from __future__ import annotations

import numpy as np
from seal_msgs_py.vehicle import load_vehicle


def warm_up() -> None:
    from .core.config import load_observer_config
    from .core.gpio import Gpio

    cfg = load_observer_config()
    vp = load_vehicle(cfg.vehicle_config or None)
    g = Gpio(cfg, vp)
    R = np.eye(3)
    for k in range(5):
        g.update(0.01 * k, np.array([0.1 * k, 0.0, 0.0]), R, vp.hover_thrust)
    g.disturbance()
