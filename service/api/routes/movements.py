"""Measured movements: ``/v1/movements`` (JSON samples) and ``/v1/movements:upload`` (files)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import TypeAdapter, ValidationError

from service.api.deps import SettingsDep
from service.api.errors import Invalid, NotFound, Problem
from service.api.schemas.movements import MovementOut, MovementPage, MovementRequest, UploadOut
from service.core.config import Settings
from service.core.db import session_scope
from service.core.tables import new_id
from service.domain import movements
from service.domain.recordings import ANGLE_UNITS, LENGTH_UNITS, TIME_UNITS, FileOptions, read_file
from solver.contract.spec import LIMITS, ModelSpec
from solver.expansion.projection import OrderRule, SampleError, check_samples
from solver.measurement import SegmentationOptions

__all__ = ["router", "recording_of"]

router = APIRouter(tags=["movements"])

_MODEL: TypeAdapter[Any] = TypeAdapter(ModelSpec)
DEFAULT_SEGMENTATION = SegmentationOptions()


def recording_of(body: MovementRequest) -> movements.Recording:
    """The recording of a request body, in SI units."""
    ts, angle, length = (
        TIME_UNITS[body.units.time],
        ANGLE_UNITS[body.units.angle],
        LENGTH_UNITS[body.units.length],
    )
    labels = {
        "label": body.label,
        "subject": body.subject,
        "session": body.session,
        "trial": body.trial,
    }
    model = body.model.model_dump() if body.model is not None else None
    if body.trajectory is not None:
        s = body.trajectory
        try:
            t, q = check_samples(s.t, s.values)
        except SampleError as exc:
            raise Invalid(f"bad samples: {exc}") from exc
        joint = s.options()
        if joint["duration"] is not None:
            joint["duration"] *= ts
        for key in ("start_derivatives", "end_derivatives"):
            if joint[key] is not None:  # row j - 1 holds q^(j): rad / s^j
                joint[key] = [
                    [v * angle / ts ** (j + 1) for v in row] for j, row in enumerate(joint[key])
                ]
        return movements.Recording(
            "trajectory",
            t * ts,
            q * angle,
            model=model,
            joint=joint,
            labels=labels,
            units={"time": body.units.time, "angle": body.units.angle},
        )
    assert body.hand_path is not None
    h = body.hand_path
    hand = h.options()
    return movements.Recording(
        "hand_path",
        None if h.t is None else np.asarray(h.t) * ts,
        np.asarray([h.x, h.y], dtype=float) * length,
        model=model,
        ik=body.ik,
        joint={"m": body.m, "rule": h.rule, "order_max": h.order_max},
        hand=hand,
        labels=labels,
        units={"time": body.units.time, "length": body.units.length},
    )


def _store_all(
    settings: Settings, recordings: list[movements.Recording], upload_id: str | None = None
) -> list[MovementOut]:
    out = []
    with session_scope(settings.database_url) as session:
        for number, recording in enumerate(recordings):
            try:
                movement, rows, _ = movements.store(session, recording, upload_id)
            except movements.MovementError as exc:
                trial = recording.labels.get("trial")
                segment = recording.segment
                where = f"trial {trial!r}: " if len(recordings) > 1 else ""
                if segment is not None:
                    where += f"segment {segment}: "
                raise Invalid(
                    f"{where}{exc}", trial=trial, index=number, segment=segment, **exc.fields
                ) from exc
            out.append(MovementOut.of(movement, rows))
    return out


@router.post(
    "/movements",
    status_code=201,
    response_model=MovementOut,
    summary="Store a measured movement",
    responses={422: {"description": "Bad samples, or a model/ik that does not fit them."}},
)
def create_movement(
    body: MovementRequest, response: Response, settings: SettingsDep
) -> MovementOut:
    """Store joint or hand samples with their projections (the joint vector; the hand path
    in the chord frame and, when its abscissa is monotone, in the paper's y(x) form; planar2
    forward or inverse kinematics between the two). Search from it with ``movement_id``."""
    (out,) = _store_all(settings, [recording_of(body)])
    response.headers["Location"] = out.links["self"]
    return out


@router.post(
    "/movements:upload",
    status_code=201,
    response_model=UploadOut,
    summary="Store the movements of a CSV or C3D file",
    responses={
        422: {
            "description": "A file that cannot be read, or options that do not fit "
            "it; the message says what is in the file."
        }
    },
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "text/csv": {"schema": {"type": "string"}},
                "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
            },
        }
    },
)
async def upload_movements(
    request: Request,
    settings: SettingsDep,
    format: Literal["csv", "c3d"] | None = Query(None, description="Default: by content."),
    label: str = Query("", max_length=200),
    subject: str = Query("", max_length=100),
    session: str = Query("", max_length=100),
    model: Literal["planar2", "arm4"] | None = Query(
        None, description="planar2: hand paths of joint CSVs, and ik of hand paths."
    ),
    l1: Annotated[float, Query(gt=0, le=10)] | None = Query(None, description="m (planar2)."),
    l2: Annotated[float, Query(gt=0, le=10)] | None = Query(None, description="m (planar2)."),
    time_unit: Literal["s", "ms"] = "s",
    angle_unit: Literal["rad", "deg"] = "rad",
    length_unit: Literal["m", "cm", "mm"] = Query("m", description="Of CSV x, y columns."),
    hand: str | None = Query(None, max_length=100, description="C3D: the hand marker."),
    shoulder: str | None = Query(None, max_length=100, description="C3D: the origin marker."),
    elbow: str | None = Query(None, max_length=100, description="C3D: for l1, l2."),
    plane: Literal["auto", "xy", "xz", "yz"] = Query(
        "xy",
        description="C3D: the movement plane; auto: fitted by principal components of the "
        "hand relative to the shoulder.",
    ),
    start: Annotated[float, Query(ge=0, le=1e6)] | None = Query(None, description="C3D: s."),
    end: Annotated[float, Query(ge=0, le=1e6)] | None = Query(None, description="C3D: s."),
    ik: Literal["none", "auto", "elbow_down", "elbow_up"] = Query(
        "none", description="auto: the branch of the elbow marker."
    ),
    segment: Literal["none", "auto"] = Query(
        "none", description="auto: one movement per movement found from the hand's speed."
    ),
    onset_fraction: float = Query(
        DEFAULT_SEGMENTATION.onset_fraction, gt=0, lt=1, description="Of the peak speed."
    ),
    min_rest: float = Query(DEFAULT_SEGMENTATION.min_rest, ge=0, le=60, description="s."),
    min_amplitude: float = Query(DEFAULT_SEGMENTATION.min_amplitude, ge=0, le=10, description="m."),
    peak_fraction: float = Query(
        DEFAULT_SEGMENTATION.peak_fraction, gt=0, lt=1, description="Of the peak speed."
    ),
    m: int = Query(3, ge=1, le=LIMITS["msd_m"], description="Of the joint projections."),
    order: int | None = Query(None, ge=0, le=LIMITS["order_max"]),
    order_max: int = Query(20, ge=0, le=LIMITS["order_max"]),
    rule: OrderRule = "auto",
) -> UploadOut:
    """One movement per trial of a CSV file (columns ``trial, t, x, y`` or ``trial, t, q1,
    q2, ...``), or the hand marker of a C3D file projected on ``plane`` within the window
    ``start``-``end`` (kept as a hand path; with ``ik`` and model planar2 also as joint
    angles). With ``segment=auto`` each movement found from the hand's speed is stored as
    a movement of its own (its trial and segment index, window and end speeds); with
    ``plane=auto`` the plane is fitted; segment lengths come from shoulder, elbow and hand
    markers in 3-D unless ``l1``/``l2`` are given. The file is the request body."""
    data = await request.body()
    segmentation = SegmentationOptions(
        onset_fraction=onset_fraction,
        min_rest=min_rest,
        min_amplitude=min_amplitude,
        peak_fraction=peak_fraction,
    )
    if not data:
        raise Invalid("the request body is empty; send the CSV or C3D file as the body")
    spec = None
    if model is None and (l1 is not None or l2 is not None):
        raise Invalid("l1 and l2 are the lengths of a model: give model (planar2)", field="model")
    if model is not None:
        lengths = {k: v for k, v in (("l1", l1), ("l2", l2)) if v is not None}
        try:
            spec = _MODEL.validate_python({"type": model, **lengths}).model_dump()
        except ValidationError as exc:
            raise Invalid(f"model: {exc.errors()[0]['msg']}") from None
    projection = {"order": order, "order_max": order_max, "rule": rule}
    options = FileOptions(
        format=format,
        label=label,
        subject=subject,
        session=session,
        model=spec,
        time_unit=time_unit,
        angle_unit=angle_unit,
        length_unit=length_unit,
        hand=hand,
        shoulder=shoulder,
        elbow=elbow,
        plane=plane,
        start=start,
        end=end,
        ik=ik,
        joint={**projection, "m": m},
        hand_options=projection,
        filename=request.headers.get("x-filename", "")[:200],
        segment=segment,
        segmentation=segmentation,
        given=tuple(k for k, v in (("l1", l1), ("l2", l2)) if v is not None),
    )
    upload_id = new_id()

    def work() -> UploadOut:
        try:
            recordings = read_file(data, options)
            found = movements.segmented(recordings, segmentation) if segment == "auto" else []
        except movements.MovementError as exc:
            raise Invalid(str(exc), **exc.fields) from exc
        stored = [part for part, _ in found] if found else recordings
        items = _store_all(settings, stored, upload_id)
        return UploadOut.of(upload_id, items, [report for _, report in found])

    return await run_in_threadpool(work)


@router.get("/movements", response_model=MovementPage, summary="List measured movements")
def list_movements(
    response: Response,
    settings: SettingsDep,
    subject: str | None = Query(None, max_length=100),
    session: str | None = Query(None, max_length=100),
    trial: str | None = Query(None, max_length=100),
    label: str | None = Query(None, max_length=200, description="Exact label."),
    model: str | None = Query(None, max_length=40, description='Model type, e.g. "planar2".'),
    upload_id: str | None = Query(None, max_length=36, description="The movements of an upload."),
    limit: int = Query(50, ge=1, le=200),
    cursor: str | None = Query(None, description="``next_cursor`` of the previous page."),
) -> MovementPage:
    """Measured movements newest first, filtered, one page at a time (without samples)."""
    filters = movements.MovementFilters(
        subject=subject,
        session=session,
        trial=trial,
        label=label,
        model=model,
        upload_id=upload_id,
    )
    with session_scope(settings.database_url) as db:
        try:
            page, next_cursor = movements.list_movements(db, filters, limit=limit, cursor=cursor)
        except movements.InvalidCursor as exc:
            raise Problem(str(exc)) from exc
        features = movements.features_of(db, [m.id for m in page])
        items = [MovementOut.of(m, features[m.id]) for m in page]
    if next_cursor is not None:
        response.headers["Link"] = f'</v1/movements?cursor={next_cursor}&limit={limit}>; rel="next"'
    return MovementPage(items=items, next_cursor=next_cursor)


@router.get("/movements/{movement_id}", response_model=MovementOut, summary="Get a movement")
def get_movement(movement_id: str, settings: SettingsDep) -> MovementOut:
    """A measured movement with its samples (SI units) and projections."""
    with session_scope(settings.database_url) as db:
        movement = movements.get_movement(db, movement_id, with_samples=True)
        if movement is None:
            raise NotFound(f"no movement {movement_id!r}")
        return MovementOut.of(
            movement, movements.features_of(db, [movement_id])[movement_id], with_samples=True
        )
