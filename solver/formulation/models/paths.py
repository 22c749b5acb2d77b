"""Planar shapes traced by the hand (sec. 2.6): ellipse (eqs 76-79), cloverleaf (eqs 85-86).

The hand position is given in the shape-centred frame ``x' = (x', y')`` as a function of
the rotation angle ``phi``, the single generalized coordinate of the path model. The
squared-jerk cost is invariant under the rigid transformation to the shoulder frame
(eqs 74, 77), so the shape frame is all the solver needs. Lengths in metres, angles in
radians.

References
----------
Biess A, Nagurka M, Flash T (2006) Simulating discrete and rhythmic multi-joint human arm
movements by optimization of nonlinear performance indices. Biological Cybernetics
94:373-391.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from solver.contract.spec import PathSpec
from solver.formulation.models.base import Model

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = [
    "ellipse",
    "ellipse_expr",
    "cloverleaf",
    "cloverleaf_expr",
    "hand_position",
    "hand_position_expr",
    "PathModel",
    "MODEL",
]


def _ellipse(phi: Any, a: float, eps: float, lib: ModuleType) -> list[Any]:
    b = a * float(np.sqrt(1.0 - eps))
    return [a * lib.cos(phi), b * lib.sin(phi)]


def _cloverleaf(phi: Any, a: float, lib: ModuleType) -> list[Any]:
    return [
        a / 2 * (lib.cos(3 * phi) - lib.cos(phi)),
        a / 2 * (lib.sin(3 * phi) + lib.sin(phi)),
    ]


_SHAPES: dict[str, Callable[[Any, PathSpec, ModuleType], list[Any]]] = {
    "ellipse": lambda phi, s, lib: _ellipse(phi, s.a, s.eps, lib),
    "cloverleaf": lambda phi, s, lib: _cloverleaf(phi, s.a, lib),
}


def ellipse(phi: ArrayLike, a: float, eps: float) -> np.ndarray:
    """Point of the ellipse ``x' = a cos phi``, ``y' = b sin phi`` (eqs 78-79).

    Parameters
    ----------
    phi : array_like, shape (...)
        Rotation angle in radians.
    a : float
        Semi-major axis in metres.
    eps : float
        Squared eccentricity ``1 - b^2/a^2`` in ``[0, 1)``, so ``b = a sqrt(1 - eps)``.

    Returns
    -------
    ndarray, shape (2, ...)
        ``(x', y')`` in metres; it satisfies the constraint of eq. 76.
    """
    return np.stack(_ellipse(np.asarray(phi, dtype=float), a, eps, np))


def ellipse_expr(phi: sp.Expr, a: float, eps: float) -> list[sp.Expr]:
    """Symbolic ``[x', y']`` of the ellipse, see :func:`ellipse`."""
    return _ellipse(phi, a, eps, sp)


def cloverleaf(phi: ArrayLike, a: float) -> np.ndarray:
    """Point of the cloverleaf (eqs 85-86).

    Parameters
    ----------
    phi : array_like, shape (...)
        Rotation angle in radians.
    a : float
        Size of the leaf in metres.

    Returns
    -------
    ndarray, shape (2, ...)
        ``x' = a/2 (cos 3phi - cos phi)``, ``y' = a/2 (sin 3phi + sin phi)`` in metres.
    """
    return np.stack(_cloverleaf(np.asarray(phi, dtype=float), a, np))


def cloverleaf_expr(phi: sp.Expr, a: float) -> list[sp.Expr]:
    """Symbolic ``[x', y']`` of the cloverleaf, see :func:`cloverleaf`."""
    return _cloverleaf(phi, a, sp)


def hand_position(spec: PathSpec, phi: ArrayLike) -> np.ndarray:
    """Hand position on the shape of a path spec, in the shape frame.

    Parameters
    ----------
    spec : PathSpec
        Shape (``ellipse`` with ``a``, ``eps``; ``cloverleaf`` with ``a``).
    phi : array_like, shape (...)
        Rotation angle in radians.

    Returns
    -------
    ndarray, shape (2, ...)
        ``(x', y')`` in metres.
    """
    return np.stack(_SHAPES[spec.shape](np.asarray(phi, dtype=float), spec, np))


def hand_position_expr(spec: PathSpec, phi: sp.Expr) -> list[sp.Expr]:
    """Symbolic hand position ``[x', y']`` on the shape of a path spec."""
    return _SHAPES[spec.shape](phi, spec, sp)


# --- the model registry's entry ----------------------------------------------------------


class PathModel(Model[PathSpec]):
    """The hand on a planar shape as a :class:`~solver.formulation.models.base.Model` (one
    coordinate)."""

    type = "path"
    title = "hand along a planar path (ellipse or cloverleaf)"
    spec = PathSpec
    hand_names = ("x'", "y'")
    provides = frozenset({"path"})
    descriptions = {
        "shape": "ellipse or cloverleaf",
        "a": "ellipse semi-major axis, or cloverleaf size",
        "eps": "squared eccentricity 1 - b^2/a^2 of the ellipse",
    }

    def default(self) -> PathSpec:
        return PathSpec(type="path", shape="ellipse")

    def coordinates(self, spec: PathSpec) -> tuple[str, ...]:
        return ("phi",)

    def hand_expr(self, spec: PathSpec, q: Sequence[sp.Expr]) -> list[sp.Expr]:
        return hand_position_expr(spec, q[0])

    def hand(self, spec: PathSpec, q: np.ndarray) -> np.ndarray:
        return hand_position(spec, np.asarray(q, dtype=float)[0])


MODEL = PathModel()
