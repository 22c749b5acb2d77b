"""From a JSON problem spec to a result JSON: the contract of the CLI and the service.

``solve_spec(spec)`` validates the spec, builds the :class:`~solver.problem.Problem`
(Lagrangian from the registries of :mod:`solver.costs`, boundary values with inverse
kinematics for hand targets), runs :func:`solver.hybrid.solve`, and returns a plain
JSON-serializable dict (keys documented in the README, "Result JSON").
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Callable

import numpy as np
import sympy as sp
from pydantic import TypeAdapter

from . import __version__
from .analysis import curvature, hand_path_coefficients, power_law, speed
from .autodiff import NAMESPACE, TaylorDual
from .costs import COSTS, MODELS, Lagrangian, build_lagrangian
from .hybrid import Solution, solve
from .models import planar2
from .problem import Boundary, Problem
from .spec import EndpointSpec, ProblemSpec

__all__ = [
    "FEATURE_ORDER",
    "build_problem",
    "validate_spec",
    "solve_spec",
    "result_json",
    "hand_kinematics",
]

#: Order of the joint coefficients stored for similarity search (the result's ``features``
#: block), whatever the output order: the coefficients are projections on an orthogonal
#: basis (eqs 12-13, 18-19), so a search compares any two movements on their common
#: leading coefficients (``service.search``).
FEATURE_ORDER = 20


def _as_spec(spec: ProblemSpec | dict[str, Any]) -> ProblemSpec:
    return spec if isinstance(spec, ProblemSpec) else ProblemSpec.model_validate(spec)


def _joint_values(spec: ProblemSpec, end: EndpointSpec, where: str, n: int) -> np.ndarray:
    """Joint values of an endpoint: ``q`` as given, or inverse kinematics of ``hand``."""
    if end.q is not None:
        if len(end.q) != n:
            raise ValueError(
                f"boundary.{where}.q: model {spec.model.type!r} has {n} coordinates, got {len(end.q)}"
            )
        return np.asarray(end.q, dtype=float)
    hand = np.asarray(end.hand, dtype=float)
    if spec.model.type == "planar2":
        if hand.size != 2:
            raise ValueError(f"boundary.{where}.hand: planar2 needs [x, y], got {hand.size} values")
        try:
            return planar2.inverse_kinematics(hand, spec.model)
        except ValueError as exc:
            raise ValueError(f"boundary.{where}.hand: {exc}") from None
    raise ValueError(
        f"boundary.{where}.hand: hand targets are supported for planar2 "
        f"(and as the final target of arm4 with redundancy resolution), not for {spec.model.type!r}"
    )


def _endpoint_rows(spec: ProblemSpec, end: EndpointSpec, where: str, n: int, m: int) -> np.ndarray:
    rows = np.zeros((m, n))
    rows[0] = _joint_values(spec, end, where, n)
    for k, name in enumerate(("dq", "ddq", "dddq"), start=1):
        value = getattr(end, name)
        if value is None:
            continue
        if k >= m:
            raise ValueError(
                f"boundary.{where}.{name}: a cost with m = {m} fixes derivatives below "
                f"order {m} only (eq. 3)"
            )
        rows[k] = value
    return rows


def _boundary(spec: ProblemSpec, n: int, m: int) -> Boundary:
    b = spec.boundary
    if b.type == "discrete":
        return Boundary.discrete(
            _endpoint_rows(spec, b.start, "start", n, m), _endpoint_rows(spec, b.end, "end", n, m)
        )
    q0 = _joint_values(spec, b.start, "start", n)
    if b.type == "periodic":
        return Boundary.rhythmic(q0, q0)
    return Boundary.rhythmic(q0, _joint_values(spec, b.end, "end", n))


def validate_spec(spec: ProblemSpec | dict[str, Any]) -> ProblemSpec:
    """Cheap checks beyond the schema: model/cost pair, coordinates, reachable targets.

    Raises
    ------
    pydantic.ValidationError
        The spec does not match the schema.
    ValueError
        The spec is well formed but not solvable; the message names the field.
    """
    spec = _as_spec(spec)
    if spec.boundary.type == "discrete" and spec.boundary.redundancy is not None:
        from .redundancy import validate

        return validate(spec)
    cost = COSTS[spec.cost.type]
    if spec.model.type not in cost.models:
        raise ValueError(
            f"cost: {spec.cost.type!r} is not defined for model {spec.model.type!r} "
            f"(it applies to: {', '.join(sorted(cost.models))})"
        )
    _boundary(spec, MODELS[spec.model.type].n, cost.order(spec.cost))
    return spec


@lru_cache(maxsize=64)
def _lagrangian(model_json: str, cost_json: str) -> Lagrangian:
    """The symbolic Lagrangian of a model and cost, built once per process."""
    model = ProblemSpec.model_fields["model"].annotation
    cost = ProblemSpec.model_fields["cost"].annotation
    return build_lagrangian(
        TypeAdapter(model).validate_json(model_json), TypeAdapter(cost).validate_json(cost_json)
    )


def build_problem(spec: ProblemSpec | dict[str, Any]) -> Problem:
    """The :class:`Problem` a spec describes."""
    spec = validate_spec(spec)
    lag = _lagrangian(spec.model.model_dump_json(), spec.cost.model_dump_json())
    name = spec.label or f"{spec.cost.type} on {spec.model.type}"
    return Problem(lag.expr, lag.jet, lag.m, spec.duration, _boundary(spec, lag.n, lag.m), name)


def _finite(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


@lru_cache(maxsize=64)
def _hand_function(model_json: str) -> Callable[..., Any]:
    """The model's hand position compiled to run on Taylor series of the joint angles."""
    model = TypeAdapter(ProblemSpec.model_fields["model"].annotation).validate_json(model_json)
    entry = MODELS[model.type]
    q = sp.symbols(f"q0:{entry.n}", real=True)
    return sp.lambdify(q, entry.hand_expr(model, q), modules=[NAMESPACE])


def hand_kinematics(spec: ProblemSpec, jet: np.ndarray) -> np.ndarray:
    """Hand position, velocity and acceleration from the joint jet, exactly (Taylor mode).

    Parameters
    ----------
    spec : ProblemSpec
    jet : ndarray, shape (>= 3, n, K)
        ``q, q', q''`` at K times.

    Returns
    -------
    ndarray, shape (3, dim, K)
        ``x, x', x''`` of the hand.
    """
    k = jet.shape[-1]
    series = []
    for i in range(jet.shape[1]):
        c = np.zeros((3, 1, k))
        c[0, 0], c[1, 0], c[2, 0] = jet[0, i], jet[1, i], 0.5 * jet[2, i]
        series.append(TaylorDual(c))
    coords = _hand_function(spec.model.model_dump_json())(*series)
    out = np.zeros((3, len(coords), k))
    for d, x in enumerate(coords):
        if isinstance(x, TaylorDual):
            out[:, d] = x.c[:, 0] * np.array([1.0, 1.0, 2.0])[:, None]
        else:
            out[0, d] = x
    return out


def _analysis(spec: ProblemSpec, solution: Solution, t: np.ndarray, jet: np.ndarray) -> dict[str, Any]:
    """Hand path, speed (eq. 81), curvature (eq. 82), power law (eq. 83), hand-path features.

    ``jet`` holds ``q, q', q''`` at the times ``t``. Rhythmic movements are analysed on 1000
    samples of one period, endpoint not repeated (DESIGN.md section 6).
    """
    if solution.problem.boundary.kind.value == "rhythmic":
        t = np.linspace(0.0, solution.problem.duration, 1000, endpoint=False)
        jet = solution.trajectory.jet(t, 2)
    x, dx, ddx = hand_kinematics(spec, jet)
    out: dict[str, Any] = {"t": t.tolist(), "hand": x.T.tolist(), "speed": speed(dx).tolist()}
    if x.shape[0] == 2:
        kappa = curvature(dx, ddx)
        out["curvature"] = [_finite(k) for k in kappa]
        if solution.problem.boundary.kind.value == "rhythmic":
            beta, gain = power_law(speed(dx), kappa)
            out["beta"], out["gain"] = beta, gain
        else:
            try:
                out["hand_path"] = hand_path_coefficients(x, spec.output.order)
            except np.linalg.LinAlgError:
                pass
    return out


def result_json(spec: ProblemSpec, solution: Solution) -> dict[str, Any]:
    """The result JSON of a solved spec (README, "Result JSON")."""
    T = solution.problem.duration
    t = np.linspace(0.0, T, spec.output.samples)
    jet = solution.trajectory.jet(t, 2)
    coeffs = solution.coefficients(spec.output.order)
    basis = solution.expansion.basis
    po, sh = solution.paramopt, solution.shooting
    result: dict[str, Any] = {
        "label": spec.label,
        "success": solution.success,
        "status": solution.status.name.lower(),
        "status_code": int(solution.status),
        "message": solution.message,
        "cost": _finite(solution.cost),
        "emax": _finite(solution.emax),
        "model": spec.model.type,
        "cost_type": spec.cost.type,
        "n": solution.problem.n,
        "m": solution.problem.m,
        "duration": T,
        "stages": {
            "paramopt": {
                "cost": _finite(po.cost), "emax": _finite(po.emax), "order": po.order,
                "iterations": po.iterations, "seconds": po.seconds, "status": po.status,
            },
            "shooting": None if sh is None else {
                "cost": _finite(sh.cost), "emax": _finite(sh.emax), "defect": _finite(sh.defect),
                "boundary_residual": _finite(sh.boundary_residual), "iterations": sh.iterations,
                "seconds": sh.seconds, "status": sh.status,
                "residual_history": [_finite(r) for r in sh.history],
            },
        },
        "seconds": solution.seconds,
        "coefficients": {
            "basis": basis.kind,
            "m": solution.problem.m,
            "order": spec.output.order,
            "n": solution.problem.n,
            "signature": f"{basis.kind}/m{solution.problem.m}/N{spec.output.order}/n{solution.problem.n}/v1",
            "values": coeffs.tolist(),
        },
        "features": {
            "joint": {"order": FEATURE_ORDER,
                      "values": solution.coefficients(FEATURE_ORDER).tolist()},
        },
        "boundary": {
            "type": solution.problem.boundary.kind.value,
            "start": solution.problem.boundary.start.tolist(),
            "end": solution.problem.boundary.end.tolist(),
        },
        "trajectory": {
            "t": t.tolist(),
            "q": jet[0].T.tolist(),
            "dq": jet[1].T.tolist(),
            "ddq": jet[2].T.tolist(),
        },
        "solver_version": __version__,
    }
    if np.all(np.isfinite(jet[0])):
        result["analysis"] = _analysis(spec, solution, t, jet)
    return result


def solve_spec(
    spec: ProblemSpec | dict[str, Any],
    *,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    cache_dir: str | None = None,
) -> dict[str, Any]:
    """Solve a problem spec and return the result JSON.

    Never raises for non-convergence (``success`` is false and ``status`` says why);
    raises ``pydantic.ValidationError`` / ``ValueError`` for a bad spec.
    """
    spec = _as_spec(spec)
    if spec.boundary.type == "discrete" and spec.boundary.redundancy is not None:
        from .redundancy import resolve

        out = resolve(spec, progress=progress, should_stop=should_stop, cache_dir=cache_dir)
        result = out["result"]
        keys = ("alpha_star", "q_final", "cost_vs_alpha", "admissible_fraction", "evaluations")
        result["redundancy"] = {k: out[k] for k in keys}
        return result
    problem = build_problem(spec)
    solution = solve(problem, spec.solver, progress, should_stop, cache_dir)
    return result_json(spec, solution)
