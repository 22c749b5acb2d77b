"""The commands ``armopt serve | worker | migrate | run``; ``run`` end to end."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from service.cli import register, worker_command, worker_environment
from service.core.config import ROOT
from tests.service.conftest import FAST_SPEC, SLOW_SPEC, TEST_SETTINGS

ARMOPT = Path(sys.executable).with_name("armopt")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command", required=True))
    return parser


def test_subcommands_and_their_defaults() -> None:
    parser = _parser()
    serve = parser.parse_args(["serve"])
    assert (serve.host, serve.port, callable(serve.func)) == ("127.0.0.1", 8000, True)
    assert parser.parse_args(["worker", "--concurrency", "3"]).concurrency == 3
    assert callable(parser.parse_args(["migrate"]).func)
    run = parser.parse_args(["run", "--port", "9000"])
    assert (run.host, run.port) == ("127.0.0.1", 9000)


def test_worker_command_uses_the_solver_queue_with_one_blas_thread() -> None:
    command = worker_command(2)
    assert command[command.index("--queues") + 1] == "solver"
    assert command[command.index("--concurrency") + 1] == "2"
    env = worker_environment({"PATH": "/bin", "OMP_NUM_THREADS": "8"})
    assert env["OMP_NUM_THREADS"] == env["OPENBLAS_NUM_THREADS"] == env["MKL_NUM_THREADS"] == "1"
    assert env["PATH"] == "/bin"


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _wait_for_line(log: Path, prefix: str, process: subprocess.Popen[bytes]) -> str:
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and process.poll() is None:
        for line in log.read_text().splitlines():
            if line.startswith(prefix):
                return line
        time.sleep(0.2)
    raise AssertionError(f"no {prefix!r} line:\n{log.read_text()[-3000:]}")


def _run_env(**settings: object) -> dict[str, str]:
    """This environment without ARMOPT_*, plus the test settings and ``settings``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("ARMOPT_")}
    env.update({f"ARMOPT_{k.upper()}": str(v) for k, v in {**TEST_SETTINGS, **settings}.items()})
    env["PYTHONPATH"] = str(ROOT)
    return env


def _start_run(
    tmp_path: Path, port: int, **settings: object
) -> tuple[subprocess.Popen[bytes], Path]:
    log = tmp_path / "run.log"
    with log.open("wb") as out:
        process = subprocess.Popen(
            [str(ARMOPT), "run", "--port", str(port)],
            cwd=tmp_path,
            env=_run_env(**settings),
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    return process, log


def _wait_state(client: httpx.Client, job_id: str, wanted: str) -> None:
    deadline = time.monotonic() + 60
    while (state := client.get(f"/v1/jobs/{job_id}").json()["state"]) != wanted:
        assert state in ("queued", "running") and time.monotonic() < deadline, state
        time.sleep(0.1)


def _ctrl_c(process: subprocess.Popen[bytes], log: Path) -> float:
    """Send SIGINT (Ctrl-C); the seconds until ``process`` exited with status 0."""
    start = time.monotonic()
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=30) == 0, log.read_text()[-3000:]
    return time.monotonic() - start


@pytest.mark.slow
def test_run_on_a_fresh_directory_then_ctrl_c(tmp_path: Path) -> None:
    assert ARMOPT.exists(), f"the armopt console script is not installed at {ARMOPT} (make install)"
    port = _free_port()
    process, log = _start_run(tmp_path, port)
    try:
        line = _wait_for_line(log, "armopt dashboard:", process)
        url = f"http://127.0.0.1:{port}/"
        assert line == f"armopt dashboard: {url}"
        assert (tmp_path / "var" / "armopt.db").exists()
        children = _children(process.pid)
        assert len(children) == 2, "the API and one worker"

        with httpx.Client(base_url=url, timeout=10) as client:
            assert client.get("/readyz").status_code == 200
            job = client.post("/v1/jobs", json=FAST_SPEC).json()
            _wait_state(client, job["id"], "succeeded")

        # Idle: Ctrl-C says what it stops and is done within 3 s (Celery alone takes 5-7 s).
        seconds = _ctrl_c(process, log)
        assert (
            "armopt: stopping the API and the worker (Ctrl-C again to stop at once)"
            in log.read_text()
        )
        assert seconds < 3.0, f"an idle `armopt run` took {seconds:.1f} s to stop"
        assert log.read_text().rstrip().endswith("armopt: stopped")
        assert not [pid for pid in children if Path(f"/proc/{pid}").exists()], "children reaped"
        with pytest.raises(httpx.ConnectError):
            httpx.get(url + "healthz", timeout=2)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.mark.slow
def test_ctrl_c_names_the_running_job_and_a_second_one_forces(tmp_path: Path) -> None:
    port = _free_port()
    # A worker that would wait a minute for its running solve.
    process, log = _start_run(tmp_path, port, shutdown_timeout=60)
    try:
        _wait_for_line(log, "armopt dashboard:", process)
        children = _children(process.pid)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/", timeout=10) as client:
            job = client.post("/v1/jobs", json={**SLOW_SPEC, "fresh": True}).json()
            _wait_state(client, job["id"], "running")
        process.send_signal(signal.SIGINT)
        line = _wait_for_line(log, "armopt: stopping: waiting up to", process)
        assert line == (
            f"armopt: stopping: waiting up to 65 s for the worker to finish its running "
            f"job {job['id'][:8]} (Ctrl-C again to stop at once)"
        )
        time.sleep(0.5)
        assert process.poll() is None, "a busy worker is waited for"
        seconds = _ctrl_c(process, log)
        assert "armopt: stopping at once" in log.read_text()
        assert seconds < 3.0, f"the second Ctrl-C took {seconds:.1f} s"
        assert not [pid for pid in children if Path(f"/proc/{pid}").exists()], "children killed"
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.mark.slow
@pytest.mark.parametrize("command", ["run", "serve", "make"])
def test_a_busy_port_is_refused_at_once(tmp_path: Path, command: str) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        argv = (
            ["make", "-s", "-C", str(ROOT), "run", f"PORT={port}"]
            if command == "make"
            else [str(ARMOPT), command, "--port", str(port)]
        )
        done = subprocess.run(
            argv, cwd=tmp_path, env=_run_env(), capture_output=True, text=True, timeout=60
        )
    assert done.returncode != 0
    assert f"armopt: port {port} is in use on 127.0.0.1" in done.stderr
    assert "armopt dashboard" not in done.stdout + done.stderr
    assert not (tmp_path / "var").exists(), "refused before migrating"
