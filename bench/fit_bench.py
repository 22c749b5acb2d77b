"""Inverse optimal control benchmark: recovery error against noise and wall time.

The synthetic subject of the tests (0.8 msd(3) + 0.2 joint-angle jerk on Table 1's arm and
boundary, 120 of 1001 samples) with Gaussian noise of 0, 0.001, 0.003 and 0.01 rad:

- ``residual``: :func:`solver.applications.inverse.residual_fit` (30 bootstrap replicates) in
  process;
- ``bilevel``: the fit task's ``auto`` path: the simplex grid solved by hybrid solves in a
  pool of 1 or 2 worker processes (as the service fans the grid out as jobs: each worker has
  derived and compiled the 0.5 / 0.5 mixture, as a warm service worker has; a new mixture
  compiles), then :func:`solver.applications.inverse.bilevel_fit` refines inline from the better of
  the
  grid's best and the residual fit's weights, its inner solves by
  :class:`solver.applications.inverse.MixturePredictor` (Newton within the expansion, no
  compilation),
  as the fit task does. The prediction job (one hybrid solve at the fitted weights) is
  timed apart (``predict s``).

Targets: a residual fit under 1 s; a two-term bilevel fit under 30 s with 2 workers.

``--arm4``: a three-term residual fit (MCTC with gravity, joint jerk, geodesic with
gravity) of one 3-D reach of the 4-DOF arm (a minimum-jerk joint movement, 200 Hz, its
shoulder, elbow and hand markers with 2 mm noise converted by
:func:`solver.formulation.models.arm4.marker_angles`), each in a fresh process: ``cold``
with an empty kernel cache (derivation and compilation included), ``warm`` with the cache
the cold run filled.

    .venv/bin/python bench/fit_bench.py                 # all noise levels, 1 and 2 workers
    .venv/bin/python bench/fit_bench.py --quick         # noise 0.003 only
    .venv/bin/python bench/fit_bench.py --arm4          # arm4, three terms, cold and warm
    .venv/bin/python bench/fit_bench.py --recorded      # 500 samples, gaps, 2 and 3 terms
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solver import solve_spec  # noqa: E402
from solver.applications.inverse import (  # noqa: E402
    MixturePredictor,
    bilevel_fit,
    measure,
    mixture_cost,
    predicted_distance,
    residual_fit,
    simplex_grid,
)
from tests.fit_subjects import (  # noqa: E402
    HAND_JERK,
    JOINT_JERK,
    MCTC,
    _optimal,
    specs,
    subject,
    task,
)

MIX = [(0.8, HAND_JERK), (0.2, JOINT_JERK)]
TERMS = [HAND_JERK, JOINT_JERK]


def _solve(weights: list[float]) -> tuple[list[float], list[list[float]]] | None:
    spec = task("msd-m3")
    spec["cost"] = mixture_cost(TERMS, weights)
    spec["output"] = {"samples": 401}
    doc = solve_spec(spec)
    if not doc["success"]:
        return None
    return doc["trajectory"]["t"], doc["trajectory"]["q"]


def _warm(_: int) -> None:
    _solve([0.5, 0.5])  # derive and compile in the worker process


def bilevel(
    t: np.ndarray, q: np.ndarray, workers: int, grid: int, tol: float, start: np.ndarray
) -> dict:
    movement = measure(t, q, 3)
    model, costs = specs("msd-m3", TERMS)

    def distance(out: tuple | None) -> float | None:
        return None if out is None else predicted_distance(movement, *out)

    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(_warm, range(workers)))
        begin = time.perf_counter()
        points = simplex_grid(2, grid)
        solved = list(pool.map(_solve, [w.tolist() for w in points]))
        landscape = [(w.tolist(), distance(out)) for w, out in zip(points, solved, strict=True)]
        grid_s = time.perf_counter() - begin
        predictor = MixturePredictor(model, costs, movement)
        fit = bilevel_fit(predictor, 2, grid=grid, tol=tol, landscape=landscape, start=start)
        seconds = time.perf_counter() - begin
    begin = time.perf_counter()
    _solve(fit.raw_weights.tolist())
    predict = time.perf_counter() - begin
    return {
        "raw_weights": fit.raw_weights.tolist(),
        "seconds": seconds,
        "grid_s": grid_s,
        "predict_s": predict,
        "solves": len(points),
        "inner": fit.evaluations + 1,
        "distance": fit.distance,
    }


ARM4_TERMS = [
    {"type": "mctc", "plane": "vertical"},
    {"type": "expression", "m": 3, "lagrangian": "d3q1**2 + d3q2**2 + d3q3**2 + d3q4**2"},
    {"type": "geodesic", "gravity_weight": 1.0},
]


def arm4_run(cache_dir: str) -> dict:
    """One arm4 three-term residual fit in this process with the kernel cache ``cache_dir``."""
    from solver.contract.spec import ProblemSpec
    from solver.derivation.kernels import set_default_cache_dir
    from solver.formulation.models import arm4

    begin = time.perf_counter()
    set_default_cache_dir(cache_dir)
    t = np.linspace(0.0, 1.0, 201)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    q0, q1 = np.array([0.9, -0.4, 0.5, 1.5]), np.array([1.8, 0.2, 0.1, 0.7])
    q = q0[:, None] + np.outer(q1 - q0, s)
    shoulder = np.array([[0.1], [0.2], [1.4]])
    rng = np.random.default_rng(1)
    markers = [
        x + 0.002 * rng.standard_normal(x.shape)
        for x in (
            np.repeat(shoulder, t.size, axis=1),
            shoulder + arm4.elbow_position(q),
            shoulder + arm4.forward_kinematics(q),
        )
    ]
    angles = arm4.marker_angles(*markers)
    spec = ProblemSpec.model_validate(
        {
            "model": {"type": "arm4", "l1": angles.l1, "l2": angles.l2},
            "cost": {"type": "sum", "terms": [{"weight": 1.0, "cost": c} for c in ARM4_TERMS]},
            "boundary": {
                "type": "discrete",
                "start": {"q": q0.tolist()},
                "end": {"q": q1.tolist()},
            },
        }
    )
    fit = residual_fit(
        spec.model, [term.cost for term in spec.cost.terms], t, angles.q, bootstrap=0
    )
    return {
        "seconds": time.perf_counter() - begin,
        "raw_weights": fit.raw_weights.tolist(),
        "residual_norm": fit.residual_norm,
    }


def arm4_bench() -> list[dict]:
    """The cold and warm arm4 fits, each in a fresh process (module notes)."""
    rows = []
    with tempfile.TemporaryDirectory() as cache_dir:
        for state in ("cold", "warm"):
            out = subprocess.run(
                [sys.executable, __file__, "--arm4-run", cache_dir],
                check=True,
                capture_output=True,
                text=True,
            )
            rows.append(
                {
                    "method": "arm4 residual, 3 terms",
                    "cache": state,
                    **json.loads(out.stdout.strip().splitlines()[-1]),
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    return rows


def recorded_like(mixture: list, noise: float = 0.003, samples: int = 500, seed: int = 7):
    """``(t, q)``: the optimal movement of ``mixture`` like a recording, ``samples`` irregular
    samples of 1001 with two gaps (0.22-0.31 s and 0.62-0.67 s: a marker hidden) and
    N(0, noise^2) rad."""
    t, q = _optimal("msd-m3", json.dumps(mixture))
    rng = np.random.default_rng(seed)
    seen = np.flatnonzero(~(((t > 0.22) & (t < 0.31)) | ((t > 0.62) & (t < 0.67))))
    inner = rng.choice(seen[1:-1], samples - 2, replace=False)
    idx = np.sort(np.r_[seen[0], inner, seen[-1]])
    return t[idx], q[:, idx] + noise * rng.standard_normal((q.shape[0], idx.size))


def recorded(repeats: int) -> None:
    """End to end on recorded-like subjects, 2 and 3 terms, in this process: the residual
    fit (30 bootstrap replicates), the bilevel refinement from it (MixturePredictor, inline)
    and the prediction (a hybrid solve at the fitted weights); the first run is cold (this
    process has compiled nothing of the terms), the others warm."""
    import os

    print(f"load average at start: {os.getloadavg()}", flush=True)
    for mixture in (MIX, [(0.6, HAND_JERK), (0.3, JOINT_JERK), (0.1, MCTC)]):
        terms = [c for _, c in mixture]
        model, costs = specs("msd-m3", terms)
        t, q = recorded_like(mixture)
        walls = []
        for _ in range(repeats):
            begin = time.perf_counter()
            fit = residual_fit(model, costs, t, q)
            residual_s = time.perf_counter() - begin
            movement = measure(t, q, 3)
            refined = bilevel_fit(
                MixturePredictor(model, costs, movement),
                len(terms),
                grid=3,
                tol=1e-3,
                start=fit.raw_weights,
            )
            bilevel_s = time.perf_counter() - begin - residual_s
            spec = task("msd-m3")
            spec["cost"] = mixture_cost(terms, refined.raw_weights.tolist())
            doc = solve_spec(spec)
            walls.append(time.perf_counter() - begin)
            print(
                f"  {len(terms)} terms, {t.size} samples: residual {residual_s:.2f} s, bilevel "
                f"{bilevel_s:.2f} s ({refined.evaluations} inner), prediction "
                f"{walls[-1] - residual_s - bilevel_s:.2f} s ({doc.status}, {doc.backend}); "
                f"end to end {walls[-1]:.2f} s; weights {np.round(refined.raw_weights, 4)} "
                f"(true {[w for w, _ in mixture]})",
                flush=True,
            )
        print(
            f"  {len(terms)} terms: cold {walls[0]:.2f} s, warm median "
            f"{float(np.median(walls[1:])):.2f} s",
            flush=True,
        )
    print(f"load average at end: {os.getloadavg()}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="noise 0.003 only")
    parser.add_argument("--arm4", action="store_true", help="the arm4 fit, cold and warm")
    parser.add_argument("--arm4-run", metavar="CACHE", help=argparse.SUPPRESS)
    parser.add_argument(
        "--recorded",
        action="store_true",
        help="only: recorded-like subjects (500 samples, gaps), 2 and 3 terms",
    )
    parser.add_argument("--repeats", type=int, default=4, help="with --recorded")
    parser.add_argument("--grid", type=int, default=3)
    parser.add_argument("--tol", type=float, default=0.001)
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    if args.arm4_run:
        print(json.dumps(arm4_run(args.arm4_run)))
        return
    if args.arm4:
        rows = arm4_bench()
        print(f"\n{'arm4 fit':24}  {'cache':5}  {'wall s':>7}  raw weights")
        for r in rows:
            weights = " / ".join(f"{w:.3f}" for w in r["raw_weights"])
            print(f"{r['method']:24}  {r['cache']:5}  {r['seconds']:7.1f}  {weights}")
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=2))
    if args.recorded:
        recorded(args.repeats)
        return
    noises = [0.003] if args.quick else [0.0, 0.001, 0.003, 0.01]
    model, costs = specs("msd-m3", TERMS)
    _solve([0.5, 0.5])  # warm this process (derivation, compilation) for the inline solves
    rows = []
    for noise in noises:
        t, q = subject("msd-m3", MIX, noise=noise)
        residual_fit(model, costs, t, q, bootstrap=0)  # warm the compiled terms
        start = time.perf_counter()
        fit = residual_fit(model, costs, t, q)
        seconds = time.perf_counter() - start
        rows.append(
            {
                "method": "residual",
                "noise": noise,
                "workers": 0,
                "error": float(abs(fit.raw_weights[0] - 0.8)),
                "seconds": seconds,
                "order": fit.movement.projection.order,
                "uncertainty": float(fit.uncertainty[0]),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
        for workers in (1, 2):
            out = bilevel(t, q, workers, args.grid, args.tol, fit.raw_weights)
            rows.append(
                {
                    "method": "bilevel",
                    "noise": noise,
                    "workers": workers,
                    "error": abs(out["raw_weights"][0] - 0.8),
                    "seconds": out["seconds"],
                    "grid_s": out["grid_s"],
                    "predict_s": out["predict_s"],
                    "solves": out["solves"],
                    "inner": out["inner"],
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    print(
        f"\n{'method':8}  {'noise rad':>9}  {'workers':>7}  {'|w1 - 0.8|':>10}  {'wall s':>7}"
        f"  {'predict s':>9}"
    )
    for r in rows:
        predict = f"{r['predict_s']:9.2f}" if "predict_s" in r else f"{'-':>9}"
        print(
            f"{r['method']:8}  {r['noise']:9.3g}  {r['workers'] or '-':>7}  "
            f"{r['error']:10.4f}  {r['seconds']:7.2f}  {predict}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
