"""Bodies of the fit routes: ``/v1/fits``.

The request (:class:`FitRequest` and its parts) is the fit domain's own type: the worker
validates the stored request again at every step of the fit task
(:mod:`service.domain.fits`), and the domain sits below the API, so it is defined there and
named here with the responses.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from service.domain.fits import FitBoundary, FitEndpoint, FitRequest, FitSamples, FitTerm

__all__ = [
    "FitRequest",
    "FitSamples",
    "FitBoundary",
    "FitEndpoint",
    "FitTerm",
    "FitJobOut",
    "FitOut",
    "FitSummary",
    "FitPage",
]


class FitJobOut(BaseModel):
    """One job a fit created: a grid point, a vertex or the prediction."""

    job_id: str
    role: str = Field(description="grid, vertex or prediction.")
    weights: list[float] | None = Field(description="The mixture weights the job solves.")
    state: str


class FitOut(BaseModel):
    """A fit: state, phase, progress and, when done, the result."""

    id: str
    label: str
    state: str
    phase: str = Field(description="start, grid, predict or done.")
    method: str = Field(description="residual, bilevel or auto.")
    model: dict[str, Any] | None = Field(description="The model spec of the predictions.")
    terms: list[dict[str, Any]] = Field(description="The candidate costs, as requested.")
    created_at: datetime
    finished_at: datetime | None
    progress: dict[str, Any] = Field(
        description="phase, finished and total of the phase, jobs_finished and jobs."
    )
    error: str | None
    attempts: int
    movement_id: str | None = Field(description="The stored measured movement fitted.")
    result: dict[str, Any] | None = Field(
        description="assessment (verdict first), weights (shares of effort), raw_weights, "
        "distance, rms, uncertainty, refinement, landscape, prediction_job_id, method."
    )
    jobs: list[FitJobOut]
    links: dict[str, str]


class FitSummary(BaseModel):
    """A fit in the list: its verdict, state and raw weights."""

    verdict: str | None = Field(
        description="explained, partly or not_explained (the result's assessment); None "
        "until the fit has one."
    )
    id: str
    label: str
    state: str
    phase: str
    method: str
    movement_id: str | None
    created_at: datetime
    raw_weights: list[float] | None
    links: dict[str, str]


class FitPage(BaseModel):
    """The newest fits first."""

    items: list[FitSummary]
