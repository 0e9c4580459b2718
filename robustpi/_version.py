"""The package version (one place; :data:`robustpi.__version__` and the reports read it)."""

__all__ = ["__version__"]

__version__ = "0.1.0"

__all__ = ["__version__"]
