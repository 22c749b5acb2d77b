"""The JSON problem spec (docs/design.md section 3), validated by pydantic.

The same spec is read by ``armopt solve`` and by ``POST /v1/jobs``. Unknown fields are
rejected and every number is range-checked, so that a bad spec fails at the boundary with
the field named, never inside the solver.

Example
-------
>>> spec = ProblemSpec.model_validate({
...     "model": {"type": "planar2", "l1": 0.30, "l2": 0.32},
...     "cost": {"type": "msd", "m": 3},
...     "duration": 1.0,
...     "boundary": {"type": "discrete",
...                  "start": {"q": [0.0, 0.5235987755982988]},
...                  "end": {"q": [2.0943951023931953, 1.0471975511965976]}}})
>>> spec.cost.m
3
"""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from solver.contract.expression import MAX_LENGTH, RESERVED, ExpressionError, jet_names, parse
from solver.contract.unions import SpecUnion, TypedSpec
from solver.contract.unions import Strict as _Strict

__all__ = [
    "AnthropometrySpec",
    "ProblemSpec",
    "ValidatedSpec",
    "PlanarSpec",
    "LinkSpec",
    "ModelSpec",
    "CostSpec",
    "MODEL_SPECS",
    "COST_SPECS",
    "TERM_COST_SPECS",
    "SolverOptions",
    "OutputOptions",
    "canonical_json",
    "spec_hash",
    "LIMITS",
]

#: Hard limits on the sizes a spec may ask for (service and CLI alike).
LIMITS: dict[str, int] = {
    "order_max": 80,
    "intervals": 400,
    "coordinates": 8,
    "duration": 100,
    "samples": 20001,
    "msd_m": 6,
    "sum_terms": 8,
    "substeps": 16,
}

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Length = Annotated[float, Field(gt=0, le=5.0, allow_inf_nan=False, description="metres")]
Mass = Annotated[float, Field(gt=0, le=100.0, allow_inf_nan=False, description="kg")]
Inertia = Annotated[float, Field(gt=0, le=10.0, allow_inf_nan=False, description="kg m^2")]
Angle = Annotated[float, Field(ge=-100.0, le=100.0, allow_inf_nan=False, description="rad")]
Vector = Annotated[list[Finite], Field(min_length=1, max_length=LIMITS["coordinates"])]


def _unit(unit: str) -> dict[str, Any]:
    """Field keywords recording a parameter's unit (read by the catalog, shown in OpenAPI)."""
    return {"json_schema_extra": {"unit": unit}}


# --- models ---------------------------------------------------------------------------


class AnthropometrySpec(_Strict):
    """The subject an arm is scaled to: segment masses, centres of mass and moments of
    inertia (and lengths not given) from de Leva's (1996) table
    (:mod:`solver.formulation.anthropometry`)."""

    mass: Annotated[float, Field(gt=0, le=300, allow_inf_nan=False, description="kg")]
    height: Annotated[float, Field(ge=0.5, le=2.5, allow_inf_nan=False, description="metres")]
    sex: Literal["female", "male"]


#: The subject a planar2 or arm4 spec is scaled to; parameters given in the spec (lengths
#: measured from markers) take precedence over the table's.
Anthropometry = Annotated[
    AnthropometrySpec | None,
    Field(description="{mass (kg), height (m), sex}: parameters not given from de Leva 1996"),
]


class Planar2Spec(TypedSpec):
    """Two-link planar arm (Fig. 5). Defaults: Table 2 (Nakano et al. 1999)."""

    type: Literal["planar2"]
    l1: Length = 0.345
    l2: Length = 0.30
    m1: Mass = 1.50
    m2: Mass = 1.11
    r1: Length = 0.11
    r2: Length = 0.17
    I1: Inertia = 0.029
    I2: Inertia = 0.047
    anthropometry: Anthropometry = None


class Arm4Spec(TypedSpec):
    """Four-DOF arm (Fig. 14, eqs 87-95). Defaults: Table 6."""

    type: Literal["arm4"]
    l1: Length = 0.30
    l2: Length = 0.32
    m1: Mass = 2.185
    m2: Mass = 1.64
    r1: Length = 0.15
    r2: Length = 0.16
    I1x: Inertia = 0.0983
    I1z: Inertia = 0.0164
    I2x: Inertia = 0.0840
    I2z: Inertia = 0.0140
    anthropometry: Anthropometry = None


class PathSpec(TypedSpec):
    """Hand constrained to a planar shape, one coordinate: the rotation angle phi.

    ``ellipse``: semi-major axis ``a`` and squared eccentricity ``eps = 1 - b^2/a^2``
    (eqs 76-79); ``cloverleaf``: size ``a`` (eqs 85-86).
    """

    type: Literal["path"]
    shape: Literal["ellipse", "cloverleaf"]
    a: Length = 0.15
    eps: Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)] = 0.0

    @model_validator(mode="after")
    def _eps_only_for_ellipse(self) -> PathSpec:
        if self.shape == "cloverleaf" and self.eps != 0.0:
            raise ValueError("eps applies to the ellipse only")
        return self


class LinkSpec(_Strict):
    """One link of the planar n-link arm: length ``l``, mass ``m``, distance ``r`` from its
    proximal joint to its centre of mass, moment of inertia ``I`` about that centre."""

    l: Length  # noqa: E741 (the paper's symbol)
    m: Mass
    r: Length
    I: Inertia  # noqa: E741 (the paper's symbol)


class PlanarSpec(TypedSpec):
    """Planar arm of 2-4 links (solver.formulation.models.planar); default: the two links of Table
    2."""

    type: Literal["planar"]
    links: Annotated[list[LinkSpec], Field(min_length=2, max_length=4)] = [
        LinkSpec(l=0.345, m=1.50, r=0.11, I=0.029),
        LinkSpec(l=0.30, m=1.11, r=0.17, I=0.047),
    ]


CoordinateName = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_]{0,31}$")]


class FreeSpec(TypedSpec):
    """Abstract coordinates without kinematics or dynamics, for expression costs.

    ``names`` (optional, one per coordinate) label the coordinates and may be used in the
    Lagrangian besides ``q1 .. qn`` (with the same derivative prefixes: ``ds``, ``dds``,
    ``d3s``). Boundary values are given by ``q`` (and derivatives) only.
    """

    type: Literal["free"]
    coordinates: Annotated[int, Field(ge=1, le=LIMITS["coordinates"], description="n")] = 1
    names: list[CoordinateName] | None = None

    @model_validator(mode="after")
    def _names(self) -> FreeSpec:
        if self.names is None:
            return self
        if len(self.names) != self.coordinates:
            raise ValueError(f"names: give one name per coordinate ({self.coordinates})")
        seen = {name: "a reserved name" for name in RESERVED}
        for base in [f"q{i + 1}" for i in range(self.coordinates)] + self.names:
            for name in jet_names(base, LIMITS["msd_m"]):
                if name in seen:
                    raise ValueError(f"names: {name!r} (from {base!r}) clashes with {seen[name]}")
                seen[name] = f"{base!r}"
        return self


#: The spec classes of the models by ``model.type``; a model registered with
#: :func:`solver.formulation.models.register_model` adds its own.
MODEL_SPECS = SpecUnion("model")
for _cls in (Planar2Spec, Arm4Spec, PathSpec, PlanarSpec, FreeSpec):
    MODEL_SPECS.register(_cls)
#: A problem's ``model``: one of :data:`MODEL_SPECS`.
ModelSpec = Annotated[TypedSpec, MODEL_SPECS]


# --- costs ----------------------------------------------------------------------------


class MsdSpec(TypedSpec):
    """Mean-squared m-th derivative of the hand (eq. 47); m = 3 is minimum jerk."""

    type: Literal["msd"]
    m: Annotated[
        int, Field(ge=1, le=LIMITS["msd_m"], description="derivative order (3: minimum jerk)")
    ] = 3


class Viscosity(_Strict):
    """Joint viscosity matrix B (eq. 64), kg m^2/s."""

    b11: Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)]
    b12: Annotated[float, Field(ge=-100, le=100, allow_inf_nan=False)]
    b22: Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)]


#: The joint viscosity of the commanded torques (eq. 60): of ``mctc`` and of the torque
#: symbols of an ``expression``.
JointViscosity = Annotated[
    Viscosity | None,
    Field(
        description="joint viscosity {b11, b12, b22}; default by plane (eqs 70-71)",
        **_unit("kg m^2/s"),
    ),
]
#: The gravitational acceleration of the commanded torques in the vertical plane.
Gravity = Annotated[
    float,
    Field(
        ge=0,
        le=100,
        allow_inf_nan=False,
        description="gravitational acceleration (vertical plane)",
        **_unit("m/s^2"),
    ),
]


class MctcSpec(TypedSpec):
    """Minimum commanded torque change (eq. 59); viscosity defaults eqs 70-71."""

    type: Literal["mctc"]
    plane: Annotated[
        Literal["horizontal", "vertical"],
        Field(description="horizontal or vertical (gravity along -y; -z on arm4)"),
    ] = "horizontal"
    viscosity: JointViscosity = None
    g: Gravity = 9.81


class PathJerkSpec(TypedSpec):
    """Squared jerk of the hand along a path model (eqs 75, 80)."""

    type: Literal["path_jerk"]


class GeodesicSpec(TypedSpec):
    """Kinetic-energy geodesic (eq. 97) plus ``gravity_weight`` times potential (eq. 103)."""

    type: Literal["geodesic"]
    gravity_weight: Annotated[
        float,
        Field(
            ge=0.0,
            le=1.0,
            allow_inf_nan=False,
            description="weight of the potential energy (eq. 103)",
        ),
    ] = 0.0
    g: Annotated[
        float,
        Field(
            ge=0,
            le=100,
            allow_inf_nan=False,
            description="gravitational acceleration",
            **_unit("m/s^2"),
        ),
    ] = 9.81


class ExpressionSpec(TypedSpec):
    """A Lagrangian ``F`` written by the user (README, "Your own cost").

    The text is parsed by a whitelist over the Python AST (:mod:`solver.contract.expression`), never
    evaluated. Symbols: ``q1 .. qn`` and derivatives ``dq1, ddq1, d3q1, ..`` up to ``m``,
    ``t``, ``pi``; the hand ``x, y`` (``z``) and its derivatives on models with a hand; the
    torques ``tau1, tau2`` of eq. 60 (``tau1 .. tau4`` of the Lagrangian on arm4) and their
    derivatives (up to ``m - 2``) on the models ``mctc`` applies to, exactly as ``mctc``
    with the same ``plane``, ``viscosity`` (default eq. 70 or 71) and ``g`` (vertical
    plane) defines them.
    Functions ``sin cos tan exp log sqrt tanh``; operators ``+ - * / **`` with numeric
    exponents ``|p| <= 12``; at most 2000 characters, nesting depth 50. ``F`` must contain
    an ``m``-th derivative, be quadratic in them with a positive-definite Hessian (checked
    at sampled jets); otherwise 422 naming ``cost.lagrangian``, the token and its position.
    """

    type: Literal["expression"]
    lagrangian: Annotated[
        str, Field(min_length=1, max_length=MAX_LENGTH, description="F, e.g. d3q1**2 + d3q2**2")
    ]
    m: Annotated[int, Field(ge=1, le=LIMITS["msd_m"], description="highest derivative in F")]
    plane: Annotated[
        Literal["horizontal", "vertical"], Field(description="plane of tau1, tau2, .. (as mctc)")
    ] = "horizontal"
    viscosity: JointViscosity = None
    g: Gravity = 9.81

    @field_validator("lagrangian")
    @classmethod
    def _whitelisted(cls, text: str) -> str:
        try:
            parse(text)
        except ExpressionError as exc:
            raise ValueError(exc.detail) from None
        return text


#: The spec classes of the costs by ``cost.type``, in catalog order; a cost registered with
#: :func:`solver.formulation.costs.register_cost` adds its own.
COST_SPECS = SpecUnion("cost")
for _cost in (MsdSpec, PathJerkSpec, MctcSpec, GeodesicSpec, ExpressionSpec):
    COST_SPECS.register(_cost)
#: The costs a term of a sum may be: every cost but the sum itself.
TERM_COST_SPECS = SpecUnion("cost term", parent=COST_SPECS, exclude=("sum",))
TermCostSpec = Annotated[TypedSpec, TERM_COST_SPECS]


class TermSpec(_Strict):
    """One term ``w_k F_k`` of a weighted sum of costs."""

    weight: Annotated[
        float, Field(ge=0.0, le=1e6, allow_inf_nan=False, description="w_k >= 0, dimensionless")
    ]
    cost: TermCostSpec


class SumSpec(TypedSpec):
    """Weighted sum of costs, ``F = sum_k w_k F_k`` (the integrand of eq. 1).

    The order ``m`` is the highest order of the terms; the terms of that order must have a
    positive total weight (their weighted Hessian in ``q^(m)`` must be positive definite),
    lower-order terms are added as they are. Why: the Euler-Lagrange equations (eq. 2, order
    2m) are solved for ``q^(2m)`` with that Hessian (eq. 24), lower-order terms do not enter
    it, and the boundary fixes ``q .. q^(m-1)`` (eq. 3) whatever the terms. Nested sums are
    not allowed (write one sum). ``analysis.terms`` gives each term's value on the solution.
    """

    type: Literal["sum"]
    terms: Annotated[
        list[TermSpec],
        Field(min_length=1, max_length=LIMITS["sum_terms"], description="[{weight, cost}]"),
    ]

    @model_validator(mode="after")
    def _some_weight(self) -> SumSpec:
        if not any(term.weight > 0 for term in self.terms):
            raise ValueError("at least one term needs a weight > 0")
        return self


COST_SPECS.register(SumSpec)
#: A problem's ``cost``: one of :data:`COST_SPECS`.
CostSpec = Annotated[TypedSpec, COST_SPECS]


# --- boundary -------------------------------------------------------------------------


class EndpointSpec(_Strict):
    """One end of a movement: joint values ``q`` (and derivatives) or a hand position.

    ``dq``, ``ddq``, ``dddq`` are the first three time derivatives (rad/s, rad/s^2, ...),
    zero when omitted; further derivatives are zero.
    """

    q: Vector | None = None
    dq: Vector | None = None
    ddq: Vector | None = None
    dddq: Vector | None = None
    hand: Annotated[list[Finite], Field(min_length=2, max_length=3)] | None = None

    @model_validator(mode="after")
    def _one_of(self) -> EndpointSpec:
        if (self.q is None) == (self.hand is None):
            raise ValueError("give exactly one of 'q' (joint values) or 'hand' (hand position)")
        if self.hand is not None and any(v is not None for v in (self.dq, self.ddq, self.dddq)):
            raise ValueError("derivatives can only be given with 'q'; a hand target is at rest")
        lengths = {len(v) for v in (self.q, self.dq, self.ddq, self.dddq) if v is not None}
        if len(lengths) > 1:
            raise ValueError("q, dq, ddq, dddq must have the same length")
        return self


class RedundancySpec(_Strict):
    """Redundancy resolution at a hand target of the 4-DOF arm (sec. 2.7.1).

    The humeral-rotation limits zeta_ext, zeta_int (eq. 114) are constants here (the paper's
    experimental functions of Wang et al. 1998 are not given); defaults -pi/2 and +pi/2.
    """

    alpha_points: Annotated[int, Field(ge=4, le=720)] = 36
    refine: Annotated[int, Field(ge=0, le=10)] = 3
    zeta_ext: Angle = -1.5707963267948966
    zeta_int: Angle = 1.5707963267948966


class DiscreteBoundarySpec(_Strict):
    """Point-to-point boundary conditions (eq. 3)."""

    type: Literal["discrete"]
    start: EndpointSpec
    end: EndpointSpec
    redundancy: RedundancySpec | None = None


class RhythmicBoundarySpec(_Strict):
    """``q(0) = start.q``, ``q(T) = end.q``, periodic derivatives (eq. 4)."""

    type: Literal["rhythmic"]
    start: EndpointSpec
    end: EndpointSpec


class PeriodicBoundarySpec(_Strict):
    """Closed periodic movement: rhythmic with ``end = start``."""

    type: Literal["periodic"]
    start: EndpointSpec


BoundarySpec = Annotated[
    DiscreteBoundarySpec | RhythmicBoundarySpec | PeriodicBoundarySpec,
    Field(discriminator="type"),
]


# --- options --------------------------------------------------------------------------


class SolverOptions(_Strict):
    """Knobs of the hybrid method (Fig. 1). All have defaults that work for the paper's cases.

    ``paramopt`` chooses the minimizer of eq. 23: ``newton`` (the default: damped Newton
    with the exact Hessian over doubling orders N <= ``order_max``, stopped when the
    coefficients have converged) or ``bfgs`` (the paper's quasi-Newton at every order
    0, ``order_step``, ..., ``order_max``); ``bfgs_max_iter`` limits the iterations of
    either per order. ``basis`` names the expansion basis of the parameter optimization (a
    key of :data:`solver.expansion.basis.BASES` that expands the boundary type); omitted,
    the registered default for the boundary type (Jacobi for discrete movements, Fourier for
    rhythmic ones), and omitted from the spec's JSON.
    """

    order_max: Annotated[int, Field(ge=1, le=LIMITS["order_max"])] = 20
    order_step: Annotated[int, Field(ge=1, le=LIMITS["order_max"])] = 1
    intervals: Annotated[int, Field(ge=2, le=LIMITS["intervals"])] = 100
    substeps: Annotated[int, Field(ge=1, le=LIMITS["substeps"])] = 1
    tol: Annotated[float, Field(ge=1e-15, le=1e-2)] = 1e-10
    newton_max_iter: Annotated[int, Field(ge=1, le=200)] = 30
    paramopt: Literal["newton", "bfgs"] = "newton"
    bfgs_max_iter: Annotated[int, Field(ge=1, le=100000)] = 2000
    quadrature_points: Annotated[int, Field(ge=16, le=4000)] | None = None
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    shooting: bool = True
    time_limit: Annotated[float, Field(gt=0, le=86400)] | None = None
    basis: Annotated[
        str | None,
        Field(
            pattern=r"^[a-z][a-z0-9_]{0,31}$",
            description="expansion basis by name (default: the boundary type's)",
            exclude_if=lambda value: value is None,
        ),
    ] = None


class OutputOptions(_Strict):
    """What the result carries: ``samples`` trajectory points on [0, T] (both ends
    included) and the projection ``order`` of the coefficient vectors."""

    samples: Annotated[int, Field(ge=2, le=LIMITS["samples"])] = 101
    order: Annotated[int, Field(ge=0, le=LIMITS["order_max"])] = 10


class ProblemSpec(_Strict):
    """A complete problem: model, cost, duration, boundary conditions, options."""

    label: Annotated[str, Field(max_length=200)] = ""
    model: ModelSpec
    cost: CostSpec
    duration: Annotated[float, Field(gt=0, le=LIMITS["duration"], allow_inf_nan=False)] = 1.0
    boundary: BoundarySpec
    solver: SolverOptions = SolverOptions()
    output: OutputOptions = OutputOptions()

    @classmethod
    def of(cls, spec: ProblemSpec | dict[str, Any]) -> ProblemSpec:
        """``spec`` as a :class:`ProblemSpec`: a dict is validated against the schema, a
        ``ProblemSpec`` (or an instance of a subclass) is returned as it is."""
        return spec if isinstance(spec, ProblemSpec) else cls.model_validate(spec)

    def problem_fields(self) -> dict[str, Any]:
        """The values of the :class:`ProblemSpec` fields (a subclass's own fields, such as a
        submission's options, left out), as validated objects."""
        return {name: getattr(self, name) for name in ProblemSpec.model_fields}


class ValidatedSpec(ProblemSpec):
    """A problem spec that :func:`solver.pipeline.validate_spec` accepted.

    A spec is validated once: ``validate_spec`` returns this type (its checks beyond the
    schema done), and :func:`solver.pipeline.solve_spec` solves it without checking it
    again. :meth:`stored` reads the JSON of one back (a job's spec, stored after
    ``validate_spec`` at submission): parsed against the schema, not checked again.
    """

    @classmethod
    def accepted(cls, spec: ProblemSpec) -> ValidatedSpec:
        """``spec`` (already validated against the schema) as checked; for ``validate_spec``."""
        fields_set = spec.model_fields_set & set(ProblemSpec.model_fields)
        return cls.model_construct(_fields_set=fields_set, **spec.problem_fields())

    @classmethod
    def stored(cls, data: dict[str, Any]) -> ValidatedSpec:
        """The spec of JSON that ``validate_spec`` accepted before (``model_dump(mode="json")``
        of a :class:`ValidatedSpec`); raises ``pydantic.ValidationError`` if it no longer
        matches the schema."""
        return cls.model_validate(data)


def canonical_json(spec: ProblemSpec | dict[str, Any]) -> str:
    """Canonical JSON of a spec: defaults filled in, keys sorted, no whitespace.

    Two specs that mean the same problem have the same canonical JSON; the ``label``
    is excluded, since it names a problem rather than defining it.
    """
    if not isinstance(spec, ProblemSpec):
        spec = ProblemSpec.model_validate(spec)
    data = spec.model_dump(mode="json", exclude={"label"})
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def spec_hash(spec: ProblemSpec | dict[str, Any], version: str) -> str:
    """SHA-256 of the canonical JSON and the solver version (for result reuse)."""
    text = canonical_json(spec) + "\n" + version
    return hashlib.sha256(text.encode()).hexdigest()
