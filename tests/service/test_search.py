"""Movement similarity: stored features, POST /v1/search, /v1/projections, /v1/sweeps.

The synthetic tests insert feature rows directly and compare every answer with a numpy
reference computed here, so the indexed search (PostgreSQL) and the exact scan (SQLite, and
PostgreSQL with ``method: exact``) are checked to give identical results on the same data.
"""

from __future__ import annotations

import copy
import math
import uuid
from typing import Any

import numpy as np
import pytest

from service.core.db import session_scope
from service.core.tables import Feature, Job, Result, new_id, utcnow
from service.domain.features import space_signature
from tests.service.conftest import FAST_SPEC, Stack

PROBLEM = "application/problem+json"
#: Signatures no solve in the tests produces: 22 components (order 10) and 120 (order 59).
SIG22 = space_signature("jacobi", 5, 2)
SIG120 = space_signature("jacobi", 6, 2)
#: A space for vectors of several orders.
SIG_ORDERS = space_signature("jacobi", 7, 2)


def _insert(stack: Stack, sig: str, vectors: np.ndarray, tag: str) -> list[dict[str, Any]]:
    """Store one succeeded job + result + joint feature per vector; returns the rows."""
    rng = np.random.default_rng(len(vectors))
    rows = []
    with session_scope(stack.settings.database_url) as session:
        for i, vector in enumerate(vectors):
            job_id, result_id = new_id(), new_id()
            model = "planar2" if i % 3 else "arm4"
            start = [float(v) for v in rng.uniform(-1, 1, 2)]
            end = [0.5, float(i % 4) * 0.1]
            session.add(
                Result(
                    id=result_id,
                    spec_hash=uuid.uuid4().hex,
                    solver_version="test",
                    success=True,
                    status="converged",
                    message="",
                    cost=float(i),
                    emax=0.0,
                    residuals={},
                    timings={},
                    document={},
                    created_at=utcnow(),
                )
            )
            session.flush()
            session.add(
                Job(
                    id=job_id,
                    spec={},
                    spec_hash=uuid.uuid4().hex,
                    solver_version="test",
                    label=f"{tag}-{i % 2}",
                    model=model,
                    cost="msd",
                    fresh=False,
                    request_hash="x",
                    state="succeeded",
                    attempts=1,
                    cancel_requested=False,
                    result_id=result_id,
                    result_reused=False,
                    created_at=utcnow(),
                )
            )
            session.flush()
            feature = Feature(
                result_id=result_id,
                job_id=job_id,
                kind="joint",
                signature=sig,
                order=len(vector) // 2 - 1,
                label=f"{tag}-{i % 2}",
                model=model,
                cost_type="msd",
                vector=[float(v) for v in vector],
                boundary={"type": "discrete", "start": [start], "end": [end]},
                endpoints=[*start, *end],
            )
            session.add(feature)
            session.flush()
            rows.append(
                {
                    "id": feature.id,
                    "job_id": job_id,
                    "vector": np.asarray(vector),
                    "model": model,
                    "label": f"{tag}-{i % 2}",
                    "endpoints": [*start, *end],
                }
            )
    return rows


def _reference(rows: list[dict[str, Any]], query: np.ndarray, k: int, keep=lambda r: True):
    chosen = [r for r in rows if keep(r)]
    d = [float(np.sqrt(np.sum((r["vector"] - query) ** 2))) for r in chosen]
    order = sorted(range(len(chosen)), key=lambda i: (d[i], chosen[i]["id"]))[:k]
    return [(chosen[i]["job_id"], d[i]) for i in order]


def _search(stack: Stack, body: dict[str, Any]) -> dict[str, Any]:
    response = stack.client.post("/v1/search", json=body)
    assert response.status_code == 200, response.text
    return response.json()


def _pairs(answer: dict[str, Any]) -> list[tuple[str, float]]:
    return [(item["job_id"], item["distance"]) for item in answer["items"]]


def _same(got: list[tuple[str, float]], want: list[tuple[str, float]]) -> None:
    assert [g[0] for g in got] == [w[0] for w in want]
    np.testing.assert_allclose([g[1] for g in got], [w[1] for w in want], rtol=1e-12)


@pytest.fixture(scope="module")
def synthetic(stack: Stack) -> list[dict[str, Any]]:
    rng = np.random.default_rng(7)
    vectors = rng.normal(size=(300, 22))
    vectors[50] = vectors[49]  # an exact tie, broken by feature id on both paths
    return _insert(stack, SIG22, vectors, f"syn-{uuid.uuid4().hex[:6]}")


def test_indexed_and_exact_search_agree_with_numpy(stack: Stack, synthetic: list) -> None:
    rng = np.random.default_rng(11)
    postgres = stack.settings.database_url.startswith("postgresql")
    for trial in range(6):
        query = synthetic[49]["vector"] + (rng.normal(scale=0.3, size=22) if trial else 0.0)
        want = _reference(synthetic, query, 10)
        body = {"vector": query.tolist(), "signature": SIG22, "k": 10}
        answer = _search(stack, body)
        assert answer["method"] == ("index" if postgres else "exact")
        _same(_pairs(answer), want)
        exact = _search(stack, {**body, "method": "exact"})
        assert exact["method"] == "exact" and exact["candidates"] == len(synthetic)
        _same(_pairs(exact), want)
    assert (
        _pairs(
            _search(stack, {"vector": synthetic[49]["vector"].tolist(), "signature": SIG22, "k": 2})
        )[0][1]
        == 0.0
    )


def test_filters_and_boundary_tolerance(stack: Stack, synthetic: list) -> None:
    query = np.zeros(22)
    label = synthetic[0]["label"]
    end = [0.5, 0.2]
    want = _reference(
        synthetic,
        query,
        7,
        lambda r: (
            r["model"] == "planar2"
            and r["label"] == label
            and max(abs(a - b) for a, b in zip(r["endpoints"][2:], end, strict=True)) <= 0.01
        ),
    )
    assert len(want) == 7
    for method in ("auto", "exact"):
        answer = _search(
            stack,
            {
                "vector": query.tolist(),
                "signature": SIG22,
                "k": 7,
                "model": "planar2",
                "cost": "msd",
                "label": label,
                "method": method,
                "boundary": {"end": end, "tolerance": 0.01},
            },
        )
        _same(_pairs(answer), want)
        assert all(item["model"] == "planar2" for item in answer["items"])
        # each hit's result figures (the indexed search reads them with the rows)
        position = {r["job_id"]: i for i, r in enumerate(synthetic)}
        assert [(item["cost"], item["emax"]) for item in answer["items"]] == [
            (float(position[item["job_id"]]), 0.0) for item in answer["items"]
        ]
    start = synthetic[3]["endpoints"][:2]
    answer = _search(
        stack,
        {
            "vector": query.tolist(),
            "signature": SIG22,
            "k": 5,
            "boundary": {"start": start, "end": synthetic[3]["endpoints"][2:], "tolerance": 1e-9},
        },
    )
    assert [item["job_id"] for item in answer["items"]] == [synthetic[3]["job_id"]]


def test_long_vectors_use_the_index(stack: Stack) -> None:
    """Vectors longer than cube's 100 dimensions: the key has 8 components."""
    rows = _insert(stack, SIG120, np.random.default_rng(3).normal(size=(20, 120)), "long")
    query = rows[4]["vector"] + 0.01
    answer = _search(stack, {"vector": query.tolist(), "signature": SIG120, "k": 3})
    postgres = stack.settings.database_url.startswith("postgresql")
    assert answer["method"] == ("index" if postgres else "exact")
    _same(_pairs(answer), _reference(rows, query, 3))


def _truncated(vector: np.ndarray, order: int) -> np.ndarray:
    """The leading coefficients ``k <= order`` of both coordinates of a 2-coordinate vector."""
    return vector.reshape(2, -1)[:, : order + 1].ravel()


def test_search_across_orders(stack: Stack) -> None:
    """Stored vectors of orders 20, 10, 5 and 2 (order 2 has fewer leading coefficients than
    the key: unkeyed), queries of orders 20, 8 and 2 (the indexed search of order 2 uses the
    key's components of orders 0-2 only), with the solver's signature (with N) or the
    search one: each distance is over the common leading coefficients, compared with a
    reference that truncates both vectors here."""
    rng = np.random.default_rng(21)
    full = rng.normal(size=(120, 2, 21)) / (1.0 + np.arange(21)) ** 1.5
    orders = [(20, 10, 5, 2)[i % 4] for i in range(120)]
    rows = []
    for order in (20, 10, 5, 2):
        members = [i for i in range(120) if orders[i] == order]
        vectors = np.asarray([_truncated(full[i].ravel(), order) for i in members])
        for row, i in zip(_insert(stack, SIG_ORDERS, vectors, f"ord{order}"), members, strict=True):
            rows.append({**row, "order": order, "full": full[i].ravel()})
    postgres = stack.settings.database_url.startswith("postgresql")
    seen = set()
    for q_order in (20, 8, 2):
        noisy = full[7].ravel() + 0.05 * rng.normal(size=42)
        query = _truncated(noisy, q_order)
        d = [
            float(
                np.linalg.norm(
                    _truncated(r["full"], min(q_order, r["order"]))
                    - _truncated(noisy, min(q_order, r["order"]))
                )
            )
            for r in rows
        ]
        want = sorted(range(len(rows)), key=lambda i: (d[i], rows[i]["id"]))[:10]
        seen |= {rows[i]["order"] for i in want}
        for sig in (SIG_ORDERS, f"jacobi/m7/N{q_order}/n2/v1"):
            answer = _search(stack, {"vector": query.tolist(), "signature": sig, "k": 10})
            assert answer["space"] == SIG_ORDERS and answer["order"] == q_order
            assert answer["signature"] == f"jacobi/m7/N{q_order}/n2/v1"
            # an order-2 query is matched on the key components it has (a box query)
            assert answer["method"] == ("index" if postgres else "exact")
            _same(_pairs(answer), [(rows[i]["job_id"], d[i]) for i in want])
            assert [item["order"] for item in answer["items"]] == [rows[i]["order"] for i in want]
            assert all(
                item["compared_order"] == min(q_order, item["order"]) for item in answer["items"]
            )
    assert seen == {20, 10, 5, 2}  # the rankings mix stored orders


def test_incompatible_and_bad_queries(stack: Stack, synthetic: list) -> None:
    sig = space_signature("jacobi", 4, 3)
    answer = _search(stack, {"vector": [0.0] * 12, "signature": sig, "k": 3})
    assert answer["items"] == [] and f"signature {sig}" in answer["message"]
    for body, status, text in [
        ({"vector": [0.0] * 5, "signature": "jacobi/m5/N10/n2/v1"}, 422, "has 22 components"),
        ({"vector": [0.0] * 5, "signature": SIG22}, 422, "for some order N, got 5"),
        ({"vector": [0.0] * 5, "signature": "nonsense"}, 422, "not of the form"),
        ({"job_id": "nope"}, 404, "no job"),
        ({"k": 3}, 422, "exactly one query"),
        ({"job_id": _failed_job(stack)}, 409, "only succeeded jobs"),
    ]:
        response = stack.client.post("/v1/search", json=body)
        assert response.status_code == status, response.text
        assert response.headers["content-type"] == PROBLEM
        assert text in response.text


def _failed_job(stack: Stack) -> str:
    job_id = new_id()
    with session_scope(stack.settings.database_url) as session:
        session.add(
            Job(
                id=job_id,
                spec={},
                spec_hash="x",
                solver_version="test",
                label="failed",
                model="planar2",
                cost="msd",
                fresh=False,
                request_hash="x",
                state="failed",
                attempts=1,
                cancel_requested=False,
                result_reused=False,
                created_at=utcnow(),
            )
        )
    return job_id


def test_projection_errors_say_why(stack: Stack) -> None:
    t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    cases = [
        (
            {"t": [0.0, 0.2, 0.1, 0.3, 0.4, 0.5], "values": [[0.0] * 6], "order": 2},
            "strictly increasing",
        ),
        ({"t": t, "values": [[0.0, 1.0, math.nan, 0.0, 0.0, 0.0]], "order": 2}, "values[0][2]"),
        ({"t": t, "values": [[0.0] * 6], "order": 9}, "too few samples for order 9"),
    ]
    for trajectory, text in cases:
        response = stack.client.post(
            "/v1/projections",
            content=_json({"trajectory": trajectory}),
            headers={"content-type": "application/json"},
        )
        assert response.status_code == 422, response.text
        assert text in response.json()["detail"]


def _json(body: Any) -> str:
    import json

    return json.dumps(body)  # allows NaN, as a lab script's json.dumps would send it


def test_search_end_to_end_by_job_and_by_projected_samples(stack: Stack) -> None:
    """Solve three movements; the query job's nearest other movement, and the projection of
    its own sampled trajectory (irregular, noisy) finding it first."""
    tag = uuid.uuid4().hex[:6]
    ids = []
    for i, end in enumerate([1.0471975511965976, 1.1, 1.6]):
        spec = copy.deepcopy(FAST_SPEC)
        spec["label"] = f"e2e-{tag}-{i}"
        spec["fresh"] = True  # own results, so that the label filter sees them
        spec["boundary"]["end"]["q"][1] = end
        ids.append(stack.submit(spec)["id"])
    docs = []
    for job_id in ids:
        assert stack.wait(job_id)["state"] == "succeeded"
        docs.append(stack.client.get(f"/v1/jobs/{job_id}/result").json())

    answer = _search(stack, {"job_id": ids[0], "k": 5, "label": f"e2e-{tag}-1"})
    assert [item["job_id"] for item in answer["items"]] == [ids[1]]
    want = math.dist(  # both stored at the feature order
        [v for row in docs[0]["features"]["joint"]["values"] for v in row],
        [v for row in docs[1]["features"]["joint"]["values"] for v in row],
    )
    assert answer["items"][0]["distance"] == pytest.approx(want, rel=1e-12)
    everyone = _search(stack, {"job_id": ids[0], "k": 50})
    assert ids[0] not in [item["job_id"] for item in everyone["items"]]

    # the query job's trajectory, sampled irregularly with noise, then projected
    doc = docs[0]
    t = np.asarray(doc["trajectory"]["t"])
    q = np.asarray(doc["trajectory"]["q"]).T
    keep = np.sort(np.random.default_rng(5).choice(np.arange(1, t.size - 1), 60, replace=False))
    keep = np.concatenate([[0], keep, [t.size - 1]])
    noisy = q[:, keep] + np.random.default_rng(6).normal(scale=1e-4, size=(2, keep.size))
    samples = {
        "trajectory": {
            "t": t[keep].tolist(),
            "values": noisy.tolist(),
            "m": doc["m"],
            "order": doc["coefficients"]["order"],
        }
    }
    projection = stack.client.post("/v1/projections", json=samples).json()
    assert projection["signature"] == doc["coefficients"]["signature"]
    found = _search(stack, {"samples": samples, "k": 3, "label": f"e2e-{tag}-0"})
    assert found["items"][0]["job_id"] == ids[0] and found["items"][0]["distance"] < 0.05
    same = _search(stack, {"coefficients": projection, "k": 3, "label": f"e2e-{tag}-0"})
    assert _pairs(same) == _pairs(found)

    # hand path: the stored hand-path features (chord frame by default, the paper's y(x)
    # form on request), searched by x-y samples of the hand; stored: the integral along the
    # cubic Hermite interpolant, projected: along the polyline through the 101 samples
    hand = np.asarray(doc["analysis"]["hand"]).T
    for frame, kind in (("chord", "hand_chord"), ("xy", "hand_path")):
        path = {
            "x": hand[0].tolist(),
            "y": hand[1].tolist(),
            "frame": frame,
            "order": doc["analysis"][kind]["order"],
        }
        hp = _search(stack, {"samples": {"hand_path": path}, "k": 1, "label": f"e2e-{tag}-0"})
        assert hp["kind"] == kind and hp["items"][0]["job_id"] == ids[0]
        assert hp["items"][0]["distance"] < 1e-4


@pytest.mark.slow
def test_sweep_over_duration(stack: Stack) -> None:
    base = {**copy.deepcopy(FAST_SPEC), "label": f"sweep-{uuid.uuid4().hex[:6]}"}
    response = stack.client.post(
        "/v1/sweeps",
        json={
            "base": base,
            "parameters": [
                {"path": "duration", "values": [0.8, 1.2]},
                {"path": "cost.m", "values": [1, 2], "names": ["m1", "m2"]},
            ],
        },
    )
    assert response.status_code == 202, response.text
    sweep = response.json()
    assert response.headers["location"] == f"/v1/sweeps/{sweep['id']}"
    assert sweep["total"] == 4 and sweep["parameters"] == ["duration", "cost.m"]
    for row in sweep["items"]:
        stack.wait(row["job_id"])
    done = stack.client.get(f"/v1/sweeps/{sweep['id']}").json()
    assert done["done"] and done["progress"] == 1.0 and done["counts"] == {"succeeded": 4}
    assert [r["parameters"] for r in done["items"]] == [
        {"duration": 0.8, "cost.m": "m1"},
        {"duration": 0.8, "cost.m": "m2"},
        {"duration": 1.2, "cost.m": "m1"},
        {"duration": 1.2, "cost.m": "m2"},
    ]
    costs = [r["cost"] for r in done["items"]]
    assert all(c is not None and c > 0 for c in costs)
    assert costs[0] > costs[2]  # a slower movement has a smaller mean squared velocity

    bad = stack.client.post(
        "/v1/sweeps", json={"base": base, "parameters": [{"path": "cost.m", "values": [1, 99]}]}
    )
    assert bad.status_code == 422 and bad.json()["point"] == 1
    assert "grid point 1" in bad.json()["detail"]
    assert stack.client.get("/v1/sweeps/nope").status_code == 404
