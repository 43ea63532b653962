"""seal_planner (see the package README and ../README.md)."""
