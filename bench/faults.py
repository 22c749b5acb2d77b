"""Fault drills against PostgreSQL and a private Redis server; prints what happened.

    .venv/bin/python bench/faults.py

(a) a worker SIGKILLed mid-solve; (b) Redis restarted (without persistence) while jobs are
queued; (c) the database unreachable for a few seconds (a TCP proxy in front of PostgreSQL
is closed and reopened); (d) a solve past its time limit, then the same worker solves on.
Uses a database ``armopt_bench_*`` on the PostgreSQL server (``ARMOPT_BENCH_DATABASE_URL``,
default the CI one) and its own redis-server on a free loopback port.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
from _stack import FAST_SPEC, SLOW_SPEC, PrivateRedis, service_stack, wait_all, worker
from sqlalchemy.engine import make_url

from tests.service.tcp_proxy import TcpProxy  # _stack puts the repository root on the path

TMP = Path(tempfile.mkdtemp(prefix="armopt-faults-"))

SETTINGS: dict[str, Any] = {
    "heartbeat_interval": 0.5,
    "heartbeat_timeout": 4.0,
    "reap_interval": 1.0,
    "requeue_after": 5.0,
    "max_attempts": 3,
    "soft_time_limit": 120.0,
    "time_limit": 150.0,
    "shutdown_timeout": 2.0,
    "web_dir": "",
    "cache_dir": str(TMP / "cache"),
}


def submit(client: httpx.Client, spec: dict[str, Any], label: str) -> str:
    response = client.post("/v1/jobs", json={**spec, "label": label, "fresh": True})
    response.raise_for_status()
    return str(response.json()["id"])


def drill_kill(client: httpx.Client, env: dict[str, str]) -> None:
    w = worker(env, TMP / "kill-1.log")
    job_id = submit(client, SLOW_SPEC, "sigkill")
    while not (job := client.get(f"/v1/jobs/{job_id}").json())["progress"]:
        if job["state"] not in ("queued", "running"):
            raise RuntimeError(f"the job ended before it could be killed: {job}")
        time.sleep(0.05)
    w.kill()
    killed = time.monotonic()
    print(
        f"(a) SIGKILL of the worker mid-solve (state {job['state']}, stage "
        f"{job['progress'].get('stage')})"
    )
    w = worker(env, TMP / "kill-2.log")
    [done] = wait_all(client, [job_id], 120)
    print(
        f"    -> {done['state']}, attempts {done['attempts']}, "
        f"{time.monotonic() - killed:.1f} s after the kill"
    )
    w.stop()


def drill_redis(client: httpx.Client, env: dict[str, str], redis: PrivateRedis) -> None:
    w = worker(env, TMP / "redis-1.log")
    busy = submit(client, SLOW_SPEC, "busy during redis restart")
    queued = [submit(client, FAST_SPEC, f"queued {i}") for i in range(8)]
    time.sleep(0.5)
    states = [client.get(f"/v1/jobs/{i}").json()["state"] for i in queued]
    redis.stop()
    down = time.monotonic()
    time.sleep(2.0)
    redis.start()
    print(
        f"(b) Redis restarted without persistence while {states.count('queued')} jobs "
        f"were queued (their messages lost) and 1 was running"
    )
    jobs = wait_all(client, [busy, *queued], 180)
    finished = sum(j["state"] == "succeeded" for j in jobs)
    print(
        f"    -> {finished}/{len(jobs)} succeeded, the last "
        f"{time.monotonic() - down:.1f} s after the restart "
        f"(worker reconnected; sweeper republished after requeue_after="
        f"{SETTINGS['requeue_after']:g} s)"
    )
    w.stop()


def drill_database(env: dict[str, str], database_url: str, broker_url: str) -> None:
    import warnings

    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

    from service.api import create_app
    from service.core.config import Settings

    url = make_url(database_url)
    proxy = TcpProxy(url.host or "127.0.0.1", url.port or 5432)
    proxied = url.set(host="127.0.0.1", port=proxy.port).render_as_string(hide_password=False)
    settings = Settings(
        database_url=proxied, broker_url=broker_url, **{k: v for k, v in SETTINGS.items()}
    )
    client = TestClient(create_app(settings))
    before = client.get("/v1/jobs?limit=1").status_code
    proxy.cut()
    answers = []
    t0 = time.monotonic()
    for _ in range(5):
        r = client.get("/v1/jobs?limit=1")
        answers.append((r.status_code, r.headers.get("retry-after"), r.headers.get("content-type")))
    r = client.post("/v1/jobs", json={**FAST_SPEC, "label": "db down"})
    answers.append((r.status_code, r.headers.get("retry-after"), r.headers.get("content-type")))
    latency = (time.monotonic() - t0) / len(answers)
    time.sleep(2.0)
    proxy.restore()
    back = time.monotonic()
    while (status := client.get("/v1/jobs?limit=1").status_code) != 200:
        time.sleep(0.1)
        if time.monotonic() - back > 30:
            break
    print(
        f"(c) database unreachable: before {before}; during {sorted(set(answers))} "
        f"(mean {latency * 1000:.0f} ms each); after it is back: {status} within "
        f"{time.monotonic() - back:.2f} s, no restart"
    )
    proxy.close()


def drill_time_limit(client: httpx.Client, env: dict[str, str]) -> None:
    limited = {**env, "ARMOPT_SOFT_TIME_LIMIT": "2", "ARMOPT_TIME_LIMIT": "5"}
    w = worker(limited, TMP / "limit.log")
    slow = submit(client, SLOW_SPEC, "past its time limit")
    fast = submit(client, FAST_SPEC, "after the time limit")
    jobs = wait_all(client, [slow, fast], 120)
    print(
        f"(d) solve past its 2 s time limit -> {jobs[0]['state']}: {jobs[0]['error']!r}; "
        f"the next job on the same worker -> {jobs[1]['state']}; worker alive: "
        f"{w.process.poll() is None}"
    )
    w.stop()


def main() -> None:
    with (
        service_stack(TMP, **SETTINGS) as stack,
        httpx.Client(base_url=stack.base, timeout=30) as client,
    ):
        drill_kill(client, stack.env)
        drill_redis(client, stack.env, stack.redis)
        drill_database(stack.env, stack.database.url, stack.redis.url)
        drill_time_limit(client, stack.env)
    print(f"logs: {TMP}")


if __name__ == "__main__":
    main()
