"""seal_observer (see the package README and ../README.md)."""
