"""Database engine, sessions and migrations.

One engine per process and URL. SQLite (the embedded default) is put in WAL mode with a busy
timeout, and every transaction starts with ``BEGIN IMMEDIATE`` so that the API and the
worker processes queue for the write lock instead of failing with "database is locked".
The schema is created only by the Alembic migrations in ``migrations/``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError, DisconnectionError, InterfaceError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeoutError
from sqlalchemy.orm import Session, sessionmaker

from service.core.config import SERVICE_DIR
from solver.support.resources import data_dir

__all__ = [
    "POOL_SIZE",
    "UNAVAILABLE",
    "unreachable",
    "get_engine",
    "session_scope",
    "alembic_config",
    "migrate",
]

#: The Alembic scripts: ``migrations/`` of the checkout, or ``service/migrations`` installed.
MIGRATIONS_DIR = data_dir(SERVICE_DIR, "migrations")

#: Connections an engine keeps open (plus a few more under bursts). The API runs at most this
#: many requests at once per process, so that a request never waits for a connection and none
#: is opened and closed per request (a new PostgreSQL connection costs a server process).
POOL_SIZE = 16
_POOL: dict[str, Any] = {"pool_size": POOL_SIZE, "max_overflow": 4}

#: The errors of a database that is unreachable or busy (not of a bad statement): the API
#: answers them with 503, a worker retries the write.
UNAVAILABLE: tuple[type[Exception], ...] = (
    OperationalError,
    InterfaceError,
    DisconnectionError,
    PoolTimeoutError,
)

#: SQLSTATE classes and codes of PostgreSQL that mean "not reachable now": connection
#: exceptions (08), operator intervention (57P01-57P05: shutdown, crash, cannot connect now)
#: and too many connections (53300). Other errors (a program limit such as cube's 100
#: dimensions, 54000) are not an outage, whatever exception class the driver chose.
_UNREACHABLE_SQLSTATE = ("08", "57P", "53300")
_SQLITE_UNREACHABLE = ("SQLITE_BUSY", "SQLITE_LOCKED", "SQLITE_CANTOPEN", "SQLITE_IOERR")


def unreachable(exc: BaseException) -> bool:
    """Whether a database error means the database is unreachable or busy (retry later)."""
    if isinstance(exc, DisconnectionError | PoolTimeoutError):
        return True
    if isinstance(exc, DBAPIError) and exc.connection_invalidated:
        return True
    orig = getattr(exc, "orig", None)
    sqlstate = getattr(orig, "sqlstate", None)
    if sqlstate:
        return str(sqlstate).startswith(_UNREACHABLE_SQLSTATE)
    sqlite_error = getattr(orig, "sqlite_errorname", None)
    if sqlite_error is not None:
        return str(sqlite_error).startswith(_SQLITE_UNREACHABLE)
    # psycopg's own connection failures (refused, timed out, closed) carry no SQLSTATE.
    return isinstance(exc, OperationalError | InterfaceError)


_engines: dict[tuple[int, str], tuple[Engine, sessionmaker[Session]]] = {}


def _configure_sqlite(engine: Engine) -> None:
    """WAL journal, busy timeout and ``BEGIN IMMEDIATE`` transactions for SQLite."""

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None  # let the "begin" hook below issue BEGIN
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA busy_timeout=30000")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        connection.exec_driver_sql("BEGIN IMMEDIATE")


def _create_engine(url: str) -> Engine:
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        if parsed.database and parsed.database != ":memory:":
            Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        pool = {} if parsed.database in (None, "", ":memory:") else _POOL  # one connection
        engine = create_engine(url, connect_args={"timeout": 30}, **pool)
        _configure_sqlite(engine)
        return engine
    connect = {"connect_timeout": 5} if parsed.get_backend_name() == "postgresql" else {}
    return create_engine(url, pool_pre_ping=True, connect_args=connect, **_POOL)


def _entry(url: str) -> tuple[Engine, sessionmaker[Session]]:
    # Keyed by pid too: a forked worker process must not reuse its parent's connections.
    key = (os.getpid(), url)
    if key not in _engines:
        engine = _create_engine(url)
        _engines[key] = engine, sessionmaker(engine, expire_on_commit=False)
    return _engines[key]


def get_engine(url: str) -> Engine:
    """The engine of ``url`` in this process (created on first use)."""
    return _entry(url)[0]


@contextmanager
def session_scope(url: str) -> Iterator[Session]:
    """A session in one transaction: committed on success, rolled back on error."""
    session = _entry(url)[1]()
    try:
        with session.begin():
            yield session
    finally:
        session.close()


def alembic_config(url: str) -> Config:
    """An Alembic configuration for the migrations in ``migrations/`` on ``url``."""
    config = Config(str(MIGRATIONS_DIR / "alembic.ini"))
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.attributes["database_url"] = url
    return config


def migrate(url: str, revision: str = "head") -> None:
    """Upgrade the database at ``url`` to ``revision`` (creating it if it is a new SQLite file)."""
    get_engine(url)  # creates the directory of a SQLite file
    command.upgrade(alembic_config(url), revision)
