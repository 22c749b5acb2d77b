"""Planar arm of n = 2-4 rigid links (``"type": "planar"``), dynamics derived from the links.

Link ``i`` (0-based) has length ``l_i``, mass ``m_i``, its centre of mass at distance
``r_i`` from its proximal joint and moment of inertia ``I_i`` about that centre. Joint
angles are relative, as for the two-link arm (Fig. 5): ``theta_1`` from the x axis,
``theta_i`` from link ``i - 1``, so the absolute angle of link ``i`` is
``phi_i = theta_1 + ... + theta_i``. The shoulder is at the origin, y points up
(gravity along -y in the vertical plane). With two links every formula reduces to the
two-link arm's (eqs 54-55, 60-69); :mod:`solver.formulation.models.planar2` remains the reference
the tests compare against.

Derivation
----------
The centre of mass of link ``i`` is ``c_i = sum_{a<i} l_a e(phi_a) + r_i e(phi_i)`` with
``e(phi) = (cos phi, sin phi)``, so ``dc_i/dtheta_j = sum_{a=j}^{i} w_a e'(phi_a)`` with
``w_a = l_a`` (``a < i``), ``w_i = r_i``. The kinetic energy
``T = 1/2 sum_i (m_i |c_i'|^2 + I_i phi_i'^2) = 1/2 theta'^T M theta'`` gives

``M_jk = sum_{i >= max(j,k)} [ I_i + m_i sum_{a=j}^{i} sum_{b=k}^{i} w_a w_b cos(phi_a - phi_b) ]``,

the potential ``V = g sum_i m_i (c_i)_y`` and the torques of the Euler-Lagrange equations
of ``T - V`` with joint viscosity ``B``:
``tau_i = sum_j M_ij theta_j'' + sum_jk (dM_ij/dtheta_k - 1/2 dM_jk/dtheta_i) theta_j'
theta_k' + sum_j B_ij theta_j' + dV/dtheta_i`` (eq. 60 for n = 2).
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from solver.contract.spec import PlanarSpec
from solver.formulation.models import planar2
from solver.formulation.models.base import Model, NotDefined

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = [
    "TWO_LINKS",
    "forward_kinematics",
    "inertia_matrix",
    "inertia_matrix_expr",
    "potential_expr",
    "kinetic_energy_expr",
    "torque_expr",
    "viscosity",
    "PlanarModel",
    "MODEL",
]

#: The two-link arm of Table 2 as a planar spec (the default of :class:`PlanarSpec`).
TWO_LINKS = PlanarSpec(type="planar")


def _angles(q: Sequence[Any]) -> list[Any]:
    """Absolute link angles ``phi_i = theta_1 + ... + theta_i``."""
    out, total = [], 0
    for qi in q:
        total = total + qi
        out.append(total)
    return out


def _hand(q: Sequence[Any], spec: PlanarSpec, lib: ModuleType) -> list[Any]:
    phi = _angles(q)
    return [
        sum(link.l * lib.cos(p) for link, p in zip(spec.links, phi, strict=True)),
        sum(link.l * lib.sin(p) for link, p in zip(spec.links, phi, strict=True)),
    ]


def _inertia(q: Sequence[Any], spec: PlanarSpec, lib: ModuleType) -> list[list[Any]]:
    phi, links, n = _angles(q), spec.links, len(spec.links)
    M: list[list[Any]] = [[0.0] * n for _ in range(n)]
    for j in range(n):
        for k in range(j, n):
            entry: Any = 0.0
            for i in range(k, n):
                w = [links[a].l for a in range(i)] + [links[i].r]
                entry = (
                    entry
                    + links[i].I
                    + links[i].m
                    * sum(
                        w[a] * w[b] * lib.cos(phi[a] - phi[b])
                        for a in range(j, i + 1)
                        for b in range(k, i + 1)
                    )
                )
            M[j][k] = M[k][j] = entry
    return M


def _potential(q: Sequence[Any], spec: PlanarSpec, g: float, lib: ModuleType) -> Any:
    phi, links = _angles(q), spec.links
    height = 0
    for i, link in enumerate(links):
        y = sum(links[a].l * lib.sin(phi[a]) for a in range(i)) + link.r * lib.sin(phi[i])
        height = height + link.m * y
    return g * height


def forward_kinematics(q: ArrayLike, spec: PlanarSpec = TWO_LINKS) -> np.ndarray:
    """Hand position ``sum_i l_i e(phi_i)``; ``q`` shape ``(n, ...)`` -> ``(2, ...)``, metres."""
    q = np.asarray(q, dtype=float)
    return np.stack(_hand(list(q), spec, np))


def inertia_matrix(q: ArrayLike, spec: PlanarSpec = TWO_LINKS) -> np.ndarray:
    """``M(theta)`` (module docstring); ``q`` shape ``(n, ...)`` -> ``(n, n, ...)``, kg m^2."""
    q = np.asarray(q, dtype=float)
    rows = _inertia(list(q), spec, np)
    return np.stack([np.stack(np.broadcast_arrays(*row)) for row in rows])


def inertia_matrix_expr(q: Sequence[sp.Expr], spec: PlanarSpec = TWO_LINKS) -> sp.Matrix:
    """Symbolic ``M(theta)``, an n x n SymPy matrix."""
    return sp.Matrix(_inertia(q, spec, sp))


def kinetic_energy_expr(
    q: Sequence[sp.Expr], dq: Sequence[sp.Expr], spec: PlanarSpec = TWO_LINKS
) -> sp.Expr:
    """Symbolic ``T = 1/2 theta'^T M(theta) theta'``."""
    v = sp.Matrix(dq)
    return (v.T * inertia_matrix_expr(q, spec) * v)[0, 0] / 2


def potential_expr(q: Sequence[sp.Expr], spec: PlanarSpec = TWO_LINKS, g: float = 9.81) -> sp.Expr:
    """Symbolic potential ``V = g sum_i m_i (c_i)_y``, zero at ``theta = 0``."""
    return _potential(q, spec, g, sp)


def torque_expr(
    q: Sequence[sp.Expr],
    dq: Sequence[sp.Expr],
    ddq: Sequence[sp.Expr],
    spec: PlanarSpec,
    B: np.ndarray,
    g: float = 0.0,
) -> list[sp.Expr]:
    """Symbolic joint torques ``M theta'' + c(theta, theta') + B theta' + dV/dtheta``.

    The velocity terms come from the Christoffel symbols of ``M`` (module docstring);
    with ``g == 0`` the gravity term is omitted.
    """
    n = len(spec.links)
    x = sp.symbols(f"x0:{n}", real=True)
    M = inertia_matrix_expr(x, spec)
    back = dict(zip(x, q, strict=True))
    dM = [M.diff(xk) for xk in x]
    tau = []
    for i in range(n):
        t = sum(M[i, j] * ddq[j] for j in range(n))
        t += sum(
            (dM[k][i, j] - dM[i][j, k] / 2) * dq[j] * dq[k] for j in range(n) for k in range(n)
        )
        t += sum(float(B[i, j]) * dq[j] for j in range(n) if B[i, j] != 0)
        tau.append(sp.sympify(t).xreplace(back))
    if g != 0:
        V = _potential(x, spec, g, sp)
        tau = [t + V.diff(xi).xreplace(back) for t, xi in zip(tau, x, strict=True)]
    return tau


def viscosity(n: int, plane: str) -> np.ndarray:
    """Joint viscosity of ``n`` joints: eq. 70 (horizontal) or 71 (vertical) on the first two
    joints, each further joint damped like the elbow (``B_22``), no further coupling."""
    base = planar2.B_VERTICAL if plane == "vertical" else planar2.B_HORIZONTAL
    B = np.diag(np.full(n, base[1, 1]))
    B[:2, :2] = base
    return B


class PlanarModel(Model[PlanarSpec]):
    """The planar n-link arm as a :class:`~solver.formulation.models.base.Model`."""

    type = "planar"
    title = "planar arm of 2-4 links"
    spec = PlanarSpec
    hand_names = ("x", "y")
    descriptions = {
        "links": "2 to 4 links from the shoulder out, each {l, m, r, I}: length (m), mass "
        "(kg), proximal joint to centre of mass (m), moment of inertia about the centre "
        "of mass (kg m^2)",
    }

    def coordinates(self, spec: PlanarSpec) -> tuple[str, ...]:
        return tuple(f"theta{i + 1}" for i in range(len(spec.links)))

    def coordinate_counts(self) -> tuple[int, int]:
        links = PlanarSpec.model_fields["links"].metadata
        return (
            next(c.min_length for c in links if hasattr(c, "min_length")),
            next(c.max_length for c in links if hasattr(c, "max_length")),
        )

    def hand_expr(self, spec: PlanarSpec, q: Sequence[sp.Expr]) -> list[sp.Expr]:
        return _hand(q, spec, sp)

    def hand(self, spec: PlanarSpec, q: np.ndarray) -> np.ndarray:
        return forward_kinematics(q, spec)

    def chain(self, spec: PlanarSpec, q: np.ndarray) -> np.ndarray:
        """The shoulder (the origin) and the distal end of each link,
        ``sum_{a <= i} l_a e(phi_a)``; the last is the hand."""
        q = np.asarray(q, dtype=float)
        phi = np.stack(_angles(list(q)))
        lengths = np.array([link.l for link in spec.links]).reshape(-1, *([1] * (q.ndim - 1)))
        steps = np.stack([lengths * np.cos(phi), lengths * np.sin(phi)], axis=1)
        return np.concatenate([np.zeros_like(steps[:1]), np.cumsum(steps, axis=0)])

    def inverse_kinematics(self, spec: PlanarSpec, hand: np.ndarray) -> np.ndarray:
        if len(spec.links) != 2:
            raise NotDefined(
                f"a planar arm of {len(spec.links)} links is redundant (many postures reach "
                "a hand target): give joint values 'q'"
            )
        a, b = spec.links
        two = planar2.TABLE2.model_copy(update={"l1": a.l, "l2": b.l})
        return planar2.MODEL.inverse_kinematics(two, hand)

    def kinetic_energy_expr(
        self, spec: PlanarSpec, q: Sequence[sp.Expr], dq: Sequence[sp.Expr]
    ) -> sp.Expr:
        return kinetic_energy_expr(q, dq, spec)

    def potential_expr(self, spec: PlanarSpec, q: Sequence[sp.Expr], g: float) -> sp.Expr:
        return potential_expr(q, spec, g)

    def torque_expr(
        self,
        spec: PlanarSpec,
        q: Sequence[sp.Expr],
        dq: Sequence[sp.Expr],
        ddq: Sequence[sp.Expr],
        viscosity: np.ndarray,
        g: float,
    ) -> list[sp.Expr]:
        return torque_expr(q, dq, ddq, spec, viscosity, g)

    def default_viscosity(self, spec: PlanarSpec, plane: str) -> np.ndarray:
        return viscosity(len(spec.links), plane)


MODEL = PlanarModel()
