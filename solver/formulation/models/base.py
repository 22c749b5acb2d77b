"""The :class:`Model` protocol: what the solver, the costs and the catalog ask of a model.

A mechanical model is one module of :mod:`solver.formulation.models` holding its formulas and one
object that implements :class:`Model`; the registry :data:`solver.formulation.models.MODELS` maps
the spec's ``model.type`` to that object. Everything the rest of the code knows about
a model goes through this interface: coordinate names and units, forward kinematics
(symbolic and numeric), inverse kinematics where it is unique, the energies and
torques where dynamics are defined, singular postures, and the parameters with their
defaults and units (read from the model's pydantic spec class).

Capabilities a model does not have raise :class:`NotDefined` (a ``ValueError``, so that
the pipeline turns it into a message naming the field).
"""

from __future__ import annotations

import builtins
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Literal, TypeVar, get_args, get_origin

import numpy as np
from pydantic import BaseModel

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = [
    "Model",
    "NotDefined",
    "Parameter",
    "CAPABILITIES",
    "lagrangian_torques",
    "parameters_of",
    "unit_of",
]

#: What a model may have that a cost may require (:attr:`Model.capabilities`): a hand
#: position, kinetic and potential energy, joint torques, a hand moving along a planar
#: shape (the path models).
CAPABILITIES = ("hand", "dynamics", "torques", "path")

#: The spec class of a model.
S = TypeVar("S", bound=BaseModel)


class NotDefined(ValueError):
    """A model capability (inverse kinematics, dynamics) that this model does not have."""


@dataclass(frozen=True)
class Parameter:
    """One spec parameter of a model or cost, as the catalog lists it."""

    name: str
    default: Any
    unit: str | None
    description: str
    choices: list[Any] | None = None


#: Units by the ``description`` the spec's annotated field types carry (solver.contract.spec).
_UNITS = {"metres": "m", "kg": "kg", "kg m^2": "kg m^2", "rad": "rad"}


def unit_of(description: str | None) -> str | None:
    """The unit symbol of a spec field from its type's description (``"metres"`` -> ``"m"``)."""
    return _UNITS.get(description or "")


def parameters_of(spec_class: type[BaseModel], descriptions: dict[str, str]) -> list[Parameter]:
    """The parameters of a spec class (every field but ``type``), defaults filled in
    (``None`` for a required field).

    Parameters
    ----------
    spec_class : pydantic model class
    descriptions : dict
        Human description per field name (the catalog's ``description``).
    """
    out = []
    for name, field in spec_class.model_fields.items():
        if name == "type":
            continue
        default = None if field.is_required() else field.get_default(call_default_factory=True)
        if isinstance(default, BaseModel):
            default = default.model_dump(mode="json")
        elif isinstance(default, list):
            default = [
                d.model_dump(mode="json") if isinstance(d, BaseModel) else d for d in default
            ]
        choices = (
            list(get_args(field.annotation)) if get_origin(field.annotation) is Literal else None
        )
        out.append(
            Parameter(
                name, default, unit_of(field.description), descriptions.get(name, ""), choices
            )
        )
    return out


def lagrangian_torques(
    kinetic: Callable[[Sequence[sp.Expr], Sequence[sp.Expr]], sp.Expr],
    potential: Callable[[Sequence[sp.Expr]], sp.Expr] | None,
    q: Sequence[sp.Expr],
    dq: Sequence[sp.Expr],
    ddq: Sequence[sp.Expr],
) -> list[sp.Expr]:
    """Joint torques of the Euler-Lagrange equations of ``L = T - V``, derived symbolically.

    ``tau_i = d/dt dT/dq'_i - dT/dq_i + dV/dq_i``, the generalized forces that drive the
    coordinates along ``q(t)`` (eq. 60 has this form for the two-link arm; eq. 99 is its
    force-free, gravity-free case).

    Parameters
    ----------
    kinetic : callable ``(x, v) -> sympy.Expr``
        Kinetic energy ``T`` in coordinate and velocity symbols.
    potential : callable ``(x) -> sympy.Expr``, optional
        Potential energy ``V``; ``None`` for none (no gravity).
    q, dq, ddq : sequence of sympy.Expr
        The coordinates, velocities and accelerations to express ``tau`` in (e.g. jet
        symbols).

    Returns
    -------
    list of sympy.Expr
        ``tau_1 .. tau_n``, linear in ``ddq``; never expanded or simplified.
    """
    n = len(q)
    x = [sp.Dummy(f"x{i}", real=True) for i in range(n)]
    v = [sp.Dummy(f"v{i}", real=True) for i in range(n)]
    a = [sp.Dummy(f"a{i}", real=True) for i in range(n)]
    T = kinetic(x, v)
    V = potential(x) if potential is not None else sp.Integer(0)
    back = dict(zip([*x, *v, *a], [*q, *dq, *ddq], strict=True))
    out = []
    for i in range(n):
        p = sp.diff(T, v[i])
        tau = sp.Add(*[sp.diff(p, x[j]) * v[j] + sp.diff(p, v[j]) * a[j] for j in range(n)])
        out.append((tau - sp.diff(T, x[i]) + sp.diff(V, x[i])).xreplace(back))
    return out


class Model(Generic[S]):
    """Base of the mechanical models, generic over the model's spec class ``S``;
    subclasses override what they define.

    Class attributes
    ----------------
    type : str
        The spec's ``model.type``.
    title : str
        Human name (catalog, dashboard).
    spec : type
        The pydantic spec class ``S`` of the model (a
        :class:`~solver.contract.unions.TypedSpec`; the built-in ones are in
        :mod:`solver.contract.spec`).
    hand_names : tuple of str
        Names of the hand coordinates (``("x", "y")`` in the plane).
    descriptions : dict
        Description of each spec parameter.
    boundary : tuple of str
        Boundary types the model is used with.
    provides : frozenset of str
        Capabilities beyond those read from the methods a model defines
        (:attr:`capabilities`): ``{"path"}`` for the path models.
    """

    type: ClassVar[str]
    title: ClassVar[str]
    spec: builtins.type[S]
    hand_names: ClassVar[tuple[str, ...]] = ("x", "y")
    descriptions: ClassVar[dict[str, str]] = {}
    boundary: ClassVar[tuple[str, ...]] = ("discrete", "rhythmic", "periodic")
    provides: ClassVar[frozenset[str]] = frozenset()

    # --- coordinates --------------------------------------------------------------------

    def coordinates(self, spec: S) -> tuple[str, ...]:
        """Names of the generalized coordinates of the model ``spec``."""
        raise NotImplementedError

    def coordinate_units(self, spec: S) -> tuple[str, ...]:
        """Units of the coordinates (radians unless a model says otherwise)."""
        return ("rad",) * len(self.coordinates(spec))

    def n(self, spec: S) -> int:
        """Number of generalized coordinates."""
        return len(self.coordinates(spec))

    def coordinate_counts(self) -> tuple[int, int]:
        """Fewest and most coordinates a spec of this model can have (default: those of
        :meth:`default`)."""
        n = self.n(self.default())
        return n, n

    @property
    def dim(self) -> int:
        """Dimension of the hand position."""
        return len(self.hand_names)

    def default(self) -> S:
        """The spec with every default filled in."""
        return self.spec.model_validate({"type": self.type})

    def parameters(self) -> list[Parameter]:
        """Spec parameters with defaults, units and descriptions."""
        return parameters_of(self.spec, self.descriptions)

    # --- kinematics ---------------------------------------------------------------------

    def hand_expr(self, spec: S, q: Sequence[sp.Expr]) -> list[sp.Expr]:
        """Symbolic hand position (length :attr:`dim`) for coordinate expressions ``q``."""
        raise NotImplementedError

    def hand(self, spec: S, q: np.ndarray) -> np.ndarray:
        """Numeric hand position: ``q`` of shape ``(n, ...)`` -> ``(dim, ...)``, metres."""
        raise NotImplementedError

    def inverse_kinematics(self, spec: S, hand: np.ndarray) -> np.ndarray:
        """The unique joint values reaching ``hand`` (shape ``(dim,)``) -> ``(n,)``.

        Raises
        ------
        NotDefined
            The model's inverse kinematics is not unique (or not implemented).
        ValueError
            The target is out of reach; the message says why.
        """
        raise NotDefined(
            f"hand targets need a unique inverse kinematics, which model {self.type!r} "
            "does not have; give joint values 'q'"
        )

    def chain(self, spec: S, q: np.ndarray) -> np.ndarray:
        """Positions of the arm's joints from its base to the hand, for drawing it:
        ``q`` of shape ``(n, ...)`` -> ``(P, dim, ...)``, metres, the last point the hand.

        Raises
        ------
        NotDefined
            The model has no links to draw (a point moving along a path, free coordinates).
        """
        raise NotDefined(f"model {self.type!r} has no links to draw")

    def singular(self, spec: S, q: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        """Which postures ``q`` (shape ``(n, ...)``) are singular -> bool array ``(...)``.

        Default: the hand Jacobian loses rank (its smallest singular value below ``tol``
        times the largest), by central differences of :meth:`hand`.
        """
        q = np.asarray(q, dtype=float)
        h = 1e-6
        cols = []
        for i in range(q.shape[0]):
            e = np.zeros_like(q)
            e[i] = h
            cols.append((self.hand(spec, q + e) - self.hand(spec, q - e)) / (2 * h))
        jac = np.moveaxis(np.stack(cols, axis=1), (0, 1), (-2, -1))
        s = np.linalg.svd(jac, compute_uv=False)
        rank = min(q.shape[0], self.dim)
        return np.asarray(s[..., rank - 1] <= tol * np.maximum(s[..., 0], 1e-300))

    # --- dynamics -----------------------------------------------------------------------

    def kinetic_energy_expr(self, spec: S, q: Sequence[sp.Expr], dq: Sequence[sp.Expr]) -> sp.Expr:
        """``1/2 q'^T M(q) q'`` (models with inertia)."""
        raise NotDefined(f"model {self.type!r} has no inertia (no kinetic energy)")

    def potential_expr(self, spec: S, q: Sequence[sp.Expr], g: float) -> sp.Expr:
        """Gravitational potential energy (models with inertia)."""
        raise NotDefined(f"model {self.type!r} has no masses (no potential energy)")

    def torque_expr(
        self,
        spec: S,
        q: Sequence[sp.Expr],
        dq: Sequence[sp.Expr],
        ddq: Sequence[sp.Expr],
        viscosity: np.ndarray,
        g: float,
    ) -> list[sp.Expr]:
        """Joint torques ``M q'' + C q' + B q' + N`` (eq. 60 for planar2)."""
        raise NotDefined(f"model {self.type!r} has no joint torques")

    def default_viscosity(self, spec: S, plane: str) -> np.ndarray:
        """The joint viscosity ``B`` used by the torque-change cost in ``plane``."""
        raise NotDefined(f"model {self.type!r} has no joint viscosity")

    @property
    def has_dynamics(self) -> bool:
        """Whether :meth:`kinetic_energy_expr` and :meth:`potential_expr` are defined."""
        return type(self).kinetic_energy_expr is not Model.kinetic_energy_expr

    @property
    def has_torques(self) -> bool:
        """Whether :meth:`torque_expr` is defined."""
        return type(self).torque_expr is not Model.torque_expr

    @property
    def capabilities(self) -> frozenset[str]:
        """What the model has, of :data:`CAPABILITIES`: ``hand`` (a hand position,
        :attr:`dim` > 0), ``dynamics`` (:attr:`has_dynamics`), ``torques``
        (:attr:`has_torques`), and the class's :attr:`provides`. A cost applies to the models
        that have every capability it requires (:class:`solver.formulation.costs.CostEntry`)."""
        derived = {
            "hand": self.dim > 0,
            "dynamics": self.has_dynamics,
            "torques": self.has_torques,
        }
        return frozenset(k for k, present in derived.items() if present) | self.provides
