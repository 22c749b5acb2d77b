"""Search compares like with like: the jobs made by fits and sweeps are marked (``purpose``)
and left out of the default search unless ``include``d; ``same_task`` keeps the stored
movements with the query's end points and warns when the nearest is far."""

from __future__ import annotations

import copy
import uuid

import pytest
from sqlalchemy import select

from service.core.db import session_scope
from service.core.tables import Feature, Job
from tests.fit_subjects import HAND_JERK, JOINT_JERK, subject, task
from tests.service.conftest import FAST_SPEC, Stack

MIX = [(0.8, HAND_JERK), (0.2, JOINT_JERK)]


def test_fit_jobs_are_left_out_of_the_default_search(stack: Stack) -> None:
    t, q = subject("msd-m3", MIX, noise=0.003, seed=11)
    model = task("msd-m3")["model"]
    stored = stack.client.post(
        "/v1/movements",
        json={
            "label": f"purpose-{uuid.uuid4().hex[:6]}",
            "model": model,
            "trajectory": {"t": t.tolist(), "values": q.tolist(), "m": 3},
        },
    )
    assert stored.status_code == 201, stored.text
    movement_id = stored.json()["id"]
    response = stack.client.post(
        "/v1/fits",
        json={
            "movement_id": movement_id,
            "method": "residual",
            "label": "purpose",
            "terms": [{"cost": HAND_JERK}, {"cost": JOINT_JERK}],
        },
    )
    assert response.status_code == 202, response.text
    fit = stack.wait_fit(response.json()["id"])
    assert fit["state"] == "succeeded", fit
    fit_jobs = {j["job_id"] for j in fit["jobs"]}
    assert len(fit_jobs) == 3  # two vertices and the prediction
    with session_scope(stack.settings.database_url) as session:
        purposes = set(session.scalars(select(Job.purpose).where(Job.id.in_(fit_jobs))))
        features = set(session.scalars(select(Feature.purpose).where(Feature.job_id.in_(fit_jobs))))
    assert purposes == {"fit"} and features == {"fit"}
    # a user's own solve of the paper's task (the subject's boundary, another cost)
    spec = task("msd-m3")
    spec["label"] = f"user-{uuid.uuid4().hex[:6]}"
    user = stack.wait(stack.submit(spec)["id"])
    assert user["state"] == "succeeded", user

    found = stack.client.post("/v1/search", json={"movement_id": movement_id, "k": 50})
    assert found.status_code == 200, found.text
    ids = {hit["job_id"] for hit in found.json()["items"]}
    assert not ids & fit_jobs and user["id"] in ids
    asked = stack.client.post(
        "/v1/search", json={"movement_id": movement_id, "k": 50, "include": ["fit"]}
    )
    nearest = asked.json()["items"]
    assert fit_jobs <= {hit["job_id"] for hit in nearest}
    # the fit's prediction is the nearest of all: the movement itself up to noise
    assert nearest[0]["job_id"] == fit["result"]["prediction_job_id"]

    # same task: the end points filter, and the noise distance of the query's samples
    same = stack.client.post(
        "/v1/search",
        json={"movement_id": movement_id, "k": 5, "same_task": True, "include": ["fit"]},
    ).json()
    assert same["query"]["noise_distance"] > 0
    assert same["items"][0]["job_id"] == fit["result"]["prediction_job_id"]
    assert same["items"][0]["distance"] < 3 * same["query"]["noise_distance"]
    assert same["warnings"] == []
    alone = stack.client.post(
        "/v1/search", json={"movement_id": movement_id, "k": 5, "same_task": True}
    ).json()
    assert all(hit["job_id"] not in fit_jobs for hit in alone["items"])
    # the user's movement of another cost on the same task: farther than the noise
    assert alone["items"][0]["job_id"] == user["id"]
    assert alone["items"][0]["distance"] > 3 * alone["query"]["noise_distance"]
    assert "far" in alone["warnings"][0]


def test_sweep_points_are_left_out_of_the_default_search(stack: Stack) -> None:
    label = f"sweep-purpose-{uuid.uuid4().hex[:6]}"
    # durations no other test solves: an identical spec would reuse a stored result, whose
    # features carry the label of the job that first solved it
    offset = int(uuid.uuid4().hex[:4], 16) / 1e7
    response = stack.client.post(
        "/v1/sweeps",
        json={
            "base": {**copy.deepcopy(FAST_SPEC), "label": label},
            "parameters": [{"path": "duration", "values": [0.9 + offset, 1.1 + offset]}],
        },
    )
    assert response.status_code == 202, response.text
    points = [row["job_id"] for row in response.json()["items"]]
    for job_id in points:
        assert stack.wait(job_id)["state"] == "succeeded"
    with session_scope(stack.settings.database_url) as session:
        assert set(session.scalars(select(Job.purpose).where(Job.id.in_(points)))) == {"sweep"}
    second = stack.client.get(f"/v1/jobs/{points[1]}").json()
    query = {"job_id": points[0], "k": 10, "label": second["spec"]["label"]}
    assert stack.client.post("/v1/search", json=query).json()["items"] == []
    asked = stack.client.post("/v1/search", json={**query, "include": ["sweep"]}).json()
    assert [hit["job_id"] for hit in asked["items"]] == [points[1]]
    # a user's submission of the same spec reuses the result and makes it a user movement
    reused = stack.submit(second["spec"])
    assert reused["state"] == "succeeded" and reused["id"] != points[1]
    found = stack.client.post("/v1/search", json=query).json()["items"]
    assert [hit["job_id"] for hit in found] == [points[1]]


@pytest.mark.parametrize(
    "body, field",
    [
        ({"vector": [0.0, 1.0], "signature": "jacobi/m3/n1/v1", "same_task": True}, "same_task"),
    ],
)
def test_same_task_needs_end_points(stack: Stack, body: dict, field: str) -> None:
    response = stack.client.post("/v1/search", json=body)
    assert response.status_code == 422, response.text
    assert field in response.text
