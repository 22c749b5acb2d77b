"""The toy model and basis of tests/toys.py through the service: submitted, solved, stored and
found by POST /v1/search, with no line of ``service`` naming them.

The session's worker is another process, which does not import the toys: the jobs go to a
scratch database no worker watches, and the test runs the worker's steps in its own process
(claim, :func:`~solver.pipeline.solve_spec`, :func:`~service.domain.jobs.finish`).
"""

from __future__ import annotations

import copy

import numpy as np
from fastapi.testclient import TestClient

from service.api import create_app
from service.core.config import Settings
from service.core.db import session_scope
from service.domain import jobs
from solver.contract.spec import ValidatedSpec
from solver.pipeline import solve_spec
from tests.solver.test_extending import SPEC


def _solve_queued(settings: Settings, job_id: str) -> None:
    with session_scope(settings.database_url) as session:
        claim = jobs.claim(session, job_id, "test-extending")
        assert claim is not None
    document = solve_spec(ValidatedSpec.stored(claim.spec), cache_dir=settings.cache_dir)
    with session_scope(settings.database_url) as session:
        assert jobs.finish(session, claim, document) is jobs.JobState.succeeded


def test_toy_movements_are_stored_and_found_by_search(scratch_settings: Settings) -> None:
    other = copy.deepcopy(SPEC)
    other["boundary"]["end"]["hand"] = [0.05, 0.3]
    with TestClient(create_app(scratch_settings)) as client:
        catalog = client.get("/v1/catalog").json()
        assert "polar" in [m["type"] for m in catalog["models"]]
        assert "sine" in [b["type"] for b in catalog["bases"]]
        ids = []
        for spec in (SPEC, other):
            response = client.post("/v1/jobs", json=spec)
            assert response.status_code == 202, response.text
            ids.append(response.json()["id"])
            _solve_queued(scratch_settings, ids[-1])
        results = [client.get(f"/v1/jobs/{i}/result").json() for i in ids]
        vectors = [np.ravel(r["features"]["joint"]["values"]) for r in results]
        answer = client.post("/v1/search", json={"job_id": ids[0], "k": 5})
        assert answer.status_code == 200, answer.text
        found = answer.json()
        assert found["space"] == "sine/m1/n2/v1"
        assert [hit["job_id"] for hit in found["items"]] == ids[1:]  # the query's own left out
        distance = found["items"][0]["distance"]
        np.testing.assert_allclose(distance, np.linalg.norm(vectors[0] - vectors[1]), rtol=1e-12)
        assert distance > 1e-2  # two distinct movements
        by_coefficients = client.post(
            "/v1/search", json={"coefficients": results[1]["coefficients"], "k": 1}
        ).json()
        assert [hit["job_id"] for hit in by_coefficients["items"]] == [ids[1]]
        assert by_coefficients["items"][0]["distance"] < 1e-12
