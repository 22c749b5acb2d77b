"""What the README promises a new user, run as written: the production block, the README's
command outputs, ``migrate --wait``, and the compose file and image commands (without Docker:
their structure is read, their commands are run outside a container)."""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
import yaml

from service.core.config import ROOT
from tests.service.conftest import FAST_SPEC
from tests.service.test_cli import _free_port, _parser, _run_env, _wait_for_line

BIN = Path(sys.executable).parent
README = (ROOT / "README.md").read_text()
#: The guide's page of the production block.
PRODUCTION = (ROOT / "docs/guide/production.md").read_text()


def _sh_block(text: str) -> str:
    match = re.search(r"```sh\n(.*?)```", text, re.S)
    assert match, "no sh block"
    return match.group(1)


def _stop_group(process: subprocess.Popen[Any]) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGINT)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


@pytest.mark.slow
def test_the_production_block_works_when_pasted(tmp_path: Path) -> None:
    """The README's block, with this machine's database, broker and a free port: the
    variables reach serve and the worker (a job submitted with the printed token is solved)."""
    block = _sh_block(PRODUCTION)
    port = _free_port()
    ours = {
        "ARMOPT_DATABASE_URL": f"sqlite:///{tmp_path}/prod.db",
        "ARMOPT_BROKER_URL": f"sqla+sqlite:///{tmp_path}/broker.sqlite",
    }
    for name, value in ours.items():
        block, n = re.subn(rf"^export {name}=\S+", f"export {name}={value}", block, flags=re.M)
        assert n == 1, f"the block exports {name} once"
    assert re.search(r"^export ARMOPT_API_TOKENS=", block, re.M), "the block sets tokens"
    assert "&&" not in block.split("armopt serve")[0].split("\n")[-1]
    block, n = re.subn(r"--port 8000", f"--port {port}", block)
    assert n == 1
    env = {k: v for k, v in _run_env().items() if k not in ours and k != "ARMOPT_API_TOKENS"}
    env["PATH"] = f"{BIN}:{env['PATH']}"
    log = tmp_path / "block.log"
    with log.open("wb") as out:
        process = subprocess.Popen(
            ["bash", "-c", block],
            cwd=tmp_path,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        line = _wait_for_line(log, "API token: ", process)
        token = line.removeprefix("API token: ").strip()
        assert len(token) >= 24
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 90
        while True:
            assert process.poll() is None, log.read_text()[-3000:]
            try:
                if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.3)
        with httpx.Client(base_url=url, timeout=10) as client:
            assert client.post("/v1/jobs", json=FAST_SPEC).status_code == 401
            headers = {"Authorization": f"Bearer {token}"}
            job = client.post("/v1/jobs", json=FAST_SPEC, headers=headers).json()
            deadline = time.monotonic() + 90
            while (
                state := client.get(f"/v1/jobs/{job['id']}", headers=headers).json()["state"]
            ) != "succeeded":
                assert state in ("queued", "running") and time.monotonic() < deadline, (
                    log.read_text()[-3000:]
                )
                time.sleep(0.2)
        assert (tmp_path / "prod.db").exists(), (
            "migrate, serve and the worker used the exported URL"
        )
        assert not (tmp_path / "var").exists(), "nothing fell back to ./var/armopt.db"
    finally:
        _stop_group(process)


@pytest.mark.slow
def test_migrate_waits_for_the_database(tmp_path: Path) -> None:
    env = {**_run_env(), "ARMOPT_DATABASE_URL": "postgresql+psycopg://armopt@127.0.0.1:1/armopt"}
    start = time.monotonic()
    done = subprocess.run(
        [str(BIN / "armopt"), "migrate", "--wait", "2"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    seconds = time.monotonic() - start
    assert done.returncode == 1, done.stderr
    assert "not ready; retrying for" in done.stderr
    assert (
        "armopt: cannot reach the database postgresql+psycopg://armopt@127.0.0.1:1/armopt"
        in done.stderr
    )
    assert seconds >= 2.0
    ok = subprocess.run(
        [str(BIN / "armopt"), "migrate", "--wait", "5"],
        cwd=tmp_path,
        env={**_run_env(), "ARMOPT_DATABASE_URL": f"sqlite:///{tmp_path}/a.db"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert ok.returncode == 0 and "migrated to the latest schema" in ok.stdout, ok.stderr


def test_the_compose_file_waits_and_checks_over_tcp() -> None:
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    check = " ".join(services["postgres"]["healthcheck"]["test"])
    assert re.search(r"pg_isready -h 127\.0\.0\.1 ", check), "TCP, not the init server's socket"
    migrate = services["migrate"]
    assert (
        migrate["command"][:3] == ["armopt", "migrate", "--wait"]
        and float(migrate["command"][3]) >= 60
    )
    assert migrate["restart"] == "on-failure"
    for name in ("api", "worker"):
        assert (
            services[name]["depends_on"]["migrate"]["condition"] == "service_completed_successfully"
        )
    parser = _parser()
    for name in ("migrate", "api", "worker"):
        command = services[name]["command"]
        assert command[0] == "armopt"
        parser.parse_args(command[1:])  # a command armopt knows, with valid options


def _dockerfile() -> tuple[list[str], dict[str, str]]:
    text = (ROOT / "Dockerfile").read_text().replace("\\\n", " ")
    cmd = json.loads(re.findall(r"^CMD (\[.*\])$", text, re.M)[-1])
    env: dict[str, str] = {}
    for line in re.findall(r"^ENV (.*)$", text, re.M):
        env.update(dict(part.split("=", 1) for part in shlex.split(line)))
    return cmd, env


@pytest.mark.slow
def test_the_images_default_command_runs_with_its_environment(tmp_path: Path) -> None:
    """``docker run armopt`` runs the CMD with the image's ENV; here outside a container
    (another port: 8000 may be taken on this machine; the cache in the temporary folder)."""
    cmd, image_env = _dockerfile()
    assert cmd == ["armopt", "run", "--host", "0.0.0.0", "--port", "8000"]
    assert image_env["ARMOPT_ALLOW_OPEN"] == "true"
    port = _free_port()
    env = {**_run_env(), **image_env, "ARMOPT_CACHE_DIR": str(tmp_path / "cache")}
    env = {k: v for k, v in env.items() if k not in ("ARMOPT_DATABASE_URL", "ARMOPT_BROKER_URL")}
    env["PATH"] = f"{BIN}:{env['PATH']}"
    argv = [*cmd[:-1], str(port)]
    log = tmp_path / "image.log"
    with log.open("wb") as out:
        process = subprocess.Popen(
            argv,
            cwd=tmp_path,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        line = _wait_for_line(log, "armopt dashboard:", process)
        assert line == f"armopt dashboard: http://127.0.0.1:{port}/"
        assert httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=5).status_code == 200
        assert (tmp_path / "var" / "armopt.db").exists()
        os.killpg(process.pid, signal.SIGINT)
        assert process.wait(timeout=20) == 0, log.read_text()[-3000:]
    finally:
        _stop_group(process)


#: Timings differ from run to run; everything else the README shows must be printed as shown.
_SECONDS = re.compile(r"\d+\.\d+ s\b")
#: So does the last digit of the cost's integration error: a difference of two cost integrals
#: of about 800 at 1e-12 relative, i.e. summation round-off (8.3e-10 and 8.4e-10 were seen).
_COST_ERROR = re.compile(r"(integration error .* rad, cost \d\.)\de")
#: And the digits of the shooting stage's E_max (eq. 58 on a solution: round-off of the terms
#: of eq. 2), which depend on the evaluation path: the numba kernels, or the interpreted
#: first solve of a Lagrangian whose kernels are still compiling (2.69e-09 and 3.43e-09 seen).
_SHOOTING_EMAX = re.compile(r"(multiple shooting .* E_max=)\d\.\d\d(e-\d\d)")


def _comparable(text: str) -> str:
    text = _COST_ERROR.sub(r"\1?e", _SECONDS.sub("<t> s", text.strip()))
    return _SHOOTING_EMAX.sub(r"\1?.??\2", text)


@pytest.mark.slow
@pytest.mark.parametrize("page", ["README.md", "docs/guide/cli.md"])
def test_the_readme_shows_what_its_commands_print(page: str) -> None:
    example = "msd-m3"
    text = (ROOT / page).read_text()
    command = f".venv/bin/armopt solve examples/{example}.json"
    after = text.index("```", text.index(command)) + 3  # past the command's own block
    shown = re.search(r"```\n(.*?)```", text[after:], re.S)
    assert shown, f"no output block after {command!r}"
    done = subprocess.run(
        [str(BIN / "armopt"), "solve", f"examples/{example}.json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    printed, expected = _comparable(done.stdout), _comparable(shown.group(1))
    assert printed == expected, (
        f"README shows:\n{shown.group(1)}\nthe command prints:\n{done.stdout}"
    )
