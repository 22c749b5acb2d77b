"""The service's subcommands of ``armopt``: ``serve``, ``worker``, ``migrate``, ``run``.

``solver.cli`` discovers :func:`register` through the entry-point group
``armopt.commands``; ``python -m service <command>`` runs the same commands without it.

- ``armopt migrate [--wait SECONDS]``: upgrade the database of ``ARMOPT_DATABASE_URL`` to the
  latest schema, retrying for ``--wait`` s while the database does not answer.
- ``armopt serve``: the API (uvicorn) on ``--host``/``--port``.
- ``armopt worker``: a Celery worker on the solver queue, one BLAS thread per process.
- ``armopt run``: migrate, then the API and one worker as child processes until Ctrl-C.

``serve`` and ``run`` refuse a port that is in use at once (exit 1, "port N is in use"),
before anything starts. The first Ctrl-C of ``run`` says what it waits for (the worker's
running jobs, if any) and stops within about a second when the worker is idle; a second
Ctrl-C stops everything at once.
"""

from __future__ import annotations

import argparse
import errno
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Any

import httpx
from sqlalchemy import select
from sqlalchemy.engine import make_url
from sqlalchemy.exc import OperationalError, SQLAlchemyError

from service.core.config import get_settings
from service.core.db import migrate, session_scope
from service.core.tables import Job, JobState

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
        sys.executable,
        "-m",
        "celery",
        "-A",
        "service.worker.tasks:celery_app",
        *(["--quiet"] if settings.log_format == "json" else []),  # no ASCII-art banner
        "worker",
        "--queues",
        settings.queue,
        "--concurrency",
        str(concurrency or settings.worker_concurrency),
        "--pool",
        "prefork",
        "--loglevel",
        settings.log_level.upper(),
        "--hostname",
        f"armopt-{os.getpid()}@%h",
        "--without-mingle",
        "--without-gossip",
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


def port_in_use(host: str, port: int) -> bool:
    """Whether ``host:port`` is taken: a bind as uvicorn makes it (``SO_REUSEADDR``) fails."""
    for family, kind, proto, _, address in socket.getaddrinfo(
        host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
    ):
        with socket.socket(family, kind, proto) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                sock.bind(address)
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    return True
                raise
    return False


def _refuse_busy_port(host: str, port: int) -> bool:
    """Print why and return True when ``port`` is taken (nothing has started yet)."""
    if not port_in_use(host, port):
        return False
    print(
        f"armopt: port {port} is in use on {host}; choose another one with --port "
        f"(make run PORT=...)",
        file=sys.stderr,
        flush=True,
    )
    return True


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service.core import logs

    if _refuse_busy_port(args.host, args.port):
        return 1
    note = _access_note(args.host)
    if note is None:
        print(
            f"armopt: refusing to serve an open API on {args.host}: set ARMOPT_API_TOKENS "
            "(or ARMOPT_ALLOW_OPEN=true behind a private network)",
            file=sys.stderr,
            flush=True,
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
    wait = getattr(args, "wait", 0.0)
    deadline = time.monotonic() + wait
    while True:
        try:
            migrate(url)
            break
        except OperationalError as exc:  # the database does not answer (yet)
            if time.monotonic() >= deadline:
                print(
                    f"armopt: cannot reach the database {_redact(url)}: {exc.orig or exc}",
                    file=sys.stderr,
                    flush=True,
                )
                return 1
            left = deadline - time.monotonic()
            print(
                f"armopt: database {_redact(url)} not ready; retrying for {left:.0f} s more",
                file=sys.stderr,
                flush=True,
            )
            time.sleep(min(2.0, max(0.1, left)))
    print(f"armopt: database migrated to the latest schema ({_redact(url)})", flush=True)
    return 0


def _redact(url: str) -> str:
    return make_url(url).render_as_string(hide_password=True)


def _wait_until_up(url: str, process: subprocess.Popen[Any], timeout: float = 60.0) -> bool:
    """Whether ``process`` (still running) answers ``/healthz`` at ``url`` within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        try:
            if httpx.get(url + "healthz", timeout=1.0).status_code == 200:
                return process.poll() is None
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    return False


def _running_jobs(worker_pid: int) -> list[str] | None:
    """Ids of the jobs the worker of ``armopt run`` (``worker_pid``) is solving; ``None``
    if the database cannot tell (then the worker is given its full shutdown time)."""
    try:
        with session_scope(get_settings().database_url) as session:
            rows = session.scalars(
                select(Job.id).where(
                    Job.state == JobState.running.value,
                    Job.worker.startswith(f"armopt-{worker_pid}@"),
                )
            )
            return list(rows)
    except SQLAlchemyError:
        return None


def _run(args: argparse.Namespace) -> int:
    if _refuse_busy_port(args.host, args.port):
        return 1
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
        interrupted = stop.is_set()
        stop.clear()
        _shutdown(api, worker, stop)
    finally:
        for child in children:
            if child.poll() is None:  # an exception above: leave nothing behind
                _kill_group(child)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    # Nothing is left to clean up (the children are reaped, the output is flushed below): skip
    # the interpreter's teardown of some 700 modules, 1-2 s on a loaded machine, so that an
    # idle `armopt run` stops within the 3 s a Ctrl-C should take.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0 if interrupted else 1)


#: Seconds an idle worker is given to finish its warm shutdown before it is killed.
IDLE_GRACE = 1.0


def _shutdown(
    api: subprocess.Popen[Any], worker: subprocess.Popen[Any], force: threading.Event
) -> None:
    """Stop the API and the worker, saying what is waited for; ``force`` (a second Ctrl-C)
    kills both at once.

    An idle worker (no running job in the database) is killed after :data:`IDLE_GRACE` s:
    Celery's warm shutdown of an idle prefork worker takes several seconds and loses
    nothing (messages are acknowledged late). A busy worker gets ``shutdown_timeout`` s
    to finish its jobs (they are re-queued after that).
    """
    for child in (api, worker):
        if child.poll() is None:
            child.terminate()
    running = _running_jobs(worker.pid) if worker.poll() is None else []
    budget = get_settings().shutdown_timeout + 5.0
    if running:
        ids = ", ".join(job_id[:8] for job_id in running)
        print(
            f"armopt: stopping: waiting up to {budget:.0f} s for the worker to finish its running "
            f"job{'s' if len(running) > 1 else ''} {ids} (Ctrl-C again to stop at once)",
            flush=True,
        )
    else:
        print("armopt: stopping the API and the worker (Ctrl-C again to stop at once)", flush=True)
    start = time.monotonic()
    while any(child.poll() is None for child in (api, worker)):
        if force.is_set():
            print("armopt: stopping at once", flush=True)
            break
        elapsed = time.monotonic() - start
        if elapsed > budget:
            break
        if worker.poll() is None and elapsed > IDLE_GRACE and _running_jobs(worker.pid) == []:
            _kill_group(worker)
        time.sleep(0.1)
    for child in (api, worker):
        if child.poll() is None:
            _kill_group(child)
    print("armopt: stopped", flush=True)


def _kill_group(child: subprocess.Popen[Any]) -> None:
    """SIGKILL ``child`` and its process group (the worker's pool processes) and reap it."""
    try:
        os.killpg(child.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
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
        "--concurrency",
        type=int,
        default=None,
        help="solver processes (default ARMOPT_WORKER_CONCURRENCY, 1)",
    )
    worker.set_defaults(func=_worker)

    migrate = subparsers.add_parser("migrate", help="upgrade the database schema")
    migrate.add_argument(
        "--wait",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="retry this long while the database does not answer (containers starting together)",
    )
    migrate.set_defaults(func=_migrate)

    run = subparsers.add_parser("run", help="migrate, then run the API and one worker until Ctrl-C")
    _add_address(run)
    run.set_defaults(func=_run)
