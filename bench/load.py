"""Load drill: the API (uvicorn) on loopback with PostgreSQL and a private Redis.

    .venv/bin/python bench/load.py [--clients 50] [--rates 50,100,200,300] [--seconds 20]

1. Solver throughput: ``--jobs`` fresh solves with 1 worker process, then with 2
   (``--concurrency 2``), in jobs per minute and their ratio.
2. API latency under load: ``--clients`` clients, at most one request in flight each,
   mixing submissions (half of them new solves, half reusing a stored result), polls of
   jobs and nearest-movement searches. For each offered rate of ``--rates`` (requests/s
   over all clients, Poisson arrivals) and then unpaced (each client sends its next request
   as soon as the last is answered: the capacity), bounded by ``--requests`` and
   ``--seconds`` per phase: p50/p95/p99 latency per kind and the error count (any non-2xx
   answer or transport error). Unpaced, latency is set by the queue (Little's law:
   clients / throughput), not by the service time; the latency target is read at the
   offered rates. ``--solving N`` keeps N worker processes solving the submitted jobs
   during these phases (on 2 cores, the API then shares the machine with the solver).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import random
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import httpx
from _stack import FAST_SPEC, MEDIUM_SPEC, service_stack, wait_all, worker

TMP = Path(tempfile.mkdtemp(prefix="armopt-load-"))

#: The issue's latency target of a submission (p99), in ms.
TARGET_MS = 100.0

#: A solve of about 2 s: long enough that per-task overheads do not hide the scaling.
THROUGHPUT_SPEC = {**MEDIUM_SPEC, "solver": {"order_max": 30, "intervals": 100}}


def throughput(client: httpx.Client, env: dict[str, str], jobs: int, processes: int) -> float:
    """Solves per minute of one worker with ``processes`` pool processes.

    Timed by the server's clocks: from the first submission (``created_at``) to the last
    ``finished_at``, so that the polling interval does not enter the figure.
    """
    w = worker(env, TMP / f"worker-{processes}.log", concurrency=processes)
    try:
        # Warm the derivation cache and the pool processes.
        warm = [
            client.post(
                "/v1/jobs", json={**THROUGHPUT_SPEC, "label": "warm", "fresh": True}
            ).json()["id"]
            for _ in range(processes)
        ]
        wait_all(client, warm, 120)
        ids = [
            client.post(
                "/v1/jobs", json={**THROUGHPUT_SPEC, "label": f"tp{processes}-{i}", "fresh": True}
            ).json()["id"]
            for i in range(jobs)
        ]
        done = wait_all(client, ids, 900, interval=0.5)
        ok = [j for j in done if j["state"] == "succeeded"]
        first = min(datetime.fromisoformat(j["created_at"]) for j in done)
        last = max(datetime.fromisoformat(j["finished_at"]) for j in ok) if ok else first
        elapsed = (last - first).total_seconds()
        rate = 60.0 * len(ok) / elapsed if elapsed > 0 else float("nan")
        solve = (
            statistics.median(
                (
                    datetime.fromisoformat(j["finished_at"])
                    - datetime.fromisoformat(j["started_at"])
                ).total_seconds()
                for j in ok
            )
            if ok
            else float("nan")
        )
        print(
            f"  {processes} worker process(es): {len(ok)}/{jobs} solves in {elapsed:.1f} s "
            f"= {rate:.1f} jobs/min (median solve {solve:.2f} s)"
        )
        return rate
    finally:
        w.stop()


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


@dataclass
class Phase:
    """The figures of one load phase."""

    latencies: dict[str, list[float]] = field(
        default_factory=lambda: {"submit": [], "poll": [], "search": []}
    )
    errors: dict[str, int] = field(default_factory=dict)
    wall: float = 0.0

    @property
    def count(self) -> int:
        return sum(len(v) for v in self.latencies.values()) + sum(self.errors.values())


async def load(
    clients: list[httpx.AsyncClient],
    total: int,
    seconds: float,
    seed_job: str,
    rate: float | None,
    seed: int = 0,
) -> Phase:
    """Drive the API with ``clients``, paced at ``rate`` requests/s in all (``None``: unpaced).

    Paced, a request's latency counts from the time it was due, so that a client that falls
    behind its schedule (the service was slow) is charged the wait (no coordinated omission).
    ``seed`` varies the random choices between phases.
    """
    phase = Phase()
    known = [seed_job]
    issued = 0
    t0 = time.monotonic()
    deadline = t0 + seconds

    async def one(client: httpx.AsyncClient, rng: random.Random, due: float) -> None:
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
        start = min(due, time.monotonic())
        try:
            response = await request
            elapsed = time.monotonic() - start
            if response.status_code >= 300:
                key = f"{kind} {response.status_code}"
                phase.errors[key] = phase.errors.get(key, 0) + 1
                return
            phase.latencies[kind].append(elapsed)
            if kind == "submit":
                known.append(response.json()["id"])
        except httpx.HTTPError as exc:
            key = f"{kind} {type(exc).__name__}"
            phase.errors[key] = phase.errors.get(key, 0) + 1

    async def client_loop(index: int) -> None:
        nonlocal issued
        rng = random.Random(1000 * seed + index)
        due = time.monotonic()
        while True:
            if rate is not None:  # Poisson arrivals, len(clients) / rate s apart on average
                due += rng.expovariate(rate / len(clients))
                if due >= deadline:
                    return
                await asyncio.sleep(max(0.0, due - time.monotonic()))
            if issued >= total or time.monotonic() >= deadline:
                return
            issued += 1
            await one(clients[index], rng, due if rate is not None else time.monotonic())

    await asyncio.gather(*(client_loop(i) for i in range(len(clients))))
    phase.wall = time.monotonic() - t0
    return phase


async def phases(
    base: str, args: argparse.Namespace, seed: str
) -> list[tuple[float | None, Phase]]:
    """A warm-up phase (not reported), then one phase per offered rate, then unpaced.

    Each client is an ``httpx.AsyncClient`` with one keep-alive connection, made before the
    timed phases (making 50 of them blocks the event loop for ~0.3 s).
    """
    async with contextlib.AsyncExitStack() as stack:
        clients = [
            await stack.enter_async_context(httpx.AsyncClient(base_url=base, timeout=30))
            for _ in range(args.clients)
        ]
        # Warm-up: opens the connections and lets each API process import and compile
        # what its first submission and search need (a cold process answers its first
        # requests in ~250 ms).
        await load(clients, 10 * args.clients, 5.0, seed, None)
        return [
            (rate, await load(clients, args.requests, args.seconds, seed, rate, phase + 1))
            for phase, rate in enumerate([*args.rates, None])
        ]


def report(phase: Phase, clients: int, rate: float | None) -> None:
    offered = f"paced at {rate:g} req/s" if rate is not None else "unpaced (capacity)"
    errors = sum(phase.errors.values())
    print(
        f"  {clients} clients, {offered}: {phase.count} requests in {phase.wall:.1f} s "
        f"({phase.count / phase.wall:.0f} req/s), errors: {errors} {phase.errors or ''}"
    )
    print(f"    {'kind':<7} {'n':>5} {'p50 ms':>8} {'p95 ms':>8} {'p99 ms':>8} {'mean ms':>8}")
    for kind, values in phase.latencies.items():
        ms = [1000 * v for v in values]
        print(
            f"    {kind:<7} {len(ms):>5} {pct(ms, 50):>8.1f} {pct(ms, 95):>8.1f} "
            f"{pct(ms, 99):>8.1f} {statistics.fmean(ms) if ms else float('nan'):>8.1f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--requests", type=int, default=5000, help="bound per phase")
    parser.add_argument("--seconds", type=float, default=20.0, help="bound per phase")
    parser.add_argument(
        "--rates",
        type=lambda text: [float(r) for r in text.split(",") if r],
        default=[50.0, 100.0, 200.0, 300.0],
        help="offered rates in req/s, comma-separated",
    )
    parser.add_argument("--jobs", type=int, default=16, help="solves per throughput run")
    parser.add_argument("--api-workers", type=int, default=2, help="ARMOPT_API_WORKERS")
    parser.add_argument(
        "--solving",
        type=int,
        default=0,
        help="worker processes solving the submitted jobs during the API load (default none)",
    )
    parser.add_argument("--skip-throughput", action="store_true")
    args = parser.parse_args()

    with service_stack(
        TMP, web_dir="", cache_dir=str(TMP / "cache"), api_workers=args.api_workers
    ) as stack:
        env, base = stack.env, stack.base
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
        solving = (
            f"{args.solving} worker process(es) solving the submissions meanwhile"
            if args.solving
            else "no worker running: submissions queue up"
        )
        print(f"API load ({args.api_workers} API processes; {solving}):")
        busy = worker(env, TMP / "solving.log", concurrency=args.solving) if args.solving else None
        try:
            results = asyncio.run(phases(base, args, seed))
        finally:
            if busy is not None:
                busy.stop()
        met = []
        for rate, phase in results:
            report(phase, args.clients, rate)
            if (
                rate is not None
                and not phase.errors
                and pct([1000 * v for v in phase.latencies["submit"]], 99) < TARGET_MS
            ):
                met.append(f"{rate:g}")
        print(
            f"  submit p99 < {TARGET_MS:g} ms with zero errors at offered rates (req/s): "
            f"{', '.join(met) or 'none'}"
        )
    print(f"logs: {TMP}")


if __name__ == "__main__":
    main()
