"""The result document: what a solve returns, as one typed pydantic model.

:func:`solver.pipeline.solve_spec` returns a :class:`ResultDocument`; the CLI writes it
(``armopt solve --json``), the service stores it and serves it at ``GET
/v1/jobs/{id}/result`` (whose OpenAPI schema is this model), feature extraction and
``armopt reproduce`` read it by attribute. Pure pydantic, no service dependencies.

Extending it
------------
Every block allows extra keys (``extra="allow"``): a stage that adds a key before it
has a typed field keeps it through validation, storage and the API, never silently
dropped. To type a new key, add an optional field to the block it belongs to (e.g.
``certificate: Certificate | None = None`` on :class:`ResultDocument`,
``integration_error: float | None = None`` on :class:`ShootingStage`); optional
blocks and keys only some movements have (``analysis``, ``redundancy``,
``analysis.beta``, ...) are left out of the JSON when ``None`` (``exclude_if``).

Numbers that are not finite are ``null`` in the JSON (``model_dump_json``; the service
stores them so), hence the ``float | None`` of the arrays.
"""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "ResultDocument",
    "ParamOptStage",
    "ShootingStage",
    "Stages",
    "Coefficients",
    "BoundaryValues",
    "TrajectorySamples",
    "HandPath",
    "CostTerm",
    "Analysis",
    "Redundancy",
    "finite",
]

Number = float | None


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by ``None`` (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


class Block(BaseModel):
    """Base of the document's blocks: extra keys kept, read by attribute or by key.

    Key access (``doc["stages"]["paramopt"]["cost"]``, ``"analysis" in doc``,
    ``doc.get("label")``) reads the same values as attributes, for scripts written
    against the JSON; new code reads attributes.
    """

    model_config = ConfigDict(extra="allow")

    def __getitem__(self, key: str) -> Any:
        if key in type(self).model_fields:
            return getattr(self, key)
        extra = self.model_extra or {}
        if key in extra:
            return extra[key]
        raise KeyError(key)

    def __contains__(self, key: object) -> bool:
        if not isinstance(key, str):
            return False
        field = type(self).model_fields.get(key)
        if field is not None:  # a None that the JSON leaves out (exclude_if) is absent
            return getattr(self, key) is not None or field.exclude_if is None
        return key in (self.model_extra or {})

    def get(self, key: str, default: Any = None) -> Any:
        """``self[key]`` if present (and not an absent optional block), else ``default``."""
        return self[key] if key in self else default

    def to_json(self) -> dict[str, Any]:
        """The JSON form as Python objects, non-finite numbers as ``None``."""
        out: dict[str, Any] = finite(self.model_dump(mode="json"))
        return out

    def keys(self) -> list[str]:
        """The keys of the JSON form."""
        return [k for k in [*type(self).model_fields, *(self.model_extra or {})] if k in self]


def _absent(value: Any) -> bool:
    """Optional blocks and keys some movements lack are left out of the JSON when None."""
    return value is None


class ParamOptStage(Block):
    """Figures of the parameter optimization (sec. 2.2)."""

    cost: Number = Field(description="Cost (eq. 1) of the optimal expansion.")
    emax: Number = Field(description="E_max (eq. 58) of the expansion.")
    order: int = Field(description="Expansion order N reached.")
    iterations: int
    seconds: float
    status: str = Field(description='"converged" or why not.')


class ShootingStage(Block):
    """Figures of multiple shooting (eqs 40-46)."""

    cost: Number
    emax: Number
    defect: Number = Field(description="Largest continuity defect at the nodes.")
    boundary_residual: Number
    iterations: int
    seconds: float
    status: str
    residual_history: list[Number] = Field(description="Newton residual per iteration.")


class Stages(Block):
    """The two stages of Fig. 1 (``shooting`` is null when disabled or not reached)."""

    paramopt: ParamOptStage
    shooting: ShootingStage | None = None


class Coefficients(Block):
    """The coefficient vectors of the returned trajectory (eqs 13, 18-19)."""

    basis: str = Field(description='"jacobi" (discrete) or "fourier" (rhythmic).')
    m: int
    order: int
    n: int
    signature: str = Field(description="solver.basis.signature: basis/m<m>/N<order>/n<n>/v1.")
    values: list[list[Number]] = Field(description="One coefficient vector per coordinate.")


class BoundaryValues(Block):
    """The joint boundary values the problem was solved with (rows: derivatives)."""

    type: str = Field(description='"discrete" or "rhythmic".')
    start: list[list[Number]]
    end: list[list[Number]]


class TrajectorySamples(Block):
    """The trajectory at ``output.samples`` times on [0, T]; rows are samples."""

    t: list[float]
    q: list[list[Number]]
    dq: list[list[Number]]
    ddq: list[list[Number]]


class HandPath(Block):
    """m = 1 coefficients of a planar hand path ``y(x)`` (eqs 72-73)."""

    abscissa: str
    order: int
    coefficients: list[Number]


class CostTerm(Block):
    """One term of a ``sum`` cost on the solution: ``value = int_0^T F_k dt`` (eq. 1)."""

    type: str
    weight: float
    cost: dict[str, Any] = Field(description="The term's cost spec.")
    value: Number
    weighted: Number = Field(description="weight * value; the terms add up to the cost.")


class Analysis(Block):
    """Hand path, speed (eq. 81), curvature (eq. 82), power law (eq. 83); the terms of a
    ``sum`` cost. A model without a hand (``free``) has only ``t`` (and ``terms``)."""

    t: list[float]
    hand: list[list[Number]] | None = Field(None, exclude_if=_absent, description="Models with a hand.")
    speed: list[Number] | None = Field(None, exclude_if=_absent, description="Models with a hand.")
    curvature: list[Number] | None = Field(None, exclude_if=_absent, description="Planar only.")
    beta: Number = Field(None, exclude_if=_absent, description="Rhythmic planar movements.")
    gain: Number = Field(None, exclude_if=_absent, description="Rhythmic planar movements.")
    hand_path: HandPath | None = Field(None, exclude_if=_absent, description="Discrete planar.")
    terms: list[CostTerm] | None = Field(None, exclude_if=_absent, description="Terms of a sum cost.")


class Redundancy(Block):
    """The redundancy resolution of the final posture (sec. 2.7.1)."""

    alpha_star: float
    q_final: list[float]
    cost_vs_alpha: list[list[Number]]
    admissible_fraction: float
    evaluations: int


class ResultDocument(Block):
    """The result of one solve (README, "Result JSON")."""

    label: str
    success: bool
    status: str = Field(description="The solve's status name, e.g. converged, not_minimum.")
    status_code: int
    message: str
    cost: Number
    emax: Number
    model: str
    cost_type: str
    n: int
    m: int
    duration: float
    stages: Stages
    seconds: dict[str, float] = Field(description="Wall seconds per stage and in total.")
    coefficients: Coefficients
    boundary: BoundaryValues
    trajectory: TrajectorySamples
    solver_version: str
    analysis: Analysis | None = Field(None, exclude_if=_absent)
    redundancy: Redundancy | None = Field(None, exclude_if=_absent)

    @classmethod
    def of(cls, document: ResultDocument | dict[str, Any]) -> ResultDocument:
        """``document`` as a :class:`ResultDocument` (a stored or written dict is validated)."""
        return document if isinstance(document, cls) else cls.model_validate(document)
