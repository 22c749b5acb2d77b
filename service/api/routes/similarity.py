"""Movement similarity: ``POST /v1/projections`` and ``POST /v1/search``."""

from __future__ import annotations

import math
from typing import Any, Literal

from fastapi import APIRouter

from service.api.deps import SettingsDep
from service.api.errors import Conflict, Invalid, NotFound
from service.api.schemas.similarity import (
    ProjectionOut,
    ProjectionRequest,
    SearchHitOut,
    SearchOut,
    SearchRequest,
)
from service.api.security import READ_ONLY
from service.core.db import session_scope
from service.domain import movements, search
from solver.expansion.basis import signature as solver_signature
from solver.expansion.projection import (
    Projection,
    SampleError,
    noise_distance,
    project_hand_path,
    project_trajectory,
)

__all__ = ["router", "project"]

router = APIRouter(tags=["similarity"])

#: ``same_task``: a nearest neighbour farther than this many noise distances of the query
#: (:func:`solver.expansion.projection.noise_distance`; two recordings of one movement are
#: about 1.4 apart) is not the query's movement up to noise.
FAR_NOISE = 3.0
#: Default tolerance of ``same_task`` on the end points: rad (joint), m (hand paths).
SAME_TASK_TOLERANCE = {"joint": 0.05, "hand": 0.02}


def project(body: ProjectionRequest) -> Projection:
    """The projection of the samples (``solver.expansion.projection``).

    A :class:`SampleError`, an overflow, or coefficients that are not finite are a 422
    naming the samples (``trajectory`` or ``hand_path``).
    """
    field = "trajectory" if body.trajectory is not None else "hand_path"
    try:
        projection = _project(body)
    except SampleError as exc:
        raise Invalid(f"bad samples: {exc}", field=field) from exc
    except (OverflowError, FloatingPointError, ZeroDivisionError) as exc:
        raise Invalid(
            f"bad samples: {field}: the projection overflows (values or duration too large "
            "or too small)",
            field=field,
        ) from exc
    figures = [*projection.vector, projection.rms_residual]
    if not all(math.isfinite(v) for v in figures):
        raise Invalid(
            f"bad samples: {field}: the projection is not finite (values or duration too large "
            "or too small)",
            field=field,
        )
    return projection


def _project(body: ProjectionRequest) -> Projection:
    if body.trajectory is not None:
        s = body.trajectory
        return project_trajectory(s.t, s.values, **s.options())
    assert body.hand_path is not None
    h = body.hand_path
    return project_hand_path(h.x, h.y, frame=h.frame, **h.options())


def _out(projection: Projection) -> ProjectionOut:
    return ProjectionOut(**projection.as_dict(), vector=projection.vector)


@router.post(
    "/projections",
    response_model=ProjectionOut,
    summary="Project measured samples onto the basis",
    responses={422: {"description": "Bad samples: unsorted times, NaN, too few for the order."}},
    openapi_extra=READ_ONLY,
)
def create_projection(body: ProjectionRequest) -> ProjectionOut:
    """Coefficient vectors of sampled trajectories (least squares on the Jacobi or Fourier
    basis, eqs 5, 13, 17-20) or of an x-y hand path (eq. 72), with the order by the threshold
    rule of eq. 21 when none is given. The answer can be passed to ``POST /v1/search`` as
    ``coefficients``."""
    return _out(project(body))


def _query(
    session: Any, body: SearchRequest
) -> tuple[str, str, list[float], dict[str, Any], str | None]:
    """(signature, kind, vector, query description, result to exclude)."""
    if body.job_id is not None:
        kind = body.kind or "joint"
        job, feature = search.query_of_job(session, body.job_id, kind)
        if job is None:
            raise NotFound(f"no job {body.job_id!r}")
        if job.state != "succeeded":
            raise Conflict(
                f"job {body.job_id} is {job.state}; only succeeded jobs have stored movements",
                state=job.state,
            )
        if feature is None:
            raise NotFound(f"job {body.job_id} has no stored {kind} coefficients", kind=kind)
        query: dict[str, Any] = {"source": "job", "job_id": job.id}
        return feature.signature, kind, list(feature.vector), query, feature.result_id
    if body.movement_id is not None:
        kind = body.kind or "joint"
        movement, stored = movements.query_of_movement(session, body.movement_id, kind)
        if movement is None:
            raise NotFound(f"no movement {body.movement_id!r}")
        if stored is None:
            raise NotFound(
                f"movement {body.movement_id} has no stored {kind} coefficients", kind=kind
            )
        query = {"source": "movement", "movement_id": movement.id}
        return stored.signature, kind, list(stored.vector), query, None
    if body.vector is not None:
        assert body.signature is not None
        return body.signature, body.kind or "joint", body.vector, {"source": "vector"}, None
    if body.coefficients is not None:
        block = body.coefficients
        vector = [v for row in block.values for v in row]
        kind = body.kind or block.kind or "joint"
        return block.signature, kind, vector, {"source": "coefficients"}, None
    assert body.samples is not None
    projection = project(body.samples)
    query = {"source": "samples", "projection": _out(projection).model_dump()}
    return projection.signature, body.kind or projection.kind, projection.vector, query, None


@router.post(
    "/search",
    response_model=SearchOut,
    summary="Nearest stored movements by d_AB",
    responses={
        404: {"description": "No such job, or it has no stored coefficients of that kind."},
        409: {"description": "The job has not succeeded (yet)."},
        422: {"description": "Bad query: signature, vector length, samples."},
    },
    openapi_extra=READ_ONLY,
)
def search_movements(body: SearchRequest, settings: SettingsDep) -> SearchOut:
    """The ``k`` stored movements nearest the query by d_AB (eqs 22, 73), nearest first,
    compared only within the query's signature (basis, m, coordinates, layout), on the
    leading coefficients the query and each stored vector have in common (any orders).

    ``target`` chooses computed movements (results of jobs, the default), measured ones
    (``POST /v1/movements``; filtered by model, label, subject, session and boundary) or
    both, merged by distance. A query from a ``movement_id`` leaves that movement out.

    On PostgreSQL the GiST indexes of the ``cube`` extension order by ``<->`` (KNN, exact:
    ``service.domain.search``), for computed and measured movements alike; SQLite uses an exact
    numpy scan, with the same results. A query with no compatible stored movement returns
    no items and a ``message``.
    """
    items: list[SearchHitOut] = []
    method: str = "exact"
    candidates: int | None = 0
    notes: list[str] = []
    messages: list[str] = []
    rows_read, recall = 0, None
    warnings: list[str] = []
    with session_scope(settings.database_url) as session:
        signature, kind, vector, query, exclude = _query(session, body)
        task = _task(session, body, kind) if body.same_task else None
        try:
            q = search.query_space(signature, vector)
        except search.SignatureError as exc:
            raise Invalid(str(exc)) from exc
        space, order = q.space, q.order
        p = search.parse_signature(space)
        signature = solver_signature(p["basis"], p["m"], order, p["n"], p.get("frame"))
        if body.target in ("computed", "all"):
            outcome, message = _computed(session, body, signature, kind, vector, exclude, task)
            items += [_computed_hit(hit, outcome.order) for hit in outcome.hits]
            method, candidates, notes = outcome.method, outcome.candidates, outcome.notes
            rows_read, recall = outcome.rows_read, outcome.recall
            space, order = outcome.signature, outcome.order
            messages += [message] if message else []
        if body.target in ("measured", "all"):
            measured = _nearest(session, body, signature, kind, vector, None, "measured", task)
            items += [_measured_hit(hit, measured.order) for hit in measured.hits]
            if body.target == "measured":
                method, notes, recall = measured.method, measured.notes, measured.recall
                space, order = measured.signature, measured.order
            elif measured.method != method:
                notes = [*notes, f"measured movements: {measured.method} search"]
            candidates = (
                None
                if candidates is None or measured.candidates is None
                else candidates + measured.candidates
            )
            rows_read += measured.rows_read
            if not measured.hits:
                messages.append(
                    f"no stored measured {kind} movement of signature {signature} matches"
                )
    items = sorted(items, key=lambda hit: hit.distance)[: body.k]
    query.update(signature=signature, kind=kind, vector=vector)
    if task is not None and task[1] is not None:
        query["noise_distance"] = task[1]
        if items and items[0].distance > FAR_NOISE * task[1]:
            warnings.append(
                f"the nearest stored movement is far: d_AB {items[0].distance:.4g} is "
                f"{items[0].distance / task[1]:.3g} times the query's noise distance "
                f"{task[1]:.3g} (the same movement up to noise: below {FAR_NOISE:g} times)"
            )
    return SearchOut(
        items=items,
        signature=signature,
        space=space,
        order=order,
        kind=kind,
        method=method,
        candidates=candidates,
        rows_read=rows_read,
        recall=recall,
        message="; ".join(messages) if not items and messages else None,
        notes=notes,
        warnings=warnings,
        query=query,
    )


def _task(session: Any, body: SearchRequest, kind: str) -> tuple[list[float], float | None]:
    """``same_task``: the query's end points (start then end, flat) and its noise distance
    (None for a computed movement, or when the samples are not at hand)."""
    if body.job_id is not None:
        _, feature = search.query_of_job(session, body.job_id, kind)
        assert feature is not None  # _query found it
        ends = feature.endpoints
        if ends is None:
            raise Invalid("same_task: the job's movement has no end points", field="same_task")
        return ends, None
    if body.movement_id is not None:
        return _movement_task(session, body.movement_id, kind)
    assert body.samples is not None
    projection = project(body.samples)
    if body.samples.trajectory is not None:
        t = body.samples.trajectory.t
        q = [list(row) for row in body.samples.trajectory.values]
        ends = [row[0] for row in q] + [row[-1] for row in q]
        return ends, _noise(projection, t)
    h = body.samples.hand_path
    assert h is not None
    return [h.x[0], h.y[0], h.x[-1], h.y[-1]], _noise(projection)


def _noise(projection: Projection, t: Any = None) -> float | None:
    """:func:`~solver.expansion.projection.noise_distance` of a query's projection (None
    if its noisy copies cannot be projected: an "xy" hand path whose abscissa noise makes
    non-monotone)."""
    try:
        return noise_distance(projection, t)
    except SampleError:
        return None


def _movement_task(session: Any, movement_id: str, kind: str) -> tuple[list[float], float | None]:
    """:func:`_task` of a stored measured movement: its stored end points, and the noise
    distance of its samples re-projected at the stored order."""
    movement, stored = movements.query_of_movement(session, movement_id, kind)
    assert movement is not None and stored is not None  # _query found them
    if stored.endpoints is None:
        raise Invalid("same_task: the movement has no end points", field="same_task")
    samples = movements.stored_samples(session, movement_id)
    p = search.parse_signature(stored.signature)
    try:
        if kind == "joint" and samples.get("t") is not None:
            values = samples.get("values") or samples.get("q")
            if values is None:
                return stored.endpoints, None
            basis = p["basis"]
            projection = project_trajectory(
                samples["t"], values, basis=basis, m=p["m"], order=stored.order
            )
            return stored.endpoints, _noise(projection, samples["t"])
        if kind != "joint" and samples.get("x") is not None:
            frame: Literal["chord", "xy"] = "chord" if kind == "hand_chord" else "xy"
            projection = project_hand_path(
                samples["x"], samples["y"], frame=frame, order=stored.order
            )
            return stored.endpoints, _noise(projection)
    except SampleError:
        pass
    return stored.endpoints, None


def _nearest(
    session: Any,
    body: SearchRequest,
    signature: str,
    kind: str,
    vector: list[float],
    exclude: str | None,
    target: Literal["computed", "measured"],
    task: tuple[list[float], float | None] | None = None,
) -> search.Outcome:
    """The nearest stored movements of one store, with the request's filters (each store
    applies those of its columns: cost to computed, subject and session to measured);
    ``task``: the query's end points for ``same_task`` (:func:`_task`)."""
    boundary = body.boundary
    start = boundary.start if boundary else None
    end = boundary.end if boundary else None
    tolerance = boundary.tolerance if boundary else 1e-6
    if task is not None:
        half = len(task[0]) // 2
        start, end = task[0][:half], task[0][half:]
        tolerance = (
            body.same_task_tolerance or SAME_TASK_TOLERANCE["joint" if kind == "joint" else "hand"]
        )
    filters = search.SearchFilters(
        model=body.model,
        cost=body.cost,
        label=body.label,
        start=start,
        end=end,
        tolerance=tolerance,
        exclude_result=exclude,
        subject=body.subject,
        session=body.session,
        exclude_movement=body.movement_id,
        include=tuple(body.include),
    )
    try:
        return search.nearest(
            session, signature, kind, vector, body.k, filters, body.method, target
        )
    except search.SignatureError as exc:
        raise Invalid(str(exc)) from exc


def _computed(
    session: Any,
    body: SearchRequest,
    signature: str,
    kind: str,
    vector: list[float],
    exclude: str | None,
    task: tuple[list[float], float | None] | None = None,
) -> tuple[search.Outcome, str | None]:
    """The nearest computed movements and, when there are none, why."""
    outcome = _nearest(session, body, signature, kind, vector, exclude, "computed", task)
    message = None
    space = outcome.signature
    if not outcome.hits:
        stored = search.stored_signatures(session, kind)
        if stored.get(space, 0) - (1 if exclude else 0) <= 0:
            others = ", ".join(f"{sig} ({count})" for sig, count in list(stored.items())[:8])
            message = (
                f"no stored {kind} movement has signature {space}; distances are "
                "defined only within one signature"
                + (f". Stored signatures: {others}" if others else "; nothing is stored yet")
            )
        else:
            message = f"no stored {kind} movement of signature {space} matches the filters"
    return outcome, message


def _computed_hit(hit: search.Hit, query_order: int) -> SearchHitOut:
    return SearchHitOut(
        order=hit.order,
        compared_order=min(hit.order, query_order),
        job_id=hit.job_id,
        label=hit.label,
        model=hit.model,
        cost_type=hit.cost_type,
        distance=hit.distance,
        cost=hit.cost,
        emax=hit.emax,
        result_id=hit.result_id,
        endpoints=hit.endpoints,
    )


def _measured_hit(hit: search.Hit, query_order: int) -> SearchHitOut:
    return SearchHitOut(
        order=hit.order,
        compared_order=min(hit.order, query_order),
        job_id=None,
        label=hit.label,
        model=hit.model,
        cost_type=None,
        distance=hit.distance,
        cost=None,
        emax=None,
        result_id=None,
        endpoints=hit.endpoints,
        target="measured",
        movement_id=hit.movement_id,
        subject=hit.subject,
        session=hit.session,
        trial=hit.trial,
    )
