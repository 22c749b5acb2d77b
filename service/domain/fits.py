"""Fits of cost mixtures to measured movements (``/v1/fits``; :mod:`solver.applications.inverse`).

A fit is a row of ``fits`` plus one ``fit_jobs`` row per job it created. The fit task
(:func:`advance`, run by a worker) moves it through its phases and never waits on other
jobs inside a worker process: when the jobs of a phase are not all finished it returns a
delay and the task is published again with that countdown.

The samples are the body's, or those of a stored measured movement (``movement_id``,
:func:`from_movement`). Unless a ``boundary`` is given, the boundary of the predictions is
the at-rest end values of a least-squares fit of all the samples
(estimated with the coefficients, :func:`solver.applications.inverse.measure`), not the two noisy
end
samples.

- ``start``: the samples are projected and the residual fit is computed (with its
  bootstrap) inline, under the fit's claim and outside any transaction (its kernels may
  take long to compile; a cancel stops their generation); the grid jobs are submitted:
  the simplex grid for ``bilevel`` / ``auto``, the K vertices (each term alone) for
  ``residual``. Identical points reuse stored results like any submission.
- ``grid``: once every grid job is finished, ``d_AB`` of each successful one is the
  landscape; the vertices' costs are the terms' minimum costs ``C*_k`` (for ``weights``).
  ``bilevel`` / ``auto`` refine the best grid point (``auto``: or the residual fit's
  weights, if better) inline in the fit task, by Newton within the expansion
  (:class:`solver.applications.inverse.MixturePredictor`); then the prediction job, a hybrid solve
  of
  the mixture at the fitted weights, is submitted. The task running the refinement holds the
  fit's claim and beats ``heartbeat_at`` (:class:`service.worker.tasks.FitMonitor`): it stops
  between inner solves once the fit is cancelled; a fit whose beats stop (its worker was
  lost) is re-queued by the reaper (:func:`reap`), and failed after ``max_attempts`` lost
  runs.
- ``predict``: once it is finished, ``distance`` and ``rms`` are those of the prediction.

Failed grid points are listed in ``result.failed`` and the best of the rest is used.
Cancelling a fit cancels its jobs.

No fit sticks: every transition is a conditional update on the fit's state (a cancel always
wins over a step running meanwhile); the task messages of a fit form one chain, named by
``task_token`` and recorded in ``enqueued_at`` when published (the outbox: a fit submitted
while the broker is away, or whose chain was lost, is published by the reaper,
:func:`unpublished`); a step that raises fails the fit with its reason; and everything the
task checks is checked at submission (:func:`validate`, on the task the grid jobs will have).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from datetime import timedelta
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, TypeAdapter, ValidationError
from sqlalchemy import CursorResult, and_, or_, select, update
from sqlalchemy.orm import Session, undefer

import solver
from service.core.config import Settings
from service.core.tables import Fit, FitJob, Job, JobState, Movement, Result, new_id, utcnow
from service.core.values import Value
from service.domain import jobs
from solver.applications.assessment import (
    Reason,
    assess_prediction,
    hand_error,
    rest_window,
)
from solver.applications.inverse import (
    PREDICTION_SAMPLES,
    MeasuredMovement,
    MixturePredictor,
    bilevel_fit,
    bilevel_uncertainty,
    effort_shares,
    joint_rms,
    measure,
    mixture_cost,
    predicted_distance,
    residual_fit,
    share_spread,
    simplex_grid,
)
from solver.contract.spec import LIMITS, ModelSpec, ProblemSpec, SumSpec
from solver.contract.unions import Strict as _Strict
from solver.expansion.projection import SampleError
from solver.formulation.costs import COSTS
from solver.formulation.models import MODELS

__all__ = [
    "FitError",
    "FitStopped",
    "FitRequest",
    "MAX_GRID_POINTS",
    "validate",
    "from_movement",
    "create",
    "task_message",
    "advance",
    "inline_inputs",
    "residual",
    "start",
    "refine",
    "predict",
    "release",
    "beat",
    "fail",
    "adopt",
    "mark_published",
    "report",
    "cancel",
    "reap",
    "unpublished",
    "list_fits",
]

#: Most grid points (jobs) of one fit.
MAX_GRID_POINTS = 200
#: Delay before the fit task looks again at unfinished jobs, in seconds.
POLL = 1.0
MAX_SAMPLES = 100_000
MAX_COORDINATES = int(LIMITS["coordinates"])

_MODEL: TypeAdapter[Any] = TypeAdapter(ModelSpec)


class FitError(ValueError):
    """A fit request that cannot be processed; ``field`` names the body field at fault."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class FitStopped(Exception):
    """The refinement stopped: the fit was cancelled, or its claim was lost."""


class FitSamples(_Strict):
    """Joint samples (``values[i][j] = q_i(t_j)``) or a planar hand path (``hand[0]`` = x,
    ``hand[1]`` = y), converted by the model's inverse kinematics where it is unique."""

    t: list[Value] = Field(min_length=4, max_length=MAX_SAMPLES, description="Times, s.")
    values: list[Annotated[list[Value], Field(max_length=MAX_SAMPLES)]] | None = Field(
        None, max_length=MAX_COORDINATES, description="values[i][j] = q_i(t_j), rad."
    )
    hand: list[Annotated[list[Value], Field(max_length=MAX_SAMPLES)]] | None = Field(
        None, max_length=3, description="hand[k][j]: hand coordinate k at t_j, m."
    )


class FitEndpoint(_Strict):
    q: list[Value] = Field(max_length=MAX_COORDINATES)


class FitBoundary(_Strict):
    """Boundary positions of the predictions (default: the at-rest end values of the
    samples' least-squares fit, :func:`solver.applications.inverse.measure`); at rest."""

    start: FitEndpoint
    end: FitEndpoint


class FitTerm(_Strict):
    cost: dict[str, Any] = Field(description="A cost spec, as a term of a sum without weight.")


class FitRequest(_Strict):
    """Body of ``POST /v1/fits``."""

    label: Annotated[str, Field(max_length=200)] = ""
    model: dict[str, Any] | None = Field(
        None,
        description='A model spec, e.g. {"type": "planar2"}; default: the movement\'s model.',
    )
    duration: Annotated[float, Field(gt=0, le=1e4)] | None = Field(
        None, description="T, s; default: the samples' span."
    )
    samples: FitSamples | None = Field(None, description="The measured samples, or movement_id.")
    movement_id: Annotated[str, Field(min_length=1, max_length=36)] | None = Field(
        None, description="A stored measured movement (/v1/movements) instead of samples."
    )
    boundary: FitBoundary | None = None
    terms: list[FitTerm] = Field(min_length=2, max_length=8, description="Candidate costs.")
    method: Literal["residual", "bilevel", "auto"] = "auto"
    grid: Annotated[int, Field(ge=2, le=50)] | None = Field(
        None,
        description="Points per edge of the simplex grid (default 5, 4 for 3 terms, 3 for more).",
    )
    tol: Annotated[float, Field(gt=0, le=0.5)] = Field(
        1e-4,
        description="Tolerance of the bilevel refinement on the effort shares (it stops on "
        "this and on 1e-7 in d_AB; 300 evaluations are a safety limit).",
    )


def _field(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _joint_values(body: FitRequest, model: Any) -> np.ndarray:
    entry = MODELS[model.type]
    n = entry.n(model)
    s = body.samples
    if s is None:
        raise FitError("samples", "give 'samples' or 'movement_id'")
    if (s.values is None) == (s.hand is None):
        raise FitError("samples", "give exactly one of 'values' (joint samples) or 'hand'")
    rows = s.values if s.values is not None else s.hand
    assert rows is not None
    where = "samples.values" if s.values is not None else "samples.hand"
    for i, row in enumerate(rows):
        if len(row) != len(s.t):
            raise FitError(f"{where}[{i}]", f"{len(row)} values for {len(s.t)} times in 't'")
    if s.values is not None:
        if len(s.values) != n:
            raise FitError(
                "samples.values",
                f"model {model.type!r} has {n} coordinates, the samples have {len(s.values)}",
            )
        return np.asarray(s.values, dtype=float)
    hand = np.asarray(s.hand, dtype=float)
    if hand.shape[0] != entry.dim:
        raise FitError(
            "samples.hand",
            f"model {model.type!r} has a {entry.dim}-D hand, the samples have {hand.shape[0]} rows",
        )
    q = np.empty((n, hand.shape[1]))
    for j in range(hand.shape[1]):
        try:
            q[:, j] = entry.inverse_kinematics(model, hand[:, j])
        except ValueError as exc:  # NotDefined is a ValueError too
            raise FitError(f"samples.hand[:][{j}]", str(exc)) from None
    return np.unwrap(q, axis=1)


def validate(body: FitRequest) -> tuple[ProblemSpec, MeasuredMovement]:
    """Check a fit request and project its samples: everything the fit task checks.

    The terms are checked as a cost first; then the samples are projected (the movement's
    duration and, unless given, its boundary are estimated from them) and the sum of all
    terms (weights 1) is validated on that task, the task every grid job will have: its
    duration within the spec's limits, a boundary from the samples (not a placeholder),
    postures the costs are defined at.

    Returns
    -------
    spec : ProblemSpec
        The sum of all terms (weights 1) on the measured task.
    movement : MeasuredMovement

    Raises
    ------
    FitError
        Naming the field (``model``, ``terms[k].cost...``, ``samples...``, ``duration``,
        ``boundary...``, ``grid``): for a duration or boundary estimated from the samples,
        ``samples.t`` and ``samples``.
    """
    model = _model(body.model)
    n = MODELS[model.type].n(model)
    spec_json = {
        "model": body.model,
        "cost": {"type": "sum", "terms": [{"weight": 1.0, "cost": t.cost} for t in body.terms]},
        "boundary": {"type": "discrete", "start": {"q": [0.0] * n}, "end": {"q": [1.0] * n}},
    }
    try:  # the terms as a cost (the schema only: the task is not known yet)
        m = COSTS["sum"].order(ProblemSpec.model_validate(spec_json).cost)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise FitError(_rename(_field(first["loc"])), first["msg"]) from None
    q = _joint_values(body, model)
    assert body.samples is not None
    ends = _ends(body, n)
    span = float(body.samples.t[-1] - body.samples.t[0])
    if body.duration is not None and body.duration < span * (1 - 1e-9):
        raise FitError(
            "duration", f"{body.duration:g} s is shorter than the samples' span of {span:g} s"
        )
    try:
        movement = measure(body.samples.t, q, m, duration=body.duration, start=ends[0], end=ends[1])
    except SampleError as exc:
        raise FitError("samples", str(exc)) from None
    k = len(body.terms)
    try:
        spec = _job_spec(body, movement, [1.0] * k, body.label)
        solver.validate_spec(spec)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise FitError(_measured(body, _field(first["loc"])), first["msg"]) from None
    except ValueError as exc:
        where, _, message = str(exc).partition(": ")
        field = _measured(body, where) if message else "terms"
        raise FitError(field, message or str(exc)) from None
    points = math.comb(_grid(body) - 1 + k - 1, k - 1)  # len(simplex_grid(k, grid))
    if body.method != "residual" and points > MAX_GRID_POINTS:
        raise FitError(
            "grid", f"{points} grid points for {k} terms; at most {MAX_GRID_POINTS} are allowed"
        )
    return spec, movement


def _measured(body: FitRequest, where: str) -> str:
    """The body field of a field of the measured task's spec: its duration is the body's
    or the samples' span, its boundary the body's or estimated from the samples."""
    if where == "duration":
        return "duration" if body.duration is not None else "samples.t"
    if where.startswith("boundary"):
        return where if body.boundary is not None else "samples"
    return _rename(where)


def _ends(body: FitRequest, n: int) -> tuple[list[float] | None, list[float] | None]:
    """The given boundary positions (``None``: estimated from the samples, :func:`measure`)."""
    if body.boundary is None:
        return None, None
    for side in ("start", "end"):
        value = getattr(body.boundary, side).q
        if len(value) != n:
            raise FitError(f"boundary.{side}.q", f"{n} values needed, got {len(value)}")
    return body.boundary.start.q, body.boundary.end.q


def _model(model: dict[str, Any] | None) -> Any:
    if model is None:
        raise FitError("model", "give 'model' (or a 'movement_id' whose movement has one)")
    try:
        return _MODEL.validate_python(model)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise FitError(_field(("model", *first["loc"][1:])), first["msg"]) from None


def from_movement(session: Session, body: FitRequest) -> FitRequest:
    """The body with the samples and, unless given, the model of its stored movement
    (``movement_id``); the body itself if it has samples.

    The movement's joint samples are used (joint angles, or the joint angles of a hand path
    stored with ``ik``); a hand path without them is converted by the model's inverse
    kinematics like a ``hand`` body.

    Raises
    ------
    FitError
        Both or neither of ``samples`` and ``movement_id``; no such movement, or one whose
        samples are outside the limits of a body's (field ``movement_id``); a ``model``
        other than the movement's, or none at all (``model``).
    """
    if body.samples is not None and body.movement_id is not None:
        raise FitError("movement_id", "give 'samples' or 'movement_id', not both")
    if body.movement_id is None:
        if body.samples is None:
            raise FitError("samples", "give 'samples' or 'movement_id'")
        return body
    movement = session.get(Movement, body.movement_id, options=[undefer(Movement.samples)])
    if movement is None:
        raise FitError("movement_id", f"no movement {body.movement_id!r}")
    stored = movement.samples
    if stored.get("t") is None:
        raise FitError("movement_id", f"movement {movement.id} has no sample times")
    joint = stored.get("values") if movement.source == "trajectory" else stored.get("q")
    try:  # stored by an older release, or by a reader with other limits: checked like a body
        samples = (
            FitSamples(t=stored["t"], values=joint)
            if joint is not None
            else FitSamples(t=stored["t"], hand=[stored["x"], stored["y"]])
        )
    except ValidationError as exc:
        first = exc.errors()[0]
        raise FitError(
            "movement_id",
            f"movement {movement.id}: samples.{_field(first['loc'])}: {first['msg']}",
        ) from None
    recorded = (movement.details or {}).get("model")
    model = body.model if body.model is not None else recorded
    if body.model is not None and recorded is not None:
        given, own = _model(body.model).model_dump(), _model(recorded).model_dump()
        if given != own:
            raise FitError(
                "model",
                f"movement {movement.id} was recorded with the model {own}, not {given} "
                "(leave 'model' out to use the movement's)",
            )
    if model is None:
        raise FitError("model", f"movement {movement.id} was stored without a model: give 'model'")
    return body.model_copy(update={"samples": samples, "model": model})


def _rename(where: str) -> str:
    """``cost.terms[k].cost...`` of the sum spec -> ``terms[k].cost...`` of the body."""
    if where.startswith("cost.terms"):
        return where[len("cost.") :]
    return where if where.startswith(("model", "terms")) else f"terms ({where})"


def _grid(body: FitRequest) -> int:
    if body.grid is not None:
        return body.grid
    return {2: 5, 3: 4}.get(len(body.terms), 3)


def _job_spec(
    body: FitRequest, movement: MeasuredMovement, weights: Any, label: str
) -> ProblemSpec:
    """The problem of ``sum_k w_k F_k`` on the measured task (boundary at rest)."""
    return ProblemSpec.model_validate(
        {
            "label": label[:200],
            "model": body.model,
            "cost": mixture_cost([t.cost for t in body.terms], [float(w) for w in weights]),
            "duration": movement.duration,
            "boundary": {
                "type": "discrete",
                "start": {"q": movement.start.tolist()},
                "end": {"q": movement.end.tolist()},
            },
            "output": {"samples": PREDICTION_SAMPLES, "order": movement.projection.order},
        }
    )


def _shown(weights: Any) -> str:
    return "[" + ", ".join(f"{float(w):.3g}" for w in weights) + "]"


def create(session: Session, body: FitRequest) -> Fit:
    """Store a fit (state ``queued``, phase ``start``, unpublished) in the caller's
    transaction; the caller publishes the fit task after commit (:func:`task_message`).

    ``body`` is one that :func:`validate` accepted (with its samples: :func:`from_movement`),
    validated outside any transaction: the API does it off its request threads.
    """
    fit = Fit(
        id=new_id(),
        label=body.label,
        movement_id=body.movement_id,
        request=body.model_dump(mode="json"),
        state=JobState.queued.value,
        phase="start",
        created_at=utcnow(),
        progress={"phase": "start", "finished": 0, "total": 0},
        task_token=new_id(),
    )
    session.add(fit)
    session.flush()
    return fit


def task_message(fit: Fit) -> tuple[str, str]:
    """The arguments of the fit's task message: its id and the token of its chain."""
    assert fit.task_token is not None
    return fit.id, fit.task_token


def _submit(
    session: Session,
    fit: Fit,
    body: FitRequest,
    movement: MeasuredMovement,
    points: list[Any],
    role: str,
    start: int,
) -> list[str]:
    to_enqueue = []
    for position, w in enumerate(points, start):
        spec = _job_spec(body, movement, w, f"fit {fit.label or fit.id[:8]} {role} w={_shown(w)}")
        job, needs_enqueue = jobs.submit(session, spec, purpose="fit")
        session.add(
            FitJob(
                fit_id=fit.id,
                position=position,
                role=role,
                weights=[float(x) for x in w],
                job_id=job.id,
            )
        )
        if needs_enqueue:
            to_enqueue.append(job.id)
    session.flush()
    return to_enqueue


def _rows(session: Session, fit_id: str, role: str | None = None) -> list[Any]:
    query = (
        select(
            FitJob.position,
            FitJob.role,
            FitJob.weights,
            Job.id,
            Job.state,
            Job.error,
            Job.result_id,
        )
        .join(Job, Job.id == FitJob.job_id)
        .where(FitJob.fit_id == fit_id)
        .order_by(FitJob.position)
    )
    if role is not None:
        query = query.where(FitJob.role == role)
    return list(session.execute(query).all())


def _documents(session: Session, rows: list[Any]) -> dict[str, dict[str, Any]]:
    ids = {r.result_id for r in rows if r.result_id}
    if not ids:
        return {}
    results = session.scalars(
        select(Result).options(undefer(Result.document)).where(Result.id.in_(ids))
    ).all()
    return {r.id: r.document for r in results}


def _terminal(state: str) -> bool:
    return JobState(state).terminal


_LIVE = (JobState.queued.value, JobState.running.value)


class Step:
    """What a step of the fit task did: the jobs to publish, the delay before the next step
    (``None``: the fit is finished, or another task carries it on), and, if the next step
    runs inline outside any transaction (the residual fit of ``start``, which compiles
    kernels; the refinement, which solves), the token of the claim this task holds on it."""

    def __init__(
        self, to_enqueue: list[str], again: float | None, claim: str | None = None
    ) -> None:
        self.to_enqueue, self.again, self.claim = to_enqueue, again, claim

    @property
    def inline(self) -> bool:
        return self.claim is not None


def _updated(session: Session, statement: Any) -> int:
    result: CursorResult[Any] = session.execute(statement)  # type: ignore[assignment]
    return result.rowcount


def _claim(session: Session, fit: Fit, worker: str) -> Step:
    """Claim the fit's inline step for this task; a fit already claimed is left to its
    holder (or, if that holder was lost, to the reaper)."""
    token = new_id()
    claimed = _updated(
        session,
        update(Fit)
        .where(Fit.id == fit.id, Fit.claim_token.is_(None))
        .values(claim_token=token, worker=worker, heartbeat_at=utcnow()),
    )
    return Step([], 0.0, claim=token) if claimed else Step([], None)


def _take(session: Session, fit_id: str, token: str | None = None) -> Fit | None:
    """The fit, moved to ``running``, if it is queued or running (and ``token`` is its
    chain's, if given); else ``None``.

    A conditional update: a cancel committed before it wins (the fit is not live), and a
    cancel that comes after waits for this transaction's lock on the row, then wins.
    """
    live = [Fit.id == fit_id, Fit.state.in_(_LIVE)]
    if token is not None:
        live.append(or_(Fit.task_token.is_(None), Fit.task_token == token))
    if not _updated(session, update(Fit).where(*live).values(state=JobState.running.value)):
        return None
    return session.get(Fit, fit_id, populate_existing=True)


def advance(
    session: Session, fit_id: str, worker: str = "worker", token: str | None = None
) -> Step:
    """One step of the fit task (see the module docstring), in one short transaction.

    ``token``: the task chain's (:func:`task_message`); a message of another chain (a
    duplicate, or one the reaper replaced) does nothing.
    """
    fit = _take(session, fit_id, token)
    if fit is None:
        return Step([], None)
    body = FitRequest.model_validate(fit.request)
    try:
        movement = validate(body)[1]
    except FitError as exc:  # validated at submission; kept for a changed solver
        _finish(fit, JobState.failed, error=str(exc))
        return Step([], None)
    if fit.phase in ("start", "refine"):
        return _claim(session, fit, worker)
    rows = _rows(session, fit.id)
    unfinished = [r for r in rows if not _terminal(r.state)]
    fit.progress = {"phase": fit.phase, "finished": len(rows) - len(unfinished), "total": len(rows)}
    if unfinished:
        return Step([], POLL)
    if fit.phase == "grid":
        points, min_costs = _landscape(rows, _documents(session, rows), movement)
        fit.data = {**(fit.data or {}), "landscape": points, "min_costs": min_costs}
        fit.phase = "refine"
        session.flush()
        return _claim(session, fit, worker)
    return _conclude(session, fit, body, movement, rows)


def inline_inputs(
    session: Session, fit_id: str
) -> tuple[str, FitRequest, MeasuredMovement, dict[str, Any]] | None:
    """What the inline step needs: the phase (``start`` or ``refine``), the body, the
    measured movement and the data so far (``None`` if the fit is past them or finished)."""
    fit = session.get(Fit, fit_id)
    if fit is None or fit.phase not in ("start", "refine") or _terminal(fit.state):
        return None
    body = FitRequest.model_validate(fit.request)
    return fit.phase, body, validate(body)[1], dict(fit.data or {})


def residual(body: FitRequest, movement: MeasuredMovement) -> dict[str, Any]:
    """The ``start`` step's data (no database access): the projection, the residual fit
    (every method: its bootstrap is the reported uncertainty), whose kernels may take long
    to compile, and its refits on the window cut at rest (:func:`_window_fit`) and with the
    shoulder moved (:func:`_shoulder_fits`)."""
    spec = validate(body)[0]
    assert isinstance(spec.cost, SumSpec)
    ends = _ends(body, movement.values.shape[0])
    terms = [t.cost for t in spec.cost.terms]
    fitted = residual_fit(
        spec.model,
        terms,
        movement.t,
        movement.values,
        duration=movement.duration,
        order=movement.projection.order,
        start=ends[0],
        end=ends[1],
    )
    return {
        "projection": movement.projection.as_dict(),
        "residual": fitted.as_dict(),
        "window": _window_fit(spec, terms, movement, ends),
        "shoulder": _shoulder_fits(body, spec, terms, movement, ends),
    }


def refine(
    body: FitRequest,
    movement: MeasuredMovement,
    data: dict[str, Any],
    should_stop: Callable[[], bool] = lambda: False,
) -> tuple[list[float], dict[str, Any], str | None]:
    """The fitted raw weights (no database access): the residual fit's for ``residual``,
    else the grid's best refined inline on the effort shares (``auto``: the residual fit's
    weights are a candidate start too), each inner solve a Newton parameter optimization
    within the expansion (:class:`solver.applications.inverse.MixturePredictor`: no
    compilation per weight, well under a second each), with the bilevel answer's own
    uncertainty (:func:`solver.applications.inverse.bilevel_uncertainty`). Returns
    ``(weights, refinement, error)``; ``refinement``: ``evaluations``, ``converged``,
    ``min_costs`` (the terms' in-expansion minimum costs) and ``uncertainty`` (``shares``,
    ``raw_weights``; None if it could not be computed).

    ``should_stop()`` is asked before each inner solve.

    Raises
    ------
    FitStopped
        ``should_stop()`` said so (the fit was cancelled or its claim lost).
    """
    residual_w = np.asarray(data["residual"]["raw_weights"])
    if body.method == "residual":
        return residual_w.tolist(), {"evaluations": 0, "converged": True}, None
    spec = validate(body)[0]
    assert isinstance(spec.cost, SumSpec)
    predictor = MixturePredictor(spec.model, [t.cost for t in spec.cost.terms], movement)

    def objective(w: np.ndarray) -> float | None:
        if should_stop():
            raise FitStopped
        return predictor(w)

    scales = predictor.min_costs()
    try:
        out = bilevel_fit(
            objective,
            len(body.terms),
            grid=_grid(body),
            tol=body.tol,
            landscape=[(p["weights"], p["distance"]) for p in data["landscape"]],
            start=residual_w if body.method == "auto" else None,
            scales=scales,
        )
    except RuntimeError as exc:
        return [], {"evaluations": 0, "converged": False}, str(exc)
    spread = None if scales is None else bilevel_uncertainty(predictor, out.raw_weights, scales)
    refinement = {
        "evaluations": out.evaluations,
        "converged": out.converged,
        "min_costs": scales,
        "uncertainty": None
        if spread is None
        else {"shares": _floats(spread[0]), "raw_weights": _floats(spread[1])},
    }
    return [float(w) for w in out.raw_weights], refinement, None


def _floats(values: Any) -> list[float | None]:
    """JSON numbers (None for an infinite or undefined value)."""
    return [float(v) if np.isfinite(v) else None for v in values]


def release(session: Session, fit_id: str, claim: str) -> bool:
    """Give the refinement's claim up; ``False`` if this run no longer held it."""
    return bool(
        _updated(
            session,
            update(Fit)
            .where(Fit.id == fit_id, Fit.claim_token == claim)
            .values(claim_token=None, worker=None),
        )
    )


def beat(session: Session, fit_id: str, claim: str) -> bool:
    """Heartbeat of the refinement; ``False`` if it should stop (the fit is finished or
    cancelled, or this run lost its claim)."""
    running = [JobState.queued.value, JobState.running.value]
    return bool(
        _updated(
            session,
            update(Fit)
            .where(Fit.id == fit_id, Fit.claim_token == claim, Fit.state.in_(running))
            .values(heartbeat_at=utcnow()),
        )
    )


def predict(
    session: Session,
    fit_id: str,
    claim: str,
    weights: list[float],
    refinement: dict[str, Any],
    error: str | None,
) -> Step:
    """After the refinement: submit the prediction job at ``weights`` (or fail the fit),
    and give the claim up; nothing if this run no longer held it."""
    if not release(session, fit_id, claim):
        return Step([], None)
    fit = session.get(Fit, fit_id)
    if fit is None or fit.phase != "refine" or _terminal(fit.state):
        return Step([], None)
    if error is not None:
        _finish(fit, JobState.failed, error=error)
        return Step([], None)
    body = FitRequest.model_validate(fit.request)
    movement = validate(body)[1]
    position = len(_rows(session, fit.id))
    to_enqueue = _submit(session, fit, body, movement, [weights], "prediction", position)
    fit.data = {**(fit.data or {}), "raw_weights": weights, "refinement": refinement}
    fit.phase = "predict"
    return Step(to_enqueue, POLL)


def start(session: Session, fit_id: str, claim: str, data: dict[str, Any]) -> Step:
    """After the residual fit (:func:`residual`): store it, submit the grid jobs (the
    simplex grid for ``bilevel`` / ``auto``, the K vertices for ``residual``) and give the
    claim up; nothing if this run no longer held it or the fit was cancelled meanwhile."""
    if not release(session, fit_id, claim):
        return Step([], None)
    fit = session.get(Fit, fit_id)
    if fit is None or fit.phase != "start" or _terminal(fit.state):
        return Step([], None)
    body = FitRequest.model_validate(fit.request)
    movement = validate(body)[1]
    k = len(body.terms)
    points = list(np.eye(k)) if body.method == "residual" else simplex_grid(k, _grid(body))
    to_enqueue = _submit(session, fit, body, movement, points, "grid", 0)
    fit.data, fit.phase = data, "grid"
    fit.progress = {"phase": "grid", "finished": 0, "total": len(points)}
    return Step(to_enqueue, POLL)


def _window_fit(
    spec: ProblemSpec,
    terms: list[Any],
    movement: MeasuredMovement,
    ends: tuple[list[float] | None, list[float] | None],
) -> dict[str, Any] | None:
    """The residual fit's raw weights on the samples of the window whose ends moved to the
    rest threshold (:func:`solver.applications.assessment.rest_window`), or None when the
    window has no rest to cut (or too few samples are left)."""
    start, end = rest_window(movement.t, movement.values)
    if start <= movement.t[0] and end >= movement.t[-1]:
        return None
    keep = (movement.t >= start) & (movement.t <= end)
    try:
        cut = residual_fit(
            spec.model,
            terms,
            movement.t[keep],
            movement.values[:, keep],
            order=movement.projection.order,
            start=ends[0],
            end=ends[1],
            bootstrap=0,
        )
    except (SampleError, ValueError):
        return None
    return {"window": [start, end], "raw_weights": cut.raw_weights.tolist()}


#: Shifts of the assumed shoulder (m) whose residual fits test the answer's sensitivity.
SHOULDER_SHIFTS = ((0.05, 0.0), (0.0, 0.05), (-0.05, 0.0), (0.0, -0.05))


def _shoulder_fits(
    body: FitRequest,
    spec: ProblemSpec,
    terms: list[Any],
    movement: MeasuredMovement,
    ends: tuple[list[float] | None, list[float] | None],
) -> list[dict[str, Any]]:
    """For hand samples (``samples.hand``, planar): the residual fit's raw weights with the
    shoulder assumed 5 cm off in each direction of the plane (the hand samples shifted the
    other way, converted again by the inverse kinematics); shifts out of reach are left out."""
    if body.samples is None or body.samples.hand is None or len(body.samples.hand) != 2:
        return []
    out = []
    hand = np.asarray(body.samples.hand, dtype=float)
    for shift in SHOULDER_SHIFTS:
        moved = hand - np.asarray(shift)[:, None]
        samples = body.samples.model_copy(update={"hand": moved.tolist()})
        try:
            q = _joint_values(body.model_copy(update={"samples": samples}), spec.model)
            fit = residual_fit(
                spec.model,
                terms,
                movement.t,
                q,
                duration=movement.duration,
                order=movement.projection.order,
                start=ends[0],
                end=ends[1],
                bootstrap=0,
            )
        except (FitError, SampleError, ValueError):
            continue
        out.append({"shift": list(shift), "raw_weights": fit.raw_weights.tolist()})
    return out


def _landscape(
    rows: list[Any], documents: dict[str, dict[str, Any]], movement: MeasuredMovement
) -> tuple[list[dict[str, Any]], list[float | None]]:
    """Grid points with their ``d_AB`` (None where the job failed) and, per vertex, the
    minimum cost ``C*_k`` of the term alone."""
    points, k = [], len(rows[0].weights) if rows else 0
    min_costs: list[float | None] = [None] * k
    for r in rows:
        doc = documents.get(r.result_id) if r.result_id else None
        d = None
        if doc is not None and doc.get("success") and r.state == JobState.succeeded.value:
            d = predicted_distance(movement, doc["trajectory"]["t"], doc["trajectory"]["q"])
            hot = [i for i, w in enumerate(r.weights) if w > 0]
            if len(hot) == 1:
                min_costs[hot[0]] = doc["cost"]
        points.append(
            {
                "weights": r.weights,
                "distance": d,
                "job_id": r.id,
                "state": r.state,
                "error": None if d is not None else (r.error or (doc or {}).get("message")),
            }
        )
    return points, min_costs


def _conclude(
    session: Session, fit: Fit, body: FitRequest, movement: MeasuredMovement, rows: list[Any]
) -> Step:
    data = dict(fit.data or {})
    prediction = [r for r in rows if r.role == "prediction"][-1]
    doc = _documents(session, [prediction]).get(prediction.result_id or "")
    raw = data["raw_weights"]
    min_costs = data["min_costs"]
    distance = rms = None
    assessment: dict[str, Any] | None = None
    hand_rms = None
    refinement = data.get("refinement", {})
    weights = effort_shares(raw, min_costs) if None not in min_costs else None
    residual = data["residual"]
    if doc is not None and doc.get("success"):
        t, q = doc["trajectory"]["t"], doc["trajectory"]["q"]
        distance = predicted_distance(movement, t, q)
        rms = joint_rms(movement, t, q)
        hand = _hand_error(body, movement, t, q)
        hand_rms = None if hand is None else hand[0]
        assessment = _assessment(session, body, movement, data, rms, hand, weights)
    uncertainty = residual["uncertainty"]
    delta = body.method != "residual" and refinement.get("uncertainty") is not None
    if delta:
        uncertainty = refinement["uncertainty"]["raw_weights"]
    fit.result = {
        "assessment": assessment,
        "method": body.method,
        "movement_id": body.movement_id,
        "boundary": {
            "start": {"q": movement.start.tolist()},
            "end": {"q": movement.end.tolist()},
            "source": "given" if body.boundary is not None else "rest_end_values",
        },
        "terms": [t.cost for t in body.terms],
        "raw_weights": raw,
        "weights": weights,
        "min_costs": min_costs,
        "distance": distance,
        "rms": None
        if rms is None
        else {"rad": rms, "deg": float(np.degrees(rms)), "hand_m": hand_rms},
        "uncertainty": uncertainty,
        "uncertainty_source": "delta" if delta else "bootstrap",
        "residual": residual,
        "landscape": [
            {k: p[k] for k in ("weights", "distance", "job_id", "state")} for p in data["landscape"]
        ],
        "failed": [
            {"weights": p["weights"], "job_id": p["job_id"], "error": p["error"]}
            for p in data["landscape"]
            if p["distance"] is None
        ],
        "sensitivity": {
            "window": data.get("window"),
            "shoulder": data.get("shoulder") or [],
        },
        "refinement_solves": refinement.get("evaluations", 0),
        "refinement": {
            "evaluations": refinement.get("evaluations", 0),
            "converged": refinement.get("converged", True),
            "share_uncertainty": (refinement.get("uncertainty") or {}).get("shares"),
        },
        "prediction_job_id": prediction.id,
        "prediction_state": prediction.state,
        "projection": data["projection"],
        "measured": {"t": movement.t.tolist(), "q": movement.values.T.tolist()},
    }
    state = JobState.succeeded if distance is not None else JobState.failed
    _finish(
        fit,
        state,
        error=None
        if distance is not None
        else f"the prediction job {prediction.id} did not succeed ({prediction.state})",
    )
    return Step([], None)


def _hand_error(
    body: FitRequest, movement: MeasuredMovement, t: Any, q: Any
) -> tuple[float, float] | None:
    """Hand-space RMS (m) of the prediction and the reach (m), for a model with a planar or
    3-D hand (None otherwise)."""
    model = _model(body.model)
    entry = MODELS[model.type]
    if entry.dim not in (2, 3):
        return None
    try:
        return hand_error(movement, t, q, lambda x: entry.hand(model, x))
    except NotImplementedError:
        return None


def _stored_warnings(session: Session, movement_id: str | None) -> list[Reason]:
    """The ``warnings`` stored with a measured movement (``code`` and ``message`` each)."""
    if movement_id is None:
        return []
    row = session.get(Movement, movement_id)
    if row is None:
        return []
    entries = getattr(row, "warnings", None) or (row.details or {}).get("warnings") or []
    return [
        Reason(str(e["code"]), str(e.get("message", e["code"])))
        for e in entries
        if isinstance(e, dict) and e.get("code")
    ]


def _assessment(
    session: Session,
    body: FitRequest,
    movement: MeasuredMovement,
    data: dict[str, Any],
    rms: float,
    hand: tuple[float, float] | None,
    shares: list[float] | None,
) -> dict[str, Any]:
    """The fit's verdict (:func:`solver.applications.assessment.assess_prediction`)."""
    refinement = data.get("refinement", {})
    residual = data["residual"]
    min_costs = data["min_costs"]
    spread: list[float] | None = None
    other = None
    if shares is not None:
        residual_sd = share_spread(residual["raw_weights"], residual["uncertainty"], min_costs)
        if body.method == "residual":
            spread = residual_sd
        else:
            given = (refinement.get("uncertainty") or {}).get("shares")
            spread = None if given is None else [np.inf if v is None else v for v in given]
            other = (effort_shares(residual["raw_weights"], min_costs), residual_sd)
    perturbed = {}
    if shares is not None:
        # the answer moved as the residual fit moves when the input does
        base = np.asarray(effort_shares(residual["raw_weights"], min_costs))
        for code, fits_ in (
            ("window_sensitive", [data["window"]] if data.get("window") else []),
            ("shoulder_sensitive", data.get("shoulder") or []),
        ):
            moves = [np.asarray(effort_shares(f["raw_weights"], min_costs)) - base for f in fits_]
            if moves:
                largest = max(moves, key=lambda m: float(np.abs(m).max()))
                perturbed[code] = (np.asarray(shares) + largest).tolist()
    verdict = assess_prediction(
        movement,
        rms,
        len(body.terms),
        perturbed=perturbed,
        hand=hand,
        warnings=_stored_warnings(session, body.movement_id),
        residual_norm=residual["residual_norm"],
        shares=shares,
        uncertainty=spread,
        residual_shares=other,
        landscape=None if body.method == "residual" else [p["distance"] for p in data["landscape"]],
        converged=refinement.get("converged", True),
        evaluations=refinement.get("evaluations"),
    )
    return verdict.as_dict()


def _finish(fit: Fit, state: JobState, error: str | None = None) -> None:
    fit.state, fit.error, fit.finished_at = state.value, error, utcnow()
    fit.progress = {**(fit.progress or {}), "phase": "done"}


def reap(session: Session, settings: Settings) -> list[tuple[str, str]]:
    """Settle the fits whose inline step lost its worker (no heartbeat for
    ``heartbeat_timeout``): re-queued (the claim dropped, a new task chain; the caller
    publishes the returned messages, :func:`task_message`) until ``max_attempts`` such
    runs, then failed saying so."""
    now = utcnow()
    stale = session.execute(
        select(Fit.id, Fit.claim_token, Fit.attempts, Fit.worker, Fit.phase).where(
            Fit.state.in_(_LIVE),
            Fit.claim_token.is_not(None),
            Fit.heartbeat_at < now - timedelta(seconds=settings.heartbeat_timeout),
        )
    ).all()
    requeue = []
    for fit in stale:
        attempts = fit.attempts + 1
        token = new_id()
        values: dict[str, Any] = {
            "claim_token": None,
            "worker": None,
            "attempts": attempts,
            "task_token": token,
            "enqueued_at": None,
        }
        if attempts >= settings.max_attempts:
            values.update(
                state=JobState.failed.value,
                finished_at=now,
                error=f"the worker running the fit's {fit.phase} step was lost "
                f"(last {fit.worker}), {attempts} time(s); max_attempts is "
                f"{settings.max_attempts}",
            )
        settled = _updated(
            session,
            update(Fit)
            .where(Fit.id == fit.id, Fit.claim_token == fit.claim_token)
            .values(**values),
        )
        if settled and "state" not in values:
            requeue.append((fit.id, token))
    return requeue


def unpublished(session: Session, settings: Settings) -> list[tuple[str, str]]:
    """The fits no task carries on, given a new task chain; the caller publishes the
    returned messages and records it (:func:`mark_published`).

    A live fit without a claim always has a task message on its way, published at
    submission and again by each step (``enqueued_at``). One never published (the broker
    was down at submission) for ``heartbeat_timeout`` seconds, or last published more than
    ``requeue_after`` seconds ago (the broker was down when a step ended, or lost the
    message), is given a new chain: a message of the old one, if it comes after all, is
    dropped.
    """
    now = utcnow()
    lost = session.execute(
        select(Fit.id, Fit.task_token).where(
            Fit.state.in_(_LIVE),
            Fit.claim_token.is_(None),
            or_(
                and_(
                    Fit.enqueued_at.is_(None),
                    Fit.created_at < now - timedelta(seconds=settings.heartbeat_timeout),
                ),
                Fit.enqueued_at < now - timedelta(seconds=settings.requeue_after),
            ),
        )
    ).all()
    messages = []
    for fit in lost:
        token = new_id()
        chain = (
            Fit.task_token.is_(None) if fit.task_token is None else Fit.task_token == fit.task_token
        )
        if _updated(
            session,
            update(Fit)
            .where(Fit.id == fit.id, Fit.claim_token.is_(None), chain)
            .values(task_token=token, enqueued_at=None),
        ):
            messages.append((fit.id, token))
    return messages


def adopt(session: Session, fit_id: str) -> str | None:
    """The token of the fit's task chain, given one if it has none (a fit of a release
    before task chains); ``None`` if there is no such fit."""
    session.execute(
        update(Fit).where(Fit.id == fit_id, Fit.task_token.is_(None)).values(task_token=new_id())
    )
    return session.scalar(select(Fit.task_token).where(Fit.id == fit_id))


def mark_published(session: Session, messages: list[tuple[str, str]]) -> None:
    """Record the publication of these task messages (of the fits' current chains)."""
    now = utcnow()
    for fit_id, token in messages:
        session.execute(
            update(Fit).where(Fit.id == fit_id, Fit.task_token == token).values(enqueued_at=now)
        )


def fail(session: Session, fit_id: str, message: str) -> bool:
    """Fail a live fit with ``message`` (its task raised); ``False`` if it was finished."""
    return bool(
        _updated(
            session,
            update(Fit)
            .where(Fit.id == fit_id, Fit.state.in_(_LIVE))
            .values(
                state=JobState.failed.value,
                error=message,
                finished_at=utcnow(),
                claim_token=None,
                worker=None,
            ),
        )
    )


def report(session: Session, fit_id: str) -> dict[str, Any] | None:
    """``GET /v1/fits/{id}`` (``None`` if there is no such fit)."""
    fit = session.get(Fit, fit_id)
    if fit is None:
        return None
    rows = _rows(session, fit.id)
    finished = sum(1 for r in rows if _terminal(r.state))
    return {
        "id": fit.id,
        "label": fit.label,
        "state": fit.state,
        "phase": fit.phase,
        "method": fit.request.get("method", "auto"),
        "model": fit.request["model"],
        "terms": fit.request["terms"],
        "created_at": fit.created_at,
        "finished_at": fit.finished_at,
        "progress": {**(fit.progress or {}), "jobs_finished": finished, "jobs": len(rows)},
        "error": fit.error,
        "attempts": fit.attempts,
        "movement_id": fit.movement_id,
        "result": fit.result,
        "jobs": [
            {"job_id": r.id, "role": r.role, "weights": r.weights, "state": r.state} for r in rows
        ],
        "links": _links(fit),
    }


def _links(fit: Fit) -> dict[str, str]:
    links = {"self": f"/v1/fits/{fit.id}", "cancel": f"/v1/fits/{fit.id}:cancel"}
    if fit.movement_id is not None:
        links["movement"] = f"/v1/movements/{fit.movement_id}"
    return links


def cancel(session: Session, fit_id: str) -> bool | None:
    """Cancel a fit and its jobs; ``None`` if there is no such fit, ``False`` if it was
    already finished.

    Conditional, like every step's transition (:func:`_take`): a cancel always wins over a
    step that runs meanwhile, which finds the fit cancelled and stops.
    """
    if session.get(Fit, fit_id) is None:
        return None
    cancelled = update(Fit).where(Fit.id == fit_id, Fit.state.in_(_LIVE))
    if not _updated(session, cancelled.values(state=JobState.cancelled.value)):
        return False  # finished before (or a step that finished it committed first)
    fit = session.get(Fit, fit_id, populate_existing=True)
    assert fit is not None
    _finish(fit, JobState.cancelled)
    for r in _rows(session, fit.id):
        if not _terminal(r.state):
            jobs.request_cancel(session, r.id)
    return True


def list_fits(
    session: Session, limit: int = 50, movement_id: str | None = None
) -> list[dict[str, Any]]:
    """The newest fits first (``GET /v1/fits``), those of ``movement_id`` if given; each
    with its ``verdict`` (None until it has one)."""
    query = select(Fit)
    if movement_id is not None:
        query = query.where(Fit.movement_id == movement_id)
    rows = session.scalars(query.order_by(Fit.created_at.desc(), Fit.id.desc()).limit(limit)).all()
    return [
        {
            "verdict": ((f.result or {}).get("assessment") or {}).get("verdict"),
            "id": f.id,
            "label": f.label,
            "state": f.state,
            "phase": f.phase,
            "method": f.request.get("method", "auto"),
            "movement_id": f.movement_id,
            "created_at": f.created_at,
            "raw_weights": (f.result or {}).get("raw_weights"),
            "links": _links(f),
        }
        for f in rows
    ]
