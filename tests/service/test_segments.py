"""Recordings cut into movements (segment=auto), their plane (plane=auto), the arm measured
from markers in 3-D, the elbow's branch and the warnings fits read: uploads of the synthetic
3-D trial of :mod:`tests.recording_subjects` as a C3D file, CSV hand paths and JSON bodies.
"""

from __future__ import annotations

import functools
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from service.client import Client
from service.client import cli as client_cli
from service.domain import movements
from solver.measurement import SegmentationOptions
from tests import recording_subjects as subjects
from tests.service.conftest import Stack

MARKERS = {"hand": "RWRA", "shoulder": "RSHO", "elbow": "RELB"}


@pytest.fixture(scope="module")
def c3d_file() -> bytes:
    """The acceptance trial without its gaps (the readers fill gaps before this step)."""
    return subjects.to_c3d(subjects.trial(seed=0, gaps=False))


def _upload(stack: Stack, data: bytes, status: int = 201, **params: Any) -> dict[str, Any]:
    response = stack.client.post(
        "/v1/movements:upload",
        content=data,
        params={"label": f"seg-{uuid.uuid4().hex[:6]}", **params},
        headers={"content-type": "application/octet-stream", "x-filename": "reaches.c3d"},
    )
    assert response.status_code == status, response.text
    return response.json()


def _angle(a: list[float], b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(abs(float(np.dot(a, b))), 1.0))))


def test_c3d_trial_of_four_reaches_is_four_movements(stack: Stack, c3d_file: bytes) -> None:
    """segment=auto, plane=auto, ik=auto on the 3-D trial: 4 movements within 20 ms of the
    truth, each in the tilted plane within 1 deg, the arm measured within 3 mm, on the
    elbow's branch, at rest at both ends, listed by their upload."""
    trial = subjects.trial(seed=0, gaps=False)
    normal, _ = subjects.plane_axes()
    out = _upload(
        stack,
        c3d_file,
        **MARKERS,
        segment="auto",
        plane="auto",
        model="planar2",
        ik="auto",
        order=8,
    )
    items, segments = out["items"], out["segments"]
    assert [m["segment"] for m in items] == [0, 1, 2, 3]
    assert [s["movement_id"] for s in segments] == [m["id"] for m in items]
    (report,) = out["trials"]
    assert report["found"] == 4 and report["noise"] == pytest.approx(2e-3, rel=0.15)
    for movement, segment, (start, end) in zip(items, segments, trial.windows, strict=True):
        assert segment["window"] == pytest.approx([start, end], abs=0.02)
        assert segment["at_rest"] == {"start": True, "end": True}
        assert segment["detected"][0] > segment["window"][0]
        assert movement["warnings"] == [] and movement["upload_id"] == out["upload_id"]
        details = movement["details"]
        plane = details["plane_fit"]
        assert _angle(plane["normal"], normal) < 1.0
        assert np.degrees(plane["plane_angles"]["xz"]) == pytest.approx(20.0, abs=1.0)
        assert plane["closest_axis_plane"] == "xz" and plane["warnings"] == []
        lengths = details["lengths"]
        assert lengths["used"] == pytest.approx({"l1": 0.31, "l2": 0.24}, abs=3e-3)
        assert lengths["source"] == {"l1": "measured", "l2": "measured"}
        assert details["elbow_branch"] == {"branch": "elbow_down", "agreement": 1.0}
        assert movement["details"]["ik"] == "elbow_down"
        assert set(movement["projections"]) >= {"hand_chord", "joint"}
        # the projection's noise: that of hand minus shoulder (2.8 mm) within a factor 2
        noise = movement["projections"]["hand_chord"]["order_rule"]["noise"]
        assert 2.83e-3 / 2 < noise < 2 * 2.83e-3
    listed = stack.client.get("/v1/movements", params={"upload_id": out["upload_id"]}).json()
    assert sorted(m["segment"] for m in listed["items"]) == [0, 1, 2, 3]
    one = stack.client.get(f"/v1/movements/{items[2]['id']}").json()
    samples = one["samples"]
    assert len(samples["out_of_plane"]) == len(samples["x"])
    # out of plane: the noise of hand minus shoulder markers, 2.8 mm per coordinate
    assert np.sqrt(np.mean(np.square(samples["out_of_plane"]))) == pytest.approx(2.8e-3, rel=0.3)
    # the joint angles follow the generating ones within the marker noise
    start, end = segments[2]["window"]
    inside = (trial.t >= start - 1e-9) & (trial.t <= end + 1e-9)
    q = np.asarray(samples["q"])
    assert np.abs(q - trial.q[:, inside]).max() < 0.05


def test_given_lengths_win_and_out_of_reach_is_422(stack: Stack, c3d_file: bytes) -> None:
    """l1 given: used and said so, l2 measured; lengths too short for the hand: a 422 with
    the sample's time, its distance and the reach; a branch the elbow contradicts: 422."""
    out = _upload(
        stack, c3d_file, **MARKERS, segment="auto", plane="auto", model="planar2", l1=0.32
    )
    lengths = out["items"][0]["details"]["lengths"]
    assert lengths["used"]["l1"] == 0.32 and lengths["source"]["l1"] == "given"
    assert lengths["used"]["l2"] == pytest.approx(0.24, abs=3e-3)
    assert "l1 as given win over the measured l1 = 0.31" in lengths["note"]
    assert out["items"][0]["model"] == "planar2"

    short = _upload(
        stack,
        c3d_file,
        422,
        **MARKERS,
        segment="auto",
        plane="auto",
        model="planar2",
        ik="auto",
        l1=0.2,
        l2=0.2,
    )
    assert short["reach"] == [0.0, pytest.approx(0.4)]
    assert short["distance"] > 0.4 and short["segment"] == 0
    assert f"at t = {short['time']:.4g} s" in short["detail"]
    assert "outside the reach 0-0.4 m" in short["detail"]

    wrong = _upload(stack, c3d_file, 422, **MARKERS, plane="auto", model="planar2", ik="elbow_up")
    assert "contradicts the elbow marker" in wrong["detail"] and wrong["branch"] == "elbow_down"
    assert "ik 'auto'" in wrong["detail"]
    lost = _upload(stack, c3d_file, 422, **MARKERS, l1=0.3)
    assert "give model (planar2)" in lost["detail"] and lost["field"] == "model"
    alone = _upload(stack, c3d_file, 422, hand="RWRA", model="planar2", ik="auto")
    assert "name it ('elbow')" in alone["detail"]
    (hand_only,) = _upload(stack, c3d_file, hand="RWRA", model="planar2", l2=0.25)["items"]
    lengths = hand_only["details"]["lengths"]
    assert lengths["source"] == {"l1": "default", "l2": "given"}
    assert "joint-space answers depend on l1 = " in lengths["note"]


def test_whole_trial_and_window_carry_warnings(stack: Stack, c3d_file: bytes) -> None:
    """segment=none (today's behaviour): the whole trial is one movement holding four speed
    peaks; a window ending inside a reach is not at rest there."""
    trial = subjects.trial(seed=0, gaps=False)
    (whole,) = _upload(stack, c3d_file, **MARKERS, plane="auto")["items"]
    assert whole["segment"] is None
    assert [w["code"] for w in whole["warnings"]] == ["several_peaks"]
    assert whole["warnings"][0]["peaks"] == 4
    start, end = trial.windows[1]
    (cut,) = _upload(stack, c3d_file, **MARKERS, start=start - 0.3, end=0.5 * (start + end))[
        "items"
    ]
    # the default axis plane xy is far off the movement's, and said so
    assert [w["code"] for w in cut["warnings"]] == ["not_at_rest_end", "out_of_plane"]
    assert cut["details"]["plane"] == "xy"
    assert cut["details"]["plane_fit"]["warnings"][0]["suggest"] == "arm4"


def test_csv_hand_paths_and_json_bodies(stack: Stack) -> None:
    """A CSV trial of two reaches is two movements; a JSON hand path cut mid-reach carries
    not_at_rest_end; one found nothing is a 422 saying why."""
    rate = 100.0
    t = np.arange(0, 2.4, 1 / rate)

    def reach(start: float, amplitude: float) -> np.ndarray:
        s = np.clip((t - start) / 0.6, 0, 1)
        return amplitude * (10 * s**3 - 15 * s**4 + 6 * s**5)

    x = 0.1 + reach(0.3, 0.2) - reach(1.4, 0.2)
    y = 0.3 + reach(0.3, 0.05) - reach(1.4, 0.05)
    rows = ["trial,t,x,y"] + [f"A,{a:.3f},{u:.6f},{v:.6f}" for a, u, v in zip(t, x, y, strict=True)]
    response = stack.client.post(
        "/v1/movements:upload",
        content=("\n".join(rows) + "\n").encode(),
        params={"segment": "auto", "order": 6},
        headers={"content-type": "text/csv"},
    )
    assert response.status_code == 201, response.text
    out = response.json()
    assert [(s["trial"], s["segment"]) for s in out["segments"]] == [("A", 0), ("A", 1)]
    assert [s["window"] for s in out["segments"]] == [
        pytest.approx([0.3, 0.9], abs=0.01),
        pytest.approx([1.4, 2.0], abs=0.01),
    ]
    cut = t < 0.6
    body = {"hand_path": {"t": t[cut].tolist(), "x": x[cut].tolist(), "y": y[cut].tolist()}}
    stored = stack.client.post("/v1/movements", json=body)
    assert stored.status_code == 201, stored.text
    assert [w["code"] for w in stored.json()["warnings"]] == ["not_at_rest_end"]
    still = ["trial,t,x,y"] + [f"A,{a:.3f},0.1,0.3" for a in t]
    refused = stack.client.post(
        "/v1/movements:upload",
        content=("\n".join(still) + "\n").encode(),
        params={"segment": "auto"},
        headers={"content-type": "text/csv"},
    )
    assert refused.status_code == 422
    assert "found no movement" in refused.json()["detail"]


def test_cli_uploads_segments_and_prints_their_warnings(
    stack: Stack,
    c3d_file: bytes,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """armopt movements upload --segment auto --plane auto: a line per movement with its
    segment index; the whole trial's line names its warning."""
    monkeypatch.setattr(
        client_cli, "Client", functools.partial(Client, transport=stack.client._transport)
    )
    path = tmp_path / "reaches.c3d"
    path.write_bytes(c3d_file)
    subject = f"cli-{uuid.uuid4().hex[:6]}"
    common = ["--hand", "RWRA", "--shoulder", "RSHO", "--elbow", "RELB", "--plane", "auto"]
    url = ["--url", "http://testserver", "--subject", subject]
    argv = ["movements", "upload", str(path), *common, "--segment", "auto", "--order", "6"]
    assert client_cli.main([*argv, "--min-rest", "0.2", *url]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[2] for line in lines] == [f"{subject}#{i}" for i in range(4)]
    assert not any("warnings" in line for line in lines)
    assert client_cli.main(["movements", "upload", str(path), *common, "--order", "6", *url]) == 0
    assert capsys.readouterr().out.strip().endswith("warnings: several_peaks")


def test_planar2_joint_samples_are_cut_where_their_hand_moves() -> None:
    """segment_recording on joint samples: the hand of planar2 forward kinematics gives the
    windows; each part keeps its joint rows and starts at t = 0."""
    trial = subjects.trial(seed=5, gaps=False)
    model = {"type": "planar2", "l1": subjects.L1, "l2": subjects.L2}
    recording = movements.Recording("trajectory", trial.t, trial.q, model=model)
    parts, report = movements.segment_recording(recording, SegmentationOptions())
    assert report["found"] == 4 and [p.segment for p in parts] == [0, 1, 2, 3]
    for part, (start, end) in zip(parts, trial.windows, strict=True):
        assert part.details["window"] == pytest.approx([start, end], abs=0.01)
        assert part.t[0] == 0.0 and part.values.shape[0] == 2
        assert part.warnings == []
    with pytest.raises(movements.MovementError, match="needs sample times"):
        movements.segment_recording(
            movements.Recording("trajectory", trial.t, trial.q), SegmentationOptions()
        )
