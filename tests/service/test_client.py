"""The lab client (service.client) and armopt submit/search/project against the test API."""

from __future__ import annotations

import copy
import functools
import io
import json
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from service.client import ApiError, Client
from service.client import cli as client_cli
from service.core.config import ROOT
from tests.service.conftest import FAST_SPEC, Stack


@pytest.fixture()
def api(stack: Stack) -> Client:
    # The TestClient's transport runs the ASGI app in-process.
    return Client("http://testserver", transport=stack.client._transport)


def test_client_workflow(api: Client, stack: Stack) -> None:
    spec = {**copy.deepcopy(FAST_SPEC), "label": f"client-{uuid.uuid4().hex[:6]}"}
    job = api.submit(spec, fresh=True)
    bar = io.StringIO()
    done = api.wait(job["id"], interval=0.1, stream=bar)
    assert done["state"] == "succeeded" and "succeeded" in bar.getvalue()
    result = api.result(job["id"])
    t = np.asarray(result["trajectory"]["t"])
    q = np.asarray(result["trajectory"]["q"]).T
    proj = api.project(t, q, m=result["m"], order=result["coefficients"]["order"])
    assert proj["signature"] == result["coefficients"]["signature"]
    hits = api.search(coefficients=proj, k=1, label=spec["label"])["items"]
    assert hits[0]["job_id"] == job["id"] and hits[0]["distance"] < 1e-3
    by_job = api.search(job["id"], k=3)  # the job's features are stored at order 20
    assert by_job["space"] == proj["signature"].replace(f"/N{proj['order']}/", "/")
    assert by_job["signature"] == proj["signature"].replace(f"/N{proj['order']}/", "/N20/")
    sweep = api.sweep(spec, {"duration": [0.9, 1.1]}, wait=True, interval=0.2, progress=False)
    assert sweep["done"] and [r["state"] for r in sweep["items"]] == ["succeeded"] * 2
    with pytest.raises(ApiError) as info:
        api.project([0.0, 0.2, 0.1, 0.3], [[0.0, 0.1, 0.2, 0.3]], order=0)
    assert info.value.status == 422 and "strictly increasing" in info.value.problem["detail"]


def test_cli_submit_project_search(
    stack: Stack, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.setattr(
        client_cli, "Client", functools.partial(Client, transport=stack.client._transport)
    )
    spec = {**copy.deepcopy(FAST_SPEC), "label": f"cli-{uuid.uuid4().hex[:6]}"}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    out = tmp_path / "result.json"
    assert (
        client_cli.main(
            [
                "submit",
                str(tmp_path / "spec.json"),
                "--result",
                str(out),
                "--quiet",
                "--fresh",
                "--url",
                "http://testserver",
            ]
        )
        == 0
    )
    result = json.loads(out.read_text())
    rows = ["t,q1,q2"] + [
        f"{t},{a},{b}"
        for t, (a, b) in zip(result["trajectory"]["t"], result["trajectory"]["q"], strict=True)
    ]
    (tmp_path / "samples.csv").write_text("\n".join(rows))
    capsys.readouterr()
    assert (
        client_cli.main(["project", str(tmp_path / "samples.csv"), "--m", "1", "--order", "10"])
        == 0
    )
    proj = json.loads(capsys.readouterr().out)
    assert proj["signature"] == result["coefficients"]["signature"]
    (tmp_path / "proj.json").write_text(json.dumps(proj))
    assert (
        client_cli.main(
            [
                "search",
                "--coefficients",
                str(tmp_path / "proj.json"),
                "--label",
                spec["label"],
                "-k",
                "2",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "index search" in text or "exact search" in text
    assert spec["label"] in text
    assert (
        client_cli.main(
            [
                "search",
                "--samples",
                str(tmp_path / "samples.csv"),
                "--m",
                "1",
                "--order",
                "3",
                "--json",
            ]
        )
        == 0
    )
    low = json.loads(capsys.readouterr().out)  # order 3 finds the order-20 features
    assert low["order"] == 3 and low["items"] and low["message"] is None
    assert all(item["compared_order"] == 3 for item in low["items"])


def test_client_imports_without_server_dependencies() -> None:
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('fastapi', 'sqlalchemy', 'celery', 'kombu', "
        "'alembic', 'pydantic_settings', 'starlette'):\n"
        "            raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import service.client, service.client.cli\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.stdout.strip() == "ok", done.stderr


def test_client_and_cli_store_and_upload_movements(
    api: Client,
    stack: Stack,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    spec = {**copy.deepcopy(FAST_SPEC), "label": f"mvc-{uuid.uuid4().hex[:6]}"}
    job = api.wait(api.submit(spec, fresh=True)["id"], interval=0.1, progress=False)
    result = api.result(job["id"])
    t = np.asarray(result["trajectory"]["t"])
    q = np.asarray(result["trajectory"]["q"]).T
    subject = f"cl-{uuid.uuid4().hex[:6]}"
    stored = api.store_movement(
        t,
        np.degrees(q),
        units={"angle": "deg"},
        m=1,
        order=10,
        labels={"subject": subject, "trial": "1"},
        model=spec["model"],
    )
    assert set(stored["projections"]) >= {"joint", "hand_chord"}
    hit = api.search(movement_id=stored["id"], k=1, label=spec["label"])["items"][0]
    assert hit["job_id"] == job["id"] and hit["distance"] < 1e-4
    hand = np.asarray(result["analysis"]["hand"]).T
    rows = ["t,x,y"] + [f"{a},{b},{c}" for a, b, c in zip(t, *hand, strict=True)]
    (tmp_path / "hand.csv").write_text("\n".join(rows) + "\n")
    (uploaded,) = api.upload_movement(tmp_path / "hand.csv", subject=subject, order=10)
    assert uploaded["details"]["file"] == "hand.csv" and uploaded["source"] == "hand_path"
    page = api.movements(subject=subject)
    assert [m["id"] for m in page["items"]] == [uploaded["id"], stored["id"]]
    assert api.movement(stored["id"])["samples"]["t"] == pytest.approx(t.tolist())

    monkeypatch.setattr(
        client_cli, "Client", functools.partial(Client, transport=stack.client._transport)
    )
    url = ["--url", "http://testserver"]
    assert (
        client_cli.main(
            [
                "movements",
                "upload",
                str(tmp_path / "hand.csv"),
                "--subject",
                subject,
                "--order",
                "10",
                *url,
            ]
        )
        == 0
    )
    line = capsys.readouterr().out
    assert "hand_path" in line and "hand_chord N=10" in line
    assert client_cli.main(["movements", "list", "--subject", subject, *url]) == 0
    assert len(capsys.readouterr().out.strip().splitlines()) == 3
    assert client_cli.main(["movements", "upload", *url]) == 2
    (tmp_path / "samples.csv").write_text(
        "t,q1,q2\n" + "\n".join(f"{a},{b},{c}" for a, b, c in zip(t, *q, strict=True)) + "\n"
    )
    assert (
        client_cli.main(
            [
                "project",
                str(tmp_path / "samples.csv"),
                "--m",
                "1",
                "--order",
                "10",
                "--store",
                "--subject",
                subject,
                *url,
            ]
        )
        == 0
    )
    again = json.loads(capsys.readouterr().out)
    assert again["subject"] == subject and again["projections"]["joint"]["order"] == 10
    assert (
        client_cli.main(["search", "--movement", stored["id"], "--target", "all", "-k", "50", *url])
        == 0
    )
    out = capsys.readouterr().out
    assert again["id"] in out and "meas." in out and job["id"] in out
