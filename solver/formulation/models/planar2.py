"""Two-link planar arm (Fig. 5): kinematics (eqs 54-57) and dynamics (eqs 60-71).

The shoulder is at the origin, the y axis points up (for movements in the vertical plane
gravity acts along -y), ``theta1`` is the shoulder angle measured from the x axis and
``theta2`` the elbow angle relative to the upper arm. Lengths in metres, masses in kg,
moments of inertia (about each link's centre of mass) in kg m^2, angles in radians.

Every formula is written once, generically over a math module (``numpy`` or ``sympy``),
and exposed twice: ``*_expr`` functions build SymPy expressions from a sequence of SymPy
expressions (e.g. jet symbols); the numeric functions take arrays of configurations of
shape ``(2, ...)`` and broadcast over the trailing axes.

References
----------
Biess A, Nagurka M, Flash T (2006) Simulating discrete and rhythmic multi-joint human arm
movements by optimization of nonlinear performance indices. Biological Cybernetics
94:373-391.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from solver.contract.spec import Planar2Spec
from solver.formulation.models.base import Model

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = [
    "TABLE2",
    "B_HORIZONTAL",
    "B_VERTICAL",
    "Planar2Constants",
    "constants",
    "forward_kinematics",
    "forward_kinematics_expr",
    "inverse_kinematics",
    "inertia_matrix",
    "inertia_matrix_expr",
    "coriolis_matrix",
    "coriolis_matrix_expr",
    "gravity_torque",
    "gravity_torque_expr",
    "potential",
    "potential_expr",
    "kinetic_energy_expr",
    "torque",
    "torque_expr",
    "Planar2Model",
    "MODEL",
]

#: The arm of Table 2 (Nakano et al. 1999): the defaults of
#: :class:`~solver.contract.spec.Planar2Spec`.
TABLE2 = Planar2Spec(type="planar2")

#: Joint viscosity for movements in the horizontal plane, eq. 70 (kg m^2/s).
B_HORIZONTAL = np.array([[0.74, 0.10], [0.10, 0.82]])

#: Joint viscosity for movements in the vertical plane, eq. 71 (kg m^2/s).
B_VERTICAL = np.array([[0.90, 0.27], [0.27, 1.0]])


@dataclass(frozen=True)
class Planar2Constants:
    """Lumped inertial constants of the two-link arm (eqs 65-69).

    Attributes
    ----------
    alpha : float
        ``I1 + I2 + m1 r1^2 + m2 (l1^2 + r2^2)`` (eq. 65), kg m^2.
    beta : float
        ``m2 l1 r2`` (eq. 66), kg m^2.
    delta : float
        ``I2 + m2 r2^2`` (eq. 67), kg m^2.
    gamma : float
        ``m1 r1 + m2 l1`` (eq. 68), kg m.
    rho : float
        ``m2 r2`` (eq. 69), kg m.
    """

    alpha: float
    beta: float
    delta: float
    gamma: float
    rho: float


def constants(spec: Planar2Spec = TABLE2) -> Planar2Constants:
    """The constants alpha, beta, delta, gamma, rho of eqs 65-69 for an arm.

    Parameters
    ----------
    spec : Planar2Spec
        Link lengths, masses, centre-of-mass distances and moments of inertia.

    Returns
    -------
    Planar2Constants
    """
    s = spec
    return Planar2Constants(
        alpha=s.I1 + s.I2 + s.m1 * s.r1**2 + s.m2 * (s.l1**2 + s.r2**2),
        beta=s.m2 * s.l1 * s.r2,
        delta=s.I2 + s.m2 * s.r2**2,
        gamma=s.m1 * s.r1 + s.m2 * s.l1,
        rho=s.m2 * s.r2,
    )


# --- formulas, generic over the math module (numpy or sympy) ----------------------------


def _fk(q: Any, l1: float, l2: float, lib: ModuleType) -> list[Any]:
    return [
        l1 * lib.cos(q[0]) + l2 * lib.cos(q[0] + q[1]),
        l1 * lib.sin(q[0]) + l2 * lib.sin(q[0] + q[1]),
    ]


def _inertia(q: Any, c: Planar2Constants, lib: ModuleType) -> list[list[Any]]:
    c2 = lib.cos(q[1])
    return [
        [c.alpha + 2 * c.beta * c2, c.delta + c.beta * c2],
        [c.delta + c.beta * c2, c.delta],
    ]


def _coriolis(q: Any, dq: Any, c: Planar2Constants, lib: ModuleType) -> list[list[Any]]:
    h = c.beta * lib.sin(q[1])
    return [
        [-h * dq[1], -h * (dq[0] + dq[1])],
        [h * dq[0], 0],
    ]


def _gravity(q: Any, c: Planar2Constants, g: float, lib: ModuleType) -> list[Any]:
    c12 = lib.cos(q[0] + q[1])
    return [g * (c.gamma * lib.cos(q[0]) + c.rho * c12), g * c.rho * c12]


def _potential(q: Any, c: Planar2Constants, g: float, lib: ModuleType) -> Any:
    return g * (c.gamma * lib.sin(q[0]) + c.rho * lib.sin(q[0] + q[1]))


def _stack(entries: list[Any]) -> np.ndarray:
    """A vector or matrix (list of lists) of broadcast-compatible entries -> one array,
    with the list axes first."""
    shape: tuple[int, ...]
    if isinstance(entries[0], list):
        shape, items = (len(entries), len(entries[0])), [e for row in entries for e in row]
    else:
        shape, items = (len(entries),), list(entries)
    flat = np.broadcast_arrays(*[np.asarray(e, dtype=float) for e in items])
    return np.stack(flat).reshape(shape + flat[0].shape)


def _as_float(q: ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(q, dtype=float)
    if arr.shape[:1] != (2,):
        raise ValueError(f"{name} must have shape (2, ...), got {arr.shape}")
    return arr


# --- kinematics -------------------------------------------------------------------------


def forward_kinematics(q: ArrayLike, spec: Planar2Spec = TABLE2) -> np.ndarray:
    """Hand position of joint configurations (eqs 54-55).

    Parameters
    ----------
    q : array_like, shape (2, ...)
        Shoulder and elbow angles ``(theta1, theta2)`` in radians.
    spec : Planar2Spec
        Arm (only ``l1``, ``l2`` are used).

    Returns
    -------
    ndarray, shape (2, ...)
        Hand position ``(x, y)`` in metres, shoulder at the origin.
    """
    return _stack(_fk(_as_float(q, "q"), spec.l1, spec.l2, np))


def forward_kinematics_expr(q: Sequence[sp.Expr], spec: Planar2Spec = TABLE2) -> list[sp.Expr]:
    """Symbolic hand position ``[x, y]`` of eqs 54-55 for joint expressions ``q``."""
    return _fk(q, spec.l1, spec.l2, sp)


def inverse_kinematics(hand: ArrayLike, spec: Planar2Spec = TABLE2) -> np.ndarray:
    """Joint angles reaching hand positions, elbow branch ``0 <= theta2 <= pi`` (eqs 56-57).

    Parameters
    ----------
    hand : array_like, shape (2, ...)
        Hand positions ``(x, y)`` in metres.
    spec : Planar2Spec
        Arm (only ``l1``, ``l2`` are used).

    Returns
    -------
    ndarray, shape (2, ...)
        ``(theta1, theta2)`` in radians; ``theta1`` lies in ``(-2 pi, pi]``, ``theta2`` in
        ``(0, pi)`` inside the workspace (``0`` or ``pi`` on its boundary circles).

    Raises
    ------
    ValueError
        If a target lies outside the annulus ``|l1 - l2| <= r <= l1 + l2`` or at the
        shoulder.

    Notes
    -----
    Eq. 56 is used with a real two-argument arctangent: the paper's expression
    ``arctan(y/x) + sign(y)(1 - sign(x)) pi/2`` is undefined at ``x = 0`` (targets T1, T2)
    and wrong on the negative x axis (``sign(0) = 0``). Eq. 57 is evaluated in the
    equivalent form ``theta2 = arccos((r^2 - l1^2 - l2^2) / (2 l1 l2))``.
    """
    x, y = _as_float(hand, "hand")
    l1, l2 = spec.l1, spec.l2
    r = np.hypot(x, y)
    lo, hi = abs(l1 - l2), l1 + l2
    tol = 1e-12 * hi
    bad = (r > hi + tol) | (r < lo - tol) | (r == 0.0)
    if np.any(bad):
        i = np.flatnonzero(np.ravel(bad))[0]
        target = (float(np.ravel(x)[i]), float(np.ravel(y)[i]))
        raise ValueError(
            f"planar2 inverse kinematics: hand target {target} m is at distance "
            f"{float(np.ravel(r)[i]):.6g} m from the shoulder, outside the reach "
            f"{lo:.6g} m <= r <= {hi:.6g} m of the arm (l1={l1}, l2={l2})"
        )
    theta2 = np.arccos(np.clip((r**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0))
    theta1 = np.arctan2(y, x) - np.arccos(np.clip((r**2 + l1**2 - l2**2) / (2 * l1 * r), -1.0, 1.0))
    return np.stack([theta1, theta2])


# --- dynamics ---------------------------------------------------------------------------


def inertia_matrix(q: ArrayLike, spec: Planar2Spec = TABLE2) -> np.ndarray:
    """Manipulator inertia matrix ``M(theta)`` of eq. 61.

    Parameters
    ----------
    q : array_like, shape (2, ...)
        Joint angles in radians.
    spec : Planar2Spec
        Arm parameters.

    Returns
    -------
    ndarray, shape (2, 2, ...)
        ``M`` in kg m^2.
    """
    return _stack(_inertia(_as_float(q, "q"), constants(spec), np))


def inertia_matrix_expr(q: Sequence[sp.Expr], spec: Planar2Spec = TABLE2) -> sp.Matrix:
    """Symbolic ``M(theta)`` of eq. 61, a 2 x 2 SymPy matrix."""
    return sp.Matrix(_inertia(q, constants(spec), sp))


def coriolis_matrix(q: ArrayLike, dq: ArrayLike, spec: Planar2Spec = TABLE2) -> np.ndarray:
    """Coriolis and centrifugal matrix ``C(theta, theta')`` of eq. 62.

    Parameters
    ----------
    q, dq : array_like, shape (2, ...)
        Joint angles (rad) and angular velocities (rad/s).
    spec : Planar2Spec
        Arm parameters.

    Returns
    -------
    ndarray, shape (2, 2, ...)
        ``C`` in kg m^2/s; ``C @ dq`` are the velocity-dependent torques.
    """
    return _stack(_coriolis(_as_float(q, "q"), _as_float(dq, "dq"), constants(spec), np))


def coriolis_matrix_expr(
    q: Sequence[sp.Expr], dq: Sequence[sp.Expr], spec: Planar2Spec = TABLE2
) -> sp.Matrix:
    """Symbolic ``C(theta, theta')`` of eq. 62, a 2 x 2 SymPy matrix."""
    return sp.Matrix(_coriolis(q, dq, constants(spec), sp))


def gravity_torque(q: ArrayLike, spec: Planar2Spec = TABLE2, g: float = 9.81) -> np.ndarray:
    """Gravitational torques ``N(theta)`` of eq. 63 (gravity along -y).

    Parameters
    ----------
    q : array_like, shape (2, ...)
        Joint angles in radians.
    spec : Planar2Spec
        Arm parameters.
    g : float
        Gravitational acceleration in m/s^2 (0 for the horizontal plane).

    Returns
    -------
    ndarray, shape (2, ...)
        ``N = dV/dtheta`` in N m, with ``V`` of :func:`potential`.
    """
    return _stack(_gravity(_as_float(q, "q"), constants(spec), g, np))


def gravity_torque_expr(
    q: Sequence[sp.Expr], spec: Planar2Spec = TABLE2, g: float = 9.81
) -> sp.Matrix:
    """Symbolic ``N(theta)`` of eq. 63, a 2 x 1 SymPy matrix."""
    return sp.Matrix(_gravity(q, constants(spec), g, sp))


def potential(q: ArrayLike, spec: Planar2Spec = TABLE2, g: float = 9.81) -> np.ndarray:
    """Potential energy of the arm in the vertical plane.

    Parameters
    ----------
    q : array_like, shape (2, ...)
        Joint angles in radians.
    spec : Planar2Spec
        Arm parameters.
    g : float
        Gravitational acceleration in m/s^2.

    Returns
    -------
    ndarray, shape (...)
        ``V = g (gamma sin theta1 + rho sin(theta1 + theta2))`` in J, zero at ``theta = 0``.

    Notes
    -----
    ``V`` is the potential whose gradient is ``N`` of eq. 63 (the centres of mass are at
    heights ``r1 sin theta1`` and ``l1 sin theta1 + r2 sin(theta1 + theta2)``).
    """
    return np.asarray(_potential(_as_float(q, "q"), constants(spec), g, np))


def potential_expr(q: Sequence[sp.Expr], spec: Planar2Spec = TABLE2, g: float = 9.81) -> sp.Expr:
    """Symbolic potential energy, see :func:`potential`."""
    return _potential(q, constants(spec), g, sp)


def kinetic_energy_expr(
    q: Sequence[sp.Expr], dq: Sequence[sp.Expr], spec: Planar2Spec = TABLE2
) -> sp.Expr:
    """Symbolic kinetic energy ``T = 1/2 theta'^T M(theta) theta'`` with ``M`` of eq. 61."""
    v = sp.Matrix(dq)
    return (v.T * inertia_matrix_expr(q, spec) * v)[0, 0] / 2


def torque(
    q: ArrayLike,
    dq: ArrayLike,
    ddq: ArrayLike,
    spec: Planar2Spec = TABLE2,
    viscosity: ArrayLike = B_HORIZONTAL,
    g: float = 0.0,
) -> np.ndarray:
    """Joint torques ``tau = M theta'' + C theta' + B theta' + N`` (eq. 60).

    Parameters
    ----------
    q, dq, ddq : array_like, shape (2, ...)
        Joint angles (rad), velocities (rad/s) and accelerations (rad/s^2).
    spec : Planar2Spec
        Arm parameters.
    viscosity : array_like, shape (2, 2)
        ``B`` of eq. 64 in kg m^2/s (eq. 70 or 71).
    g : float
        Gravitational acceleration in m/s^2; 0 (the default) for the horizontal plane.

    Returns
    -------
    ndarray, shape (2, ...)
        ``(tau1, tau2)``, shoulder and elbow torques in N m.
    """
    q, dq, ddq = _as_float(q, "q"), _as_float(dq, "dq"), _as_float(ddq, "ddq")
    B = np.asarray(viscosity, dtype=float)
    tau: np.ndarray = (
        np.einsum("ij...,j...->i...", inertia_matrix(q, spec), ddq)
        + np.einsum("ij...,j...->i...", coriolis_matrix(q, dq, spec), dq)
        + np.einsum("ij,j...->i...", B, dq)
        + gravity_torque(q, spec, g)
    )
    return tau


def torque_expr(
    q: Sequence[sp.Expr],
    dq: Sequence[sp.Expr],
    ddq: Sequence[sp.Expr],
    spec: Planar2Spec = TABLE2,
    viscosity: ArrayLike = B_HORIZONTAL,
    g: float = 0.0,
) -> list[sp.Expr]:
    """Symbolic joint torques ``[tau1, tau2]`` of eq. 60, see :func:`torque`.

    With ``g == 0`` the gravity term is omitted rather than multiplied by zero, which keeps
    the expressions short.
    """
    v, a = sp.Matrix(dq), sp.Matrix(ddq)
    B = sp.Matrix(np.asarray(viscosity, dtype=float).tolist())
    tau = inertia_matrix_expr(q, spec) * a + coriolis_matrix_expr(q, dq, spec) * v + B * v
    if g != 0:
        tau += gravity_torque_expr(q, spec, g)
    return list(tau)


# --- the model registry's entry ----------------------------------------------------------


class Planar2Model(Model[Planar2Spec]):
    """The two-link planar arm as a :class:`~solver.formulation.models.base.Model`."""

    type = "planar2"
    title = "two-link planar arm"
    spec = Planar2Spec
    hand_names = ("x", "y")
    descriptions = {
        "l1": "upper-arm length",
        "l2": "forearm length",
        "m1": "upper-arm mass",
        "m2": "forearm mass",
        "r1": "shoulder to upper-arm centre of mass",
        "r2": "elbow to forearm centre of mass",
        "I1": "upper-arm moment of inertia about its centre of mass",
        "I2": "forearm moment of inertia about its centre of mass",
        "anthropometry": "the subject (body mass, height, sex) the parameters not given are "
        "scaled to (de Leva 1996)",
    }

    def coordinates(self, spec: Planar2Spec) -> tuple[str, ...]:
        return ("theta1", "theta2")

    def hand_expr(self, spec: Planar2Spec, q: Sequence[sp.Expr]) -> list[sp.Expr]:
        return forward_kinematics_expr(q, spec)

    def hand(self, spec: Planar2Spec, q: np.ndarray) -> np.ndarray:
        return forward_kinematics(q, spec)

    def chain(self, spec: Planar2Spec, q: np.ndarray) -> np.ndarray:
        """Shoulder (the origin), elbow ``l1 (cos theta1, sin theta1)`` and hand."""
        q = _as_float(q, "q")
        elbow = spec.l1 * np.stack([np.cos(q[0]), np.sin(q[0])])
        return np.stack([np.zeros_like(elbow), elbow, forward_kinematics(q, spec)])

    def inverse_kinematics(self, spec: Planar2Spec, hand: np.ndarray) -> np.ndarray:
        if np.size(hand) != 2:
            raise ValueError(f"planar2 needs [x, y], got {np.size(hand)} values")
        return inverse_kinematics(hand, spec)

    def kinetic_energy_expr(
        self, spec: Planar2Spec, q: Sequence[sp.Expr], dq: Sequence[sp.Expr]
    ) -> sp.Expr:
        return kinetic_energy_expr(q, dq, spec)

    def potential_expr(self, spec: Planar2Spec, q: Sequence[sp.Expr], g: float) -> sp.Expr:
        return potential_expr(q, spec, g)

    def torque_expr(
        self,
        spec: Planar2Spec,
        q: Sequence[sp.Expr],
        dq: Sequence[sp.Expr],
        ddq: Sequence[sp.Expr],
        viscosity: np.ndarray,
        g: float,
    ) -> list[sp.Expr]:
        return torque_expr(q, dq, ddq, spec, viscosity, g)

    def default_viscosity(self, spec: Planar2Spec, plane: str) -> np.ndarray:
        return B_VERTICAL if plane == "vertical" else B_HORIZONTAL


MODEL = Planar2Model()
