"""Mechanical models of the paper and beyond, and their registry :data:`MODELS`.

Each model is one module holding its formulas and one :class:`~solver.formulation.models.base.Model`
object (``MODEL``); adding a model is a new module plus its line below.
"""

from solver.formulation.models import arm4, free, paths, planar, planar2
from solver.formulation.models.base import Model, NotDefined, Parameter

__all__ = ["MODELS", "Model", "NotDefined", "Parameter"]

#: Models by the spec's ``model.type``.
MODELS: dict[str, Model] = {
    m.type: m for m in (planar2.MODEL, arm4.MODEL, paths.MODEL, planar.MODEL, free.MODEL)
}
