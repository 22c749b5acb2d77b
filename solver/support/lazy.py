"""SymPy imported on first use: ``import solver`` and a solve from the derivation cache
(:mod:`solver.derivation.cache`) never import it (a third of a second of a cold start).

The modules that build expressions import ``sympy`` from here at run time and the real
module for type checking::

    if TYPE_CHECKING:
        import sympy as sp
    else:
        from solver.support.lazy import sympy as sp
"""

from __future__ import annotations

import importlib
import types
from typing import Any

__all__ = ["LazyModule", "sympy"]


class LazyModule(types.ModuleType):
    """A module imported on its first attribute access; its namespace is then copied in,
    so later accesses are plain attribute lookups."""

    def __getattr__(self, name: str) -> Any:
        module = importlib.import_module(self.__name__)
        self.__dict__.update(module.__dict__)
        return getattr(module, name)


sympy = LazyModule("sympy")
