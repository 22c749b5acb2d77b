"""Race: examples/msd-m3.json as shipped vs Hermite-Simpson/IPOPT vs solve_bvp.

Run by hand (not a test)::

    .venv/bin/python bench/race.py                 # the race, 7 interleaved rounds
    .venv/bin/python bench/race.py --extras        # also: cold start, MCTC/geodesic, reproduce
    .venv/bin/python bench/race.py --latency       # also: msd-m1 submit -> succeeded, embedded
    .venv/bin/python bench/race.py --cold          # only: cold start, new process, cache present
    .venv/bin/python bench/race.py --torque        # only: MCTC and the planar n-link arm

One process, one BLAS thread (as a worker runs), the three methods interleaved round by
round, so that the load of a shared machine hits them alike: the ratios are what counts.

- ``ours``: ``solver.solve_spec`` on examples/msd-m3.json exactly as shipped (Newton
  parameter optimization, numba backend, 101 output samples, analysis included);
  accuracy max|dtheta| at its 101 output times against the analytic minimum-jerk
  solution (straight hand path, inverse kinematics).
- ``hs-ipopt``: Hermite-Simpson collocation in CasADi + IPOPT on our derived Lagrangian
  (:mod:`_peer`), on the smallest mesh of :data:`_peer.MESHES` whose cost agrees with ours to
  1e-8 (relative), the NLP built once (its construction reported apart), solves reusing it;
  max|dtheta| at its nodes.
- ``solve_bvp``: scipy's collocation on our canonical system with its exact Jacobian,
  tol 1e-7 (:func:`solver_bench.bvp_problem`); max|dtheta| at 1001 times.

``--torque``: Table 3 tasks (mctc-h-T1-T2, mctc-v-T1-T4), T1->T2 at T = 0.5, 2, 4 s and MCTC
on the planar arm of 2, 3, 4 links (0.8 s between joint postures): ours warm (kernels
compiled) against the matched HS peer, interleaved; a problem ours does not solve prints its
diagnosis (statuses, messages, residual history).

Both peers start from our parameter-optimization trajectory (order 20), which is not
included in their times. The split of ours (compile / parameter optimization / shooting /
output / analysis) comes from a second, stage-by-stage run per round.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import copy  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import _peer  # noqa: E402
import solver_bench as sb  # noqa: E402

EXAMPLES = HERE.parent / "examples"
SPEC = json.loads((EXAMPLES / "msd-m3.json").read_text())


def _median(xs: list[float]) -> float:
    return statistics.median(xs)


def ours_call() -> dict:
    import solver

    return solver.solve_spec(copy.deepcopy(SPEC))


def ours_accuracy(result: dict) -> float:
    t = np.asarray(result["trajectory"]["t"])
    q = np.asarray(result["trajectory"]["q"]).T
    return float(np.max(np.abs(q - sb.exact_theta(3, t))))


def ours_split() -> dict[str, float]:
    """Stage times of one solve of the spec, output and analysis timed on their own."""
    from solver.contract.spec import ProblemSpec
    from solver.method.hybrid import solve
    from solver.pipeline import _analysis, build_problem

    spec = ProblemSpec.model_validate(copy.deepcopy(SPEC))
    t0 = time.perf_counter()
    problem = build_problem(spec)
    build = time.perf_counter() - t0
    solution = solve(problem, spec.solver)
    t1 = time.perf_counter()
    t = np.linspace(0.0, problem.duration, spec.output.samples)
    jet = solution.trajectory.jet(t, 2)
    solution.coefficients(spec.output.order)
    t2 = time.perf_counter()
    _analysis(spec, solution, t, jet, {})
    t3 = time.perf_counter()
    s = solution.seconds
    return {
        "build": build,
        "compile": s["compile"],
        "paramopt": s["paramopt"],
        "shooting": s.get("shooting", 0.0),
        "output": t2 - t1,
        "analysis": t3 - t2,
    }


def race(rounds: int) -> dict[str, float]:
    print(f"load average at start: {os.getloadavg()}", flush=True)
    setup = sb.Setup(3)  # compiles the kernels (backend auto): ours runs on them, warm
    print("  the peer's mesh: the smallest whose cost agrees with ours to 1e-8", flush=True)
    peer, _ = _peer.matched(SPEC, ours_call()["cost"])
    assert peer is not None, "no Hermite-Simpson mesh agrees with our cost to 1e-8"
    hs_build = peer.build_seconds
    bvp_call, bvp_finish = sb.bvp_problem(setup, 1e-7)

    runs = {
        "ours": lambda: ours_call(),
        "hs-ipopt": peer.solve,
        "solve_bvp": bvp_call,
    }
    times: dict[str, list[float]] = {k: [] for k in runs}
    outputs: dict[str, object] = {}
    for name, fn in runs.items():  # first calls (cold for ours: compilation in this process)
        t0 = time.perf_counter()
        outputs[name] = fn()
        print(f"  first call {name}: {time.perf_counter() - t0:.3f} s", flush=True)
    splits = []
    for r in range(rounds):
        for name, fn in runs.items():
            t0 = time.perf_counter()
            outputs[name] = fn()
            times[name].append(time.perf_counter() - t0)
        splits.append(ours_split())
        print(
            f"  round {r + 1}: " + ", ".join(f"{k} {v[-1]:.3f}" for k, v in times.items()),
            flush=True,
        )

    ours = outputs["ours"]
    hs_cost, hs_note = peer.cost(outputs["hs-ipopt"]), f"K = {peer.intervals}, {peer.status()}"
    bvp_cost, bvp_q, bvp_note = bvp_finish(outputs["solve_bvp"])
    acc = {
        "ours": ours_accuracy(ours),
        "hs-ipopt": peer.node_error(outputs["hs-ipopt"], lambda t: sb.exact_theta(3, t)),
        "solve_bvp": sb.accuracy(3, bvp_q, bvp_cost)[1],
    }
    cost = {"ours": ours["cost"], "hs-ipopt": hs_cost, "solve_bvp": bvp_cost}
    cstar = sb.exact_cost(3)
    print(
        f"\nmsd-m3 race, {rounds} interleaved rounds (median [min .. max] wall s); "
        f"HS NLP construction {hs_build:.2f} s (not in the times)"
    )
    print(
        f"  {'method':<10} {'median':>8} {'min':>8} {'max':>8} "
        f"{'max|dth|':>9} {'|C-C*|/C*':>9}  note"
    )
    notes = {
        "ours": f"{ours['status']}, {ours['backend']}, N={ours['stages']['paramopt']['order']}, "
        f"newton {ours['stages']['shooting']['iterations']}",
        "hs-ipopt": hs_note,
        "solve_bvp": bvp_note,
    }
    for name, ts in times.items():
        print(
            f"  {name:<10} {_median(ts):8.3f} {min(ts):8.3f} {max(ts):8.3f} {acc[name]:9.1e} "
            f"{abs(cost[name] - cstar) / cstar:9.1e}  {notes[name]}"
        )
    ratio_hs = [a / b for a, b in zip(times["ours"], times["hs-ipopt"], strict=True)]
    ratio_bvp = [a / b for a, b in zip(times["ours"], times["solve_bvp"], strict=True)]
    print(
        f"  ours / hs-ipopt per round: median {_median(ratio_hs):.3f} "
        f"[{min(ratio_hs):.3f} .. {max(ratio_hs):.3f}]  (target <= 0.5)"
    )
    print(f"  ours / solve_bvp per round: median {_median(ratio_bvp):.3f}")
    keys = splits[0].keys()
    print(
        "  split of ours (median s): "
        + ", ".join(f"{k} {_median([s[k] for s in splits]):.4f}" for k in keys)
    )
    print(f"load average at end: {os.getloadavg()}", flush=True)
    return {"hs": _median(times["hs-ipopt"]), "ours": _median(times["ours"])}


COLD = r"""
import time
start = time.perf_counter()
import json, sys
import solver
result = solver.solve_spec(json.load(open(sys.argv[1])), cache_dir=sys.argv[2])
print(json.dumps({"seconds": time.perf_counter() - start, "success": result["success"],
                  "compile": result["seconds"]["compile"], "sympy": "sympy" in sys.modules}))
"""


#: The peer of a cold start: a new process importing what every numerical Python program
#: imports (the ratio to it is what stays comparable under load).
PEER = "import numpy, scipy.integrate"


def _wall(cmd: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=HERE.parent)
    return time.perf_counter() - t0, proc.stdout


def cold_start(runs: int = 5) -> None:
    """New process, compiled cache present: wall time to the first result (in-process, and
    ``armopt solve``), each run next to :data:`PEER`; medians of ``runs``."""
    spec = str(EXAMPLES / "msd-m3.json")
    armopt = str(Path(sys.executable).with_name("armopt"))
    with tempfile.TemporaryDirectory() as cache:
        wall, out = _wall([sys.executable, "-c", COLD, spec, cache])
        inner = json.loads(out.strip().splitlines()[-1])
        print(
            f"  cold process, empty cache (compiles): {wall:.2f} s wall "
            f"(compile {inner['compile']:.2f} s)",
            flush=True,
        )
        print(f"  load average: {os.getloadavg()}")
        rows = []
        for _ in range(runs):
            peer = _wall([sys.executable, "-c", PEER])[0]
            wall, out = _wall([sys.executable, "-c", COLD, spec, cache])
            cli = _wall([armopt, "solve", spec, "--cache-dir", cache])[0]
            inner = json.loads(out.strip().splitlines()[-1])
            rows.append((peer, wall, cli))
            print(
                f"  cache present: solve_spec {wall:.2f} s wall "
                f"(in-process {inner['seconds']:.2f} s, "
                f"compile {inner['compile']:.2f} s, sympy imported: {inner['sympy']}), "
                f"armopt solve {cli:.2f} s; peer {peer:.2f} s",
                flush=True,
            )
        peer, wall, cli = (_median([r[i] for r in rows]) for i in range(3))
        print(
            f"  median of {runs}: solve_spec {wall:.2f} s = {wall / peer:.2f} peer, armopt solve "
            f"{cli:.2f} s = {cli / peer:.2f} peer (peer `{PEER}` {peer:.2f} s)"
        )
        print(f"  load average: {os.getloadavg()}", flush=True)


def warm_examples(names: list[str], hs: float, repeats: int = 5) -> None:
    import solver

    for name in names:
        spec = json.loads((EXAMPLES / f"{name}.json").read_text())
        solver.solve_spec(copy.deepcopy(spec))
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = solver.solve_spec(copy.deepcopy(spec))
            ts.append(time.perf_counter() - t0)
        print(
            f"  {name:<18} warm median {_median(ts):.3f} s = {_median(ts) / hs:.3f} HS/IPOPT "
            f"({r['status']}, "
            f"N={r['stages']['paramopt']['order']}, cost {r['cost']:.10g})",
            flush=True,
        )


def reproduce_times(hs: float) -> None:
    """``armopt reproduce`` in this process, every example Lagrangian compiled beforehand."""
    from solver import build_problem, compile_lagrangian
    from solver.reproduce import reproduce

    t0 = time.perf_counter()
    for path in sorted(EXAMPLES.glob("*.json")):
        spec = json.loads(path.read_text())
        if spec["boundary"].get("redundancy") is None:
            problem = build_problem(spec)
            compile_lagrangian(problem.lagrangian, problem.jet, problem.m)
    print(f"  (compiling the example Lagrangians first: {time.perf_counter() - t0:.1f} s)")
    for paper in (False, True):
        out = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(out):
            code = reproduce(EXAMPLES, paper=paper)
        wall = time.perf_counter() - t0
        label = "--paper (BFGS)" if paper else "default (Newton)"
        print(
            f"  armopt reproduce {label}: {wall:.2f} s = {wall / hs:.1f} HS/IPOPT solves, "
            f"exit {code}",
            flush=True,
        )


def latency(submissions: int, cache: str) -> None:
    """msd-m1 as shipped, submit -> succeeded on the embedded default, 1 s vs 0.1 s polling."""
    import _stack
    import httpx

    from service.core.db import migrate

    spec = json.loads((EXAMPLES / "msd-m1.json").read_text())
    for interval in (1.0, 0.1):
        with tempfile.TemporaryDirectory() as tmp:
            db = f"sqlite:///{tmp}/armopt.db"
            migrate(db)
            env = _stack.environment(
                database_url=db,
                broker_url=f"sqla+sqlite:///{tmp}/broker.sqlite",
                broker_polling_interval=interval,
                cache_dir=cache,
                web_dir="",
            )
            port = _stack.free_port()
            api = _stack.api(env, Path(tmp) / "api.log", port)
            # the worker warms up (compiles the example costs, or loads them from the cache)
            worker = _stack.Process(["worker", "--concurrency", "1"], env, Path(tmp) / "worker.log")
            worker.wait_for(b" ready.", timeout=900)
            try:
                lat = []
                with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
                    for i in range(submissions + 1):
                        t0 = time.perf_counter()
                        job = client.post(
                            "/v1/jobs", json={**spec, "label": f"lat{i}", "fresh": True}
                        ).json()
                        while client.get(f"/v1/jobs/{job['id']}").json()["state"] not in (
                            "succeeded",
                            "failed",
                            "cancelled",
                        ):
                            time.sleep(0.01)
                        if i:  # the first job is the worker's first solve
                            lat.append(time.perf_counter() - t0)
                print(
                    f"  polling {interval:.1f} s: msd-m1 submit -> succeeded median "
                    f"{_median(lat):.3f} s "
                    f"[{min(lat):.3f} .. {max(lat):.3f}] over {len(lat)} jobs",
                    flush=True,
                )
            finally:
                worker.stop()
                api.stop()


#: The planar arms of tests/solver/test_planar.py (2-4 links), MCTC between joint postures.
LINKS = [
    {"l": 0.30, "m": 2.0, "r": 0.14, "I": 0.030},
    {"l": 0.27, "m": 1.3, "r": 0.12, "I": 0.020},
    {"l": 0.18, "m": 0.5, "r": 0.08, "I": 0.004},
]
LINKS4 = LINKS[:2] + [
    {"l": 0.12, "m": 0.4, "r": 0.05, "I": 0.002},
    {"l": 0.08, "m": 0.2, "r": 0.04, "I": 0.001},
]
POSTURES = {
    2: ([0.3, 1.2], [1.0, 0.7]),
    3: ([0.3, 1.2, 0.5], [1.0, 0.7, 0.1]),
    4: ([0.3, 1.2, 0.5, 0.2], [1.0, 0.7, 0.1, -0.2]),
}


def planar_spec(n: int) -> dict:
    """MCTC on the planar n-link arm, 0.8 s between joint postures."""
    q0, qf = POSTURES[n]
    return {
        "label": f"planar {n}-link MCTC",
        "model": {"type": "planar", "links": LINKS4 if n == 4 else LINKS[:n]},
        "cost": {"type": "mctc"},
        "duration": 0.8,
        "boundary": {"type": "discrete", "start": {"q": q0}, "end": {"q": qf}},
        "solver": {"order_max": 15, "intervals": 100},
    }


def torque_specs() -> dict[str, dict]:
    """The torque-cost and n-link problems of the race: Table 3 tasks, T1->T2 at other
    durations, the planar arm of 2, 3 and 4 links."""
    specs = {
        name: json.loads((EXAMPLES / f"{name}.json").read_text())
        for name in ("mctc-h-T1-T2", "mctc-v-T1-T4")
    }
    for duration in (0.5, 2.0, 4.0):
        spec = copy.deepcopy(specs["mctc-h-T1-T2"])
        spec["duration"] = duration
        specs[f"mctc-h-T1-T2 T={duration:g}"] = spec
    for n in (2, 3, 4):
        specs[f"planar{n} mctc"] = planar_spec(n)
    return specs


def torque_race(rounds: int, only: str | None) -> None:
    """Ours warm against the matched HS/IPOPT peer, interleaved round by round."""
    import solver
    from solver.derivation.euler_lagrange import compile_problem

    print(f"load average at start: {os.getloadavg()}", flush=True)
    rows = []
    for name, spec in torque_specs().items():
        if only and only not in name:
            continue
        print(f"\n{name}:", flush=True)
        t0 = time.perf_counter()
        first = solver.solve_spec(copy.deepcopy(spec))
        cold = time.perf_counter() - t0
        # warm means compiled: the kernels now (the first solve ran without them if new)
        compile_problem(solver.build_problem(copy.deepcopy(spec)), backend="numba")
        ours = solver.solve_spec(copy.deepcopy(spec))
        print(
            f"  ours first solve {cold:.2f} s ({first.backend}), {ours.status}: "
            f"C={ours.cost}, {ours.message}",
            flush=True,
        )
        if not ours.success:
            sh = ours.stages.shooting
            print(
                f"  diagnosis: {ours.stages.paramopt.message} (C={ours.stages.paramopt.cost}, "
                f"N={ours.stages.paramopt.order}); {sh.message if sh else 'no shooting'}; "
                f"residuals {[f'{r:.3g}' for r in sh.residual_history] if sh else []}"
            )
            rows.append((name, None, None, None, None, ours.status))
            continue
        peer, _ = _peer.matched(spec, ours.cost)
        if peer is None:
            rows.append((name, None, None, None, None, "no HS mesh agrees to 1e-8"))
            continue
        times: dict[str, list[float]] = {"ours": [], "peer": []}
        for _ in range(rounds):
            t0 = time.perf_counter()
            solver.solve_spec(copy.deepcopy(spec))
            times["ours"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            peer.solve()
            times["peer"].append(time.perf_counter() - t0)
        ratio = _median([a / b for a, b in zip(times["ours"], times["peer"], strict=True)])
        rows.append(
            (
                name,
                _median(times["ours"]),
                _median(times["peer"]),
                peer.intervals,
                ratio,
                ours.status,
            )
        )
        print(
            f"  ours {_median(times['ours']):.3f} s, HS K={peer.intervals} "
            f"{_median(times['peer']):.3f} s (build {peer.build_seconds:.2f} s): "
            f"ours / peer {ratio:.2f}",
            flush=True,
        )
    print(f"\ntorque costs and n links, medians of {rounds} interleaved rounds:")
    print(f"  {'problem':<22} {'ours s':>7} {'HS s':>7} {'K':>5} {'ours/HS':>8}  status")
    for name, a, b, k, ratio, status in rows:
        if a is None:
            print(f"  {name:<22} {'-':>7} {'-':>7} {'-':>5} {'-':>8}  {status}")
        else:
            print(f"  {name:<22} {a:7.3f} {b:7.3f} {k:5d} {ratio:8.2f}  {status}")
    print(f"load average at end: {os.getloadavg()}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument(
        "--extras",
        action="store_true",
        help="cold start, MCTC and geodesic examples, armopt reproduce",
    )
    parser.add_argument("--latency", action="store_true", help="embedded service latency of msd-m1")
    parser.add_argument(
        "--cold",
        action="store_true",
        help="only the cold start (new process, empty then present cache)",
    )
    parser.add_argument("--submissions", type=int, default=15)
    parser.add_argument(
        "--cache-dir",
        default=str(HERE.parent / ".armopt-cache"),
        help="the workers' compiled-kernel cache (--latency)",
    )
    parser.add_argument(
        "--torque",
        action="store_true",
        help="only: MCTC and the planar n-link arm against the matched HS peer",
    )
    parser.add_argument("--only", default=None, help="with --torque: problems whose name has this")
    args = parser.parse_args()
    if args.torque:
        torque_race(args.rounds, args.only)
        return
    if args.cold:
        print("cold start (new process):")
        cold_start()
        print(f"load average at exit: {os.getloadavg()}")
        return
    figures = race(args.rounds)
    if args.extras:
        print("\ncold start (new process):")
        cold_start()
        print("\nwarm examples:")
        warm_examples(
            ["mctc-h-T1-T2", "mctc-v-T1-T6", "geodesic-1-2", "geodesic-w1-1-4", "msd-m1"],
            figures["hs"],
        )
        print("\nreproduce:")
        reproduce_times(figures["hs"])
    if args.latency:
        print("\nembedded service latency:")
        latency(args.submissions, args.cache_dir)
    print(f"load average at exit: {os.getloadavg()}")


if __name__ == "__main__":
    main()
