"""zenform: distributed event-triggered fixed-time formation control.

``zenform.simulate(scenario, engine="sim" | "distributed", out=None, overrides=...)`` runs a
scenario into a run directory and returns it as a ``zenform.Run``; ``zenform.load_run(path)``
reads any run directory back; ``zenform.sweep(scenario, vary, out=..., cluster=...)`` runs a
grid (``zenform/api.py``). They are imported on first use, so
``import zenform`` stays cheap.
"""

from zenform._version import __version__ as __version__

_API = ("simulate", "sweep", "load_run", "Run")
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        from zenform import api
        return getattr(api, name)
    raise AttributeError(f"module 'zenform' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_API))
