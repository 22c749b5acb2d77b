"""The solver's version: stored with every result and in every spec hash of the service."""

__version__ = "0.1.0"
