#!/usr/bin/env python3
"""SEAL-py benchmarks: ``seal_bench.py <name> [--json] [options]``.

Each benchmark is ``scripts/bench_<name>.py`` (``add_arguments``, ``run(**options)``);
``seal_bench.py all --markdown`` runs every one of them (real PX4 only with ``--with-px4``) and
writes ``BENCHMARKS.md``.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cli import dispatch  # noqa: E402

BENCHMARKS = {name: f"bench_{name}" for name in ("sim", "observer", "nmpc", "planner", "graph", "px4", "soak", "faults", "all")}

if __name__ == "__main__":
    raise SystemExit(dispatch(__doc__, BENCHMARKS))
