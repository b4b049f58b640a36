"""The package version (also the distribution's, read by setuptools from here)."""

__version__ = "0.1.0"
