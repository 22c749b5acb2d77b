"""Mechanical models of the paper and beyond, and their registry :data:`MODELS`.

Each model is one module holding its formulas and one :class:`~solver.formulation.models.base.Model`
object (``MODEL``); adding a model is a new module plus its :func:`register_model` call (below
for the built-in ones; from any module for others, docs/extending.md).
"""

from typing import Any

from solver.contract.spec import MODEL_SPECS
from solver.contract.unions import TypedSpec, tag_of
from solver.formulation.models import arm4, free, paths, planar, planar2
from solver.formulation.models.base import CAPABILITIES, Model, NotDefined, Parameter

__all__ = ["MODELS", "CAPABILITIES", "Model", "NotDefined", "Parameter", "register_model"]

#: Models by the spec's ``model.type``, in catalog order.
MODELS: dict[str, Model[Any]] = {}


def register_model(model: Model[Any]) -> Model[Any]:
    """Add a model to :data:`MODELS` and its spec class to the spec's ``model`` union
    (:data:`solver.contract.spec.MODEL_SPECS`), so that specs of it validate, its costs
    follow from its capabilities and the catalog lists it.

    Raises
    ------
    ValueError
        Another model has the same ``type``, or its spec class's ``type`` differs.
    TypeError
        The spec class is not a :class:`~solver.contract.unions.TypedSpec`.
    """
    if MODELS.get(model.type, model) is not model:
        raise ValueError(f"a model of type {model.type!r} is registered already")
    if not issubclass(model.spec, TypedSpec):
        raise TypeError(f"the spec class of model {model.type!r} must be a TypedSpec")
    if tag_of(model.spec) != model.type:
        raise ValueError(f"the spec class of model {model.type!r} has another type")
    MODEL_SPECS.register(model.spec)
    MODELS[model.type] = model
    return model


for _model in (planar2.MODEL, arm4.MODEL, paths.MODEL, planar.MODEL, free.MODEL):
    register_model(_model)
