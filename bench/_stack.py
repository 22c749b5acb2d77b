"""Helpers of the service drills (``bench/faults.py``, ``bench/load.py``): a private
database on the PostgreSQL server, a private Redis server on another loopback port,
worker and API subprocesses. Nothing here touches the shared Redis or PostgreSQL beyond
creating and dropping one database."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ADMIN_URL = os.environ.get(
    "ARMOPT_BENCH_DATABASE_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
)

#: Table 1, m = 1 (examples/msd-m1.json) at a low order: solves in well under a second.
FAST_SPEC: dict[str, Any] = {
    **{
        k: v
        for k, v in json.loads((ROOT / "examples" / "msd-m1.json").read_text()).items()
        if k != "label"
    },
    "solver": {"order_max": 6, "intervals": 20},
}
MEDIUM_SPEC = {
    **FAST_SPEC,
    "cost": {"type": "msd", "m": 3},
    "solver": {"order_max": 12, "intervals": 50},
}
#: About 7 s here (order and intervals at the spec limits): runs past a 2 s time limit.
SLOW_SPEC = {
    **FAST_SPEC,
    "cost": {"type": "msd", "m": 3},
    "solver": {"order_max": 80, "intervals": 400, "paramopt": "bfgs"},
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PrivateRedis:
    """A redis-server of our own on a free loopback port (never the shared one)."""

    def __init__(self) -> None:
        self.port = free_port()
        self.dir = Path(tempfile.mkdtemp(prefix="armopt-redis-"))

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        subprocess.run(
            [
                "redis-server",
                "--daemonize",
                "yes",
                "--bind",
                "127.0.0.1",
                "--port",
                str(self.port),
                "--save",
                "",
                "--appendonly",
                "no",
                "--dir",
                str(self.dir),
                "--logfile",
                str(self.dir / "redis.log"),
            ],
            check=True,
        )
        for _ in range(100):
            if self._ping():
                return
            time.sleep(0.05)
        raise RuntimeError("private redis did not start")

    def _ping(self) -> bool:
        done = subprocess.run(
            ["redis-cli", "-p", str(self.port), "ping"], capture_output=True, text=True
        )
        return done.stdout.strip() == "PONG"

    def stop(self) -> None:
        subprocess.run(
            ["redis-cli", "-p", str(self.port), "shutdown", "nosave"], capture_output=True
        )
        for _ in range(100):
            if not self._ping():
                return
            time.sleep(0.05)

    def close(self) -> None:
        self.stop()
        shutil.rmtree(self.dir, ignore_errors=True)


class PrivateDatabase:
    """A database ``armopt_bench_<random>`` on the PostgreSQL server, dropped at close."""

    def __init__(self) -> None:
        self.name = f"armopt_bench_{uuid.uuid4().hex[:10]}"
        admin = create_engine(ADMIN_URL, isolation_level="AUTOCOMMIT")
        with admin.connect() as connection:
            connection.execute(text(f'CREATE DATABASE "{self.name}"'))
        admin.dispose()
        self.url = make_url(ADMIN_URL).set(database=self.name).render_as_string(hide_password=False)

    def close(self) -> None:
        admin = create_engine(ADMIN_URL, isolation_level="AUTOCOMMIT")
        with admin.connect() as connection:
            connection.execute(text(f'DROP DATABASE IF EXISTS "{self.name}" WITH (FORCE)'))
        admin.dispose()


def environment(**settings: Any) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ARMOPT_")}
    env.update({f"ARMOPT_{k.upper()}": str(v) for k, v in settings.items()})
    env["PYTHONPATH"] = str(ROOT)
    return env


class Process:
    """A service subprocess in its own process group (SIGKILLed as a whole)."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        handle = log.open("wb")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "service", *args],
            cwd=ROOT,
            env=env,
            stdout=handle,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        handle.close()

    def wait_for(self, marker: bytes, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if marker in self.log.read_bytes():
                return
            if self.process.poll() is not None:
                break
            time.sleep(0.1)
        raise RuntimeError(f"{self.log.name}: no {marker!r}:\n{self.log.read_text()[-3000:]}")

    def kill(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait()

    def stop(self, timeout: float = 20.0) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()


def worker(env: dict[str, str], log: Path, concurrency: int = 1) -> Process:
    process = Process(["worker", "--concurrency", str(concurrency)], env, log)
    process.wait_for(b" ready.", timeout=900)  # a first warm-up compiles the example costs
    return process


def api(env: dict[str, str], log: Path, port: int) -> Process:
    process = Process(["serve", "--port", str(port)], env, log)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return process
        except httpx.HTTPError:
            time.sleep(0.1)
    raise RuntimeError(log.read_text()[-3000:])


def wait_all(
    client: httpx.Client, ids: list[str], timeout: float, interval: float = 0.2
) -> list[dict[str, Any]]:
    deadline = time.monotonic() + timeout
    while True:
        jobs = [client.get(f"/v1/jobs/{i}").json() for i in ids]
        if all(j["state"] in ("succeeded", "failed", "cancelled") for j in jobs):
            return jobs
        if time.monotonic() > deadline:
            return jobs
        time.sleep(interval)


@dataclass
class ServiceStack:
    """A migrated private database, a private Redis and the API, as :func:`service_stack` made."""

    database: PrivateDatabase
    redis: PrivateRedis
    env: dict[str, str]
    base: str


@contextmanager
def service_stack(log_dir: Path, **settings: Any) -> Iterator[ServiceStack]:
    """Create a private database and Redis, migrate, start the API with ``settings``
    (its log in ``log_dir/api.log``); stop and drop everything at exit."""
    from service.core.db import migrate

    database = PrivateDatabase()
    redis = PrivateRedis()
    server = None
    try:
        redis.start()
        migrate(database.url)
        env = environment(database_url=database.url, broker_url=redis.url, **settings)
        port = free_port()
        server = api(env, log_dir / "api.log", port)
        yield ServiceStack(database, redis, env, f"http://127.0.0.1:{port}")
    finally:
        if server is not None:
            server.stop()
        redis.close()
        database.close()
