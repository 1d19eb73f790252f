"""zenform: distributed event-triggered fixed-time formation control."""

__version__ = "0.1.0"
