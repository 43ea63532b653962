"""seal_controller (see the package README and ../README.md)."""
