"""Shared test fixtures.

Every test that starts ROS gets its own ``ROS_DOMAIN_ID`` (so concurrent test runs and a
running demo do not see each other) and DDS discovery limited to this host.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
VENV_BIN = Path(sys.executable).parent
# scripts/ is the place that joins the cores; make its modules importable in tests.
if str(ROOT / "scripts") not in sys.path:
    sys.path.insert(0, str(ROOT / "scripts"))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

# test domains stay off PX4 SITL's UDP ports (domain 48's DDS participants bind 19410+, where PX4 SIH's ground
# truth arrives: the PX4 tests' referee would go blind)
from seal_launch import free_domain  # noqa: E402 - scripts/ is on sys.path only from here


@pytest.fixture
def ros_env(monkeypatch):
    """Environment for child processes that use ROS: a private domain id, localhost discovery."""
    domain = str(free_domain())
    monkeypatch.setenv("ROS_DOMAIN_ID", domain)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env = dict(os.environ)
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def ros_context():
    """A fresh rclpy context on a private domain id (for nodes built in-process), shut down afterwards."""
    import rclpy

    c = rclpy.context.Context()
    rclpy.init(context=c, domain_id=free_domain())
    yield c
    rclpy.try_shutdown(context=c)
