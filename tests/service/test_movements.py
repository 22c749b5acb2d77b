"""Measured movements: POST/GET /v1/movements, CSV and C3D upload, search by movement_id and
target (computed, measured, all), on both backends.

Measured movements here are computed ones, sampled, with noise and in other units or file
formats, so that every answer has a known source to find.
"""

from __future__ import annotations

import copy
import tempfile
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from service.domain.movements import joint_angles
from solver.contract.spec import Planar2Spec
from solver.formulation.models import planar2
from tests.service.conftest import FAST_SPEC, Stack

PROBLEM = "application/problem+json"
ARM = {"type": "planar2", "l1": 0.3, "l2": 0.32}  # the arm of FAST_SPEC (examples/msd-m1)


@pytest.fixture(scope="module")
def solved(stack: Stack) -> list[dict[str, Any]]:
    """Three computed movements (msd m = 1, N = 10) with their result documents."""
    tag = uuid.uuid4().hex[:6]
    jobs = []
    for i, end in enumerate([1.0471975511965976, 1.3, 1.6]):
        spec = copy.deepcopy(FAST_SPEC)
        spec["label"] = f"mv-{tag}-{i}"
        spec["fresh"] = True
        spec["boundary"]["end"]["q"][1] = end
        jobs.append(stack.submit(spec)["id"])
    out = []
    for job_id in jobs:
        assert stack.wait(job_id)["state"] == "succeeded"
        out.append({"job_id": job_id, "doc": stack.client.get(f"/v1/jobs/{job_id}/result").json()})
    return out


def _post(stack: Stack, body: dict[str, Any], status: int = 201) -> dict[str, Any]:
    response = stack.client.post("/v1/movements", json=body)
    assert response.status_code == status, response.text
    return response.json()


def _search(stack: Stack, body: dict[str, Any]) -> dict[str, Any]:
    response = stack.client.post("/v1/search", json=body)
    assert response.status_code == 200, response.text
    return response.json()


def _noisy_q(doc: dict[str, Any], seed: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(doc["trajectory"]["t"])
    q = np.asarray(doc["trajectory"]["q"]).T
    return t, q + np.random.default_rng(seed).normal(scale=scale, size=q.shape)


def test_store_joint_samples_in_other_units_and_search_both_ways(
    stack: Stack, solved: list[dict[str, Any]]
) -> None:
    source = solved[1]
    doc = source["doc"]
    t, q = _noisy_q(doc, 1, 1e-4)
    subject = f"s-{uuid.uuid4().hex[:6]}"
    body = {
        "subject": subject,
        "session": "a",
        "trial": "1",
        "label": "joint",
        "model": ARM,
        "units": {"time": "ms", "angle": "deg"},
        "trajectory": {
            "t": (t * 1e3).tolist(),
            "values": np.degrees(q).tolist(),
            "m": 1,
            "order": 10,
        },
    }
    stored = _post(stack, body)
    assert stored["subject"] == subject and stored["source"] == "trajectory"
    assert set(stored["projections"]) == {"joint", "hand_chord", "hand_path"}
    joint = stored["projections"]["joint"]
    assert joint["signature"] == doc["coefficients"]["signature"] == "jacobi/m1/N10/n2/v1"
    si = stack.client.post(
        "/v1/projections",
        json={"trajectory": {"t": t.tolist(), "values": q.tolist(), "m": 1, "order": 10}},
    ).json()
    np.testing.assert_allclose(joint["vector"], si["vector"], atol=1e-12)  # units converted
    # the chord-frame hand path of the forward kinematics
    hand = planar2.forward_kinematics(q, Planar2Spec(**ARM))
    assert stored["projections"]["hand_chord"]["frame"]["start"] == pytest.approx(hand[:, 0])

    # from the measured movement to its computed source
    found = _search(stack, {"movement_id": stored["id"], "k": 1})
    assert (
        found["query"]["source"] == "movement" and found["items"][0]["job_id"] == source["job_id"]
    )
    assert found["items"][0]["target"] == "computed" and found["items"][0]["distance"] < 2e-3
    # from the computed movement to the measured one, and both
    measured = _search(
        stack, {"job_id": source["job_id"], "target": "measured", "subject": subject}
    )
    assert [i["movement_id"] for i in measured["items"]] == [stored["id"]]
    assert measured["items"][0]["distance"] == pytest.approx(found["items"][0]["distance"])
    both = _search(stack, {"job_id": source["job_id"], "target": "all", "k": 50})
    targets = {i["target"] for i in both["items"]}
    assert targets == {"computed", "measured"}
    distances = [i["distance"] for i in both["items"]]
    assert distances == sorted(distances)
    # a movement never finds itself among measured movements
    itself = _search(stack, {"movement_id": stored["id"], "target": "measured", "subject": subject})
    assert itself["items"] == [] and "no stored measured" in itself["message"]

    one = stack.client.get(f"/v1/movements/{stored['id']}").json()
    np.testing.assert_allclose(one["samples"]["values"], q, atol=1e-12)
    np.testing.assert_allclose(one["samples"]["t"], t, atol=1e-12)
    assert stack.client.get(f"/v1/movements/{uuid.uuid4()}").status_code == 404
    missing = stack.client.post(
        "/v1/search", json={"movement_id": stored["id"], "kind": "hand_path", "k": 1}
    )
    assert missing.status_code == 200  # it has one (forward kinematics)


def test_noisy_hand_path_with_ik_and_list_pages(stack: Stack, solved: list[dict[str, Any]]) -> None:
    """A hand path at 0.5 % noise projects in the chord frame (rarely in y(x)) with the order
    rule stopping at the noise; with ik its joint angles are on the elbow_down branch."""
    subject = f"h-{uuid.uuid4().hex[:6]}"
    ids = []
    for n, source in enumerate(solved):
        doc = source["doc"]
        hand = np.asarray(doc["analysis"]["hand"]).T
        noisy = hand + 0.005 * np.ptp(hand, axis=1).max() * np.random.default_rng(n).normal(
            size=hand.shape
        )
        body = {
            "subject": subject,
            "trial": str(n),
            "model": ARM,
            "ik": "elbow_down",
            "m": 1,
            "hand_path": {
                "x": noisy[0].tolist(),
                "y": noisy[1].tolist(),
                "t": doc["trajectory"]["t"],
                "order_max": 10,
            },
        }
        stored = _post(stack, body)
        ids.append(stored["id"])
        assert set(stored["projections"]) >= {"joint", "hand_chord"}
        chord = stored["projections"]["hand_chord"]
        assert chord["order_rule"]["rule"] == "noise" and chord["order_rule"]["noise"] > 1e-4
        if "hand_path" not in stored["projections"]:
            assert any("y(x)" in note for note in stored["details"]["notes"])
        one = stack.client.get(f"/v1/movements/{stored['id']}").json()["samples"]
        fitted = np.asarray(one["fitted"]["hand_chord"])  # the expansion at the samples
        residual = np.hypot(*(fitted - noisy))  # normal to the chord: the fit's residual
        assert float(np.sqrt(np.mean(residual**2))) == pytest.approx(
            chord["rms_residual"], rel=1e-6
        )
        q = np.asarray(one["q"])
        assert np.all(q[1] >= 0)  # elbow_down
        error = q - np.asarray(doc["trajectory"]["q"]).T  # hand noise 2.7 mm here
        assert float(np.sqrt(np.mean(error**2))) < 0.03
    page = stack.client.get("/v1/movements", params={"subject": subject, "limit": 2})
    first = page.json()
    assert [m["id"] for m in first["items"]] == ids[::-1][:2]
    assert 'rel="next"' in page.headers["link"]
    rest = stack.client.get(
        "/v1/movements", params={"subject": subject, "limit": 2, "cursor": first["next_cursor"]}
    ).json()
    assert [m["id"] for m in rest["items"]] == ids[:1] and rest["next_cursor"] is None
    assert stack.client.get("/v1/movements", params={"cursor": "nope"}).status_code == 400


def test_joint_angles_on_both_elbow_branches() -> None:
    arm = Planar2Spec(**ARM)
    hand = np.array([[0.1, 0.2, -0.15], [0.4, 0.3, 0.35]])
    down, up = joint_angles(hand, arm, "elbow_down"), joint_angles(hand, arm, "elbow_up")
    assert np.all(down[1] > 0) and np.all(up[1] < 0)
    for q in (down, up):
        np.testing.assert_allclose(planar2.forward_kinematics(q, arm), hand, atol=1e-12)


def test_bad_movements_are_422_saying_why(stack: Stack) -> None:
    cases = [
        (
            {
                "trajectory": {"t": [0, 1], "values": [[0, 1]]},
                "hand_path": {"x": [0, 1], "y": [0, 1]},
            },
            "exactly one",
        ),
        (
            {
                "hand_path": {"x": [0.1, 0.2, 0.3, 0.4], "y": [0.3] * 4, "t": [0, 1, 2, 3]},
                "ik": "elbow_up",
            },
            "needs a planar2 model",
        ),
        (
            {
                "hand_path": {"x": [2.0, 2.1, 2.2, 2.3], "y": [0.3] * 4, "t": [0, 1, 2, 3]},
                "ik": "elbow_up",
                "model": ARM,
            },
            "outside the reach",
        ),
        (
            {"trajectory": {"t": [0, 0.2, 0.1, 0.3, 0.4], "values": [[0] * 5]}},
            "strictly increasing",
        ),
    ]
    short = stack.client.post(
        "/v1/search",
        json={
            "vector": [0.0] * 3,
            "signature": "jacobi/m1/N10/n1/v1/chord",
            "kind": "hand_chord",
            "target": "measured",
        },
    )
    assert short.status_code == 422 and "has 11 components, got 3" in short.text
    for body, text in cases:
        response = stack.client.post("/v1/movements", json=body)
        assert response.status_code == 422, response.text
        assert response.headers["content-type"].startswith(PROBLEM)
        assert text in response.text


def _csv(trials: dict[str, np.ndarray], t: np.ndarray, columns: str) -> bytes:
    lines = [f"trial,t,{columns}"]
    for name, values in trials.items():
        lines += [
            ",".join([name, f"{ti:.6f}", *(f"{v:.9g}" for v in row)])
            for ti, row in zip(t, values.T, strict=True)
        ]
    return ("\n".join(lines) + "\n").encode()


def test_csv_upload_with_several_trials(stack: Stack, solved: list[dict[str, Any]]) -> None:
    session = f"csv-{uuid.uuid4().hex[:6]}"
    t = np.asarray(solved[0]["doc"]["trajectory"]["t"])
    trials = {
        f"T{i}": np.asarray(s["doc"]["analysis"]["hand"]).T * 1e3 for i, s in enumerate(solved)
    }
    response = stack.client.post(
        "/v1/movements:upload",
        content=_csv(trials, t, "x,y"),
        params={"session": session, "length_unit": "mm", "order": 10},
        headers={"content-type": "text/csv"},
    )
    assert response.status_code == 201, response.text
    items = response.json()["items"]
    assert [m["trial"] for m in items] == ["T0", "T1", "T2"]
    for item, source in zip(items, solved, strict=True):
        stored = np.asarray(source["doc"]["analysis"]["hand_chord"]["coefficients"])
        np.testing.assert_allclose(item["projections"]["hand_chord"]["vector"], stored, atol=1e-4)
        found = _search(
            stack,
            {
                "movement_id": item["id"],
                "kind": "hand_chord",
                "k": 1,
                "label": source["doc"]["label"],
            },
        )
        assert found["items"][0]["job_id"] == source["job_id"]
    listed = stack.client.get("/v1/movements", params={"session": session}).json()["items"]
    assert len(listed) == 3

    bad = stack.client.post(
        "/v1/movements:upload",
        content=b"time,wrist\n0,1\n1,2\n",
        headers={"content-type": "text/csv"},
    )
    assert bad.status_code == 422 and "['time', 'wrist']" in bad.json()["detail"]
    empty = stack.client.post("/v1/movements:upload", content=b"")
    assert empty.status_code == 422 and "empty" in empty.json()["detail"]


def _c3d_file(doc: dict[str, Any], seed: int) -> bytes:
    """The arm of a computed movement as motion capture: shoulder, elbow and hand markers in
    mm in the x-z plane of the lab (shoulder at (500, 1200, 1400) mm), 0.3 s at rest before
    and after, 0.5 mm noise, 100 Hz, and an unrelated marker (written by ezc3d)."""
    import ezc3d

    q = np.asarray(doc["trajectory"]["q"]).T  # 101 samples on [0, 1] s
    q = np.hstack([np.repeat(q[:, :1], 30, axis=1), q[:, 1:-1], np.repeat(q[:, -1:], 31, axis=1)])
    arm = Planar2Spec(**ARM)
    elbow = arm.l1 * np.array([np.cos(q[0]), np.sin(q[0])])
    hand = planar2.forward_kinematics(q, arm)
    shoulder = np.array([0.5, 1.4])
    rng = np.random.default_rng(seed)
    points = np.ones((4, 4, q.shape[1]))
    for row, xz in enumerate(
        (shoulder[:, None], shoulder[:, None] + elbow, shoulder[:, None] + hand)
    ):
        xz = np.broadcast_to(xz, (2, q.shape[1]))
        points[:3, row] = [xz[0] * 1e3, np.full(q.shape[1], 1200.0), xz[1] * 1e3]
    points[:3, :3] += rng.normal(scale=0.5, size=(3, 3, q.shape[1]))
    points[:3, 3] = np.array([[0.0], [0.0], [900.0]])
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ["RSHO", "RELB", "RFIN", "HEAD"]
    c3d["data"]["points"] = points
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "trial.c3d"
        c3d.write(str(path))
        return path.read_bytes()


@pytest.mark.slow
def test_c3d_upload_projection_search_fit(stack: Stack, solved: list[dict[str, Any]]) -> None:
    """Acceptance: a C3D file written here goes upload -> projection (hand path and
    elbow_down joint angles, l1 and l2 from the markers) -> search finding its computed
    source -> fit of a cost mixture from the stored movement, which finds the source's
    cost (msd m = 1, the hand's velocity) rather than the joints' velocity."""
    source = solved[2]
    data = _c3d_file(source["doc"], 4)
    params = {
        "hand": "RFIN",
        "shoulder": "RSHO",
        "elbow": "RELB",
        "plane": "xz",
        "start": 0.29,
        "end": 1.29,
        "model": "planar2",
        "ik": "elbow_down",
        "m": 1,
        "order": 10,
        "label": "c3d",
    }
    response = stack.client.post(
        "/v1/movements:upload",
        content=data,
        params=params,
        headers={"content-type": "application/octet-stream", "x-filename": "trial04.c3d"},
    )
    assert response.status_code == 201, response.text
    (movement,) = response.json()["items"]
    details = movement["details"]
    assert details["format"] == "c3d" and details["file"] == "trial04.c3d"
    assert details["markers"] == ["RSHO", "RELB", "RFIN", "HEAD"]
    assert details["window"] == pytest.approx([0.29, 1.29], abs=0.011)
    assert details["lengths_from_markers"] == pytest.approx([0.3, 0.32], abs=2e-3)
    assert movement["projections"]["joint"]["signature"] == "jacobi/m1/N10/n2/v1"
    found = _search(stack, {"movement_id": movement["id"], "k": 5})
    best = found["items"][0]["distance"]
    # the source, or a job of the same spec solved by another test (an exact tie)
    assert source["job_id"] in [h["job_id"] for h in found["items"] if h["distance"] == best]
    hand = _search(
        stack,
        {
            "movement_id": movement["id"],
            "kind": "hand_chord",
            "k": 1,
            "label": source["doc"]["label"],
        },
    )
    assert hand["items"][0]["distance"] < 2e-3
    terms = [
        {"cost": {"type": "msd", "m": 1}},
        {"cost": {"type": "expression", "m": 1, "lagrangian": "dq1**2+dq2**2"}},
    ]
    started = stack.client.post(
        "/v1/fits", json={"movement_id": movement["id"], "terms": terms, "method": "residual"}
    )
    assert started.status_code == 202, started.text
    fit = stack.wait_fit(started.json()["id"])
    assert fit["state"] == "succeeded", fit
    assert fit["movement_id"] == movement["id"]
    assert fit["model"]["l1"] == pytest.approx(0.3, abs=2e-3)  # the movement's, from markers
    assert fit["result"]["raw_weights"][0] > 0.95, fit["result"]["raw_weights"]
    assert fit["result"]["rms"]["deg"] < 1.0  # the prediction follows the recording (0.77)
    listed = stack.client.get("/v1/fits", params={"movement_id": movement["id"]}).json()
    assert [f["id"] for f in listed["items"]] == [fit["id"]]

    wrong = stack.client.post(
        "/v1/movements:upload", content=data, params={**params, "hand": "LFIN"}
    )
    assert wrong.status_code == 422
    detail = wrong.json()["detail"]
    assert "no marker 'LFIN'" in detail and "['RSHO', 'RELB', 'RFIN', 'HEAD']" in detail
    assert "frames at 100 Hz" in detail
    garbage = stack.client.post(
        "/v1/movements:upload", content=b"\x02P" + b"\x00" * 600, params=params
    )
    assert garbage.status_code == 422 and "C3D" in garbage.json()["detail"]
    window = stack.client.post(
        "/v1/movements:upload", content=data, params={**params, "start": 50.0, "end": 60.0}
    )
    assert window.status_code == 422 and "holds 0 frames" in window.json()["detail"]


def test_noisy_joint_samples_at_the_default_order_find_their_source(
    stack: Stack, solved: list[dict[str, Any]]
) -> None:
    """Acceptance: joint samples with 0.002 rad noise, projected with the default
    order rule (it stops at the noise, not at N = 10), find their source among the stored
    N = 10 results, compared on the common leading coefficients (search across orders)."""
    ours = {s["job_id"] for s in solved}  # other tests store the same specs: rank among ours
    for n, source in enumerate(solved):
        for seed in range(3):
            t, q = _noisy_q(source["doc"], 10 * n + seed, 0.002)
            samples = {"trajectory": {"t": t.tolist(), "values": q.tolist(), "m": 1}}
            projection = stack.client.post("/v1/projections", json=samples).json()
            assert projection["order_rule"]["rule"] == "noise"
            assert projection["order_rule"]["noise"] == pytest.approx(0.002, rel=0.3)
            found = _search(stack, {"samples": samples, "k": 200})
            ranked = [i["job_id"] for i in found["items"] if i["job_id"] in ours]
            assert ranked and ranked[0] == source["job_id"], (n, seed, projection["order"])
