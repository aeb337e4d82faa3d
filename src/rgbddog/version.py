"""The package version (one place; rgbddog.__version__ re-exports it)."""
__version__ = "0.1.0"
