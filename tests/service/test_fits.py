"""POST /v1/fits: the residual and bilevel fits through the service (both backends), bad
input named, cancellation of a fit's jobs, fits that cannot stick (a final cancel, the
outbox, a failing step, everything the task checks checked at submission)."""

from __future__ import annotations

import time
import uuid
from datetime import timedelta
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import undefer

from service.api import create_app
from service.core.config import Settings
from service.core.db import session_scope
from service.core.tables import Fit, Movement, utcnow
from service.domain import fits
from solver.contract.spec import Planar2Spec
from solver.formulation.models import planar2
from tests.fit_subjects import GEODESIC, HAND_JERK, JOINT_JERK, subject, task
from tests.service.conftest import FAST_SPEC, TERMINAL, Stack

TERMS = [{"cost": HAND_JERK}, {"cost": JOINT_JERK}]


def _body(**extra: Any) -> dict[str, Any]:
    t, q = subject("msd-m3", [(0.8, HAND_JERK), (0.2, JOINT_JERK)], noise=0.003)
    return {
        "label": f"fit-{uuid.uuid4().hex[:6]}",
        "model": task("msd-m3")["model"],
        "samples": {"t": t.tolist(), "values": q.tolist()},
        "terms": TERMS,
        **extra,
    }


def _wait_fit(stack: Stack, fit_id: str) -> dict[str, Any]:
    return stack.wait_fit(fit_id)


def _start(stack: Stack, body: dict[str, Any]) -> dict[str, Any]:
    response = stack.client.post("/v1/fits", json=body)
    assert response.status_code == 202, response.text
    fit = response.json()
    assert response.headers["location"] == f"/v1/fits/{fit['id']}"
    return fit


def test_a_hand_path_is_converted_by_the_inverse_kinematics() -> None:
    """``samples.hand`` on planar2: the model's inverse kinematics (unique on this task's
    elbow side) gives the joint samples back, so the fit sees the same measured movement
    as from the joint angles themselves."""
    joint = _body()
    q = np.asarray(joint["samples"]["values"])
    hand = planar2.forward_kinematics(q, Planar2Spec(**joint["model"]))
    by_hand = {**joint, "samples": {"t": joint["samples"]["t"], "hand": hand.tolist()}}
    from_joints = fits.validate(fits.FitRequest.model_validate(joint))[1]
    from_hand = fits.validate(fits.FitRequest.model_validate(by_hand))[1]
    assert np.max(np.abs(from_hand.values - q)) < 1e-12
    assert np.max(np.abs(from_hand.coefficients - from_joints.coefficients)) < 1e-10
    assert np.max(np.abs(from_hand.start - from_joints.start)) < 1e-10


@pytest.mark.slow
def test_residual_then_bilevel_fit_recover_the_mixture(stack: Stack) -> None:
    fit = _wait_fit(stack, _start(stack, _body(method="residual"))["id"])
    assert fit["state"] == "succeeded", fit
    result = fit["result"]
    assert result["method"] == "residual"
    assert result["raw_weights"] == pytest.approx([0.8, 0.2], abs=0.05)
    assert sum(result["raw_weights"]) == pytest.approx(1.0)
    # weights: raw weights times each term's minimum cost (the vertices' job costs)
    c = result["min_costs"]
    shares = [result["raw_weights"][k] * c[k] for k in range(2)]
    assert result["weights"] == pytest.approx([s / sum(shares) for s in shares], rel=1e-9)
    assert [p["weights"] for p in result["landscape"]] == [[1.0, 0.0], [0.0, 1.0]]
    assert result["rms"]["rad"] == pytest.approx(0.003, rel=0.4)  # the noise
    assert result["rms"]["deg"] == pytest.approx(result["rms"]["rad"] * 57.29577951, rel=1e-9)
    assert 0 < result["distance"] < min(p["distance"] for p in result["landscape"])
    assert len(result["uncertainty"]) == 2 and result["failed"] == []
    # the verdict: the subject's mixture explains it (at the noise, 0.14 % of the reach)
    assessment = result["assessment"]
    assert assessment["verdict"] == "explained", assessment
    assert assessment["rms_over_noise"] == pytest.approx(1.0, abs=0.2)
    assert assessment["rms_over_amplitude"] < 0.01
    assert result["rms"]["hand_m"] == pytest.approx(0.0017, rel=0.4)
    assert result["uncertainty_source"] == "bootstrap"
    prediction = stack.client.get(f"/v1/jobs/{result['prediction_job_id']}").json()
    assert prediction["state"] == "succeeded"

    fit = _wait_fit(stack, _start(stack, _body(method="bilevel", grid=3, tol=0.01))["id"])
    assert fit["state"] == "succeeded", fit
    result = fit["result"]
    assert result["raw_weights"] == pytest.approx([0.8, 0.2], abs=0.05)
    assert result["assessment"]["verdict"] == "explained", result["assessment"]
    assert result["refinement"]["converged"] and result["uncertainty_source"] == "delta"
    assert 0 < result["refinement"]["share_uncertainty"][0] < 0.05
    assert [p["weights"] for p in result["landscape"]] == [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    assert result["distance"] <= min(p["distance"] for p in result["landscape"]) + 1e-12
    grid_jobs = [j for j in fit["jobs"] if j["role"] == "grid"]
    assert len(grid_jobs) == 3 and all(j["state"] == "succeeded" for j in grid_jobs)
    listed = stack.client.get("/v1/fits").json()["items"]
    assert fit["id"] in [f["id"] for f in listed]


@pytest.mark.parametrize(
    "change, field",
    [
        ({"terms": TERMS[:1]}, "terms"),
        (
            {"terms": [TERMS[0], {"cost": {"type": "expression", "m": 3, "lagrangian": "zz"}}]},
            "terms[1].cost.lagrangian",
        ),
        ({"samples": {"t": [0, 0.5, 0.7, 1.0], "values": [[0, 1, 2, 3]]}}, "samples.values"),
        (
            {"samples": {"t": [0, 0.5, 0.7, 1.0], "hand": [[5, 5, 5, 5], [0, 0, 0, 0]]}},
            "samples.hand[:][0]",
        ),
        ({"grid": 30, "terms": TERMS * 2}, "grid"),
        ({"samples": {"t": [0, 0.7, 0.5, 1.0], "values": [[0, 1, 2, 3]] * 2}}, "samples"),
    ],
)
def test_bad_input_is_422_naming_the_field(stack: Stack, change: dict, field: str) -> None:
    response = stack.client.post("/v1/fits", json={**_body(), **change})
    assert response.status_code == 422, response.text
    problem = response.json()
    where = problem.get("field") or str(problem.get("errors", problem))
    assert field in where, problem


@pytest.mark.slow
def test_cancelled_fit_cancels_its_jobs(stack: Stack) -> None:
    fit = _start(stack, _body(method="bilevel", grid=6, label=f"cancel-{uuid.uuid4().hex[:6]}"))
    deadline = time.monotonic() + 60
    while not stack.client.get(f"/v1/fits/{fit['id']}").json()["jobs"]:
        assert time.monotonic() < deadline
        time.sleep(0.2)
    response = stack.client.post(f"/v1/fits/{fit['id']}:cancel")
    assert response.status_code == 200 and response.json()["state"] == "cancelled"
    for job in response.json()["jobs"]:
        done = stack.wait(job["job_id"])
        assert done["state"] in ("cancelled", "succeeded")  # reused or finished first
    assert any(
        stack.client.get(f"/v1/jobs/{j['job_id']}").json()["state"] == "cancelled"
        for j in response.json()["jobs"]
    )
    assert stack.client.post("/v1/fits/nope:cancel").status_code == 404
    assert stack.client.get("/v1/fits/nope").status_code == 404


def _store_movement(stack: Stack, **extra: Any) -> dict[str, Any]:
    t, q = subject("msd-m3", [(0.8, HAND_JERK), (0.2, JOINT_JERK)], noise=0.003)
    body = {
        "label": f"measured-{uuid.uuid4().hex[:6]}",
        "model": task("msd-m3")["model"],
        "trajectory": {"t": t.tolist(), "values": q.tolist(), "m": 3},
        **extra,
    }
    response = stack.client.post("/v1/movements", json=body)
    assert response.status_code == 201, response.text
    return response.json()


def test_fit_from_a_stored_movement(stack: Stack) -> None:
    movement = _store_movement(stack)
    body = {
        "movement_id": movement["id"],
        "terms": TERMS,
        "method": "residual",
        "label": f"from-movement-{uuid.uuid4().hex[:6]}",
    }
    fit = _wait_fit(stack, _start(stack, body)["id"])
    assert fit["state"] == "succeeded", fit
    assert fit["movement_id"] == fit["result"]["movement_id"] == movement["id"]
    assert fit["links"]["movement"] == f"/v1/movements/{movement['id']}"
    # the movement's model (as stored: every parameter), by default
    assert fit["model"] == {**fit["model"], **task("msd-m3")["model"]}
    assert fit["result"]["raw_weights"] == pytest.approx([0.8, 0.2], abs=0.05)
    # the same samples in the body give the same fit
    direct = _wait_fit(stack, _start(stack, _body(method="residual"))["id"])
    assert fit["result"]["raw_weights"] == pytest.approx(direct["result"]["raw_weights"], abs=1e-9)
    listed = stack.client.get("/v1/fits", params={"movement_id": movement["id"]}).json()
    assert [f["id"] for f in listed["items"]] == [fit["id"]]
    assert listed["items"][0]["movement_id"] == movement["id"]
    other = stack.client.get("/v1/fits", params={"movement_id": "nope"}).json()
    assert other["items"] == []


@pytest.mark.parametrize(
    "change, field, says",
    [
        (
            {"samples": {"t": [0, 0.5, 0.7, 1.0], "values": [[0, 1, 2, 3]] * 2}},
            "movement_id",
            "not both",
        ),
        ({"movement_id": None}, "samples", "'samples' or 'movement_id'"),
        ({"movement_id": "no-such-movement"}, "movement_id", "no movement 'no-such-movement'"),
        ({"model": {"type": "planar2", "l1": 0.31, "l2": 0.32}}, "model", "recorded with"),
    ],
)
def test_bad_movement_fits_are_422_naming_the_field(
    stack: Stack, change: dict, field: str, says: str
) -> None:
    movement = _store_movement(stack)
    body = {"movement_id": movement["id"], "terms": TERMS, **change}
    response = stack.client.post("/v1/fits", json=body)
    assert response.status_code == 422, response.text
    problem = response.json()
    assert problem["field"] == field and says in problem["detail"], problem


def test_a_movement_without_a_model_needs_one(stack: Stack) -> None:
    movement = _store_movement(stack, model=None)
    body = {"movement_id": movement["id"], "terms": TERMS, "method": "residual"}
    response = stack.client.post("/v1/fits", json=body)
    assert response.status_code == 422 and response.json()["field"] == "model"
    assert "without a model" in response.json()["detail"]
    response = stack.client.post("/v1/fits", json={**body, "model": task("msd-m3")["model"]})
    assert response.status_code == 202, response.text


def test_default_boundary_is_the_projection_end_values_at_rest() -> None:
    """The boundary defaults to the at-rest end values of the projected samples,
    estimated from all of them: over 12 noisy subjects (0.003 rad) its error is less than
    half the end samples' own noise; a given boundary is used as given."""
    true = task("msd-m3")["boundary"]
    q0, qT = np.array(true["start"]["q"]), np.array(true["end"]["q"])
    estimated, samples = [], []
    for seed in range(12):
        t, q = subject("msd-m3", [(0.8, HAND_JERK), (0.2, JOINT_JERK)], noise=0.003, seed=seed)
        body = fits.FitRequest.model_validate(
            {**_body(), "samples": {"t": t.tolist(), "values": q.tolist()}}
        )
        movement = fits.validate(body)[1]
        estimated += [*(movement.start - q0), *(movement.end - qT)]
        samples += [*(q[:, 0] - q0), *(q[:, -1] - qT)]
    rms_estimated = float(np.sqrt(np.mean(np.square(estimated))))
    rms_samples = float(np.sqrt(np.mean(np.square(samples))))
    assert rms_samples == pytest.approx(0.003, rel=0.35)
    assert rms_estimated < 0.5 * rms_samples, (rms_estimated, rms_samples)
    given = {"start": {"q": [0.01, 0.5]}, "end": {"q": [2.1, 1.05]}}
    movement = fits.validate(fits.FitRequest.model_validate({**_body(), "boundary": given}))[1]
    assert movement.start.tolist() == [0.01, 0.5] and movement.end.tolist() == [2.1, 1.05]


def _claim(stack: Stack, fit_id: str) -> str | None:
    with session_scope(stack.settings.database_url) as session:
        return session.get(Fit, fit_id).claim_token


def _wait_phase(stack: Stack, fit_id: str, phase: str, timeout: float = 300.0) -> None:
    """Until the fit reaches ``phase`` (its grid jobs done, for ``refine``)."""
    deadline = time.monotonic() + timeout
    while (fit := stack.client.get(f"/v1/fits/{fit_id}").json())["phase"] != phase:
        assert fit["state"] not in TERMINAL and time.monotonic() < deadline, fit
        time.sleep(0.05)


def test_cancel_once_the_grid_is_done_ends_the_fit(stack: Stack) -> None:
    """A cancel sent when the fit leaves its grid: the fit ends cancelled with no result,
    no claim is left on it, its prediction job (if it got that far) is cancelled and the
    worker is free for other jobs. (The refinement's inline solves take about 4 ms each
    since the mixture predictor, the whole refinement under 0.1 s: too short to aim a
    cancel at from outside. That it stops between inner solves is
    :func:`test_the_refinement_asks_to_stop_before_each_inner_solve`.)"""
    fit = _start(
        stack,
        _body(method="bilevel", grid=3, tol=1e-4, label=f"cancel-refine-{uuid.uuid4().hex[:6]}"),
    )
    _wait_phase(stack, fit["id"], "refine")
    cancelled_at = time.monotonic()
    response = stack.client.post(f"/v1/fits/{fit['id']}:cancel")
    assert response.status_code == 200 and response.json()["state"] == "cancelled"
    while _claim(stack, fit["id"]) is not None:  # given up by a refinement under way
        assert time.monotonic() - cancelled_at < 45, "the refinement did not stop"
        time.sleep(0.1)
    job = stack.submit(
        {**FAST_SPEC, "label": f"after-cancel-{uuid.uuid4().hex[:6]}", "fresh": True}
    )
    assert stack.wait(job["id"], timeout=60)["state"] == "succeeded"
    after = stack.client.get(f"/v1/fits/{fit['id']}").json()
    assert after["state"] == "cancelled" and after["result"] is None
    predictions = [j["state"] for j in after["jobs"] if j["role"] == "prediction"]
    assert predictions in ([], ["cancelled"])


def test_the_refinement_asks_to_stop_before_each_inner_solve() -> None:
    """``refine`` consults ``should_stop`` before every inline solve and stops at the first
    yes: three solves run, the fourth is refused (the refinement needs more than four)."""
    body = fits.FitRequest.model_validate(_body(method="bilevel", grid=3, tol=1e-4))
    movement = fits.validate(body)[1]
    grid = [([1.0, 0.0], 0.02), ([0.5, 0.5], 0.01), ([0.0, 1.0], 0.03)]
    data = {
        "residual": {"raw_weights": [0.8, 0.2]},
        "landscape": [{"weights": w, "distance": d} for w, d in grid],
    }
    asked: list[int] = []

    def should_stop() -> bool:
        asked.append(len(asked))
        return len(asked) > 3

    with pytest.raises(fits.FitStopped):
        fits.refine(body, movement, data, should_stop)
    assert len(asked) == 4
    weights, refinement, error = fits.refine(body, movement, data)
    assert error is None and refinement["evaluations"] > 4 and refinement["converged"]
    assert weights[0] == pytest.approx(0.8, abs=0.1)


@pytest.mark.slow
def test_a_fit_whose_refinement_lost_its_worker_is_requeued(stack: Stack) -> None:
    """A fit left as a kill -9 mid-refinement leaves it (phase ``refine``, its claim held
    by a worker that no longer beats; planted here from a finished fit's request and grid,
    since the refinement itself now takes under 0.1 s): the running worker's reaper finds
    the heartbeat stale, drops the claim and re-publishes the fit task; the refinement runs
    again and the fit succeeds with the same weights, one lost run counted."""
    done = _wait_fit(
        stack,
        _start(
            stack, _body(method="bilevel", grid=3, tol=0.3, label=f"refined-{uuid.uuid4().hex[:6]}")
        )["id"],
    )
    assert done["state"] == "succeeded", done
    stale = utcnow() - timedelta(seconds=10 * stack.settings.heartbeat_timeout)
    with session_scope(stack.settings.database_url) as session:
        source = session.get(Fit, done["id"])
        assert source is not None
        lost = Fit(
            label=f"killed-refine-{uuid.uuid4().hex[:6]}",
            request=source.request,
            data=source.data,
            state="running",
            phase="refine",
            created_at=utcnow(),
            progress={"phase": "refine", "finished": 0, "total": 0},
            claim_token="lost-run",
            worker="killed-worker",
            heartbeat_at=stale,
        )
        session.add(lost)
        session.flush()
        fit_id = lost.id
    after = _wait_fit(stack, fit_id)
    assert after["state"] == "succeeded", after
    assert after["attempts"] == 1
    logs = "".join(w.log.read_text() for w in stack.workers)
    assert f"fit {fit_id}: its inline step lost its worker" in logs
    result = after["result"]
    assert result["raw_weights"] == pytest.approx(done["result"]["raw_weights"], abs=1e-9)
    assert result["raw_weights"][0] == pytest.approx(0.8, abs=0.15)


@pytest.mark.slow
@pytest.mark.parametrize("attempts, state", [(0, "running"), (1, "failed")])
def test_the_reaper_requeues_a_lost_refinement_then_fails_it(
    scratch_settings: Settings, attempts: int, state: str
) -> None:
    """max_attempts 2: the first lost run is re-queued (the claim dropped, the id returned
    for publication), the second fails the fit saying why."""
    stale = utcnow() - timedelta(seconds=2 * scratch_settings.heartbeat_timeout)
    with session_scope(scratch_settings.database_url) as session:
        fit = fits.create(session, fits.FitRequest.model_validate(_body()))
        fit.state, fit.phase, fit.attempts = "running", "refine", attempts
        fit.claim_token, fit.worker, fit.heartbeat_at = "lost-run", "w1", stale
        fit_id = fit.id
    with session_scope(scratch_settings.database_url) as session:
        requeued = fits.reap(session, scratch_settings)
        after = session.get(Fit, fit_id)
        assert (after.state, after.claim_token, after.attempts) == (state, None, attempts + 1)
    if state == "running":
        assert requeued == [(fit_id, after.task_token)] and after.error is None
        assert after.enqueued_at is None, "a new chain, published by the caller"
    else:
        assert requeued == [] and after.finished_at is not None
        assert after.error == (
            "the worker running the fit's refine step was lost (last w1), "
            "2 time(s); max_attempts is 2"
        )
    with session_scope(scratch_settings.database_url) as session:  # a fresh beat: left alone
        session.get(Fit, fit_id).claim_token = "live-run"
        session.get(Fit, fit_id).heartbeat_at = utcnow()
    with session_scope(scratch_settings.database_url) as session:
        assert fits.reap(session, scratch_settings) == []


def test_a_fit_of_hand_samples_is_tested_against_the_shoulder(stack: Stack) -> None:
    """Hand samples: the residual fit again with the shoulder assumed 5 cm off in each
    direction. The subject's raw weights move by about 0.5 (hand and joint jerk trade off
    with the posture): the movement is explained, its weights sensitive to the shoulder."""
    joint = _body(method="residual")
    q = np.asarray(joint["samples"]["values"])
    hand = planar2.forward_kinematics(q, Planar2Spec(**joint["model"]))
    body = {**joint, "samples": {"t": joint["samples"]["t"], "hand": hand.tolist()}}
    fit = _wait_fit(stack, _start(stack, body)["id"])
    assert fit["state"] == "succeeded", fit
    result = fit["result"]
    shifted = result["sensitivity"]["shoulder"]
    # -5 cm in x takes the hand out of reach at the end of this reach (left out)
    assert [s["shift"] for s in shifted] == [[0.05, 0.0], [0.0, 0.05], [0.0, -0.05]]
    moved = max(abs(s["raw_weights"][0] - result["raw_weights"][0]) for s in shifted)
    assert moved > 0.2
    assert result["sensitivity"]["window"] is None  # no rest padding to cut
    assert result["assessment"]["verdict"] == "explained"
    codes = {r["code"] for r in result["assessment"]["reasons"]}
    assert "shoulder_sensitive" in codes and "window_sensitive" not in codes


# --- fits that cannot stick -------------------------------------------------------------


def _fit_ids(stack: Stack) -> set[str]:
    return {f["id"] for f in stack.client.get("/v1/fits?limit=200").json()["items"]}


@pytest.mark.parametrize(
    ("change", "field", "reason"),
    [
        ({"duration": 200.0}, "duration", "less than or equal to 100"),
        ({"duration": 1e-9}, "duration", "shorter than the samples' span"),
        ("span", "samples.t", "less than or equal to 100"),
        ("unequal", "samples.values[1]", "117 values for 120 times"),
    ],
    ids=["duration-200", "duration-1e-9", "span-1e4-1e12", "unequal-lengths"],
)
def test_what_the_task_checks_is_checked_at_submission(
    stack: Stack, change: Any, field: str, reason: str
) -> None:
    """Each was accepted (202) and then failed in the task, or answered 500; now a 422
    problem naming the field, and no fit row is left behind."""
    body = _body()
    if change == "span":
        body["samples"]["t"] = np.geomspace(1e4, 1e12, len(body["samples"]["t"])).tolist()
    elif change == "unequal":
        body["samples"]["values"][1] = body["samples"]["values"][1][:-3]
    else:
        body.update(change)
    before = _fit_ids(stack)
    response = stack.client.post("/v1/fits", json=body)
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/problem+json"
    assert response.json()["field"] == field, response.json()
    assert reason in response.json()["detail"]
    assert _fit_ids(stack) == before


def test_a_stored_movement_past_the_limits_is_422(stack: Stack) -> None:
    """A movement whose times reach 1.2e32 s (as an unchecked reader stored one): 422 on
    movement_id, not a 500."""
    movement = _store_movement(stack)
    with session_scope(stack.settings.database_url) as session:
        row = session.get(Movement, movement["id"], options=[undefer(Movement.samples)])
        assert row is not None
        row.samples = {**row.samples, "t": [t * 1.2e32 for t in row.samples["t"]]}
    before = _fit_ids(stack)
    response = stack.client.post(
        "/v1/fits", json={"movement_id": movement["id"], "terms": TERMS, "method": "residual"}
    )
    assert response.status_code == 422, response.text
    problem = response.json()
    assert problem["field"] == "movement_id" and "samples.t" in problem["detail"], problem
    assert _fit_ids(stack) == before


@pytest.mark.parametrize(
    "terms",
    [[{"type": "msd", "m": 3}, {"type": "msd", "m": 2}], [{"type": "msd", "m": 3}, GEODESIC]],
    ids=["msd3-msd2", "msd3-geodesic"],
)
def test_hand_costs_on_top_are_validated_on_the_samples_boundary(terms: list) -> None:
    """Hand-space costs of the top order, no boundary given: validated on the boundary the
    fit will use (the samples' at-rest end values), not on a placeholder [0, 0] -> [1, 1]
    (a straight arm, singular for them)."""
    body = fits.FitRequest.model_validate({**_body(), "terms": [{"cost": c} for c in terms]})
    spec, movement = fits.validate(body)
    assert spec.boundary.start.q == pytest.approx(movement.start.tolist())
    assert abs(movement.start[1]) > 0.3  # the elbow of Table 1's task is bent
    assert spec.duration == pytest.approx(movement.duration)


def test_a_cancel_wins_over_a_step_running_meanwhile(scratch_settings: Settings) -> None:
    """The interleaving of the lost cancel: the task takes the fit (start: its claim), the
    residual fit runs outside any transaction, a cancel commits meanwhile; the step's end
    finds the fit cancelled and submits nothing, and later steps do nothing either."""
    url = scratch_settings.database_url
    with session_scope(url) as session:
        body = fits.FitRequest.model_validate(_body(method="residual"))
        fit_id, token = fits.task_message(fits.create(session, body))
    with session_scope(url) as session:
        step = fits.advance(session, fit_id, "w1", token)
    assert step.claim is not None
    with session_scope(url) as session:
        phase, body, movement, data = fits.inline_inputs(session, fit_id)
    assert phase == "start"
    computed = fits.residual(body, movement)
    with session_scope(url) as session:
        assert fits.cancel(session, fit_id) is True
    with session_scope(url) as session:
        after = fits.start(session, fit_id, step.claim, computed)
        assert (after.to_enqueue, after.again) == ([], None)
    with session_scope(url) as session:
        assert fits.advance(session, fit_id, "w1", token).again is None
        assert fits.cancel(session, fit_id) is False
    with session_scope(url) as session:
        fit = session.get(Fit, fit_id)
        assert fit is not None and fit.state == "cancelled" and fit.phase == "start"
        assert fits.report(session, fit_id)["jobs"] == []


def test_cancel_of_a_queued_fit_is_final(stack: Stack) -> None:
    fit = _start(stack, _body(method="residual", label=f"cancel-q-{uuid.uuid4().hex[:6]}"))
    cancel = stack.client.post(f"/v1/fits/{fit['id']}:cancel")
    assert cancel.status_code == 200 and cancel.json()["state"] == "cancelled"
    deadline = time.monotonic() + 8  # the worker has taken its task by then
    while time.monotonic() < deadline:
        after = stack.client.get(f"/v1/fits/{fit['id']}").json()
        assert after["state"] == "cancelled", after
        time.sleep(0.5)
    assert after["result"] is None
    assert all(j["state"] in ("cancelled", "succeeded") for j in after["jobs"]), after["jobs"]


def test_a_duplicate_task_message_does_nothing(scratch_settings: Settings) -> None:
    """Only the fit's current chain steps it: a message of a replaced chain (the reaper
    gave the fit a new one) or of another fit's is dropped."""
    url = scratch_settings.database_url
    with session_scope(url) as session:
        fit_id, token = fits.task_message(
            fits.create(session, fits.FitRequest.model_validate(_body()))
        )
    with session_scope(url) as session:
        assert fits.advance(session, fit_id, "w1", "another-chain").claim is None
        assert session.get(Fit, fit_id).state == "queued"
    with session_scope(url) as session:
        assert fits.advance(session, fit_id, "w1", token).claim is not None


def test_a_fit_submitted_while_the_broker_is_down_finishes_after_recovery(
    stack: Stack,
) -> None:
    """The API's broker is unreachable: the fit is stored unpublished (its outbox entry)
    and answered at once; the reaper of the running worker publishes it once it has been
    unpublished for heartbeat_timeout, and the fit finishes."""
    down = stack.settings.model_copy(update={"broker_url": "redis://127.0.0.1:9/0"})
    with TestClient(create_app(down)) as client:
        started = time.monotonic()
        response = client.post(
            "/v1/fits", json=_body(method="residual", label=f"outage-{uuid.uuid4().hex[:6]}")
        )
        assert response.status_code == 202, response.text
        assert time.monotonic() - started < 5
    fit_id = response.json()["id"]
    with session_scope(stack.settings.database_url) as session:
        fit = session.get(Fit, fit_id)
        assert fit is not None and fit.enqueued_at is None, "never published by the API"
    done = stack.wait_fit(fit_id, timeout=300)
    assert done["state"] == "succeeded", done
    assert done["result"]["raw_weights"][0] == pytest.approx(0.8, abs=0.15)
    logs = "".join(w.log.read_text() for w in stack.workers)
    assert f"fit {fit_id}: no task message carries it on; publishing one" in logs


def test_a_step_that_raises_fails_the_fit_with_its_reason(stack: Stack) -> None:
    """A fit row whose request the task cannot read (stored by another release): its step
    raises, and the fit ends failed saying why instead of staying queued."""
    with session_scope(stack.settings.database_url) as session:
        request = fits.FitRequest.model_validate(_body()).model_dump(mode="json")
        broken = Fit(
            label="broken",
            request={**request, "grid": "many"},
            state="queued",
            phase="start",
            created_at=utcnow() - timedelta(minutes=5),
            progress={"phase": "start"},
            task_token="t0",
        )
        session.add(broken)
        session.flush()
        fit_id = broken.id
    done = stack.wait_fit(fit_id, timeout=60)
    assert done["state"] == "failed", done
    assert done["error"].startswith("the fit task failed: ValidationError:"), done["error"]
