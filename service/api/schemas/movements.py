"""Bodies of the measured-movement routes: ``/v1/movements``."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, model_validator

from service.api.schemas.similarity import HandPathSamples, ProjectionOut, TrajectorySamples
from service.core.tables import Movement, MovementFeature
from solver.contract.spec import LIMITS, ModelSpec
from solver.contract.unions import Strict as _Strict

__all__ = ["Units", "MovementRequest", "MovementOut", "MovementPage", "UploadOut"]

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
        None, description="t, values (joint) or x, y (and q from 'ik'), SI; on GET of one."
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
            links={"self": f"/v1/movements/{movement.id}"},
        )


class MovementPage(BaseModel):
    """One page of movements, newest first."""

    items: list[MovementOut]
    next_cursor: str | None = Field(description="Pass as ``cursor`` for the next page.")


class UploadOut(BaseModel):
    """The movements made from an uploaded file (one per trial)."""

    items: list[MovementOut]
