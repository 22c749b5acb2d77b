"""The embedded broker: kombu's SQLAlchemy transport, polling faster than once a second.

kombu's virtual transports sleep ``Transport.polling_interval`` seconds (1 s by default)
whenever a queue is empty, so on the embedded default a job waits up to a second before a
worker sees it. The interval cannot be given as a broker transport option here: the
SQLAlchemy transport hands its transport options to ``sqlalchemy.create_engine``, which
rejects unknown keywords. :func:`install` therefore registers a subclass with the wanted
interval under the transport's aliases (``sqla``, ``sqlalchemy``), so broker URLs such as
``sqla+sqlite:///var/broker.sqlite`` keep working unchanged.
"""

from __future__ import annotations

from kombu.transport import TRANSPORT_ALIASES
from kombu.transport import sqlalchemy as _sqlalchemy

__all__ = ["Transport", "install", "is_embedded"]

_ALIASES = ("sqla", "sqlalchemy")


class Transport(_sqlalchemy.Transport):
    """kombu's SQLAlchemy transport with a configurable ``polling_interval`` (seconds)."""

    polling_interval = 0.1


def is_embedded(broker_url: str) -> bool:
    """Whether a broker URL uses kombu's SQLAlchemy transport (``sqla+...``)."""
    return broker_url.split("+", 1)[0] in _ALIASES and "+" in broker_url.split("://", 1)[0]


def install(polling_interval: float) -> None:
    """Use :class:`Transport`, polling every ``polling_interval`` s, for ``sqla+`` URLs."""
    Transport.polling_interval = polling_interval
    for alias in _ALIASES:
        TRANSPORT_ALIASES[alias] = f"{__name__}:Transport"
