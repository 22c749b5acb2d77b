"""The result document: what a solve returns, as one typed pydantic model.

:func:`solver.pipeline.solve_spec` returns a :class:`ResultDocument`; the CLI writes it
(``armopt solve --json``), the service stores it and serves it at ``GET
/v1/jobs/{id}/result`` (whose OpenAPI schema is this model), feature extraction and
``armopt reproduce`` read it by attribute. Pure pydantic, no service dependencies.

Extending it
------------
Every block allows extra keys (``extra="allow"``): a stage that adds a key before it
has a typed field keeps it through validation, storage and the API, never silently
dropped. To type a new key, add an optional field to the block it belongs to (as
``certificate: Certificate | None`` on :class:`ResultDocument` and
``integration_error`` on :class:`ShootingStage`); optional
blocks and keys only some movements have (``analysis``, ``redundancy``,
``analysis.beta``, ...) are left out of the JSON when ``None`` (``exclude_if``).

Numbers that are not finite are ``null`` in the JSON (``model_dump_json``; the service
stores them so), hence the ``float | None`` of the arrays.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, JsonValue, model_validator

from solver.contract.status import MESSAGES, Stage, status_of

__all__ = [
    "EMAX_LEGEND",
    "ResultDocument",
    "ParamOptStage",
    "ShootingStage",
    "IntegrationStage",
    "Stages",
    "Coefficients",
    "BoundaryValues",
    "TrajectorySamples",
    "HandPath",
    "CostTerm",
    "Analysis",
    "Redundancy",
    "Certificate",
    "StoredCoefficients",
    "Features",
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


def _status_field(stage: Stage, default: Any = ...) -> Any:
    """The ``status`` of a stage's block: a :class:`solver.contract.status.Status` key that
    ``stage``
    reports (the JSON schema lists them)."""
    keys: list[JsonValue] = [s.key for s in MESSAGES[stage]]
    return Field(
        default,
        description=f"Status of the {stage.value} stage (solver.contract.status.MESSAGES).",
        json_schema_extra={"enum": keys},
    )


class Reported(Block):
    """A block that reports a status: ``status`` (a key of :class:`solver.contract.status.Status`
    that the block's stage reports) and ``message`` (:data:`solver.contract.status.MESSAGES`).

    A number or a name in any case is read as the status's key; the free text that the
    parameter optimization wrote as its status before (``"iteration limit"``, SciPy's
    messages) is read as its status, the text kept as ``message``
    (:func:`solver.contract.status.status_of`).
    """

    stage: ClassVar[Stage]

    @model_validator(mode="before")
    @classmethod
    def _status(cls, data: Any) -> Any:
        if not isinstance(data, dict) or data.get("status") is None:
            return data
        status, legacy = status_of(data["status"], cls.stage)
        data = {**data, "status": status.key}
        if legacy is not None and not data.get("message"):
            data["message"] = legacy
        return data


#: One sentence each on the two residual figures of a shooting solve (printed by ``armopt
#: solve`` and ``armopt reproduce``).
EMAX_LEGEND = (
    "E_max: eq. 58 on each stage's own trajectory, as in the paper's Table 1 (for shooting, "
    "on the flow: round-off of the terms of eq. 2 for a solution).",
    "relative residual: eq. 58 on the node jets alone over the size of the terms of eq. 2; "
    "near its interpolation floor the nodes fit as one solution, far above it they do not.",
)


class ParamOptStage(Reported):
    """Figures of the parameter optimization (sec. 2.2)."""

    stage: ClassVar[Stage] = Stage.PARAMOPT

    cost: Number = Field(description="Cost (eq. 1) of the optimal expansion.")
    emax: Number = Field(description="E_max (eq. 58) of the expansion.")
    quadrature_error: Number = Field(
        None,
        description="Error of the optimizer's cost quadrature: its difference from a composite "
        "Gauss-Legendre cost, plus that rule's own error estimate.",
    )
    order: int = Field(description="Expansion order N reached.")
    iterations: int
    seconds: float
    status: str = _status_field(Stage.PARAMOPT)
    message: str = Field("", description="What the status means, with the optimizer's words.")


class ShootingStage(Reported):
    """Figures of multiple shooting (eqs 40-46)."""

    stage: ClassVar[Stage] = Stage.SHOOTING

    cost: Number
    emax: Number = Field(
        description="E_max (eq. 58) on the shooting solution (the flow), the paper's Table 1 "
        "column: round-off of the terms of eq. 2."
    )
    defect: Number = Field(description="Largest continuity defect at the nodes.")
    boundary_residual: Number
    iterations: int
    seconds: float
    status: str = _status_field(Stage.SHOOTING)
    message: str = Field("", description="What the status means.")
    residual_history: list[Number] = Field(description="Newton residual per iteration.")
    emax_flow: Number = Field(None, description="Deprecated alias of emax (one release).")
    relative_residual: Number = Field(
        None,
        description="Flow-independent check: eq. 58 on the node jets (Hermite interpolation "
        "between the nodes, boundary values at the ends) over the magnitude of the terms of "
        "eq. 2; dimensionless.",
    )
    relative_residual_floor: Number = Field(
        None,
        description="The part of relative_residual that interpolating q^(2m) between the "
        "nodes alone gives; relative_residual near it is the representation's floor.",
    )
    integration_error: Number = Field(
        None, description="Estimated global integration error, max over the trajectory (rad)."
    )
    cost_error: Number = Field(None, description="Estimated integration error of the cost.")
    intervals: int | None = Field(None, description="Shooting intervals of the returned solution.")
    substeps: int | None = Field(None, description="DOP853 steps per interval.")
    refinements: list[dict[str, Any]] = Field(
        default_factory=list, description="Grids rejected as too coarse, with their errors."
    )


class IntegrationStage(Reported):
    """The control of the integration error of a converged shooting solution
    (:mod:`solver.method.integration_error`; its figures are ``integration_error``, ``cost_error``
    and
    ``refinements`` of :class:`ShootingStage`)."""

    stage: ClassVar[Stage] = Stage.INTEGRATION

    status: str = _status_field(Stage.INTEGRATION)
    message: str = Field("", description="What the status means, with the error reached.")


class Stages(Block):
    """The two stages of Fig. 1 (``shooting`` is null when disabled or not reached) and the
    integration-error control (absent unless shooting converged)."""

    paramopt: ParamOptStage
    shooting: ShootingStage | None = None
    integration: IntegrationStage | None = Field(None, exclude_if=_absent)


class Coefficients(Block):
    """The coefficient vectors of the returned trajectory (eqs 13, 18-19)."""

    basis: str = Field(description='"jacobi" (discrete) or "fourier" (rhythmic).')
    m: int
    order: int
    n: int
    signature: str = Field(
        description="solver.expansion.basis.signature: basis/m<m>/N<order>/n<n>/v1."
    )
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
    """m = 1 coefficients of a planar hand path (eqs 72-73): the paper's ``y(x)`` form
    (``abscissa`` x or y) or the chord frame (``frame: "chord"``, no abscissa); with
    ``frame``, ``start``, ``end``, ``length`` (``solver.expansion.handpath``)."""

    abscissa: str | None = None
    order: int
    coefficients: list[Number]


class ArmSnapshots(Block):
    """The arm at a few instants, for drawing it: the positions of its joints from the base
    to the hand (``Model.chain``), metres."""

    t: list[float]
    points: list[list[list[Number]]] = Field(description="Per instant, the joints' positions.")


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
    hand: list[list[Number]] | None = Field(None, exclude_if=_absent, description="Not for free.")
    speed: list[Number] | None = Field(None, exclude_if=_absent, description="Not for free.")
    curvature: list[Number] | None = Field(None, exclude_if=_absent, description="Planar only.")
    beta: Number = Field(None, exclude_if=_absent, description="Rhythmic planar movements.")
    gain: Number = Field(None, exclude_if=_absent, description="Rhythmic planar movements.")
    hand_path: HandPath | None = Field(None, exclude_if=_absent, description="Discrete planar.")
    hand_chord: HandPath | None = Field(
        None, exclude_if=_absent, description="Discrete planar: the chord frame."
    )
    terms: list[CostTerm] | None = Field(None, exclude_if=_absent, description="sum costs.")
    arm: ArmSnapshots | None = Field(
        None, exclude_if=_absent, description="Models with links to draw (not path, free)."
    )


class Legendre(Block):
    """Strengthened Legendre condition: d^2F/d(q^(m))^2 positive definite along the trajectory."""

    holds: bool
    min_eigenvalue: Number
    time: Number = Field(None, description="Where the smallest eigenvalue occurs (s).")


class ConjugatePoint(Block):
    """Jacobi condition: points conjugate to t = 0 in (0, T], counted with multiplicity."""

    found: bool
    time: Number = Field(None, description="The first conjugate point (s).")
    times: list[Number] = Field(
        default_factory=list, description="Every distinct conjugate point found (s), ascending."
    )
    multiplicities: list[int] = Field(default_factory=list, description="Multiplicity of each.")
    count: int = Field(0, description="Conjugate points counted with multiplicity.")


class Hessian(Block):
    """Smallest eigenvalue of the Hessian of eq. 23 at the projection of the solution."""

    min_eigenvalue: Number
    order: int | None


class Certificate(Reported):
    """Second-variation certificate of a converged solve (solver.method.certificate)."""

    stage: ClassVar[Stage] = Stage.CERTIFICATE

    verdict: str = Field(description='"minimum", "not_minimum" or "undetermined".')
    status: str | None = _status_field(Stage.CERTIFICATE, None)
    legendre: Legendre
    conjugate_point: ConjugatePoint
    hessian: Hessian
    message: str
    seconds: float = Field(0.0, description="Time the certificate took.")

    @model_validator(mode="after")
    def _status_is_verdict(self) -> Certificate:
        """``status`` is the verdict (documents written before it existed lack it)."""
        if self.status is None:
            self.status = self.verdict
        return self


class Redundancy(Reported):
    """The redundancy resolution of the final posture (sec. 2.7.1)."""

    stage: ClassVar[Stage] = Stage.REDUNDANCY

    alpha_star: float
    q_final: list[float]
    cost_vs_alpha: list[list[Number]]
    admissible_fraction: float
    evaluations: int
    status: str | None = _status_field(Stage.REDUNDANCY, None)
    message: str = Field("", description="What the status means.")


class StoredCoefficients(Block):
    """Coefficient vectors at a fixed order (``solver.pipeline.FEATURE_ORDER``)."""

    order: int
    values: list[list[Number]] = Field(description="One coefficient vector per coordinate.")


class Features(Block):
    """What similarity search stores of the result: the joint coefficients, and for a
    discrete planar movement the hand path's (paper's y(x) form and chord frame, one vector
    each), at the fixed feature order, whatever the output order (the leading ones are the
    output order's)."""

    joint: StoredCoefficients
    hand_path: StoredCoefficients | None = Field(
        None, exclude_if=_absent, description="Discrete planar: y(x) (eq. 72)."
    )
    hand_chord: StoredCoefficients | None = Field(
        None, exclude_if=_absent, description="Discrete planar: the chord frame."
    )


class ModelParameter(BaseModel):
    """One length or inertial parameter of a scaled model and where its value came from."""

    name: str
    value: float
    unit: str | None
    source: str = Field(
        description="de Leva (1996), Table 4 with the subject; 'given' (in the spec, e.g. "
        "measured from markers); or 'default' (the paper's table)."
    )


class ResultDocument(Reported):
    """The result of one solve (README, "Result JSON")."""

    stage: ClassVar[Stage] = Stage.SOLVE

    label: str
    success: bool
    status: str = _status_field(Stage.SOLVE)
    status_code: int = Field(
        description="The number of the status (solver.contract.status.Status)."
    )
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
    backend: Literal["numba", "dual"] | None = Field(
        None,
        exclude_if=_absent,
        description="How F's derivatives were evaluated: the compiled numba kernels, or Dual "
        "numbers (a Lagrangian's first solve, while its kernels compile in the background).",
    )
    certificate: Certificate | None = Field(
        None, description="Second-variation certificate; null unless shooting converged accurately."
    )
    analysis: Analysis | None = Field(None, exclude_if=_absent)
    redundancy: Redundancy | None = Field(None, exclude_if=_absent)
    features: Features | None = Field(None, exclude_if=_absent)
    model_parameters: list[ModelParameter] | None = Field(
        None,
        exclude_if=_absent,
        description="With a model's anthropometry: every parameter used and its source.",
    )

    @classmethod
    def of(cls, document: ResultDocument | dict[str, Any]) -> ResultDocument:
        """``document`` as a :class:`ResultDocument` (a stored or written dict is validated)."""
        return document if isinstance(document, cls) else cls.model_validate(document)
