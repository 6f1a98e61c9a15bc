"""The version of qpformation (one place; the package and the build read it)."""

__all__ = ["__version__"]

__version__ = "0.2.0"
