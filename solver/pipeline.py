"""From a JSON problem spec to a result JSON: the contract of the CLI and the service.

``solve_spec(spec)`` validates the spec, builds the :class:`~solver.formulation.problem.Problem`
(Lagrangian from the registries of :mod:`solver.formulation.costs`, boundary values with the model's
inverse kinematics for hand targets), runs :func:`solver.method.hybrid.solve`, and returns a
:class:`~solver.contract.result.ResultDocument` (README, "Result JSON"; docs/design.md).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np

from solver.analysis.kinematics import curvature, hand_path_coefficients, power_law, speed
from solver.analysis.terms import term_values
from solver.applications.redundancy import Resolution, resolve, validate_redundancy
from solver.contract.result import Redundancy, ResultDocument
from solver.contract.spec import ProblemSpec, ValidatedSpec
from solver.derivation.autodiff import TaylorDual, lambdified
from solver.derivation.cache import derive
from solver.derivation.euler_lagrange import compile_problem
from solver.derivation.from_spec import boundary_values, problem_of
from solver.derivation.legendre import check_legendre
from solver.expansion.basis import basis_for, signature
from solver.expansion.handpath import Frame
from solver.formulation.anthropometry import scaled, scaled_parameters
from solver.formulation.costs import COSTS, check_cost, check_determined
from solver.formulation.models import MODELS, NotDefined
from solver.formulation.problem import Problem
from solver.method.hybrid import Solution, check_problem, solve
from solver.support.control import Control
from solver.support.threads import one_blas_thread
from solver.support.version import __version__

__all__ = [
    "FEATURE_ORDER",
    "build_problem",
    "validate_spec",
    "solve_spec",
    "result_document",
    "redundancy_document",
    "hand_kinematics",
]

#: Order of the joint coefficients stored for similarity search (the result's ``features``
#: block), whatever the output order: the coefficients are projections on an orthogonal
#: basis (eqs 12-13, 18-19), so a search compares any two movements on their common
#: leading coefficients (``service.domain.search``).
FEATURE_ORDER = 20


def validate_spec(
    spec: ProblemSpec | dict[str, Any], cache_dir: str | None = None
) -> ValidatedSpec:
    """Checks beyond the schema: model/cost pair, coordinates, reachable targets, for costs
    the user assembles (``sum``, ``expression``) their symbols and orders and the Legendre
    condition (:func:`check_legendre`, naming the field), and
    :func:`solver.method.hybrid.check_problem` (singular start/end postures, m = 1 rhythmic
    movements, Lagrangians the method does not apply to) on the Lagrangian compiled with
    the Dual-number backend (a tenth of a second, where the numba kernels the solve uses
    take seconds: the API validates every submission).

    A model with an ``anthropometry`` block is scaled to the subject here
    (:func:`solver.formulation.anthropometry.scaled`): the validated spec carries every
    parameter explicitly, and its result lists them with their sources
    (``model_parameters``).

    A spec is validated once: the result is a :class:`~solver.contract.spec.ValidatedSpec`, which
    travels as it is (``validate_spec`` and :func:`solve_spec` return it unchecked again).
    The Lagrangian comes from the derivation cache in ``cache_dir``
    (:func:`solver.derivation.cache.derive`; default
    :func:`solver.derivation.kernels.default_cache_dir`):
    every check runs on what a record holds, without SymPy for a built-in cost.

    Raises
    ------
    pydantic.ValidationError
        The spec does not match the schema.
    ValueError
        The spec is well formed but not solvable; the message names the field.
    """
    if isinstance(spec, ValidatedSpec):
        return spec
    spec = ProblemSpec.of(spec)
    spec = spec.model_copy(update={"model": scaled(spec.model)})
    if spec.boundary.type == "discrete" and spec.boundary.redundancy is not None:
        return ValidatedSpec.accepted(validate_redundancy(spec))
    cost = COSTS[spec.cost.type]
    if spec.model.type not in cost.models:
        raise ValueError(
            f"cost: {spec.cost.type!r} is not defined for model {spec.model.type!r} "
            f"(it applies to: {', '.join(sorted(cost.models))})"
        )
    check_determined(spec.model, spec.cost)
    if spec.solver.basis is not None:
        try:
            basis = basis_for(spec.boundary.type, spec.solver.basis)
            basis.create(cost.order(spec.cost), basis.first_order)
        except ValueError as exc:
            raise ValueError(f"solver.basis: {exc}") from None
    boundary_values(spec, MODELS[spec.model.type].n(spec.model), cost.order(spec.cost))
    if spec.cost.type in _USER_BUILT:
        check_cost(spec.model, spec.cost)
    problem = problem_of(spec, cache_dir)
    lag = compile_problem(problem, backend="dual")
    if spec.cost.type in _USER_BUILT:
        check_legendre(
            lag,
            problem.boundary.start[0],
            problem.boundary.end[0],
            spec.duration,
            _USER_BUILT[spec.cost.type],
            spec.solver.seed,
        )
    check_problem(problem, lag, spec.solver.seed)
    return ValidatedSpec.accepted(spec)


#: Costs the user assembles, checked for the Legendre condition before solving: the spec
#: field the message names.
_USER_BUILT = {"sum": "cost", "expression": "cost.lagrangian"}


def build_problem(spec: ProblemSpec | dict[str, Any]) -> Problem:
    """The :class:`Problem` a spec describes."""
    return problem_of(validate_spec(spec))


def _finite(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


@lru_cache(maxsize=64)
def _hand_function(source: str) -> Callable[..., Any]:
    """The model's hand position compiled to run on Taylor series of the joint angles."""
    return lambdified(source, "hand")


def hand_kinematics(spec: ProblemSpec, jet: np.ndarray, cache_dir: str | None = None) -> np.ndarray:
    """Hand position, velocity and acceleration from the joint jet, exactly (Taylor mode).

    Parameters
    ----------
    spec : ProblemSpec
    jet : ndarray, shape (>= 3, n, K)
        ``q, q', q''`` at K times.
    cache_dir : str, optional
        Of the model's derivation record (:func:`solver.derivation.cache.derive`).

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
    hand = derive(spec.model.model_dump_json(), spec.cost.model_dump_json(), cache_dir).hand
    if hand is None:
        raise ValueError(f"model {spec.model.type!r} has no hand")
    coords = _hand_function(hand)(*series)
    out = np.zeros((3, len(coords), k))
    for d, x in enumerate(coords):
        if isinstance(x, TaylorDual):
            out[:, d] = x.c[:, 0] * np.array([1.0, 1.0, 2.0])[:, None]
        else:
            out[0, d] = x
    return out


def _analysis(
    spec: ProblemSpec,
    solution: Solution,
    t: np.ndarray,
    jet: np.ndarray,
    features: dict[str, Any],
    cache_dir: str | None = None,
) -> dict[str, Any]:
    """Hand path, speed (eq. 81), curvature (eq. 82), power law (eq. 83), hand-path features.

    ``jet`` holds ``q, q', q''`` at the times ``t``. Rhythmic movements are analysed on 1000
    samples of one period, endpoint not repeated (docs/design.md section 6). A discrete planar
    movement gets its hand path in the paper's y(x) form (``hand_path``, eq. 72) and in the
    rotation-invariant chord frame (``hand_chord``, :mod:`solver.expansion.handpath`) at the output
    order, and both again at :data:`FEATURE_ORDER` in ``features`` (what search stores: the
    leading coefficients are the output order's, eq. 13 being a projection).
    """
    if solution.problem.boundary.kind.value == "rhythmic":
        t = np.linspace(0.0, solution.problem.duration, 1000, endpoint=False)
        jet = solution.trajectory.jet(t, 2)
    if MODELS[spec.model.type].dim == 0:  # a free model: no hand to analyse
        return {"t": t.tolist()}
    x, dx, ddx = hand_kinematics(spec, jet, cache_dir)
    out: dict[str, Any] = {"t": t.tolist(), "hand": x.T.tolist(), "speed": speed(dx).tolist()}
    arm = _arm(spec, t, jet[0])
    if arm is not None:
        out["arm"] = arm
    if x.shape[0] == 2:
        kappa = curvature(dx, ddx)
        out["curvature"] = [_finite(k) for k in kappa]
        if solution.problem.boundary.kind.value == "rhythmic":
            beta, gain = power_law(speed(dx), kappa)
            out["beta"], out["gain"] = beta, gain
        else:
            try:
                frames: tuple[tuple[str, Frame], ...] = (
                    ("hand_path", "xy"),
                    ("hand_chord", "chord"),
                )
                for key, frame in frames:
                    out[key] = hand_path_coefficients(x, spec.output.order, frame=frame, t=t, dx=dx)
                    stored = (
                        out[key]
                        if spec.output.order == FEATURE_ORDER
                        else hand_path_coefficients(x, FEATURE_ORDER, frame=frame, t=t, dx=dx)
                    )
                    features[key] = {"order": FEATURE_ORDER, "values": [stored["coefficients"]]}
            except ValueError:  # the hand ends where it started: no path to expand
                pass
    return out


#: How many instants ``analysis.arm`` draws the arm at.
ARM_INSTANTS = 5


def _arm(spec: ProblemSpec, t: np.ndarray, q: np.ndarray) -> dict[str, Any] | None:
    """The arm's joints (:meth:`~solver.formulation.models.base.Model.chain`) at
    :data:`ARM_INSTANTS` evenly spaced samples of ``t`` (``q``: shape (n, K)); ``None`` for a
    model without links."""
    pick = np.round(np.linspace(0, t.size - 1, ARM_INSTANTS)).astype(int)
    try:
        points = MODELS[spec.model.type].chain(spec.model, q[:, pick])
    except NotDefined:
        return None
    return {"t": t[pick].tolist(), "points": np.moveaxis(points, -1, 0).tolist()}


def result_document(
    spec: ProblemSpec, solution: Solution, cache_dir: str | None = None
) -> ResultDocument:
    """The result document of a solved spec (README, "Result JSON")."""
    T = solution.problem.duration
    t = np.linspace(0.0, T, spec.output.samples)
    jet = solution.trajectory.jet(t, 2)
    coeffs = solution.coefficients(spec.output.order)
    basis = solution.expansion.basis
    po, sh = solution.paramopt, solution.shooting
    result: dict[str, Any] = {
        "label": spec.label,
        "success": solution.success,
        "status": solution.status.key,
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
                "cost": _finite(po.cost),
                "emax": _finite(po.emax),
                "quadrature_error": _finite(po.quadrature_error),
                "order": po.order,
                "iterations": po.iterations,
                "seconds": po.seconds,
                "status": po.status.key,
                "message": po.message,
            },
            "shooting": None
            if sh is None
            else {
                "cost": _finite(sh.cost),
                "emax": _finite(sh.emax),
                "defect": _finite(sh.defect),
                "boundary_residual": _finite(sh.boundary_residual),
                "iterations": sh.iterations,
                "seconds": sh.seconds,
                "status": sh.status.key,
                "message": sh.message,
                "residual_history": [_finite(r) for r in sh.history],
                "emax_flow": _finite(sh.emax_flow),
                "relative_residual": _finite(sh.relative_residual),
                "relative_residual_floor": _finite(sh.relative_residual_floor),
                "integration_error": _finite(sh.integration_error),
                "cost_error": _finite(sh.cost_error),
                "intervals": sh.intervals,
                "substeps": sh.substeps,
                "refinements": sh.refinements,
            },
            "integration": None
            if sh is None or sh.integration is None
            else {"status": sh.integration.key, "message": sh.integration_message},
        },
        "seconds": solution.seconds,
        "certificate": None if solution.certificate is None else solution.certificate.to_json(),
        "coefficients": {
            "basis": basis.kind,
            "m": solution.problem.m,
            "order": spec.output.order,
            "n": solution.problem.n,
            "signature": signature(
                basis.kind, solution.problem.m, spec.output.order, solution.problem.n
            ),
            "values": coeffs.tolist(),
        },
        "features": {
            "joint": {
                "order": FEATURE_ORDER,
                "values": solution.coefficients(FEATURE_ORDER).tolist(),
            },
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
        "backend": "dual" if solution.lagrangian.kernels is None else "numba",
    }
    if getattr(spec.model, "anthropometry", None) is not None:
        result["model_parameters"] = scaled_parameters(spec.model)
    if np.all(np.isfinite(jet[0])):
        result["analysis"] = _analysis(spec, solution, t, jet, result["features"], cache_dir)
        if spec.cost.type == "sum":
            result["analysis"]["terms"] = term_values(
                spec.model, spec.cost, solution.trajectory, T, spec.solver.intervals
            )
    return ResultDocument.model_validate(result)


def solve_spec(
    spec: ProblemSpec | dict[str, Any],
    *,
    control: Control | None = None,
    cache_dir: str | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> ResultDocument:
    """Solve a problem spec and return its result document.

    A :class:`~solver.contract.spec.ValidatedSpec` is solved as it is; any other spec is validated
    first (:func:`validate_spec`, once). Never raises for non-convergence (``success`` is
    false and ``status`` says why); raises ``pydantic.ValidationError`` / ``ValueError``
    for a bad spec. ``control`` receives the stages' progress reports and may cancel the
    solve (:class:`~solver.support.control.Control`); ``progress`` and ``should_stop``, the
    callbacks of earlier releases, build one when ``control`` is not given. BLAS runs on one
    thread meanwhile (:func:`one_blas_thread`).
    """
    if control is None and (progress is not None or should_stop is not None):
        control = Control(progress=progress, should_stop=should_stop)
    with one_blas_thread():
        spec = validate_spec(spec, cache_dir)
        if spec.boundary.type == "discrete" and spec.boundary.redundancy is not None:
            out = resolve(spec, control=control, cache_dir=cache_dir)
            return redundancy_document(out, cache_dir)
        solution = solve(
            problem_of(spec, cache_dir), spec.solver, control=control, cache_dir=cache_dir
        )
        return result_document(spec, solution, cache_dir)


def redundancy_document(out: Resolution, cache_dir: str | None = None) -> ResultDocument:
    """The result document of a redundancy resolution: the optimal movement's, with its
    ``redundancy`` block (sec. 2.7.1)."""
    block = Redundancy(
        alpha_star=out.alpha_star,
        q_final=out.q_final,
        cost_vs_alpha=out.cost_vs_alpha,
        admissible_fraction=out.admissible_fraction,
        evaluations=out.evaluations,
        status=out.status.key,
        message=out.message,
    )
    document = result_document(out.spec, out.solution, cache_dir)
    return document.model_copy(update={"redundancy": block})
