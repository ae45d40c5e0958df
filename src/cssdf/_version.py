"""The package version, in a module of its own: data.generate records it without importing cssdf."""

__version__ = "0.1.0"
