"""seal_sim (see the package README and ../README.md)."""
