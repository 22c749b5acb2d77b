"""Expression costs vs the built-in costs they equal: derivation and evaluation speed.

Run by hand (not a test)::

    .venv/bin/python bench/expression_bench.py

For each pair (built-in cost, expression written by a user), on the Table-1 arm:

- ``msd`` m = 3 vs ``"d3x**2 + d3y**2"``;
- ``mctc`` (horizontal) vs ``"dtau1**2 + dtau2**2"``;

it prints whether the two SymPy Lagrangians are equal (then the compiled code is the same
object, keyed on the expression), the seconds of a cold build of the expression (parse,
symbol substitution, SymPy derivatives), of a second build of an equal text written
differently (the derivation cache keyed on the canonical parse), and the median time of
``CompiledLagrangian.derivatives`` (gradient and Hessian on 800 jets) for both, with their
ratio. Ratios are measured in one process, so the machine's load cancels.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from solver.contract.spec import ExpressionSpec, MctcSpec, MsdSpec, Planar2Spec
from solver.derivation.euler_lagrange import compile_lagrangian
from solver.formulation.costs import build_lagrangian

ARM = Planar2Spec(type="planar2", l1=0.30, l2=0.32)
PAIRS = [
    (MsdSpec(type="msd", m=3), "d3x**2 + d3y**2", "(d3y)**2 + (d3x)**2"),
    (MctcSpec(type="mctc"), "dtau1**2 + dtau2**2", "dtau2 ** 2 + dtau1 ** 2"),
]


def _median_seconds(f, repeats: int = 15) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    rng = np.random.default_rng(0)
    print(
        f"{'cost':8} {'equal':5} {'build s':>8} {'rebuild s':>9} {'builtin ms':>10} "
        f"{'expr ms':>8} {'ratio':>6}"
    )
    for builtin, text, rewritten in PAIRS:
        m = 3
        start = time.perf_counter()
        expr = build_lagrangian(ARM, ExpressionSpec(type="expression", lagrangian=text, m=m))
        build = time.perf_counter() - start
        start = time.perf_counter()
        build_lagrangian(ARM, ExpressionSpec(type="expression", lagrangian=rewritten, m=m))
        rebuild = time.perf_counter() - start
        ref = build_lagrangian(ARM, builtin)
        a = compile_lagrangian(ref.expr, ref.jet, m)
        b = compile_lagrangian(expr.expr, expr.jet, m)
        t = rng.uniform(0, 1, 800)
        jet = rng.normal(size=(m + 1, 2, 800))
        ta = _median_seconds(lambda a=a, t=t, jet=jet: a.derivatives(t, jet, True))
        tb = _median_seconds(lambda b=b, t=t, jet=jet: b.derivatives(t, jet, True))
        print(
            f"{builtin.type:8} {str(ref.expr == expr.expr):5} {build:8.3f} {rebuild:9.4f} "
            f"{1e3 * ta:10.2f} {1e3 * tb:8.2f} {tb / ta:6.2f}"
        )


if __name__ == "__main__":
    main()
