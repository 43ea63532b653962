#!/usr/bin/env python3
"""SEAL-py experiments: ``seal_experiment.py <name> [--json] [options]``.

Each experiment is ``scripts/experiment_<name>.py`` (``add_arguments``, ``run(**options)``).
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cli import dispatch  # noqa: E402

EXPERIMENTS = {name: f"experiment_{name}" for name in ("ablation", "run", "planning", "suite", "robustness")}

if __name__ == "__main__":
    raise SystemExit(dispatch(__doc__, EXPERIMENTS))
