"""A Hermite-Simpson / IPOPT peer for any problem spec (CasADi, exact Hessian), its mesh
chosen for agreement with our cost.

The Lagrangian is the one the solver derives for the spec (its derivation record's
lambdified source, run on CasADi SX symbols instead of Dual numbers), so the peer solves
exactly our problem: states ``q .. q^(m-1)``, control ``u = q^(m)``, the separated
Hermite-Simpson form with Simpson quadrature of F, the boundary rows of eq. 3. The initial
guess is our parameter-optimization trajectory (not timed). The NLP is built once per mesh
(its construction reported apart) and solved again from the same guess for the warm times.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Meshes tried, smallest first, until the peer's cost agrees with ours.
MESHES = (25, 50, 75, 100, 150, 200, 250, 300, 400, 600, 800, 1200, 1600)


@dataclass
class Peer:
    """A built Hermite-Simpson NLP: ``solve()`` runs IPOPT from the guess."""

    intervals: int
    build_seconds: float
    nlp: Any
    guess: np.ndarray
    nodes: np.ndarray
    n: int
    nx: int

    def solve(self) -> Any:
        return self.nlp(x0=self.guess, lbg=0, ubg=0)

    def cost(self, out: Any) -> float:
        return float(out["f"])

    def node_error(self, out: Any, exact) -> float:
        """max |q - exact(t)| at the mesh nodes."""
        w = np.asarray(out["x"]).ravel()
        n = self.n
        xs = w[: self.nx * (self.intervals + 1)].reshape(self.intervals + 1, self.nx).T
        return float(np.max(np.abs(xs[:n] - exact(self.nodes))))

    def status(self) -> str:
        stats = self.nlp.stats()
        return f"{stats['return_status']}, iters {stats['iter_count']}"


def _lagrangian(spec: dict):
    """``F(t, x, u)`` as a CasADi function of the spec's derived Lagrangian, with n, m."""
    import casadi as ca

    from solver.derivation.autodiff import NAMESPACE, lambdified
    from solver.pipeline import build_problem

    problem = build_problem(copy.deepcopy(spec))
    d = problem.derivation
    assert d is not None, "a spec's problem carries its derivation record"
    names = {name: getattr(ca, name) for name in ("sin", "cos", "tan", "exp", "log", "sqrt")}
    names.update(atan=ca.atan, tanh=ca.tanh)
    f = lambdified(d.source, "peer")
    f.__globals__.update({k: names.get(k, v) for k, v in NAMESPACE.items()})
    n, m = d.n, d.m
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", m * n)
    u = ca.SX.sym("u", n)
    value = f(t, *[x[i] for i in range(m * n)], *[u[i] for i in range(n)])
    return ca.Function("F", [t, x, u], [value]), problem


def build(spec: dict, intervals: int, guess) -> Peer:
    """The Hermite-Simpson NLP of ``spec`` on ``intervals`` equal intervals; ``guess(t, r)``
    gives the jet ``q .. q^(r)`` of the initial trajectory at times t."""
    import casadi as ca

    t0 = time.perf_counter()
    F, problem = _lagrangian(spec)
    n, m, T = problem.n, problem.m, problem.duration
    nx, h = m * n, problem.duration / intervals
    tn = np.linspace(0.0, T, intervals + 1)
    tm = tn[:-1] + h / 2
    X = ca.SX.sym("X", nx, intervals + 1)
    U = ca.SX.sym("U", n, intervals + 1)
    XM = ca.SX.sym("XM", nx, intervals)
    UM = ca.SX.sym("UM", n, intervals)
    fn = F.map(intervals + 1)(ca.DM(tn).T, X, U)
    fmid = F.map(intervals)(ca.DM(tm).T, XM, UM)
    J = h / 6 * (ca.sum2(fn[:, :-1]) + ca.sum2(fn[:, 1:]) + 4 * ca.sum2(fmid))

    def dyn(x, v):
        return ca.vertcat(x[n:, :], v) if m > 1 else v

    Dn, Dm = dyn(X, U), dyn(XM, UM)
    g_mid = XM - (X[:, :-1] + X[:, 1:]) / 2 - h / 8 * (Dn[:, :-1] - Dn[:, 1:])
    g_simp = X[:, 1:] - X[:, :-1] - h / 6 * (Dn[:, :-1] + 4 * Dm + Dn[:, 1:])
    start = problem.boundary.start.reshape(-1)
    end = problem.boundary.end.reshape(-1)
    g_bc = ca.vertcat(X[:, 0] - start, X[:, -1] - end)
    w = ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(XM), ca.vec(UM))
    g = ca.vertcat(ca.vec(g_mid), ca.vec(g_simp), g_bc)
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-12, "ipopt.sb": "yes"}
    nlp = ca.nlpsol("S", "ipopt", {"x": w, "f": J, "g": g}, opts)
    jn, jm = guess(tn, m), guess(tm, m)
    w0 = np.concatenate(
        [
            jn[:m].reshape(nx, -1).T.reshape(-1),
            jn[m].T.reshape(-1),
            jm[:m].reshape(nx, -1).T.reshape(-1),
            jm[m].T.reshape(-1),
        ]
    )
    return Peer(intervals, time.perf_counter() - t0, nlp, w0, tn, n, nx)


def guess_of(spec: dict):
    """Our parameter-optimization trajectory of the spec (``jet(t, r)``), not timed."""
    from solver.contract.spec import SolverOptions
    from solver.method.hybrid import solve
    from solver.pipeline import build_problem

    problem = build_problem(copy.deepcopy(spec))
    order = int(spec.get("solver", {}).get("order_max", 20))
    solution = solve(problem, SolverOptions(shooting=False, order_max=order))
    return solution.trajectory.jet


def matched(spec: dict, cost: float, rtol: float = 1e-8, log=print) -> tuple[Peer | None, list]:
    """The peer on the smallest mesh of :data:`MESHES` whose cost agrees with ``cost`` to
    ``rtol`` (relative), and the ladder tried ``[(K, cost, relative difference, status)]``."""
    guess = guess_of(spec)
    ladder = []
    for k in MESHES:
        peer = build(spec, k, guess)
        out = peer.solve()
        c = peer.cost(out)
        rel = abs(c - cost) / max(abs(cost), 1e-300)
        ladder.append((k, c, rel, peer.status()))
        log(
            f"    HS K={k:<5d} C={c:.12g}  |dC|/C={rel:.1e}  build {peer.build_seconds:.2f} s"
            f"  ({peer.status()})"
        )
        if math.isfinite(rel) and rel <= rtol:
            return peer, ladder
    return None, ladder
