"""A toy model and a toy basis added from outside the package, as docs/extending.md shows.

Importing this module registers them (one line each); nothing in ``solver`` or ``service``
names them (the toy cost is in ``tests/toy_cost.py``, imported in a process of its own: a
cost offered on every model would change the catalog the other tests check). The tests that
use them (``tests/solver/test_extending.py``,
``tests/service/test_extending.py``) check a solve, the catalog and a search against the
analytic solution of the toy problem.

- ``polar``: a point mass ``mass`` at the end of a telescopic arm, coordinates the arm's
  length ``r`` (metres) and angle ``phi`` (radians); hand ``(r cos phi, r sin phi)``, kinetic
  energy ``mass/2 (r'^2 + r^2 phi'^2)``, potential ``mass g r sin phi``. Its geodesic (the
  kinetic energy alone) is the straight line of the hand at constant speed, its cost
  ``mass |x(T) - x(0)|^2 / (2 T)``.
- ``sine``: ``phi_k(tau) = sin((k + 1) pi tau)``, ``k = 0..N``, for discrete movements of
  costs of order m = 1 (the functions vanish at both ends, their derivatives do not);
  orthogonal, ``int_0^1 phi_j phi_k = delta_jk / 2``, like the Jacobi basis (eq. 12).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated, ClassVar, Literal

import numpy as np
import sympy as sp
from pydantic import Field

from solver.contract.unions import TypedSpec
from solver.expansion.basis import gauss_legendre, register_basis, signature
from solver.formulation.models import Model, register_model


class PolarSpec(TypedSpec):
    """A point mass on a telescopic arm."""

    type: Literal["polar"]
    mass: Annotated[float, Field(gt=0, le=100.0, allow_inf_nan=False, description="kg")] = 1.0


class PolarModel(Model[PolarSpec]):
    """The point mass on a telescopic arm as a model."""

    type = "polar"
    title = "point mass on a telescopic arm"
    spec = PolarSpec
    descriptions = {"mass": "the point mass"}

    def coordinates(self, spec: PolarSpec) -> tuple[str, ...]:
        return ("r", "phi")

    def coordinate_units(self, spec: PolarSpec) -> tuple[str, ...]:
        return ("m", "rad")

    def hand_expr(self, spec: PolarSpec, q: Sequence[sp.Expr]) -> list[sp.Expr]:
        return [q[0] * sp.cos(q[1]), q[0] * sp.sin(q[1])]

    def hand(self, spec: PolarSpec, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        return np.stack([q[0] * np.cos(q[1]), q[0] * np.sin(q[1])])

    def chain(self, spec: PolarSpec, q: np.ndarray) -> np.ndarray:
        hand = self.hand(spec, q)
        return np.stack([np.zeros_like(hand), hand])

    def inverse_kinematics(self, spec: PolarSpec, hand: np.ndarray) -> np.ndarray:
        x, y = np.asarray(hand, dtype=float)
        r = float(np.hypot(x, y))
        if r == 0.0:
            raise ValueError("the hand at the pivot has no unique angle")
        return np.array([r, float(np.arctan2(y, x))])

    def kinetic_energy_expr(
        self, spec: PolarSpec, q: Sequence[sp.Expr], dq: Sequence[sp.Expr]
    ) -> sp.Expr:
        return sp.Float(spec.mass) / 2 * (dq[0] ** 2 + q[0] ** 2 * dq[1] ** 2)

    def potential_expr(self, spec: PolarSpec, q: Sequence[sp.Expr], g: float) -> sp.Expr:
        return sp.Float(spec.mass * g) * q[0] * sp.sin(q[1])


@dataclass(frozen=True)
class SineBasis:
    """``sin((k + 1) pi tau)``, ``k = 0..order``, for discrete movements with m = 1."""

    order: int
    kind: Literal["sine"] = "sine"
    boundary: ClassVar[tuple[str, ...]] = ("discrete",)
    first_order: ClassVar[int] = 0

    @classmethod
    def create(cls, m: int, order: int) -> SineBasis:
        if m != 1:
            raise ValueError(
                f"the sine basis expands costs of order m = 1 only (the derivatives of its "
                f"functions do not vanish at the ends), got m = {m}"
            )
        return cls(order)

    @staticmethod
    def size_of(order: int) -> int:
        return order + 1

    @staticmethod
    def order_of(size: int) -> int | None:
        return size - 1 if size >= 1 else None

    @property
    def size(self) -> int:
        return self.size_of(self.order)

    def matrix(self, tau: np.ndarray, deriv: int = 0) -> np.ndarray:
        w = np.pi * np.arange(1, self.size + 1)
        tau = np.asarray(tau, dtype=float).ravel()
        return w**deriv * np.sin(np.outer(tau, w) + deriv * np.pi / 2)

    def signature(self, n: int, m: int | None = None) -> str:
        return signature(self.kind, 1, self.order, n)

    def with_order(self, order: int) -> SineBasis:
        return SineBasis(order)

    def min_samples(self) -> int:
        return self.size + 2

    def project(self, residual: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        tau, w = gauss_legendre(max(4 * self.size + 16, 64))
        return 2.0 * (residual(tau) * w) @ self.matrix(tau, 0)


MODEL = register_model(PolarModel())
register_basis(SineBasis)
