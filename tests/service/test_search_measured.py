"""Measured movements are searched like computed ones: on PostgreSQL by the exact KNN scan
of their own GiST index (key version 0), with the labels, model and end points filtered in
the index; every answer equals the exact scan's and a numpy reference computed here."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from service.core.db import session_scope
from service.core.tables import Movement, MovementFeature
from service.domain.features import space_signature
from tests.service.conftest import Stack

SIG = space_signature("jacobi", 12, 2)


@pytest.fixture(scope="module")
def measured(stack: Stack) -> list[dict[str, Any]]:
    """300 measured joint movements of orders 10 and 4 (3 subjects, 2 sessions)."""
    rng = np.random.default_rng(12)
    rows = []
    with session_scope(stack.settings.database_url) as session:
        for i in range(300):
            order = 10 if i % 5 else 4
            vector = rng.normal(size=(2, order + 1)) / (1.0 + np.arange(order + 1)) ** 1.5
            labels = {
                "subject": f"s{i % 3}",
                "session": f"d{i % 2}",
                "trial": str(i),
                "label": f"lab{i % 4}",
                "model": "planar2" if i % 7 else "arm4",
            }
            ends = [float(v) for v in rng.uniform(-1, 1, 4)]
            movement = Movement(source="trajectory", samples={}, units={}, details={}, **labels)
            session.add(movement)
            session.flush()
            feature = MovementFeature(
                movement_id=movement.id,
                kind="joint",
                signature=SIG,
                order=order,
                vector=vector.ravel().tolist(),
                projection={},
                endpoints=ends,
                **labels,
            )
            session.add(feature)
            session.flush()
            rows.append(
                {
                    "id": feature.id,
                    "movement_id": movement.id,
                    "vector": vector,
                    "endpoints": ends,
                    **labels,
                }
            )
    return rows


def _reference(rows: list[dict[str, Any]], query: np.ndarray, k: int, keep) -> list[tuple]:
    q = query.reshape(2, -1)
    out = []
    for r in rows:
        if keep(r):
            per = min(q.shape[1], r["vector"].shape[1])
            d = float(np.linalg.norm(r["vector"][:, :per] - q[:, :per]))
            out.append((d, r["id"], r["movement_id"]))
    return [(m, d) for d, _, m in sorted(out)[:k]]


@pytest.mark.parametrize(
    "filters, keep",
    [
        ({}, lambda r: True),
        (
            {"subject": "s1", "session": "d0"},
            lambda r: r["subject"] == "s1" and r["session"] == "d0",
        ),
        (
            {"model": "planar2", "label": "lab2"},
            lambda r: r["model"] == "planar2" and r["label"] == "lab2",
        ),
        (
            {"boundary": {"start": [0.0, 0.0], "tolerance": 0.6}, "subject": "s2"},
            lambda r: r["subject"] == "s2" and all(abs(v) <= 0.6 for v in r["endpoints"][:2]),
        ),
    ],
)
def test_measured_search_is_indexed_and_exact(
    stack: Stack, measured: list[dict[str, Any]], filters: dict[str, Any], keep
) -> None:
    postgres = stack.settings.database_url.startswith("postgresql")
    rng = np.random.default_rng(len(filters))
    for i, order in ((3, 10), (40, 6), (77, 2)):
        base = np.pad(measured[i]["vector"], ((0, 0), (0, 11)))[:, : order + 1]
        query = base + 0.01 * rng.normal(size=base.shape)
        want = _reference(measured, query.ravel(), 7, keep)
        body = {
            "vector": query.ravel().tolist(),
            "signature": SIG,
            "k": 7,
            "target": "measured",
            **filters,
        }
        answers = {}
        for method in ("auto", "exact"):
            response = stack.client.post("/v1/search", json={**body, "method": method})
            assert response.status_code == 200, response.text
            answers[method] = response.json()
        auto = answers["auto"]
        assert auto["method"] == ("index" if postgres else "exact"), auto["notes"]
        for answer in answers.values():
            got = [(item["movement_id"], item["distance"]) for item in answer["items"]]
            assert [g[0] for g in got] == [w[0] for w in want]
            np.testing.assert_allclose([g[1] for g in got], [w[1] for w in want], rtol=1e-12)
            assert all(item["target"] == "measured" for item in answer["items"])
        if postgres and not filters:
            assert auto["rows_read"] < len(measured) / 3  # the KNN stream stopped early
        assert all(item["compared_order"] == min(order, item["order"]) for item in auto["items"])
