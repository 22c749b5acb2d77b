"""The service's subcommands of ``armopt``: ``serve``, ``worker``, ``migrate``, ``run``.

``solver.cli`` discovers :func:`register` through the entry-point group
``armopt.commands``; ``python -m service <command>`` runs the same commands without it.

- ``armopt migrate``: upgrade the database of ``ARMOPT_DATABASE_URL`` to the latest schema.
- ``armopt serve``: the API (uvicorn) on ``--host``/``--port``.
- ``armopt worker``: a Celery worker on the solver queue, one BLAS thread per process.
- ``armopt run``: migrate, then the API and one worker as child processes until Ctrl-C.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Any

import httpx
from sqlalchemy.engine import make_url

from service.config import get_settings
from service.db import migrate

__all__ = ["register", "worker_command", "worker_environment"]

#: Thread-count variables of the BLAS/OpenMP libraries numpy and scipy may load.
BLAS_THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def worker_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with one BLAS thread per process."""
    env = dict(os.environ if base is None else base)
    env.update({name: "1" for name in BLAS_THREAD_VARIABLES})
    return env


def worker_command(concurrency: int | None = None) -> list[str]:
    """The command line of a Celery worker on the solver queue."""
    settings = get_settings()
    return [
        sys.executable, "-m", "celery", "-A", "service.tasks:celery_app",
        *(["--quiet"] if settings.log_format == "json" else []),  # no ASCII-art banner
        "worker",
        "--queues", settings.queue,
        "--concurrency", str(concurrency or settings.worker_concurrency),
        "--pool", "prefork",
        "--loglevel", settings.log_level.upper(),
        "--hostname", f"armopt-{os.getpid()}@%h",
        "--without-mingle", "--without-gossip",
    ]


LOOPBACK = ("127.0.0.1", "localhost", "::1")


def _access_note(host: str) -> str | None:
    """The access line printed at start, or ``None`` if an open API must not bind ``host``."""
    settings = get_settings()
    if settings.write_token_set:
        reads = "need a token too" if settings.protect_reads else "are open"
        return f"armopt: writes need a bearer token (ARMOPT_API_TOKENS); reads {reads}"
    if host not in LOOPBACK and not settings.allow_open:
        return None
    where = "on loopback only" if host in LOOPBACK else f"on {host} (ARMOPT_ALLOW_OPEN)"
    return f"armopt: no ARMOPT_API_TOKENS: the API is open, without tokens, {where}"


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service import logs

    note = _access_note(args.host)
    if note is None:
        print(
            f"armopt: refusing to serve an open API on {args.host}: set ARMOPT_API_TOKENS "
            "(or ARMOPT_ALLOW_OPEN=true behind a private network)",
            file=sys.stderr, flush=True,
        )
        return 2
    print(note, flush=True)
    settings = get_settings()
    uvicorn.run(
        "service.api:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        workers=settings.api_workers,
        log_config=logs.server_config(settings.log_level, settings.log_format),
        log_level=settings.log_level.lower(),
    )
    return 0


def _worker(args: argparse.Namespace) -> int:
    command = worker_command(args.concurrency)
    # exec: the BLAS settings must be in place before numpy is first imported.
    os.execvpe(command[0], command, worker_environment())


def _migrate(args: argparse.Namespace) -> int:
    url = get_settings().database_url
    migrate(url)
    print(f"armopt: database migrated to the latest schema ({_redact(url)})", flush=True)
    return 0


def _redact(url: str) -> str:
    return make_url(url).render_as_string(hide_password=True)


def _wait_until_up(url: str, process: subprocess.Popen[Any], timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        try:
            if httpx.get(url + "healthz", timeout=1.0).status_code == 200:
                return True
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    return False


def _run(args: argparse.Namespace) -> int:
    status = _migrate(args)
    if status:
        return status
    me = [sys.executable, "-m", "service"]
    # New sessions: Ctrl-C reaches only this process, which stops the children in order.
    api = subprocess.Popen(
        [*me, "serve", "--host", args.host, "--port", str(args.port)], start_new_session=True
    )
    worker = subprocess.Popen([*me, "worker"], start_new_session=True)
    children = [api, worker]
    stop = threading.Event()
    previous = {
        signum: signal.signal(signum, lambda *_: stop.set())
        for signum in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        host = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
        url = f"http://{host}:{args.port}/"
        if _wait_until_up(url, api):
            print(f"armopt dashboard: {url}", flush=True)
            print("armopt: press Ctrl-C to stop", flush=True)
        while not stop.wait(0.5):
            if any(child.poll() is not None for child in children):
                print("armopt: a child process exited; stopping", file=sys.stderr, flush=True)
                break
    finally:
        _stop(children, get_settings().shutdown_timeout + 5.0)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0 if stop.is_set() else 1


def _stop(children: list[subprocess.Popen[Any]], timeout: float) -> None:
    """SIGTERM the children, then SIGKILL those still running after ``timeout`` s."""
    for child in children:
        if child.poll() is None:
            child.terminate()
    deadline = time.monotonic() + timeout
    for child in children:
        try:
            child.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def _add_address(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="interface (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")


def register(subparsers: Any) -> None:
    """Add the service's subcommands to the ``armopt`` parser's ``subparsers``."""
    serve = subparsers.add_parser("serve", help="run the HTTP API")
    _add_address(serve)
    serve.set_defaults(func=_serve)

    worker = subparsers.add_parser("worker", help="run a Celery worker on the solver queue")
    worker.add_argument(
        "--concurrency", type=int, default=None,
        help="solver processes (default ARMOPT_WORKER_CONCURRENCY, 1)",
    )
    worker.set_defaults(func=_worker)

    migrate = subparsers.add_parser("migrate", help="upgrade the database schema")
    migrate.set_defaults(func=_migrate)

    run = subparsers.add_parser(
        "run", help="migrate, then run the API and one worker until Ctrl-C"
    )
    _add_address(run)
    run.set_defaults(func=_run)
