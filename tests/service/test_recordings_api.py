"""Recordings through the service: ``/v1/movements:upload`` with real files, CSV headers by
name, units, the upload's own size limit, hostile C3D files (4xx problem+json, never 500,
never a hang), and a planar ``t,x,y`` hand path projected as x against y by every entry
point (the upload route, ``armopt project``, ``armopt fit``)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.api import create_app
from service.client import cli as client_cli
from service.client.http import Client
from service.domain.recordings import inspect_c3d
from tests.service.conftest import Stack
from tests.service.test_recordings import _parameter, _patched, _written

PROBLEM = "application/problem+json"
DATA = Path(__file__).resolve().parents[1] / "data"
#: A manipulandum's planar reach: 0.14 m along x at 1 kHz, no shoulder recorded.
T = np.linspace(0.0, 0.5, 501)
S = 10 * (T / 0.5) ** 3 - 15 * (T / 0.5) ** 4 + 6 * (T / 0.5) ** 5
X, Y = 0.25 + 0.14 * S, 0.35 + 0.01 * np.sin(np.pi * S)


def _reach_csv(header: str = "t,x,y") -> str:
    columns = {"t": T, "x": X, "y": Y}
    names = header.split(",")
    rows = zip(*(columns[n] for n in names), strict=True)
    return header + "\n" + "".join(",".join(f"{v:.9g}" for v in row) + "\n" for row in rows)


def _upload(stack: Stack, content: bytes | str, status: int = 201, **params: Any) -> Any:
    response = stack.client.post(
        "/v1/movements:upload",
        content=content,
        params=params,
        headers={"content-type": "application/octet-stream"},
    )
    assert response.status_code == status, response.text
    if status >= 400:
        assert response.headers["content-type"] == PROBLEM
    return response.json()


def test_upload_projects_a_reach_as_x_against_y_whatever_the_column_order(stack: Stack) -> None:
    (movement,) = _upload(stack, _reach_csv("y,t,x"), order=8)["items"]
    stored = stack.client.get(f"/v1/movements/{movement['id']}").json()["samples"]
    np.testing.assert_allclose(stored["x"], X, atol=1e-9)
    np.testing.assert_allclose(stored["y"], Y, atol=1e-9)
    frame = movement["projections"]["hand_chord"]["frame"]
    assert frame["length"] == pytest.approx(0.14, abs=1e-6)
    assert movement["details"]["columns"] == ["x", "y"]


def test_cli_project_reads_t_x_y_by_name(
    stack: Stack,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``armopt project FILE --hand-path`` on ``t,x,y``: the 0.14 m reach (reading the first
    two columns gave t against x, "length 0.358")."""
    monkeypatch.setattr(
        client_cli,
        "_client",
        lambda args: Client("http://testserver", transport=stack.client._transport),
    )
    path = tmp_path / "reach.csv"
    path.write_text(_reach_csv("t,x,y"))
    assert client_cli.main(["project", str(path), "--hand-path", "--order", "8"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frame"]["length"] == pytest.approx(0.14, abs=1e-6)
    assert out["frame"]["start"] == pytest.approx([X[0], Y[0]], abs=1e-9)
    path.write_text(_reach_csv("t,x,y").replace("t,x,y", "t,x,wrist_y"))
    assert client_cli.main(["project", str(path), "--hand-path"]) == 2
    assert "cannot be mapped: ['wrist_y']" in capsys.readouterr().err


def test_cli_fit_reads_t_x_y_by_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``armopt fit FILE --hand`` sends x and y as the hand's rows and t as the times,
    whatever the column order (the fit itself is tested in test_fit_cli)."""
    sent: dict[str, Any] = {}

    class Recorder:
        def __enter__(self) -> Recorder:
            return self

        def __exit__(self, *exc: object) -> None:
            return None

        def fit(self, model: Any, **kwargs: Any) -> dict[str, Any]:
            sent.update(kwargs)
            return {"id": "f", "state": "failed", "error": "recorded"}

    monkeypatch.setattr(client_cli, "_client", lambda args: Recorder())
    path = tmp_path / "reach.csv"
    path.write_text(_reach_csv("x,t,y"))
    code = client_cli.main(
        [
            "fit",
            str(path),
            "--hand",
            "--model",
            "planar2",
            "--term",
            "msd:3",
            "--term",
            "mctc",
            "--quiet",
        ]
    )
    assert code == 1 and "recorded" in capsys.readouterr().out
    np.testing.assert_allclose(sent["t"], T)
    np.testing.assert_allclose(sent["hand"], [X, Y])
    path.write_text("t,q2,q1\n0,2,1\n1,4,3\n")
    client_cli.main(
        ["fit", str(path), "--model", "planar2", "--term", "msd:3", "--term", "mctc", "--quiet"]
    )
    assert sent["values"] == [[1.0, 3.0], [2.0, 4.0]]
    path.write_text("t,q1,q3\n0,2,1\n1,4,3\n")
    assert (
        client_cli.main(
            ["fit", str(path), "--model", "planar2", "--term", "msd:3", "--term", "mctc"]
        )
        == 2
    )
    assert "q1..qn without gaps" in capsys.readouterr().err


def test_unknown_headers_units_and_limits_are_422_saying_why(stack: Stack) -> None:
    bad = _upload(stack, "time,wrist,x\n0,1,2\n1,2,3\n", 422)
    assert "cannot be mapped: ['wrist']" in bad["detail"] and "NAME_x" in bad["detail"]
    rows = [line.split(",") for line in _reach_csv().splitlines()[1:]]
    in_mm = "t,x,y\n" + "".join(f"{r[0]},{float(r[1]) * 1e3},{float(r[2]) * 1e3}\n" for r in rows)
    assert "looks like mm: set length_unit" in _upload(stack, in_mm, 422)["detail"]
    stored = _upload(stack, in_mm, length_unit="mm", order=8)["items"][0]
    assert stored["projections"]["hand_chord"]["frame"]["length"] == pytest.approx(0.14, 1e-6)
    degrees = "t,q1,q2\n" + "".join(f"{t:.3f},{-97 + 40 * t},{30.0}\n" for t in T[::50])
    assert "looks like degrees: set angle_unit" in _upload(stack, degrees, 422)["detail"]
    nine = (
        "t,"
        + ",".join(f"q{i}" for i in range(1, 10))
        + "\n"
        + "".join(f"{t}," + ",".join("0.1" for _ in range(9)) + "\n" for t in (0, 0.5, 1.0, 1.5))
    )
    assert "at most 8 coordinates" in _upload(stack, nine, 422)["detail"]
    span = "t,x,y\n" + "".join(f"{t * 1e4:.1f},0.3,{0.3 + 0.01 * t}\n" for t in np.arange(5))
    assert "spans 40000 s" in _upload(stack, span, 422)["detail"]


def test_upload_limit_is_its_own_setting_named_in_the_413(stack: Stack) -> None:
    small = stack.settings.model_copy(update={"max_upload_bytes": 4096})
    with TestClient(create_app(small)) as client:
        response = client.post("/v1/movements:upload", content=b"t,x,y\n" + b"0,0,0\n" * 2000)
        assert response.status_code == 413 and response.headers["content-type"] == PROBLEM
        assert "max_upload_bytes=4096" in response.json()["detail"]
        assert "ARMOPT_MAX_UPLOAD_BYTES" in response.json()["detail"]
    data = (DATA / "vicon_nexus_upper_limb.c3d").read_bytes()
    big = data + b"\0" * (stack.settings.max_body_bytes + 1 - len(data))  # past max_body_bytes
    (movement,) = _upload(stack, big, hand="WRIST", shoulder="acro_tip", plane="xz", order=10)[
        "items"
    ]
    assert movement["details"]["frames_read"] == 300


def test_real_files_uploaded_with_bare_names(stack: Stack) -> None:
    """The Vicon trial as C3D and as Nexus CSV: the same hand path (within the CSV's 0.01 mm
    digits), its marker names, reader, vendor and units said; details.hand is the marker."""
    params = {
        "hand": "wrist",
        "shoulder": "ACRO_TIP",
        "plane": "xz",
        "order": 10,
        "start": 0.5,
        "end": 2.5,
    }
    (c3d,) = _upload(stack, (DATA / "vicon_nexus_upper_limb.c3d").read_bytes(), **params)["items"]
    (nexus,) = _upload(stack, (DATA / "vicon_nexus_upper_limb.csv").read_bytes(), **params)["items"]
    for movement, reader, fmt in ((c3d, "ezc3d", "c3d"), (nexus, "armopt", "nexus_csv")):
        details = movement["details"]
        assert details["hand"] == "Daphnee:WRIST" and details["shoulder"] == "Daphnee:ACRO_tip"
        assert details["reader"].startswith(reader) and details["format"] == fmt
        assert details["units"] == "mm" and details["window"] == pytest.approx([0.5, 2.5])
        assert details["hand_options"]["order"] == 10
    a = stack.client.get(f"/v1/movements/{c3d['id']}").json()["samples"]
    b = stack.client.get(f"/v1/movements/{nexus['id']}").json()["samples"]
    np.testing.assert_allclose(a["x"], b["x"], atol=1e-5)
    np.testing.assert_allclose(a["y"], b["y"], atol=1e-5)
    ambiguous = _upload(stack, (DATA / "optitrack_tennis_serve.c3d").read_bytes(), 422, hand="RWR")
    assert "closest: ['Derrick:RWRA', 'Derrick:RWRB']" in ambiguous["detail"]


def test_a_device_without_shoulder_says_joint_answers_depend_on_it(stack: Stack) -> None:
    (movement,) = _upload(
        stack,
        _reach_csv(),
        shoulder_x=0.05,
        shoulder_y=-0.1,
        model="planar2",
        l1=0.31,
        l2=0.34,
        ik="elbow_down",
        order=8,
    )["items"]
    notes = " ".join(movement["details"]["notes"])
    assert "no shoulder marker: the shoulder is taken at [0.05, -0.1] m" in notes
    assert "l1 = 0.31 m, l2 = 0.34 m" in notes and "depend on them" in notes
    samples = stack.client.get(f"/v1/movements/{movement['id']}").json()["samples"]
    np.testing.assert_allclose(samples["x"], X - 0.05, atol=1e-9)


def test_hostile_c3d_uploads_are_4xx_problems_quickly(stack: Stack, tmp_path: Path) -> None:
    path = _written(tmp_path)
    layout = inspect_c3d(path.read_bytes())
    used, frames, rate = (_parameter(path, n) for n in ("POINT:USED", "POINT:FRAMES", "POINT:RATE"))
    start = (layout.data_start - 1) * 512
    hostile = [
        _patched(path, [(used, b"\0\0"), (2, b"\0\0"), (8, b"\xff\xff"), (frames, b"\xff\xff")]),
        _patched(path, [(used, b"\0\0"), (frames, (2000).to_bytes(2, "little"))]),
        _patched(path, [], keep=start),
        _patched(path, [(16, (60000).to_bytes(2, "little"))]),
        _patched(path, [(rate, np.float32(1e-30).tobytes())]),
        _patched(path, [(rate, np.float32(1e30).tobytes())]),
        _patched(path, [(512 + 3, b"\x53")]),  # processor type 83: unknown
    ]
    for hostile_file in hostile:
        began = time.monotonic()
        detail = _upload(stack, hostile_file.read_bytes(), 422, hand="RFIN")["detail"]
        assert time.monotonic() - began < 5.0, detail
        assert "C3D" in detail
    half = _patched(path, [], keep=start + 60 * layout.frame_bytes)
    (movement,) = _upload(stack, half.read_bytes(), hand="RFIN", end=1.19, order=4)["items"]
    assert (movement["details"]["frames_announced"], movement["details"]["frames_read"]) == (
        120,
        60,
    )
    assert any("announces 120 frames and holds 60" in n for n in movement["details"]["notes"])
