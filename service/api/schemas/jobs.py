"""Request and response bodies of the API (pydantic v2; they make the OpenAPI at /docs)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from service.core.tables import Job, JobState, Result
from solver.contract.spec import ProblemSpec

__all__ = ["JobRequest", "Progress", "ResultSummary", "JobLinks", "JobOut", "JobPage"]


class JobRequest(ProblemSpec):
    """A problem spec (docs/design.md section 3) plus the options of its submission."""

    fresh: bool = Field(
        False, description="Solve again even if an identical spec has a stored result."
    )

    def problem(self) -> ProblemSpec:
        """The problem spec without the submission options: the fields as FastAPI
        validated them (not validated again)."""
        fields_set = self.model_fields_set & set(ProblemSpec.model_fields)
        return ProblemSpec.model_construct(_fields_set=fields_set, **self.problem_fields())


class Progress(BaseModel):
    """The latest progress report of a running solve."""

    model_config = ConfigDict(extra="allow")

    stage: str | None = Field(None, description='"paramopt" or "shooting".')
    order: int | None = Field(None, description="Expansion order N of the current stage.")
    iteration: int | None = Field(None, description="Newton iteration of multiple shooting.")
    residual: float | None = Field(None, description="Newton residual norm.")
    cost: float | None = Field(None, description="Cost at the latest order N.")


class ResultSummary(BaseModel):
    """Key figures of a job's result; the full document is at ``links.result``."""

    id: str
    success: bool
    status: str
    message: str
    cost: float | None
    emax: float | None
    reused: bool = Field(description="Whether the result was computed for an earlier job.")

    @classmethod
    def of(cls, result: Result, reused: bool) -> ResultSummary:
        """The summary of ``result``."""
        return cls(
            id=result.id,
            success=result.success,
            status=result.status,
            message=result.message,
            cost=result.cost,
            emax=result.emax,
            reused=reused,
        )


class JobLinks(BaseModel):
    """Related resources of a job."""

    self: str
    result: str
    trajectory_csv: str
    cancel: str


class JobOut(BaseModel):
    """A job resource."""

    id: str
    state: JobState
    label: str
    model: str
    cost: str
    spec_hash: str = Field(description="SHA-256 of the canonical spec and the solver version.")
    solver_version: str
    fresh: bool
    attempts: int = Field(description="Runs started so far (more than one after a lost worker).")
    cancel_requested: bool
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    progress: Progress | None
    error: str | None = Field(description="Why the job failed.")
    result: ResultSummary | None
    spec: dict[str, Any]
    links: JobLinks

    @classmethod
    def of(cls, job: Job) -> JobOut:
        """The resource of ``job`` (its ``result`` relationship must be loaded)."""
        path = f"/v1/jobs/{job.id}"
        return cls(
            id=job.id,
            state=JobState(job.state),
            label=job.label,
            model=job.model,
            cost=job.cost,
            spec_hash=job.spec_hash,
            solver_version=job.solver_version,
            fresh=job.fresh,
            attempts=job.attempts,
            cancel_requested=job.cancel_requested,
            created_at=job.created_at,
            started_at=job.started_at,
            finished_at=job.finished_at,
            progress=Progress.model_validate(job.progress) if job.progress else None,
            error=job.error,
            result=None if job.result is None else ResultSummary.of(job.result, job.result_reused),
            spec=job.spec,
            links=JobLinks(
                self=path,
                result=f"{path}/result",
                trajectory_csv=f"{path}/trajectory.csv",
                cancel=f"{path}:cancel",
            ),
        )


class JobPage(BaseModel):
    """One page of the job listing, newest first."""

    items: list[JobOut]
    next_cursor: str | None = Field(description="Pass as ``cursor`` for the next page.")
