"""The catalog resource: ``GET /v1/catalog``, what the solver offers (solver.catalog)."""

from __future__ import annotations

from functools import lru_cache

from fastapi import APIRouter

from solver.catalog import Catalog, catalog

__all__ = ["router"]

router = APIRouter(tags=["catalog"])


@lru_cache(maxsize=1)
def _catalog() -> Catalog:
    return catalog()


@router.get("/catalog", response_model=Catalog, summary="Models, costs, bases and limits")
def get_catalog() -> Catalog:
    """Models (coordinates, parameters with defaults and units, costs), costs (the models they
    apply to, their parameters), bases and the limits: what a spec may ask for."""
    return _catalog()
