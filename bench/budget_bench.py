"""The reads of the job list while 40 heavy expressions are submitted at once.

The issue's acceptance: 40 submissions of the two expressions too complex to derive (a
product of 100 sines on planar2, arm4 with m = 6), from 40 threads, leave ``GET /v1/jobs``
p95 under 200 ms. This runs ``armopt serve`` (one process) on a private SQLite database
(seeded with 200 stored jobs), and measures, interleaved round by round, the p95 of a
reader's ``GET /v1/jobs?limit=20`` with the burst (ours) and without it (the peer: the same
reader alone), and the latency of each heavy submission (all 422; 40 connections of one
client). One submission of each kind warms the server first.

    .venv/bin/python bench/budget_bench.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.core.config import Settings  # noqa: E402
from service.core.db import migrate, session_scope  # noqa: E402
from service.domain import jobs  # noqa: E402
from solver.contract.spec import ProblemSpec  # noqa: E402
from tests.heavy_expressions import ARM4_M6, sine_product  # noqa: E402

SPEC = json.loads((ROOT / "examples" / "msd-m1.json").read_text())
PLANAR = {
    **copy.deepcopy(SPEC),
    "cost": {"type": "expression", "lagrangian": sine_product(100), "m": 3},
}
ARM4 = {
    "model": {"type": "arm4"},
    "cost": {"type": "expression", "lagrangian": ARM4_M6, "m": 6},
    "duration": 1.0,
    "boundary": {
        "type": "discrete",
        "start": {"q": [0.1, 0.2, 0.3, 0.4]},
        "end": {"q": [0.5, 0.6, 0.7, 0.8]},
    },
}


def _serve(settings: Settings) -> tuple[subprocess.Popen[bytes], str]:
    """``armopt serve`` (one uvicorn process) on ``settings``: the server apart from the
    bench's own client threads."""
    with socket.create_server(("127.0.0.1", 0)) as probe:
        port = probe.getsockname()[1]
    env = {k: v for k, v in os.environ.items() if not k.startswith("ARMOPT_")}
    env.update(
        {
            f"ARMOPT_{k.upper()}": "" if v is None else str(v)
            for k, v in settings.model_dump().items()
        }
    )
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    server = subprocess.Popen(
        [sys.executable, "-m", "service", "serve", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return server, url
        except httpx.HTTPError:
            assert time.monotonic() < deadline, "the server did not start"
            time.sleep(0.2)


def _reads(client: httpx.Client, until: threading.Event, at_least: int) -> list[float]:
    out: list[float] = []
    while not until.is_set() or len(out) < at_least:
        started = time.perf_counter()
        assert client.get("/v1/jobs", params={"limit": 20}).status_code == 200
        out.append(time.perf_counter() - started)
    return out


def _burst(client: httpx.Client) -> list[float]:
    def submit(i: int) -> float:
        started = time.perf_counter()
        response = client.post("/v1/jobs", json={**(PLANAR, ARM4)[i % 2], "label": f"b{i}"})
        assert response.status_code == 422, response.text
        return time.perf_counter() - started

    with ThreadPoolExecutor(40) as pool:
        return list(pool.map(submit, range(40)))


def _burst_then(client: httpx.Client, out: list[float], done: threading.Event) -> None:
    out.extend(_burst(client))
    done.set()


def p95(values: list[float]) -> float:
    return statistics.quantiles(values, n=20)[-1]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="armopt-budget-"))
    settings = Settings(
        database_url=f"sqlite:///{tmp}/armopt.db",
        broker_url=f"sqla+sqlite:///{tmp}/broker.sqlite",
        web_dir="",
        warm_up_examples="",
        cache_dir=str(tmp / "cache"),
    )
    migrate(settings.database_url)
    with session_scope(settings.database_url) as session:
        for i in range(200):
            jobs.submit(
                session,
                ProblemSpec.model_validate(
                    {**SPEC, "label": f"seed {i}", "duration": 1.0 + i / 1000}
                ),
            )
    server, url = _serve(settings)
    submitter = httpx.Client(base_url=url, timeout=60, limits=httpx.Limits(max_connections=40))
    ours: list[float] = []
    peer: list[float] = []
    submissions: list[float] = []
    with httpx.Client(base_url=url, timeout=60) as client:
        for body in (PLANAR, ARM4):  # warm: SymPy imported, the models' kinematics built
            assert client.post("/v1/jobs", json=body).status_code == 422
        for _ in range(args.rounds):
            done = threading.Event()
            timer = threading.Timer(1.0, done.set)
            timer.start()
            peer += _reads(client, done, 40)
            done = threading.Event()
            burst: list[float] = []
            thread = threading.Thread(target=_burst_then, args=(submitter, burst, done))
            thread.start()
            ours += _reads(client, done, 40)
            thread.join()
            submissions += burst
    submitter.close()
    server.terminate()
    server.wait(10)
    print(f"GET /v1/jobs?limit=20, {args.rounds} rounds interleaved")
    print(
        f"  alone (peer):          p95 {1000 * p95(peer):7.1f} ms  median "
        f"{1000 * statistics.median(peer):6.1f} ms  ({len(peer)} reads)"
    )
    print(
        f"  during 40 heavy posts: p95 {1000 * p95(ours):7.1f} ms  median "
        f"{1000 * statistics.median(ours):6.1f} ms  ({len(ours)} reads)"
    )
    print(f"  ratio of the p95s: {p95(ours) / p95(peer):.2f}")
    print(
        f"heavy submissions (422): p95 {1000 * p95(submissions):.1f} ms, max "
        f"{1000 * max(submissions):.1f} ms ({len(submissions)})"
    )


if __name__ == "__main__":
    main()
