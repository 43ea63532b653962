"""Build seal_controller's compiled solver once, so a controller start loads it instead of compiling.

Registered as the ``seal_controller`` entry point of ``seal_py.warmup`` (see
``seal_msgs_py.warmup``). The NMPC's CasADi functions are generated as C and compiled with gcc
(``codegen: cached``, seal_controller/README.md); the shared object is cached by a hash of the
generated code, so building the default ``Nmpc`` once here (15-45 s on a busy 2-core machine)
lets every later ``controller_node`` start, a respawn included, load it in well under a second.
One solve also runs the flatness reference (seal_msgs_py's compiled kernel) with the controller's
argument types.
"""
from __future__ import annotations

from seal_msgs_py.types import Disturbance, State, Trajectory
from seal_msgs_py.vehicle import load_vehicle


def warm_up() -> None:
    from .core.config import load_controller_config
    from .core.se3 import make_tracker

    cfg = load_controller_config()
    vp = load_vehicle()
    tracker = make_tracker(cfg, vp)
    ref = Trajectory.hold([0.0, 0.0, 1.0], 0.0, duration=2.0)
    tracker.solve(State(p=[0.0, 0.0, 1.0], t=0.0), ref, 0.0, Disturbance())
