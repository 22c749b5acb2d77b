"""Fixtures of the service tests: a real database, a real broker, real worker processes.

Every test runs on each available backend:

- ``embedded``: SQLite and the kombu SQLAlchemy broker in a temporary directory (always);
- ``production``: PostgreSQL and Redis, when ``ARMOPT_TEST_DATABASE_URL`` and
  ``ARMOPT_TEST_BROKER_URL`` are set (``.ci/run`` sets them). Each session creates its own
  database ``armopt_test_<random>`` and Redis key prefix, and deletes them at the end. If the
  variables are
  set but a server does not answer, the session stops with an error: no silent skip.

The database-outage tests of ``test_reliability.py`` need a server to lose (a TCP proxy in
front of PostgreSQL) and run on the production backend only.

Workers are ``python -m service worker`` subprocesses (never eager mode), killed at teardown.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import redis
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

from service.api import create_app
from service.core.config import ROOT, Settings
from service.core.db import migrate
from service.worker import warmup
from tests.conftest import KERNEL_CACHE

#: Table 1, m = 1 (examples/msd-m1.json) at a low order: solves in well under a second.
FAST_SPEC: dict[str, Any] = {
    **{
        k: v
        for k, v in json.loads((ROOT / "examples" / "msd-m1.json").read_text()).items()
        if k != "label"
    },
    "solver": {"order_max": 6, "intervals": 20},
}

#: A solve of about 7 s here (order and intervals at the spec limits), to cancel mid-way or
#: to run past a time limit of 1-2 s.
SLOW_SPEC: dict[str, Any] = {
    **FAST_SPEC,
    "cost": {"type": "msd", "m": 3},
    # the paper's BFGS at every order up to 80: Newton (the default) would finish in ~1 s
    "solver": {"order_max": 80, "intervals": 400, "paramopt": "bfgs"},
}

#: A solve of a few seconds, to kill its worker mid-way and still see it re-run quickly.
MEDIUM_SPEC: dict[str, Any] = {
    **FAST_SPEC,
    "cost": {"type": "msd", "m": 3},
    # the paper's BFGS over 60 orders (2-3 s warm): Newton, the default, and the compiled
    # kernels solve smaller specs before a test can kill their worker
    "solver": {"order_max": 60, "intervals": 200, "paramopt": "bfgs"},
}

TERMINAL = ("succeeded", "failed", "cancelled")

#: Fast heartbeats and sweeps, so that a lost worker is noticed within seconds.
TEST_SETTINGS: dict[str, Any] = {
    "heartbeat_interval": 0.2,
    "heartbeat_timeout": 3.0,
    "reap_interval": 0.5,
    "soft_time_limit": 120.0,
    "time_limit": 150.0,
    "max_attempts": 2,
    "shutdown_timeout": 2.0,
    "web_dir": "",
    "key_refresh_interval": 0.0,  # the tests that refit keys call search_keys themselves
    "warm_up_examples": "",  # the session's workers warm the test specs (make_settings)
    "cache_dir": KERNEL_CACHE,  # one compiled-kernel cache for the session (tests/conftest.py)
}


def settings_env(settings: Settings) -> dict[str, str]:
    """The environment that gives a subprocess ``settings``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("ARMOPT_")}
    for name, value in settings.model_dump().items():
        env[f"ARMOPT_{name.upper()}"] = "" if value is None else str(value)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


@dataclass
class Worker:
    """A ``python -m service worker`` process (its own process group, killed as a whole)."""

    process: subprocess.Popen[bytes]
    log: Path

    @classmethod
    def start(cls, env: dict[str, str], log: Path, *args: str) -> Worker:
        handle = log.open("wb")
        process = subprocess.Popen(
            [sys.executable, "-m", "service", "worker", *args],
            cwd=ROOT,
            env=env,
            stdout=handle,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        handle.close()
        worker = cls(process, log)
        worker.wait_ready()
        return worker

    def wait_ready(self, timeout: float = 300.0) -> None:  # the first warm-up compiles
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if b" ready." in self.log.read_bytes():
                return
            if self.process.poll() is not None:
                break
            time.sleep(0.1)
        raise RuntimeError(f"worker did not start:\n{self.log.read_text()[-3000:]}")

    def kill(self) -> None:
        """SIGKILL the worker and its pool processes (a machine dying, not a shutdown)."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait()


@dataclass
class Stack:
    """One backend: settings, an API client and the worker processes of the session."""

    name: str
    settings: Settings
    tmp: Path
    client: TestClient
    workers: list[Worker] = field(default_factory=list)

    @property
    def env(self) -> dict[str, str]:
        return settings_env(self.settings)

    def start_worker(self) -> Worker:
        log = self.tmp / f"worker-{len(self.workers)}.log"
        warm_cache(self.settings)
        worker = Worker.start(self.env, log)
        self.workers.append(worker)
        return worker

    def submit(self, spec: dict[str, Any], **headers: str) -> dict[str, Any]:
        response = self.client.post("/v1/jobs", json=spec, headers=headers)
        assert response.status_code == 202, response.text
        return response.json()

    def wait(
        self, job_id: str, states: tuple[str, ...] = TERMINAL, timeout: float = 120.0
    ) -> dict[str, Any]:
        return self._poll(f"/v1/jobs/{job_id}", states, timeout, 0.1)

    def wait_fit(self, fit_id: str, timeout: float = 400.0) -> dict[str, Any]:
        return self._poll(f"/v1/fits/{fit_id}", TERMINAL, timeout, 0.3)

    def _poll(
        self, path: str, states: tuple[str, ...], timeout: float, interval: float
    ) -> dict[str, Any]:
        """GET ``path`` until its ``state`` is one of ``states`` (the workers' logs if not)."""
        deadline = time.monotonic() + timeout
        while True:
            answer = self.client.get(path).json()
            if answer["state"] in states:
                return answer
            if time.monotonic() > deadline:
                logs = "\n".join(w.log.read_text()[-3000:] for w in self.workers)
                raise AssertionError(f"{path} stuck in {answer['state']}: {answer}\n{logs}")
            time.sleep(interval)


def _fail_loudly(what: str, url: str, exc: Exception) -> None:
    pytest.exit(
        f"{what} at {make_url(url).render_as_string(hide_password=True)} does not answer "
        f"({exc!r}); unset ARMOPT_TEST_DATABASE_URL / ARMOPT_TEST_BROKER_URL to use the "
        "embedded backend",
        returncode=3,
    )


@dataclass
class Backend:
    """Where one session's data lives: a database URL, a broker URL, a Redis key prefix."""

    database_url: str
    broker_url: str
    broker_prefix: str = ""
    cleanup: list[Any] = field(default_factory=list)

    @classmethod
    def embedded(cls, tmp: Path) -> Backend:
        return cls(f"sqlite:///{tmp}/armopt.db", f"sqla+sqlite:///{tmp}/broker.sqlite")

    @classmethod
    def production(cls, database_url: str, broker_url: str) -> Backend:
        try:
            client = redis.Redis.from_url(broker_url, socket_timeout=5)
            client.ping()
        except redis.RedisError as exc:
            _fail_loudly("Redis", broker_url, exc)
        suffix = uuid.uuid4().hex[:10]
        prefix = f"armopt-test-{suffix}:"
        backend = cls(create_database(database_url, suffix), broker_url, prefix)
        backend.cleanup.append(lambda: drop_database(backend.database_url))
        backend.cleanup.append(lambda: _delete_keys(client, prefix))
        return backend

    def close(self) -> None:
        for step in reversed(self.cleanup):
            step()


def _delete_keys(client: redis.Redis, prefix: str) -> None:
    keys = list(client.scan_iter(match=f"{prefix}*"))
    if keys:
        client.delete(*keys)


def create_database(admin_url: str, suffix: str) -> str:
    """Create the database ``armopt_test_<suffix>`` on the server of ``admin_url``."""
    name = f"armopt_test_{suffix}"
    try:
        admin = create_engine(admin_url, isolation_level="AUTOCOMMIT")
        with admin.connect() as connection:
            connection.execute(text(f'CREATE DATABASE "{name}"'))
        admin.dispose()
    except Exception as exc:  # noqa: BLE001
        _fail_loudly("PostgreSQL", admin_url, exc)
    return make_url(admin_url).set(database=name).render_as_string(hide_password=False)


def drop_database(url: str) -> None:
    """Drop the database of ``url`` (closing any connection still open to it)."""
    parsed = make_url(url)
    admin = create_engine(
        parsed.set(database=os.environ.get("ARMOPT_TEST_ADMIN_DB", "postgres")),
        isolation_level="AUTOCOMMIT",
    )
    with admin.connect() as connection:
        connection.execute(text(f'DROP DATABASE IF EXISTS "{parsed.database}" WITH (FORCE)'))
    admin.dispose()


def backends() -> list[str]:
    """The backends of this run: always ``embedded``, ``production`` when configured."""
    database = os.environ.get("ARMOPT_TEST_DATABASE_URL")
    broker = os.environ.get("ARMOPT_TEST_BROKER_URL")
    if bool(database) != bool(broker):
        raise pytest.UsageError(
            "set both ARMOPT_TEST_DATABASE_URL and ARMOPT_TEST_BROKER_URL, or neither"
        )
    return ["embedded", "production"] if database else ["embedded"]


def make_backend(name: str, tmp: Path) -> Backend:
    """The backend ``name`` for one session, with its data under ``tmp``."""
    if name == "embedded":
        return Backend.embedded(tmp)
    return Backend.production(
        os.environ["ARMOPT_TEST_DATABASE_URL"], os.environ["ARMOPT_TEST_BROKER_URL"]
    )


def make_settings(backend: Backend, tmp: Path, **overrides: Any) -> Settings:
    """Test settings on ``backend`` (the kernel cache is shared by the session)."""
    return Settings(
        database_url=backend.database_url,
        broker_url=backend.broker_url,
        broker_prefix=backend.broker_prefix,
        **{**TEST_SETTINGS, "warm_up_examples": str(_warm_up_examples(tmp.parent)), **overrides},
    )


def warm_cache(settings: Settings) -> None:
    """Compile the warm-up specs into the session's kernel cache in this process (once), so
    that a worker finds the cache present and warms up before it takes jobs: on an empty
    cache it would take them at once and compile in the background (service.worker.warmup), and a
    test job would wait for a compilation without progress."""
    if settings.warm_up_examples is not None:
        warmup.warm(settings.cache_dir, settings.warm_up_examples)


def _warm_up_examples(directory: Path) -> Path:
    """The test specs' Lagrangians, which the workers compile before taking jobs."""
    examples = directory / "warm-up"
    if not examples.is_dir():
        examples.mkdir()
        for name, spec in (("fast", FAST_SPEC), ("medium", MEDIUM_SPEC)):
            (examples / f"{name}.json").write_text(json.dumps(spec))
    return examples


@pytest.fixture(scope="session", params=backends())
def stack(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Stack]:
    """A migrated database, a broker, the API and one running worker, for the session."""
    tmp = tmp_path_factory.mktemp(request.param)
    backend = make_backend(request.param, tmp)
    try:
        settings = make_settings(backend, tmp)
        migrate(settings.database_url)
        with TestClient(create_app(settings)) as client:
            stack = Stack(request.param, settings, tmp, client)
            try:
                stack.start_worker()
                yield stack
            finally:
                for worker in stack.workers:
                    worker.kill()
    finally:
        backend.close()


@pytest.fixture()
def scratch_backend(stack: Stack, tmp_path: Path) -> Iterator[Backend]:
    """An empty database (no schema) and a broker of the same kind as ``stack``."""
    backend = make_backend(stack.name, tmp_path)
    try:
        yield backend
    finally:
        backend.close()


@pytest.fixture()
def scratch_settings(scratch_backend: Backend, tmp_path: Path) -> Settings:
    """Settings on a migrated scratch database that no worker watches."""
    settings = make_settings(scratch_backend, tmp_path)
    migrate(settings.database_url)
    return settings
