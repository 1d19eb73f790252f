"""The zenform version, in a module that imports nothing (``zenform.__version__`` re-exports it)."""

__version__ = "0.1.0"
