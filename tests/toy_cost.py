"""A toy cost added from outside the package, as docs/extending.md shows: ``joint_jerk``,
``F = sum_i (d^3 q_i / dt^3)^2``, on any model (it requires no capability). Its minimum is
the quintic of eq. 118 in each coordinate, cost ``720 |q(T) - q(0)|^2 / T^5``.

Importing this module registers it; ``tests/solver/test_extending.py`` does so in a process
of its own, since a cost offered on every model changes the catalog other tests check.
"""

from __future__ import annotations

from typing import Literal

import sympy as sp

from solver.contract.unions import TypedSpec
from solver.formulation.costs import CostEntry, register_cost
from solver.formulation.problem import JetSymbols


class JointJerkSpec(TypedSpec):
    """Squared jerk of the joint angles."""

    type: Literal["joint_jerk"]


def joint_jerk(model: TypedSpec, cost: JointJerkSpec, jet: JetSymbols) -> sp.Expr:
    """``F = sum_i (d^3 q_i / dt^3)^2`` in the jet symbols (``jet.q[3]``: the third
    derivatives)."""
    return sp.Add(*[d3q**2 for d3q in jet.q[3]])


register_cost(CostEntry(JointJerkSpec, lambda cost: 3, joint_jerk, "squared jerk of the joints"))
