"""Bodies of the sweep routes: ``/v1/sweeps``."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field, model_validator

from solver.contract.unions import Strict as _Strict

__all__ = ["SweepParameter", "SweepRequest", "SweepRow", "SweepOut"]


class SweepParameter(_Strict):
    """One axis of the grid: a dotted path into the spec and the values it takes."""

    path: str = Field(
        min_length=1,
        max_length=200,
        description='e.g. "model.eps", "duration", "cost.gravity_weight", "boundary" (a target '
        'pair as a whole boundary object), "boundary.end.q.1" (list index).',
    )
    values: list[Any] = Field(min_length=1, max_length=400)
    names: list[str] | None = Field(
        None, description="A name per value for the table and labels (e.g. target pair '1-2')."
    )

    @model_validator(mode="after")
    def _names(self) -> SweepParameter:
        if self.names is not None and len(self.names) != len(self.values):
            raise ValueError("'names' needs one name per value")
        return self


class SweepRequest(_Strict):
    """A base spec and a grid over one or two parameters; one job per grid point."""

    base: dict[str, Any] = Field(description="A problem spec (as for POST /v1/jobs).")
    parameters: list[SweepParameter] = Field(min_length=1, max_length=2)
    label: str = Field("", max_length=150)
    fresh: bool = False


class SweepRow(BaseModel):
    """One grid point: its parameter values, job and key figures."""

    position: int
    parameters: dict[str, Any]
    job_id: str
    state: str
    cost: float | None = None
    emax: float | None = None
    beta: float | None = Field(None, description="Power-law exponent (rhythmic planar paths).")
    status: str | None = None
    error: str | None = None


class SweepOut(BaseModel):
    """Progress and (when done) the table of a sweep."""

    id: str
    label: str
    parameters: list[str]
    created_at: datetime
    total: int
    counts: dict[str, int] = Field(description="Jobs per state.")
    progress: float = Field(description="Fraction of the jobs finished.")
    done: bool
    items: list[SweepRow] = Field(description="One row per grid point, in grid order.")
    links: dict[str, str]
