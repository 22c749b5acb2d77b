"""A real package: the wheel, installed non-editable in a fresh virtual environment and run
from a temporary directory, migrates, serves the dashboard and the catalog, solves, and
reproduces an example.

The wheel is built by pip (setuptools from PyPI or the pip cache) and installed with
``--no-deps``; its dependencies come from this test's own environment through a ``.pth``
line, so that the test runs in seconds and offline. The test asserts that ``solver`` and
``service`` are imported from the fresh environment, not from the checkout.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("package")
    wheels, source = tmp / "wheels", tmp / "source"
    # a clean copy of the sources, so that no stale build/ of the checkout leaks into the wheel
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build", "var", ".*")
    for name in ("solver", "service", "web", "migrations", "examples"):
        shutil.copytree(ROOT / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(source)],
        check=True,
        cwd=tmp,
        timeout=120,
    )
    (wheel,) = wheels.glob("armopt-*.whl")
    env_dir = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(env_dir)], check=True, timeout=120)
    purelib = subprocess.run(
        [
            str(env_dir / "bin" / "python"),
            "-c",
            "import sysconfig; print(sysconfig.get_path('purelib'))",
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(purelib, "armopt-test-dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    subprocess.run(
        [str(env_dir / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", str(wheel)],
        check=True,
        cwd=tmp,
        timeout=120,
    )
    return env_dir


def _env(tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ARMOPT_") and k != "PYTHONPATH"}
    env.update(
        ARMOPT_DATABASE_URL=f"sqlite:///{tmp}/jobs.db",
        ARMOPT_BROKER_URL=f"sqla+sqlite:///{tmp}/broker.sqlite",
        ARMOPT_CACHE_DIR=str(tmp / "cache"),
    )
    return env


@pytest.mark.slow
def test_installed_wheel_works_from_any_directory(venv: Path, tmp_path: Path) -> None:
    bin_ = venv / "bin"
    env = _env(tmp_path)

    def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=timeout
        )

    where = run(
        str(bin_ / "python"),
        "-c",
        "import solver, service, service.core.db, service.core.config as c; "
        "print(solver.__file__); print(service.core.db.MIGRATIONS_DIR); print(c.WEB_DIR)",
    )
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert line.startswith(str(venv)), where.stdout  # the installed copy, not the checkout

    spec = tmp_path / "spec.json"
    spec.write_text(
        json.dumps(
            {
                "model": {"type": "planar2"},
                "cost": {"type": "msd", "m": 1},
                "boundary": {
                    "type": "discrete",
                    "start": {"q": [0.2, 1.0]},
                    "end": {"q": [1.0, 0.6]},
                },
                "solver": {"order_max": 4, "intervals": 10},
            }
        )
    )
    solved = run(str(bin_ / "armopt"), "solve", str(spec), "--json")
    assert solved.returncode == 0, solved.stderr
    assert json.loads(solved.stdout)["status"] == "converged"

    reproduced = run(str(bin_ / "armopt"), "reproduce", "--only", "msd-m1")
    assert reproduced.returncode == 0, reproduced.stdout + reproduced.stderr
    assert "Table 1" in reproduced.stdout and "msd-m1" in reproduced.stdout

    migrated = run(str(bin_ / "armopt"), "migrate")
    assert migrated.returncode == 0, migrated.stderr
    assert (tmp_path / "jobs.db").is_file()

    port = _free_port()
    server = subprocess.Popen(
        [str(bin_ / "armopt"), "run", "--port", str(port)],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while True:
            try:
                page = httpx.get(base + "/", timeout=2)
                break
            except httpx.TransportError:
                assert server.poll() is None and time.monotonic() < deadline, (
                    "armopt run did not start"
                )
                time.sleep(0.3)
        assert page.status_code == 200 and "<html" in page.text.lower()
        script = httpx.get(base + "/js/main.js")  # the dashboard's modules are package data
        assert script.status_code == 200 and "import" in script.text
        catalog = httpx.get(base + "/v1/catalog").json()
        assert {m["type"] for m in catalog["models"]} >= {"planar2", "arm4", "planar"}
        assert {c["type"] for c in catalog["costs"]} >= {"msd", "mctc", "geodesic"}
        schema = httpx.get(base + "/openapi.json").json()
        assert "ResultDocument" in schema["components"]["schemas"]
        examples = httpx.get(base + "/v1/examples").json()
        assert any(item["name"] == "msd-m1" for item in examples["items"])
        job = httpx.post(base + "/v1/jobs", json=json.loads(spec.read_text())).json()
        deadline = time.monotonic() + 60
        while (state := httpx.get(f"{base}/v1/jobs/{job['id']}").json()["state"]) in (
            "queued",
            "running",
        ):
            assert time.monotonic() < deadline, "the job did not finish"
            time.sleep(0.3)
        assert state == "succeeded"
        result = httpx.get(f"{base}/v1/jobs/{job['id']}/result").json()
        assert result["coefficients"]["signature"] == "jacobi/m1/N10/n2/v1"
    finally:
        os.killpg(server.pid, signal.SIGINT)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()
