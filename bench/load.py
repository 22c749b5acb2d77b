"""Load drill: the API (uvicorn) on loopback with PostgreSQL and a private Redis.

    .venv/bin/python bench/load.py [--clients 50] [--requests 3000] [--seconds 60]

1. Solver throughput: ``--jobs`` fresh solves with 1 worker process, then with 2
   (``--concurrency 2``), in jobs per minute and their ratio.
2. API load: ``--clients`` concurrent clients (bounded total requests and time) mixing
   submissions (half of them new solves, half reusing a stored result), polls of jobs and
   nearest-movement searches; p50/p95/p99 latency per kind and the error count (any
   non-2xx answer or transport error).
"""

from __future__ import annotations

import argparse
import asyncio
import random
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

from _stack import (
    FAST_SPEC, MEDIUM_SPEC, PrivateDatabase, PrivateRedis, api, environment, free_port,
    wait_all, worker,
)

TMP = Path(tempfile.mkdtemp(prefix="armopt-load-"))

#: A solve of a few seconds: long enough that per-task overheads do not hide the scaling.
THROUGHPUT_SPEC = {**MEDIUM_SPEC, "solver": {"order_max": 20, "intervals": 100}}


def throughput(client: httpx.Client, env: dict[str, str], jobs: int, processes: int) -> float:
    w = worker(env, TMP / f"worker-{processes}.log", concurrency=processes)
    try:
        # Warm the derivation cache and the pool processes.
        warm = [client.post("/v1/jobs", json={**THROUGHPUT_SPEC, "label": "warm", "fresh": True})
                .json()["id"] for _ in range(processes)]
        wait_all(client, warm, 120)
        t0 = time.monotonic()
        ids = [client.post("/v1/jobs", json={**THROUGHPUT_SPEC, "label": f"tp{processes}-{i}",
                                             "fresh": True}).json()["id"]
               for i in range(jobs)]
        done = wait_all(client, ids, 600, interval=1.0)
        elapsed = time.monotonic() - t0
        ok = sum(j["state"] == "succeeded" for j in done)
        rate = 60.0 * ok / elapsed
        print(f"  {processes} worker process(es): {ok}/{jobs} solves in {elapsed:.1f} s "
              f"= {rate:.1f} jobs/min")
        return rate
    finally:
        w.stop()


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


async def load(base: str, clients: int, total: int, seconds: float, seed_job: str) -> None:
    latencies: dict[str, list[float]] = {"submit": [], "poll": [], "search": []}
    errors: dict[str, int] = {}
    known = [seed_job]
    issued = 0
    deadline = time.monotonic() + seconds
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)

    async def one(client: httpx.AsyncClient, rng: random.Random) -> None:
        roll = rng.random()
        if roll < 0.3:
            kind = "submit"
            spec = {**FAST_SPEC, "label": f"load {rng.random()}"}
            if rng.random() < 0.5:  # a new solve (enqueued), else a reused result
                spec["duration"] = round(rng.uniform(0.5, 2.0), 6)
            request = client.post("/v1/jobs", json=spec)
        elif roll < 0.8:
            kind = "poll"
            request = client.get(f"/v1/jobs/{rng.choice(known)}")
        else:
            kind = "search"
            request = client.post("/v1/search", json={"job_id": seed_job, "k": 5})
        t0 = time.perf_counter()
        try:
            response = await request
            elapsed = time.perf_counter() - t0
            if response.status_code >= 300:
                key = f"{kind} {response.status_code}"
                errors[key] = errors.get(key, 0) + 1
                return
            latencies[kind].append(elapsed)
            if kind == "submit":
                known.append(response.json()["id"])
        except httpx.HTTPError as exc:
            key = f"{kind} {type(exc).__name__}"
            errors[key] = errors.get(key, 0) + 1

    async def client_loop(index: int) -> None:
        nonlocal issued
        rng = random.Random(index)
        async with httpx.AsyncClient(base_url=base, timeout=30, limits=limits) as client:
            while issued < total and time.monotonic() < deadline:
                issued += 1
                await one(client, rng)

    t0 = time.monotonic()
    await asyncio.gather(*(client_loop(i) for i in range(clients)))
    wall = time.monotonic() - t0
    count = sum(len(v) for v in latencies.values()) + sum(errors.values())
    print(f"  {clients} clients, {count} requests in {wall:.1f} s ({count / wall:.0f} req/s), "
          f"errors: {sum(errors.values())} {errors or ''}")
    print(f"  {'kind':<7} {'n':>5} {'p50 ms':>8} {'p95 ms':>8} {'p99 ms':>8} {'mean ms':>8}")
    for kind, values in latencies.items():
        ms = [1000 * v for v in values]
        print(f"  {kind:<7} {len(ms):>5} {pct(ms, 50):>8.1f} {pct(ms, 95):>8.1f} "
              f"{pct(ms, 99):>8.1f} {statistics.fmean(ms) if ms else float('nan'):>8.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--requests", type=int, default=3000)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--jobs", type=int, default=12, help="solves per throughput run")
    parser.add_argument("--skip-throughput", action="store_true")
    args = parser.parse_args()

    database = PrivateDatabase()
    redis = PrivateRedis()
    redis.start()
    server = None
    try:
        from service.db import migrate

        migrate(database.url)
        env = environment(database_url=database.url, broker_url=redis.url, web_dir="",
                          cache_dir=str(TMP / "cache"))
        port = free_port()
        server = api(env, TMP / "api.log", port)
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, timeout=30) as client:
            if not args.skip_throughput:
                print("solver throughput (PostgreSQL + Redis):")
                one = throughput(client, env, args.jobs, 1)
                two = throughput(client, env, args.jobs, 2)
                print(f"  ratio 2 vs 1 processes: {two / one:.2f}x")
            # A stored movement to search around, solved by a worker that then stops.
            w = worker(env, TMP / "seed.log")
            seed = client.post("/v1/jobs", json={**FAST_SPEC, "label": "seed"}).json()["id"]
            wait_all(client, [seed], 120)
            w.stop()
        print("API load (no worker running: submissions queue up):")
        asyncio.run(load(base, args.clients, args.requests, args.seconds, seed))
    finally:
        if server is not None:
            server.stop()
        redis.close()
        database.close()
    print(f"logs: {TMP}")


if __name__ == "__main__":
    main()
