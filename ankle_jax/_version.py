"""The package version, in one place (read by the metadata of cubes and reports)."""

__version__ = "0.2.0"
