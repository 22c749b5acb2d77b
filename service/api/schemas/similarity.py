"""Bodies of the similarity routes: ``/v1/projections``, ``/v1/search``."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from service.core.values import MAX_MAGNITUDE, Value
from solver.contract.spec import LIMITS
from solver.contract.unions import Strict as _Strict
from solver.expansion.basis import BASES
from solver.expansion.projection import DEFAULT_ORDER_MAX, DEFAULT_THRESHOLD, OrderRule

__all__ = [
    "TrajectorySamples",
    "HandPathSamples",
    "ProjectionRequest",
    "ProjectionOut",
    "BoundaryFilter",
    "CoefficientsIn",
    "SearchRequest",
    "SearchHitOut",
    "SearchOut",
]

MAX_SAMPLES = int(LIMITS["samples"])
COORDINATES = int(LIMITS["coordinates"])
Order = Annotated[int, Field(ge=0, le=LIMITS["order_max"])]
#: Which stored vectors a search compares with.
Kind = Literal["joint", "hand_path", "hand_chord"]
RULE_DESCRIPTION = (
    "Order rule when no order is given: auto (eq. 21 on smooth samples, 'noise' on noisy "
    "ones), threshold (eq. 21), noise (the residual reaches the estimated noise level: F "
    "test against order_max at 1 %), gcv (generalised cross-validation)."
)
Positive = Annotated[float, Field(gt=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]


class TrajectorySamples(_Strict):
    """Sampled joint coordinates: ``values[i][j] = q_i(t[j])``."""

    t: list[Value] = Field(min_length=2, max_length=MAX_SAMPLES, description="Times, s.")
    values: list[Annotated[list[Value], Field(max_length=MAX_SAMPLES)]] = Field(
        min_length=1, max_length=COORDINATES, description="One list per coordinate."
    )
    basis: str = Field(
        "jacobi",
        max_length=32,
        description="A basis of the catalog: jacobi: discrete movement (eq. 5); fourier: "
        "rhythmic (eq. 17).",
    )
    m: Annotated[int, Field(ge=1, le=LIMITS["msd_m"])] = Field(
        3, description="Order of the Jacobi basis (the cost's m); part of the signature."
    )
    order: Order | None = Field(None, description="N; by the threshold rule of eq. 21 if omitted.")
    duration: Positive | None = Field(None, description="T; default t[-1] - t[0].")
    start_derivatives: list[list[Value]] | None = Field(
        None, description="q^(j)(0), j = 1..m-1 (rows); zero (at rest) if omitted."
    )
    end_derivatives: list[list[Value]] | None = Field(
        None, description="q^(j)(T), j = 1..m-1 (rows); zero (at rest) if omitted."
    )
    threshold: Positive = DEFAULT_THRESHOLD
    order_max: Order = DEFAULT_ORDER_MAX
    rule: OrderRule = Field("auto", description=RULE_DESCRIPTION)

    @field_validator("basis")
    @classmethod
    def _registered(cls, basis: str) -> str:
        if basis not in BASES:
            raise ValueError(f"unknown basis {basis!r}; known: {', '.join(BASES)}")
        return basis

    def options(self) -> dict[str, Any]:
        """The options of ``solver.expansion.projection.project_trajectory`` (without the
        samples)."""
        return self.model_dump(exclude={"t", "values"})


class HandPathSamples(_Strict):
    """A planar hand path as x-y samples in the order of the movement."""

    x: list[Value] = Field(min_length=2, max_length=MAX_SAMPLES)
    y: list[Value] = Field(min_length=2, max_length=MAX_SAMPLES)
    t: list[Value] | None = Field(
        None,
        max_length=MAX_SAMPLES,
        description="Sample times, s (stored with a movement; needed for 'ik').",
    )
    frame: Literal["chord", "xy"] = Field(
        "chord",
        description="chord: deviation normal to the start-end chord (rotation-invariant, "
        "takes noisy paths; kind hand_chord); xy: the paper's y(x), eq. 72 (kind hand_path).",
    )
    order: Order | None = None
    threshold: Positive = DEFAULT_THRESHOLD
    order_max: Order = DEFAULT_ORDER_MAX
    rule: OrderRule = Field("auto", description=RULE_DESCRIPTION)

    def options(self) -> dict[str, Any]:
        """The options of ``solver.expansion.projection.project_hand_path`` (without the frame)."""
        return {
            "order": self.order,
            "threshold": self.threshold,
            "order_max": self.order_max,
            "rule": self.rule,
        }


class ProjectionRequest(_Strict):
    """Exactly one of ``trajectory`` (joint samples) or ``hand_path`` (x-y samples)."""

    trajectory: TrajectorySamples | None = None
    hand_path: HandPathSamples | None = None

    @model_validator(mode="after")
    def _one(self) -> ProjectionRequest:
        if (self.trajectory is None) == (self.hand_path is None):
            raise ValueError("give exactly one of 'trajectory' or 'hand_path'")
        return self


class ProjectionOut(BaseModel):
    """Coefficient vectors in the layout of the result JSON's ``coefficients`` block."""

    kind: Kind
    basis: str
    m: int
    order: int
    n: int
    signature: str
    values: list[list[float]] = Field(description="One coefficient vector per coordinate.")
    vector: list[float] = Field(description="The flat feature vector (coordinate-major).")
    order_rule: dict[str, Any] = Field(
        description="How the order was chosen: rule (given, threshold, noise, gcv), noise "
        "(the estimated noise level, units of the samples) and the rule's figures "
        "(threshold, met, change of eq. 21; f, level of the noise rule; gcv per order)."
    )
    rms_residual: float = Field(description="RMS difference of samples and fitted expansion.")
    abscissa: str | None = None
    frame: dict[str, Any] | None = Field(
        None, description="A hand path's frame: frame (chord or xy), start, end, length."
    )


class BoundaryFilter(_Strict):
    """Stored movements whose start/end positions are within ``tolerance`` of these."""

    start: list[Value] | None = Field(
        None, max_length=COORDINATES, description="q(0), or the hand's start [x, y]."
    )
    end: list[Value] | None = Field(
        None, max_length=COORDINATES, description="q(T), or the hand's end [x, y]."
    )
    tolerance: Annotated[float, Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False)] = 1e-6

    @model_validator(mode="after")
    def _some(self) -> BoundaryFilter:
        if self.start is None and self.end is None:
            raise ValueError("give 'start', 'end' or both")
        return self


class CoefficientsIn(BaseModel):
    """A ``coefficients`` block (of a result or a projection): signature and values."""

    model_config = ConfigDict(extra="ignore")

    signature: str = Field(max_length=200)
    values: list[Annotated[list[Value], Field(max_length=10_000)]] = Field(
        min_length=1, max_length=COORDINATES
    )
    kind: Kind | None = None

    @field_validator("values")
    @classmethod
    def _rectangular(cls, values: list[list[float]]) -> list[list[float]]:
        lengths = {len(row) for row in values}
        if len(lengths) != 1:
            raise ValueError(
                f"'values' must have one row of the same length per coordinate (got rows of "
                f"{', '.join(str(n) for n in sorted(lengths))} values)"
            )
        return values


class SearchRequest(_Strict):
    """A query (exactly one of ``job_id``, ``movement_id``, ``vector`` + ``signature``,
    ``coefficients``, ``samples``), ``k``, the ``target`` and optional filters."""

    job_id: str | None = Field(None, description="The stored movement of this job.")
    movement_id: str | None = Field(None, description="A stored measured movement.")
    vector: list[Value] | None = Field(None, max_length=10_000, description="Flat vector.")
    signature: str | None = Field(
        None,
        max_length=200,
        description='e.g. "jacobi/m3/n2/v1" (any order) or "jacobi/m3/N10/n2/v1".',
    )
    coefficients: CoefficientsIn | None = Field(
        None, description="A result's or projection's coefficients block."
    )
    samples: ProjectionRequest | None = Field(None, description="Raw samples, projected first.")
    kind: Kind | None = Field(
        None,
        description="Which vectors to compare (default joint; hand_chord or hand_path for "
        "x-y samples, as projected).",
    )
    target: Literal["computed", "measured", "all"] = Field(
        "computed",
        description="Search computed movements (results of jobs), measured ones "
        "(POST /v1/movements) or both.",
    )
    k: Annotated[int, Field(ge=1, le=200)] = 10
    model: str | None = None
    cost: str | None = Field(None, description='Cost type, e.g. "msd".')
    label: str | None = None
    subject: str | None = Field(None, description="Measured movements of this subject only.")
    session: str | None = Field(None, description="Measured movements of this session only.")
    boundary: BoundaryFilter | None = None
    include: list[Literal["fit", "sweep"]] = Field(
        default_factory=list,
        max_length=2,
        description="Computed movements of these purposes too: the grid and prediction jobs "
        "of fits, the points of sweeps (left out by default).",
    )
    same_task: bool = Field(
        False,
        description="Only stored movements whose start and end are the query's (within "
        "'same_task_tolerance'), with a warning when the nearest is farther than "
        "3 times the query's own noise distance (queries with samples or a movement_id).",
    )
    same_task_tolerance: Annotated[float, Field(gt=0, le=MAX_MAGNITUDE)] | None = Field(
        None, description="Of 'same_task': default 0.05 rad (joint), 0.02 m (hand paths)."
    )
    method: Literal["auto", "index", "exact", "approximate"] = Field(
        "auto",
        description="auto: the cube index on PostgreSQL (exact), the exact scan elsewhere; "
        "approximate: a fixed number of rows per key (PostgreSQL), with its measured recall.",
    )

    @model_validator(mode="after")
    def _one_query(self) -> SearchRequest:
        given = [
            name
            for name, value in (
                ("job_id", self.job_id),
                ("movement_id", self.movement_id),
                ("vector", self.vector),
                ("coefficients", self.coefficients),
                ("samples", self.samples),
            )
            if value is not None
        ]
        if len(given) != 1:
            raise ValueError(
                "give exactly one query: 'job_id', 'movement_id', 'vector' (with 'signature'), "
                f"'coefficients' or 'samples' (got {', '.join(given) or 'none'})"
            )
        if self.vector is not None and self.signature is None:
            raise ValueError("a 'vector' needs its 'signature'")
        if self.same_task and (self.vector is not None or self.coefficients is not None):
            raise ValueError(
                "'same_task' needs a query with end points: 'job_id', 'movement_id' or "
                "'samples' (a 'vector' or 'coefficients' has none)"
            )
        if self.same_task and self.boundary is not None:
            raise ValueError("give 'same_task' or 'boundary', not both")
        return self


class SearchHitOut(BaseModel):
    """One stored movement near the query: computed (a job's result) or measured."""

    job_id: str | None = Field(description="The job of a computed movement.")
    label: str
    model: str
    cost_type: str | None
    distance: float = Field(description="d_AB (eqs 22, 73).")
    cost: float | None
    emax: float | None
    result_id: str | None
    endpoints: list[float] | None = Field(description="Start then end positions.")
    order: int | None = Field(None, description="Order N of the stored vector (computed).")
    compared_order: int | None = Field(
        None, description="min(order, query order): d_AB is over the leading coefficients up to it."
    )
    target: Literal["computed", "measured"] = "computed"
    movement_id: str | None = Field(None, description="The measured movement.")
    subject: str | None = None
    session: str | None = None
    trial: str | None = None


class SearchOut(BaseModel):
    """The k nearest stored movements, nearest first."""

    items: list[SearchHitOut]
    signature: str = Field(description='The query\'s signature, e.g. "jacobi/m3/N10/n2/v1".')
    space: str = Field(
        description='The search space, without order: "jacobi/m3/n2/v1"; stored vectors of '
        "any order in it are compared on their common leading coefficients."
    )
    order: int = Field(description="Order N of the query vector.")
    kind: str
    method: Literal["index", "exact", "approximate"] = Field(
        description="index: KNN on the cube GiST index (PostgreSQL, exact); exact: numpy "
        "scan; approximate: a fixed number of KNN rows per key."
    )
    candidates: int | None = Field(description="Rows the exact scan ranked.")
    rows_read: int = Field(description="Rows read from the database for this answer.")
    recall: dict[str, Any] | None = Field(
        None, description="approximate: {k, queries, recall} measured when the key was fitted."
    )
    message: str | None = Field(description="Why nothing was found, when so.")
    notes: list[str] = Field(description="E.g. why the exact scan was used on PostgreSQL.")
    warnings: list[str] = Field(
        default_factory=list,
        description="same_task: the nearest is farther than 3 times the query's noise "
        "distance (no stored movement is this one up to noise).",
    )
    query: dict[str, Any] = Field(description="The query vector, its source and projection.")
