"""Solver benchmark: the hybrid method vs scipy solve_bvp vs CasADi/IPOPT collocation.

Run by hand (not a test)::

    .venv/bin/python bench/solver_bench.py            # full run (several minutes)
    .venv/bin/python bench/solver_bench.py --quick    # one setting per method, m = 3 only

Problem: Table 1 of Biess et al. (2006), planar two-link arm l1 = 0.30, l2 = 0.32,
theta0 = (0, pi/6), thetaf = (2 pi/3, pi/3), T = 1, cost F = |d^m x_hand / dt^m|^2 in
joint space, m = 3 (minimum jerk) and m = 2. The analytic optimum is the straight hand
path x*(t) = x0 + f_m(tau) (xf - x0), mapped to the joints by inverse kinematics (elbow
branch of the paper), with C* = |xf - x0|^2 int_0^1 (f_m^(m))^2 dtau.

Methods (one table row per setting):

- ``hybrid``   ours, ``solver.solve_spec`` (parameter optimization + multiple shooting);
- ``paramopt`` ours with ``solver.method.shooting = False``;
- ``solve_bvp`` scipy.integrate.solve_bvp on the canonical Euler-Lagrange system of our
  package (``CompiledLagrangian.rhs`` with its exact Jacobian), initial guess = our
  parameter-optimization trajectory (order_max 20), at several tolerances;
- ``hs-ipopt`` Hermite-Simpson direct collocation in CasADi + IPOPT (states q..q^(m-1),
  control u = q^(m), Simpson quadrature of F written in CasADi symbols from the forward
  kinematics, x^(m) by nested ``jtimes`` total derivatives), whole NLP in SX, exact
  Hessian, MUMPS; initial guess = the same parameter-optimization trajectory (nodes and
  midpoints). q at the 1001 times: piecewise Hermite interpolation of q..q^(m) at the nodes.

Times are wall seconds in this process. "cold" is the first call of a setting; only the
first hybrid row of the first m is a true process-cold start (symbolic derivation and
compilation of the Lagrangian; later rows reuse the in-process compile cache). "warm" is
the median of ``--repeats`` later calls. Hybrid/paramopt times are around
``solve_spec`` (so they include ``build_problem``'s SymPy work and the result JSON);
solve_bvp times are of the ``solve_bvp`` call only (the parameter-optimization guess,
printed once, is not included); hs-ipopt cold = NLP construction + first solve, warm =
median of solves reusing the constructed NLP object. Accuracy: relative cost error |C - C*| / C*,
and
max |dtheta| over 1001 equally spaced times against the analytic joint solution.
E_max (eq. 58) is reported for our methods only (from the solver's own Taylor-mode
residual); for the peers it is "n/a" (the residual of the EL equations on a jet rebuilt
from a canonical state is zero by construction, and finite differences of order 2m = 6
are meaningless at these accuracies).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import statistics
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

L1, L2 = 0.30, 0.32
TH0 = np.array([0.0, math.pi / 6])
THF = np.array([2 * math.pi / 3, math.pi / 3])
T = 1.0
SAMPLES = 1001
T_EVAL = np.linspace(0.0, T, SAMPLES)

ROWS: list[dict] = []


# --- analytic solution ---------------------------------------------------------------


def hand(theta: np.ndarray) -> np.ndarray:
    """Forward kinematics; theta shape (2, K) -> (2, K)."""
    t1, t2 = theta[0], theta[0] + theta[1]
    return np.array([L1 * np.cos(t1) + L2 * np.cos(t2), L1 * np.sin(t1) + L2 * np.sin(t2)])


def f_profile(m: int, tau: np.ndarray) -> np.ndarray:
    if m == 2:
        return 3 * tau**2 - 2 * tau**3
    if m == 3:
        return 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    raise ValueError(m)


def exact_cost(m: int) -> float:
    x0, xf = hand(TH0[:, None])[:, 0], hand(THF[:, None])[:, 0]
    integral = {2: 12.0, 3: 720.0}[
        m
    ]  # int_0^1 (f_m^(m))^2: (6-12t)^2 -> 12; (60-360t+360t^2)^2 -> 720
    return float(np.sum((xf - x0) ** 2) * integral)


def exact_theta(m: int, t: np.ndarray) -> np.ndarray:
    x0, xf = hand(TH0[:, None])[:, 0], hand(THF[:, None])[:, 0]
    f = f_profile(m, t / T)
    x = x0[:, None] + f[None, :] * (xf - x0)[:, None]
    r2 = x[0] ** 2 + x[1] ** 2
    r = np.sqrt(r2)
    th1 = np.arctan2(x[1], x[0]) - np.arccos((r2 + L1**2 - L2**2) / (2 * L1 * r))
    th2 = math.pi - np.arccos((L1**2 + L2**2 - r2) / (2 * L1 * L2))
    return np.array([th1, th2])


def check_analytic() -> None:
    for m in (2, 3):
        th = exact_theta(m, np.array([0.0, T]))
        assert np.allclose(th[:, 0], TH0, atol=1e-12) and np.allclose(th[:, 1], THF, atol=1e-12), th


def accuracy(m: int, q: np.ndarray, cost: float) -> tuple[float, float]:
    """(|C - C*| / C*, max |dtheta|) for q of shape (2, 1001) at T_EVAL."""
    cstar = exact_cost(m)
    return abs(cost - cstar) / cstar, float(np.max(np.abs(q - exact_theta(m, T_EVAL))))


# --- bookkeeping ---------------------------------------------------------------------


def record(m, method, settings, cold, warm, cost, q, emax, note="", extra=None):
    cerr, dth = accuracy(m, q, cost) if q is not None else (float("nan"), float("nan"))
    row = dict(
        m=m,
        method=method,
        settings=settings,
        cold=cold,
        warm=warm,
        cost=cost,
        cerr=cerr,
        dth=dth,
        emax=emax,
        note=note,
        extra=extra or {},
    )
    ROWS.append(row)
    print(f"  {fmt_row(row)}", flush=True)
    return row


def _g(x, spec=".2e"):
    if x is None:
        return "n/a"
    if isinstance(x, str):
        return x
    if not np.isfinite(x):
        return "nan"
    return format(x, spec)


def fmt_row(r) -> str:
    return (
        f"m={r['m']} {r['method']:<9} {r['settings']:<28} "
        f"cold {_g(r['cold'], '7.3f'):>7}  warm {_g(r['warm'], '7.3f'):>7}  "
        f"|dC|/C* {_g(r['cerr'])}  max|dth| {_g(r['dth'])}  Emax {_g(r['emax'])}"
        + (f"  {r['note']}" if r["note"] else "")
    )


def timed(fn, repeats: int, cold_too: bool = True):
    """Run fn() 1 + repeats times; returns (cold seconds, median warm seconds, last result)."""
    t0 = time.perf_counter()
    out = fn()
    cold = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        warm.append(time.perf_counter() - t0)
    return cold, (statistics.median(warm) if warm else None), out


# --- ours ----------------------------------------------------------------------------


def base_spec(m: int) -> dict:
    with open(os.path.join(ROOT, "examples", f"msd-m{m}.json"), encoding="utf-8") as fh:
        spec = json.load(fh)
    spec["output"] = {"samples": SAMPLES}
    return spec


def run_ours(m: int, solver_opts: dict, repeats: int, label: str, method: str = "hybrid"):
    import solver

    spec = base_spec(m)
    spec["solver"] = dict(spec.get("solver", {}), **solver_opts)
    secs = []

    def call():
        r = solver.solve_spec(copy.deepcopy(spec))
        secs.append(r["seconds"])
        return r

    cold, warm, r = timed(call, repeats)
    q = np.asarray(r["trajectory"]["q"]).T
    t = np.asarray(r["trajectory"]["t"])
    assert t.size == SAMPLES and np.allclose(t, T_EVAL)
    warm_secs = (
        {k: statistics.median(s.get(k, 0.0) for s in secs[1:]) for k in secs[0]}
        if len(secs) > 1
        else {}
    )
    sh = r["stages"]["shooting"]
    note = r["status"]
    if sh is not None:
        note += f", newton {sh['iterations']}"
    note += f", N={r['stages']['paramopt']['order']} bfgs {r['stages']['paramopt']['iterations']}"
    return record(
        m,
        method,
        label,
        cold,
        warm,
        r["cost"],
        q,
        r["emax"],
        note,
        extra={"cold_seconds": secs[0], "warm_seconds": warm_secs},
    )


# --- shared initial guess: our parameter-optimization trajectory ----------------------


class Setup:
    """Problem, compiled Lagrangian and parameter-optimization guess for one m."""

    def __init__(self, m: int) -> None:
        from solver.contract.spec import SolverOptions
        from solver.derivation.euler_lagrange import compile_lagrangian
        from solver.method.hybrid import solve
        from solver.pipeline import build_problem

        self.m = m
        self.prob = build_problem(base_spec(m))
        self.L = compile_lagrangian(self.prob.lagrangian, self.prob.jet, self.prob.m)
        t0 = time.perf_counter()
        self.po = solve(self.prob, SolverOptions(shooting=False, order_max=20))
        self.guess_seconds = time.perf_counter() - t0
        self.n = self.prob.n

    def jet(self, t: np.ndarray, upto: int) -> np.ndarray:
        return self.po.trajectory.jet(t, upto)


# --- peer (a): scipy solve_bvp -------------------------------------------------------


def bvp_problem(setup: Setup, tol: float, nodes: int = 101):
    """``(call, finish)``: one solve_bvp call, and ``finish(sol) -> (cost, q at T_EVAL, note)``."""
    from scipy.integrate import solve_bvp

    m, n, L, prob = setup.m, setup.n, setup.L, setup.prob
    mn, dim = m * n, 2 * m * n
    start = prob.boundary.start.reshape(-1)
    end = prob.boundary.end.reshape(-1)
    x = np.linspace(0.0, T, nodes)
    y0 = L.canonical_from_jet(x, setup.jet(x, 2 * m - 1))

    def fun(t, y):
        return L.rhs(t, y, jacobian=False)[0]

    def fun_jac(t, y):
        _, jac, _ = L.rhs(t, y, jacobian=True)
        return jac

    ea = np.zeros((dim, dim))
    eb = np.zeros((dim, dim))
    ea[:mn, :mn] = np.eye(mn)
    eb[mn:, :mn] = np.eye(mn)

    def bc(ya, yb):
        return np.concatenate([ya[:mn] - start, yb[:mn] - end])

    def bc_jac(ya, yb):
        return ea, eb

    def call():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return solve_bvp(
                fun, bc, x, y0, fun_jac=fun_jac, bc_jac=bc_jac, tol=tol, max_nodes=100000
            )

    def finish(sol):
        note = f"status {sol.status} ({'ok' if sol.success else 'FAILED'}), nodes {sol.x.size}"
        if not sol.success:
            note += f": {sol.message}"
        # cost: F along the C1 cubic interpolant of the canonical state, composite Simpson
        tt = np.linspace(0.0, T, 20001)
        f = L.rhs(tt, sol.sol(tt), jacobian=False)[2]
        return float(simpson(f, tt)), sol.sol(T_EVAL)[:n], note

    return call, finish


def run_bvp(setup: Setup, tol: float, repeats: int, nodes: int = 101):
    call, finish = bvp_problem(setup, tol, nodes)
    cold, warm, sol = timed(call, repeats)
    cost, q, note = finish(sol)
    return record(
        setup.m,
        "solve_bvp",
        f"tol={tol:g}",
        cold,
        warm,
        cost,
        q,
        None,
        note,
        extra={"success": bool(sol.success), "nodes": int(sol.x.size)},
    )


def simpson(f: np.ndarray, t: np.ndarray) -> float:
    h = (t[-1] - t[0]) / (t.size - 1)
    return h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())


# --- peer (b): Hermite-Simpson collocation with CasADi + IPOPT ------------------------


def casadi_integrand(m: int):
    """CasADi Function F(X, u): X = (q, ..., q^(m-1)) (2m), u = q^(m) (2)."""
    import casadi as ca

    jet = [ca.SX.sym(f"q{k}", 2) for k in range(m + 1)]
    th1, th2 = jet[0][0], jet[0][0] + jet[0][1]
    x = ca.vertcat(L1 * ca.cos(th1) + L2 * ca.cos(th2), L1 * ca.sin(th1) + L2 * ca.sin(th2))
    # total time derivative: D g = sum_k dg/dq^(k) q^(k+1)
    d = x
    for order in range(m):
        d = sum((ca.jtimes(d, jet[k], jet[k + 1]) for k in range(order + 1)), ca.SX.zeros(2))
    f = ca.sumsqr(d)
    return ca.Function("F", [ca.vertcat(*jet[:m]), jet[m]], [f])


def hs_problem(setup: Setup, intervals: int):
    """``(build, w0, finish)``: the NLP constructor, its initial guess, and
    ``finish(solver, res) -> (cost, q at T_EVAL, note, success)``."""
    import casadi as ca
    from scipy.interpolate import BPoly

    m, n, prob = setup.m, setup.n, setup.prob
    nx = m * n
    h = T / intervals
    tn = np.linspace(0.0, T, intervals + 1)
    tm = tn[:-1] + h / 2
    # initial guess from the parameter-optimization jet
    jn = setup.jet(tn, m)  # (m+1, n, K)
    jm = setup.jet(tm, m)
    x_guess = jn[:m].reshape(nx, -1)
    u_guess = jn[m]
    xm_guess = jm[:m].reshape(nx, -1)
    um_guess = jm[m]
    start = prob.boundary.start.reshape(-1)
    end = prob.boundary.end.reshape(-1)
    F = casadi_integrand(m)

    def dyn(X, U):  # X (nx, K), U (n, K)
        return ca.vertcat(X[n:, :], U) if m > 1 else U

    def build():
        X = ca.SX.sym("X", nx, intervals + 1)
        U = ca.SX.sym("U", n, intervals + 1)
        XM = ca.SX.sym("XM", nx, intervals)
        UM = ca.SX.sym("UM", n, intervals)
        fn = F.map(intervals + 1)(X, U)
        fmid = F.map(intervals)(XM, UM)
        J = h / 6 * (ca.sum2(fn[:, :-1]) + ca.sum2(fn[:, 1:]) + 4 * ca.sum2(fmid))
        Dn = dyn(X, U)
        Dm = dyn(XM, UM)
        g_mid = XM - (X[:, :-1] + X[:, 1:]) / 2 - h / 8 * (Dn[:, :-1] - Dn[:, 1:])
        g_simp = X[:, 1:] - X[:, :-1] - h / 6 * (Dn[:, :-1] + 4 * Dm + Dn[:, 1:])
        g_bc = ca.vertcat(X[:, 0] - start, X[:, -1] - end)
        w = ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(XM), ca.vec(UM))
        g = ca.vertcat(ca.vec(g_mid), ca.vec(g_simp), g_bc)
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-12, "ipopt.sb": "yes"}
        return ca.nlpsol("S", "ipopt", {"x": w, "f": J, "g": g}, opts)

    # CasADi vec() is column-major: node by node, matching the .T.reshape below
    w0 = np.concatenate(
        [
            x_guess.T.reshape(-1),
            u_guess.T.reshape(-1),
            xm_guess.T.reshape(-1),
            um_guess.T.reshape(-1),
        ]
    )

    def finish(S, res):
        stats = S.stats()
        w = np.asarray(res["x"]).ravel()
        Xs = w[: nx * (intervals + 1)].reshape(intervals + 1, nx).T  # (nx, K)
        Us = w[nx * (intervals + 1) : (nx + n) * (intervals + 1)].reshape(intervals + 1, n).T
        # interpolate q by piecewise Hermite polynomials matching q..q^(m) at the nodes
        q = np.empty((n, SAMPLES))
        for i in range(n):
            derivs = np.stack([Xs[k * n + i] for k in range(m)] + [Us[i]], axis=1)
            q[i] = BPoly.from_derivatives(tn, derivs)(T_EVAL)
        note = f"{stats['return_status']}, iters {stats['iter_count']}, vars {w.size}"
        return float(res["f"]), q, note, bool(stats["success"])

    return build, w0, finish


def run_hs(setup: Setup, intervals: int, repeats: int):
    build, w0, finish = hs_problem(setup, intervals)
    # cold = NLP construction + first solve; warm = median of solves reusing the NLP object
    t0 = time.perf_counter()
    S = build()
    t_build = time.perf_counter() - t0
    solve_once = lambda: S(x0=w0, lbg=0, ubg=0)  # noqa: E731
    cold, warm, res = timed(solve_once, repeats)
    cold += t_build
    cost, q, note, success = finish(S, res)
    return record(
        setup.m,
        "hs-ipopt",
        f"intervals={intervals}",
        cold,
        warm,
        cost,
        q,
        None,
        f"{note}, build {t_build:.2f}s",
        extra={"success": success},
    )


# --- report --------------------------------------------------------------------------


def table() -> str:
    head = (
        f"{'m':>1} {'method':<9} {'settings':<34} {'cold s':>7} {'warm s':>7} "
        f"{'|C-C*|/C*':>9} {'max|dth|':>9} {'E_max':>8}  note"
    )
    lines = [head, "-" * len(head)]
    for r in ROWS:
        lines.append(
            f"{r['m']:>1} {r['method']:<9} {r['settings']:<34} {_g(r['cold'], '7.3f'):>7} "
            f"{_g(r['warm'], '7.3f'):>7} {_g(r['cerr'], '9.1e'):>9} {_g(r['dth'], '9.1e'):>9} "
            f"{_g(r['emax'], '8.1e'):>8}  {r['note']}"
        )
    return "\n".join(lines)


def breakdown() -> str:
    lines = [
        "seconds dict of our runs (cold call | median of warm calls):",
        f"{'m':>1} {'method':<9} {'settings':<34} {'compile':>15} {'paramopt':>15} "
        f"{'shooting':>15} {'total':>15}",
    ]
    for r in ROWS:
        if r["method"] not in ("hybrid", "paramopt"):
            continue
        c, w = r["extra"]["cold_seconds"], r["extra"]["warm_seconds"]
        cells = [
            f"{c.get(k, 0.0):6.3f} |{w.get(k, float('nan')):6.3f}"
            for k in ("compile", "paramopt", "shooting", "total")
        ]
        lines.append(
            f"{r['m']:>1} {r['method']:<9} {r['settings']:<34} "
            + " ".join(f"{x:>15}" for x in cells)
        )
    return "\n".join(lines)


def ratios() -> str:
    lines = [
        "time ratios, ours (hybrid, warm) / cheapest peer setting (warm) with max|dth| <= ours:"
    ]
    for m in sorted({r["m"] for r in ROWS}):
        ours = [r for r in ROWS if r["m"] == m and r["method"] == "hybrid"]
        for peer in ("solve_bvp", "hs-ipopt"):
            cands = [
                r
                for r in ROWS
                if r["m"] == m
                and r["method"] == peer
                and r["extra"].get("success", True)
                and np.isfinite(r["dth"])
            ]
            if not cands:
                continue
            best = min(cands, key=lambda r: r["dth"])
            for o in ours:
                ok = [r for r in cands if r["dth"] <= o["dth"]]
                t_o = o["warm"] if o["warm"] is not None else o["cold"]
                if ok:
                    p = min(ok, key=lambda r: r["warm"] if r["warm"] is not None else r["cold"])
                    t_p = p["warm"] if p["warm"] is not None else p["cold"]
                    lines.append(
                        f"  m={m} ours [{o['settings']}] {t_o:.3f}s (dth {o['dth']:.1e}) vs "
                        f"{peer} [{p['settings']}] {t_p:.3f}s (dth {p['dth']:.1e}): "
                        f"ratio {t_o / t_p:.2f}"
                    )
                else:
                    lines.append(
                        f"  m={m} ours [{o['settings']}] {t_o:.3f}s (dth {o['dth']:.1e}) vs "
                        f"{peer}: no setting reaches it (best {best['settings']}: "
                        f"dth {best['dth']:.1e}, {best['warm'] or best['cold']:.3f}s)"
                    )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one setting per method, m = 3 only")
    ap.add_argument(
        "--repeats", type=int, default=None, help="warm runs per setting (default 3, quick 1)"
    )
    ap.add_argument("--m", type=int, nargs="*", default=None, help="which m (default 3 2; quick 3)")
    ap.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = ap.parse_args()
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else 3)
    ms = args.m or ([3] if args.quick else [3, 2])
    check_analytic()
    t_start = time.perf_counter()

    fast = dict(order_max=30, order_step=30, paramopt="newton", intervals=100, substeps=1)
    if args.quick:
        hybrid_settings = [fast, dict(order_max=20, intervals=100, substeps=1)]
        bvp_tols = [1e-6]
        hs_meshes = [400]
    else:
        hybrid_settings = [fast, dict(fast, intervals=60), dict(fast, order_max=20, order_step=20)]
        hybrid_settings += [dict(order_max=o, intervals=100, substeps=1) for o in (10, 15, 20, 30)]
        hybrid_settings += [
            dict(order_max=20, intervals=50, substeps=1),
            dict(order_max=20, intervals=50, substeps=2),
            dict(order_max=20, intervals=100, substeps=2),
        ]
        bvp_tols = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
        hs_meshes = [100, 200, 400, 800]

    for m in ms:
        print(f"== m = {m}: C* = {exact_cost(m):.6f}", flush=True)
        for _k, s in enumerate(hybrid_settings):
            label = f"N={s['order_max']} p={s['intervals']} sub={s['substeps']}"
            if s.get("paramopt") == "newton":
                label += " newton direct"
            run_ours(m, s, repeats, label)
        run_ours(m, dict(order_max=20, shooting=False), repeats, "N=20 shooting=False", "paramopt")
        setup = Setup(m)
        print(
            f"  (peer initial guess: paramopt N=20, {setup.guess_seconds:.3f}s, not in peer times)"
        )
        for tol in bvp_tols:
            run_bvp(setup, tol, repeats)
        for p in hs_meshes:
            run_hs(setup, p, repeats)

    print()
    print(
        f"Table 1 problem, T_EVAL = {SAMPLES} times; times: wall seconds, cold = first call in "
        f"process, warm = median of {repeats}; E_max n/a for peers (see docstring)"
    )
    print(table())
    print()
    print(breakdown())
    print()
    print(ratios())
    print(
        f"\nbenchmark wall time {time.perf_counter() - t_start:.1f}s, load average "
        f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(ROWS, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
