"""Newton parameter optimization (the default) against the paper's successive BFGS.

On every paper case in ``examples/`` both minimize eq. 23 at the order Newton ends with;
Newton's minimum must be the same as BFGS's to 1e-14 relative, or lower (where BFGS stops
at its gradient tolerance a few 1e-12 above the minimum, as on three MCTC cases), never
higher; and it must take fewer iterations.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import EXAMPLES

from solver import build_problem, compile_lagrangian
from solver.contract.spec import SolverOptions
from solver.contract.status import Status
from solver.formulation.problem import BoundaryKind
from solver.method.hybrid import _particular
from solver.method.paramopt import (
    coefficients_converged,
    make_expansion_factory,
    newton_orders,
    optimize_coefficients,
)

CASES = sorted(
    p.stem
    for p in EXAMPLES.glob("*.json")
    if json.loads(p.read_text())["boundary"].get("redundancy") is None
)


def _setup(name: str):
    spec = json.loads((EXAMPLES / f"{name}.json").read_text())
    problem = build_problem(spec)
    options = SolverOptions.model_validate(spec.get("solver", {}))
    lag = compile_lagrangian(problem.lagrangian, problem.jet, problem.m)
    make = make_expansion_factory(
        problem.boundary.kind.value, problem.m, _particular(problem), problem.duration
    )
    order_min = 0 if problem.boundary.kind is BoundaryKind.DISCRETE else 1
    return options, lag, make, order_min


@pytest.mark.parametrize("name", CASES)
def test_newton_reaches_the_bfgs_minimum(name) -> None:
    options, lag, make, order_min = _setup(name)
    assert options.paramopt == "newton"  # the default
    common = {
        "order_min": order_min,
        "order_step": options.order_step,
        "max_iter": options.bfgs_max_iter,
        "seed": options.seed,
    }
    newton = optimize_coefficients(
        lag, make, order_max=options.order_max, method="newton", **common
    )
    bfgs = optimize_coefficients(lag, make, order_max=newton.order, method="bfgs", **common)
    assert newton.converged and newton.order == bfgs.order
    assert newton.cost <= bfgs.cost * (1 + 1e-14)
    # the same minimum to 1e-14, except where BFGS stops at its gradient tolerance above
    # it (mctc-h-T1-T6, mctc-h-T3-T6, mctc-v-T3-T6: 3e-12 .. 6e-12; mctc-h-T1-T2 3.0e-11 and
    # mctc-v-T1-T6 1.4e-11, where a basis normalized 1e-13 differently stops BFGS there while
    # Newton's minimum is the same to the last bit), or where its line search fails in the
    # round-off of the last digits (status diverged; mctc-v-T1-T2 7.4e-11 in one CI run,
    # < 1e-14 in others): never more than 1e-10
    bfgs_stops_early = (
        "mctc-h-T1-T2",
        "mctc-h-T1-T6",
        "mctc-h-T3-T6",
        "mctc-v-T1-T6",
        "mctc-v-T3-T6",
    )
    early = name in bfgs_stops_early or bfgs.status is not Status.CONVERGED
    slack = 1e-10 if early else 1e-14
    assert bfgs.cost - newton.cost <= slack * bfgs.cost
    assert newton.iterations < bfgs.iterations
    # both visited orders end at the same one; Newton's are the doubling ones
    assert [o for o, _ in newton.history] == newton_orders(
        order_min, options.order_max, options.order_step
    )[: len(newton.history)]


def test_newton_stops_when_the_coefficients_have_converged() -> None:
    """Ellipse eps = 0.1: the coefficients at N = 16 equal those at N = 8 (to 1e-10)."""
    options, lag, make, order_min = _setup("ellipse-eps0.1")
    result = optimize_coefficients(lag, make, order_min=order_min, order_max=80, max_iter=200)
    orders = [o for o, _ in result.history]
    assert orders == [1, 2, 4, 8, 16] and result.order == 16
    # and it is a real stop: going on to N = 32 changes nothing
    further = optimize_coefficients(lag, make, order_min=32, order_max=32, max_iter=200)
    padded = np.zeros_like(further.coefficients)
    padded[:, : result.coefficients.shape[1]] = result.coefficients
    assert coefficients_converged(result.coefficients, further.coefficients, 1e-9)
    assert abs(further.cost - result.cost) <= 1e-13 * result.cost


def test_coefficients_converged_compares_common_and_added_terms() -> None:
    low = np.array([[1.0, 0.5]])
    assert coefficients_converged(low, np.array([[1.0, 0.5, 1e-12]]))
    assert not coefficients_converged(low, np.array([[1.0, 0.5, 1e-6]]))
    assert not coefficients_converged(low, np.array([[1.0, 0.5 + 1e-6, 0.0]]))
    assert newton_orders(0, 30, 1) == [0, 1, 2, 4, 8, 16, 30]
    assert newton_orders(0, 20, 20) == [0, 20]


def test_unknown_method_is_rejected() -> None:
    options, lag, make, order_min = _setup("msd-m1")
    with pytest.raises(ValueError, match="paramopt"):
        optimize_coefficients(lag, make, order_min=0, order_max=2, method="lbfgs")
