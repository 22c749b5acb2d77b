"""What the solver offers, as data: models, costs, bases and limits (``GET /v1/catalog``).

Built from the registries (:data:`solver.formulation.models.MODELS`,
:data:`solver.formulation.costs.COSTS`,
:data:`solver.expansion.basis.BASES`) and the spec classes, so that a client (the dashboard) builds
its forms, labels and coordinate names from it instead of keeping its own tables. Keys
may be added, never renamed.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from solver.contract.spec import LIMITS
from solver.contract.status import MESSAGES, Status
from solver.expansion.basis import BASES
from solver.formulation.costs import COSTS, conditions, expression_symbols
from solver.formulation.models import MODELS
from solver.formulation.models.base import Parameter, parameters_of

__all__ = [
    "Catalog",
    "ModelInfo",
    "CostInfo",
    "BasisInfo",
    "ParameterInfo",
    "StatusInfo",
    "catalog",
]


class ParameterInfo(BaseModel):
    """One parameter of a model or cost spec."""

    name: str
    default: Any = Field(description="The value used when the spec omits the parameter.")
    unit: str | None = Field(description="SI unit, or null for dimensionless/choice values.")
    description: str
    choices: list[Any] | None = Field(None, description="The allowed values of a choice.")


class ModelInfo(BaseModel):
    """A mechanical model (``model.type`` of a spec)."""

    type: str
    title: str
    coordinates: list[str] = Field(description="Coordinate names of the default model.")
    coordinate_units: list[str]
    hand: list[str] = Field(description="Names of the hand coordinates.")
    parameters: list[ParameterInfo]
    costs: list[str] = Field(description="Cost types defined for this model.")
    cost_conditions: dict[str, str] = Field(
        default_factory=dict,
        description="Per cost type, the condition under which it applies, where it does not "
        "apply to every spec of this model (e.g. msd on a planar arm of 2 links only).",
    )
    boundary: list[str] = Field(description="Boundary types this model is used with.")
    capabilities: list[str] = Field(
        default_factory=list,
        description="What the model has that costs require: hand, dynamics, torques, path.",
    )


class CostInfo(BaseModel):
    """A performance index (``cost.type`` of a spec)."""

    model_config = ConfigDict(extra="allow")

    type: str
    title: str
    models: list[str] = Field(description="Model types the cost is defined for.")
    conditions: dict[str, str] = Field(
        default_factory=dict,
        description="Per model type, the condition under which the cost applies, where it "
        "does not apply to every spec of the model.",
    )
    parameters: list[ParameterInfo]
    requires: list[str] = Field(
        default_factory=list,
        description="The model capabilities the cost needs; it applies to the models that "
        "have them all.",
    )
    symbols: dict[str, list[str]] | None = Field(
        None,
        description="Per model, the symbols a user expression may use (expression costs).",
        exclude_if=lambda value: value is None,
    )


class BasisInfo(BaseModel):
    """An expansion basis of the parameter optimization (sec. 2.1)."""

    type: str
    boundary: list[str] = Field(description="Boundary types the basis expands.")


class StatusInfo(BaseModel):
    """A status a stage reports (:class:`solver.contract.status.Status`) and what it means."""

    status: str = Field(description="The key in the result JSON, e.g. max_iterations.")
    code: int = Field(description="Its number (the result's status_code).")
    messages: dict[str, str] = Field(
        description="Per stage reporting it (solve, paramopt, shooting, integration, "
        "certificate, redundancy), the message (solver.contract.status.MESSAGES)."
    )


class Catalog(BaseModel):
    """Everything a client needs to build a problem spec and to read its result."""

    models: list[ModelInfo]
    costs: list[CostInfo]
    bases: list[BasisInfo]
    limits: dict[str, int | float] = Field(
        description="Hard limits on the sizes a spec may ask for."
    )
    statuses: list[StatusInfo] = Field(
        default_factory=list, description="The one table of statuses and their messages."
    )


def _cost_parameters(name: str) -> tuple[list[Parameter], dict[str, str]]:
    """A cost's parameters with the descriptions and units its spec fields carry."""
    spec = COSTS[name].spec
    fields = spec.model_fields
    descriptions = {k: f.description or "" for k, f in fields.items()}
    units = {
        k: str(f.json_schema_extra["unit"])
        for k, f in fields.items()
        if isinstance(f.json_schema_extra, dict) and "unit" in f.json_schema_extra
    }
    return parameters_of(spec, descriptions), units


def _info(parameters: list[Parameter], units: dict[str, str] | None = None) -> list[ParameterInfo]:
    units = units or {}
    return [
        ParameterInfo(
            name=p.name,
            default=p.default,
            unit=units.get(p.name, p.unit),
            description=p.description,
            choices=p.choices,
        )
        for p in parameters
    ]


def catalog() -> Catalog:
    """The catalog of the registries (see the module docstring)."""
    models = []
    for name, model in MODELS.items():
        spec = model.default()
        models.append(
            ModelInfo(
                type=name,
                title=model.title,
                coordinates=list(model.coordinates(spec)),
                coordinate_units=list(model.coordinate_units(spec)),
                hand=list(model.hand_names),
                parameters=_info(model.parameters()),
                costs=[c for c, entry in COSTS.items() if name in entry.models],
                cost_conditions={c: conditions(c)[name] for c in COSTS if name in conditions(c)},
                boundary=list(model.boundary),
                capabilities=sorted(model.capabilities),
            )
        )
    costs = []
    for name, entry in COSTS.items():
        costs.append(
            CostInfo(
                type=name,
                title=entry.title,
                models=[m for m in MODELS if m in entry.models],
                conditions=conditions(name),
                parameters=_info(*_cost_parameters(name)),
                requires=sorted(entry.requires),
                symbols=(
                    {m: expression_symbols(m) for m in MODELS if m in entry.models}
                    if name == "expression"
                    else None
                ),
            )
        )
    bases = [BasisInfo(type=name, boundary=list(cls.boundary)) for name, cls in BASES.items()]
    statuses = [
        StatusInfo(
            status=status.key,
            code=int(status),
            messages={
                stage.value: table[status] for stage, table in MESSAGES.items() if status in table
            },
        )
        for status in Status
    ]
    return Catalog(models=models, costs=costs, bases=bases, limits=dict(LIMITS), statuses=statuses)
