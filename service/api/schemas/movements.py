"""Bodies of the measured-movement routes: ``/v1/movements``."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, model_validator

from service.api.schemas.similarity import HandPathSamples, ProjectionOut, TrajectorySamples
from service.core.tables import Movement, MovementFeature
from solver.contract.spec import LIMITS, ModelSpec
from solver.contract.unions import Strict as _Strict

__all__ = ["Units", "MovementRequest", "MovementOut", "MovementPage", "SegmentOut", "UploadOut"]

Label = Annotated[str, Field(max_length=100)]
IkBranch = Literal["none", "elbow_down", "elbow_up"]


class Units(_Strict):
    """The units of the samples; they are stored converted to SI."""

    time: Literal["s", "ms"] = "s"
    angle: Literal["rad", "deg"] = "rad"
    length: Literal["m", "cm", "mm"] = "m"


class MovementRequest(_Strict):
    """A measured movement: exactly one of ``trajectory`` (joint samples) or ``hand_path``
    (x-y samples of the hand), its labels and model."""

    label: str = Field("", max_length=200)
    subject: Label = ""
    session: Label = ""
    trial: Label = ""
    model: ModelSpec | None = Field(
        None,
        description="The arm the coordinates belong to (planar2: its hand path is stored "
        "too) or that 'ik' uses.",
    )
    units: Units = Field(default_factory=Units)
    trajectory: TrajectorySamples | None = Field(
        None, description="Joint samples and their projection options (as POST /v1/projections)."
    )
    hand_path: HandPathSamples | None = Field(
        None, description="Hand x-y samples (t optional) and their projection options."
    )
    ik: IkBranch = Field(
        "none",
        description="Joint angles of a hand path by planar2 inverse kinematics: elbow_down "
        "(0 <= theta2 <= pi, the branch of the computed movements) or elbow_up (its mirror).",
    )
    m: Annotated[int, Field(ge=1, le=LIMITS["msd_m"])] = Field(
        3, description="m of the joint projection of 'ik' angles."
    )

    @model_validator(mode="after")
    def _one(self) -> MovementRequest:
        if (self.trajectory is None) == (self.hand_path is None):
            raise ValueError("give exactly one of 'trajectory' or 'hand_path'")
        h = self.hand_path
        if h is not None and len(h.y) != len(h.x):
            raise ValueError(f"hand_path.x has {len(h.x)} samples, hand_path.y {len(h.y)}")
        if h is not None and h.t is not None and len(h.t) != len(h.x):
            raise ValueError("hand_path.t needs one time per x-y sample")
        return self


class MovementOut(BaseModel):
    """A stored measured movement with its projections."""

    id: str
    label: str
    subject: str
    session: str
    trial: str
    model: str = Field(description='Model type ("" if none).')
    source: Literal["trajectory", "hand_path"]
    created_at: datetime
    units: dict[str, Any] = Field(description="The units the samples came in.")
    details: dict[str, Any] = Field(description="File, markers, plane, window, options, notes.")
    projections: dict[str, ProjectionOut] = Field(
        description="By kind: joint, hand_chord (chord frame), hand_path (paper's y(x))."
    )
    samples: dict[str, Any] | None = Field(
        None,
        description="t, values (joint) or x, y (and q from 'ik'), out_of_plane (markers), SI; "
        "on GET of one.",
    )
    segment: int | None = Field(
        None, description="Index among the movements found in its trial (segment=auto)."
    )
    upload_id: str | None = Field(None, description="Shared by the movements of one upload.")
    warnings: list[dict[str, Any]] = Field(
        default_factory=list,
        description="{code, message, ...}: not_at_rest_start, not_at_rest_end, several_peaks, "
        "out_of_plane, elbow_branch_mixed.",
    )
    links: dict[str, str]

    @classmethod
    def of(
        cls, movement: Movement, features: list[MovementFeature], *, with_samples: bool = False
    ) -> MovementOut:
        """The view of a movement row and its feature rows."""
        return cls(
            id=movement.id,
            label=movement.label,
            subject=movement.subject,
            session=movement.session,
            trial=movement.trial,
            model=movement.model,
            source=movement.source,
            created_at=movement.created_at,
            units=movement.units,
            details=movement.details,
            projections={f.kind: ProjectionOut(**f.projection, vector=f.vector) for f in features},
            samples=movement.samples if with_samples else None,
            segment=movement.segment,
            upload_id=movement.upload_id,
            warnings=movement.warnings or [],
            links={"self": f"/v1/movements/{movement.id}"},
        )


class MovementPage(BaseModel):
    """One page of movements, newest first."""

    items: list[MovementOut]
    next_cursor: str | None = Field(description="Pass as ``cursor`` for the next page.")


class SegmentOut(BaseModel):
    """A movement found in a trial by ``segment=auto``."""

    movement_id: str
    trial: str
    segment: int
    window: list[float] = Field(description="Start and end in the trial's times, s.")
    detected: list[float] = Field(description="Where the speed crosses onset_fraction, s.")
    peak_speed: float = Field(description="m/s.")
    start_speed: float = Field(description="m/s.")
    end_speed: float = Field(description="m/s.")
    at_rest: dict[str, bool]
    warnings: list[dict[str, Any]]


class UploadOut(BaseModel):
    """The movements made from an uploaded file (one per trial, or per movement found)."""

    items: list[MovementOut]
    upload_id: str | None = Field(None, description="GET /v1/movements?upload_id= lists them.")
    segments: list[SegmentOut] = Field(
        default_factory=list, description="segment=auto: the movements found, in file order."
    )
    trials: list[dict[str, Any]] = Field(
        default_factory=list,
        description="segment=auto: per trial, how many were found, the runs discarded, the "
        "noise and threshold and the options.",
    )

    @classmethod
    def of(
        cls, upload_id: str, items: list[MovementOut], reports: list[dict[str, Any]]
    ) -> UploadOut:
        """The answer of an upload: its movements and, segmented, what was found."""
        segments = []
        trials: list[dict[str, Any]] = []
        for item, report in zip(items, reports, strict=False):
            found = item.details.get("segment") or {}
            segments.append(
                SegmentOut(
                    movement_id=item.id,
                    trial=item.trial,
                    segment=item.segment if item.segment is not None else found["index"],
                    window=item.details["window"],
                    detected=found["detected"],
                    peak_speed=found["peak_speed"],
                    start_speed=found["start_speed"],
                    end_speed=found["end_speed"],
                    at_rest=found["at_rest"],
                    warnings=item.warnings,
                )
            )
            if not any(t["trial"] == item.trial for t in trials):
                trials.append({"trial": item.trial, **report})
        return cls(items=items, upload_id=upload_id, segments=segments, trials=trials)
