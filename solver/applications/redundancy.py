"""Redundancy resolution at the final target of the four-DOF arm (sec. 2.7.1, Fig. 17).

A pointing movement of the arm of sec. 2.7 is given by the initial configuration and the
final *hand* position only (eq. 107): ``theta(0) = theta_0``, ``x_h(1) = x_f``. The final
configurations reaching ``x_f`` form a one-parameter family ``theta(alpha, x_f)``, the
rotation of the elbow on its circle about the shoulder-hand axis (eqs 108-111,
:func:`solver.formulation.models.arm4.inverse_kinematics`), restricted to the biomechanically
admissible set ``I(x_f)`` (eqs 112-115, :func:`solver.formulation.models.arm4.admissible`). The
optimal movement is the geodesic of least cost over that family.

:func:`resolve` computes it in three steps:

1. *Grid.* ``alpha_points`` rotation angles uniform on ``[0, 2 pi)``; the admissible ones
   are kept, and for each the configuration-space problem with ``end = {"q":
   theta(alpha)}`` is solved by parameter optimization at a modest order (the *screening*
   options, see :func:`screening_options`).
2. *Refinement.* ``refine`` rounds of successively finer grids around the best angle so
   far: with the current spacing ``h``, the angles ``alpha* +- h/3, alpha* +- 2h/3`` are
   added (admissible ones only) and ``h`` becomes ``h/3``.
3. *Final solve.* The full hybrid method (the spec's own solver options) at ``alpha*``.

Screening costs are parameter-optimization minima over a subspace, so they bound the
true cost of each angle from above; the final cost (a converged shooting solution whose
cost does not exceed its own parameter optimization's) is therefore at most every
screening cost in ``cost_vs_alpha``.

References
----------
Biess A, Nagurka M, Flash T (2006) Simulating discrete and rhythmic multi-joint human arm
movements by optimization of nonlinear performance indices. Biological Cybernetics
94:373-391.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from solver.contract.spec import (
    Arm4Spec,
    DiscreteBoundarySpec,
    EndpointSpec,
    ProblemSpec,
    RedundancySpec,
    SolverOptions,
)
from solver.contract.status import Stage, Status, message
from solver.derivation.from_spec import problem_of
from solver.formulation.costs import COSTS
from solver.formulation.models import arm4
from solver.formulation.problem import Problem
from solver.method.hybrid import Solution, solve
from solver.support.control import Control

__all__ = [
    "Resolution",
    "resolve",
    "validate_redundancy",
    "admissible_postures",
    "screening_options",
    "SCREENING",
]

#: Upper limits of the screening options used on the alpha grid (step 1 and 2).
SCREENING = {"order_max": 6, "bfgs_max_iter": 500}

_TWO_PI = 2.0 * np.pi


def screening_options(options: SolverOptions) -> SolverOptions:
    """Solver options of the grid solves: the spec's, capped at :data:`SCREENING`, no shooting.

    The spec's ``time_limit`` applies to the whole resolution (:func:`resolve` gives every
    solve the time that is left), not to each screening solve.

    Parameters
    ----------
    options : SolverOptions
        The spec's solver options (used unchanged for the final solve).

    Returns
    -------
    SolverOptions
    """
    return options.model_copy(
        update={
            "order_max": min(options.order_max, SCREENING["order_max"]),
            "order_step": 1,
            "bfgs_max_iter": min(options.bfgs_max_iter, SCREENING["bfgs_max_iter"]),
            "shooting": False,
            "time_limit": None,
        }
    )


@dataclass(frozen=True)
class Resolution:
    """Outcome of :func:`resolve`.

    Attributes
    ----------
    alpha_star : float
        Optimal elbow rotation angle (rad, in ``[0, 2 pi)``).
    q_final : list of float
        The 4 final joint angles at ``alpha_star``.
    cost_vs_alpha : list of [alpha, cost]
        Every admissible screening solve, sorted by alpha.
    admissible_fraction : float
        Share of the alpha grid inside ``I(x_f)``.
    screening : SolverOptions
        The options of the grid solves.
    evaluations : int
    cancelled : bool
    seconds : float
    status : Status
        Of the search over alpha (stage ``redundancy`` of :data:`solver.contract.status.MESSAGES`):
        ``CONVERGED`` (searched and refined), ``CANCELLED`` or ``TIME_LIMIT``.
    spec : ProblemSpec
        The final problem: the spec with ``boundary.end.q = q_final``, no redundancy block.
    solution : Solution
        The hybrid solve of ``spec`` with the spec's own solver options.
    """

    alpha_star: float
    q_final: list[float]
    cost_vs_alpha: list[list[float]]
    admissible_fraction: float
    screening: SolverOptions
    evaluations: int
    cancelled: bool
    seconds: float
    spec: ProblemSpec
    solution: Solution
    status: Status = Status.CONVERGED

    @property
    def message(self) -> str:
        """What :attr:`status` means (:func:`solver.contract.status.message`)."""
        return message(self.status, Stage.REDUNDANCY)


def _redundancy(spec: ProblemSpec) -> tuple[DiscreteBoundarySpec, RedundancySpec]:
    """The discrete boundary of a redundancy spec and its ``redundancy`` block."""
    b = spec.boundary
    if not isinstance(b, DiscreteBoundarySpec) or b.redundancy is None:
        raise ValueError(
            "boundary: redundancy resolution needs a discrete boundary with a "
            "'redundancy' block (alpha_points, refine, zeta_ext, zeta_int)"
        )
    return b, b.redundancy


def _check(spec: ProblemSpec) -> tuple[np.ndarray, np.ndarray]:
    """The initial configuration and the hand target of a redundancy spec; ValueError if not one."""
    if spec.model.type != "arm4":
        raise ValueError(
            f"model: redundancy resolution (sec. 2.7.1) applies to the arm4 model, "
            f"not {spec.model.type!r}"
        )
    if "arm4" not in COSTS[spec.cost.type].models:
        raise ValueError(f"cost: {spec.cost.type!r} is not defined for model 'arm4'")
    b, r = _redundancy(spec)
    if b.start.q is None or len(b.start.q) != 4:
        raise ValueError(
            "boundary.start.q: redundancy resolution needs the initial configuration as "
            "4 joint angles (theta, eta, zeta, phi) (eq. 107)"
        )
    if b.end.hand is None or len(b.end.hand) != 3:
        raise ValueError(
            "boundary.end.hand: redundancy resolution needs the final target as a hand "
            "position [x, y, z] in metres (eq. 107)"
        )
    if not r.zeta_ext < r.zeta_int:
        raise ValueError(
            f"boundary.redundancy: zeta_ext ({r.zeta_ext}) must be below zeta_int ({r.zeta_int})"
        )
    return np.asarray(b.start.q, dtype=float), np.asarray(b.end.hand, dtype=float)


def admissible_postures(
    x_f: np.ndarray,
    alpha: np.ndarray,
    model: Arm4Spec,
    zeta_ext: float,
    zeta_int: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Final configurations ``theta(alpha, x_f)`` and which of them are admissible.

    Parameters
    ----------
    x_f : ndarray, shape (3,)
        Hand target in metres.
    alpha : ndarray, shape (K,)
        Elbow rotation angles (rad), see :func:`solver.formulation.models.arm4.elbow_circle`.
    model : Arm4Spec
    zeta_ext, zeta_int : float
        Humeral-rotation limits of eq. 114 (rad).

    Returns
    -------
    q : ndarray, shape (4, K)
        Joint angles (eqs 108-111).
    ok : ndarray of bool, shape (K,)
        Eqs 112-115 hold and the configuration reaches ``x_f`` (to 1e-9 m; this excludes
        the singular postures where eqs 108-111 are undefined).

    Raises
    ------
    ValueError
        If the target is out of reach.
    """
    q = arm4.inverse_kinematics(x_f, alpha, model)
    reach = np.linalg.norm(arm4.forward_kinematics(q, model) - x_f[:, None], axis=0)
    ok = arm4.admissible(q, zeta_ext, zeta_int) & (reach <= 1e-9)
    return q, ok


def _grid(spec: ProblemSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``q0, x_f`` and the alpha grid with its postures and admissibility; ValueError if empty."""
    q0, x_f = _check(spec)
    _, red = _redundancy(spec)
    assert isinstance(spec.model, Arm4Spec)  # _check: the model is arm4
    try:
        alpha = np.arange(red.alpha_points) * (_TWO_PI / red.alpha_points)
        q_grid, ok = admissible_postures(x_f, alpha, spec.model, red.zeta_ext, red.zeta_int)
    except ValueError as exc:
        raise ValueError(f"boundary.end.hand: target not reachable: {exc}") from None
    if not np.any(ok):
        raise ValueError(
            f"boundary.end.hand: no admissible final posture reaches {x_f.tolist()} m: none "
            f"of the {red.alpha_points} elbow positions on the circle satisfies eqs 112-115 "
            f"(0 <= theta <= pi, -3pi/4 <= eta <= pi/3, {red.zeta_ext:.4g} <= zeta <= "
            f"{red.zeta_int:.4g}, 0 < phi < pi)"
        )
    return q0, x_f, alpha, q_grid, ok


def validate_redundancy(spec: ProblemSpec | dict[str, Any]) -> ProblemSpec:
    """Cheap checks of a redundancy spec, without solving (for a 422 at submission).

    Model ``arm4`` with a cost defined on it, ``start.q`` with 4 angles, ``end.hand`` with
    3 coordinates, ``zeta_ext < zeta_int``, a reachable target and a non-empty admissible
    set on the alpha grid.

    Raises
    ------
    pydantic.ValidationError
        The spec does not match the schema.
    ValueError
        As :func:`resolve`; the message names the field.
    """
    spec = ProblemSpec.of(spec)
    _grid(spec)
    return spec


def resolve(
    spec: ProblemSpec | dict[str, Any],
    *,
    control: Control | None = None,
    cache_dir: str | None = None,
) -> Resolution:
    """Optimal final posture and geodesic for a hand target of the arm4 model (sec. 2.7.1).

    Parameters
    ----------
    spec : ProblemSpec or dict
        Model ``arm4``, any cost defined on it (the paper: ``geodesic``), boundary
        ``{"type": "discrete", "start": {"q": [4 angles]}, "end": {"hand": [x, y, z]},
        "redundancy": {"alpha_points", "refine", "zeta_ext", "zeta_int"}}``. The spec's
        ``solver`` options are used for the final solve; the grid uses
        :func:`screening_options` of them.
    control : Control, optional
        Receives ``{"stage": "redundancy", "alpha": a, "cost": c, "evaluations": k}`` after
        every screening solve; its cancel check is asked between solves (and passed to
        them): a cancel ends the search, and the final solve then returns status
        ``cancelled``. The spec's ``solver.time_limit`` bounds the whole resolution the same
        way (the control's deadline): each solve gets the time left, and the final one ends
        ``time_limit`` when none is.
    cache_dir : str, optional
        Passed to :func:`solver.method.hybrid.solve`.

    Returns
    -------
    Resolution
        The final problem is built once per candidate posture (one Lagrangian for all)
        and solved by :func:`solver.method.hybrid.solve` directly;
        :func:`solver.pipeline.redundancy_document` makes its result document.

    Raises
    ------
    pydantic.ValidationError
        The spec does not match the schema.
    ValueError
        Not a redundancy spec (the message names the field), the target is out of reach,
        or no elbow position on the circle gives an admissible posture (eqs 112-115).

    Notes
    -----
    The cost as a function of alpha is assumed unimodal within one grid spacing of the
    best grid angle; a finer ``alpha_points`` guards against missing a narrow basin.
    """
    start_time = time.monotonic()
    spec = ProblemSpec.of(spec)
    control = (control or Control()).with_time_limit(spec.solver.time_limit)
    quiet = replace(control, progress=None)  # the solves' own reports stay out of the search's
    _, x_f, alpha, q_grid, ok = _grid(spec)
    boundary, red = _redundancy(spec)
    model = spec.model
    assert isinstance(model, Arm4Spec)  # _grid: the model is arm4
    start = boundary.start
    screen = screening_options(spec.solver)
    costs: dict[float, float] = {}

    def spec_for(q_f: np.ndarray) -> ProblemSpec:
        end = EndpointSpec(q=[float(v) for v in q_f])
        boundary = DiscreteBoundarySpec(type="discrete", start=start, end=end)
        return spec.model_copy(update={"boundary": boundary})

    def problem_for(q_f: np.ndarray) -> Problem:
        return problem_of(spec_for(q_f))  # the Lagrangian is built once (problems.lagrangian)

    def evaluate(a: float, q_f: np.ndarray) -> float:
        a = float(np.mod(a, _TWO_PI))
        if a not in costs and not control.stop_reason():
            solution = solve(problem_for(q_f), screen, control=quiet, cache_dir=cache_dir)
            if solution.status in (Status.CANCELLED, Status.TIME_LIMIT):
                return float("inf")
            c = solution.cost
            costs[a] = float(c) if np.isfinite(c) else float("inf")
            control.report(stage="redundancy", alpha=a, cost=costs[a], evaluations=len(costs))
        return costs.get(a, float("inf"))

    for a, q_f in zip(alpha[ok], q_grid[:, ok].T, strict=True):
        evaluate(a, q_f)

    h = _TWO_PI / red.alpha_points
    for _ in range(red.refine):
        if control.stop_reason() or not costs:
            break
        best = min(costs, key=costs.__getitem__)
        trial = best + h * np.array([-2.0, -1.0, 1.0, 2.0]) / 3.0
        q_t, ok_t = admissible_postures(x_f, trial, model, red.zeta_ext, red.zeta_int)
        for a, q_f in zip(trial[ok_t], q_t[:, ok_t].T, strict=True):
            evaluate(a, q_f)
        h /= 3.0

    finite = {a: c for a, c in costs.items() if np.isfinite(c)}
    cancelled = control.cancelled()
    if cancelled:
        status = Status.CANCELLED
    elif control.past_deadline():
        status = Status.TIME_LIMIT
    else:
        status = Status.CONVERGED
    if not finite:  # cancelled before any screening solve, or none gave a finite cost:
        finite = {float(alpha[ok][0]): float("inf")}  # the final solve reports its status
    alpha_star = min(finite, key=finite.__getitem__)
    q_star = admissible_postures(x_f, np.array([alpha_star]), model, red.zeta_ext, red.zeta_int)[0][
        :, 0
    ]
    final = spec_for(q_star)
    solution = solve(problem_for(q_star), spec.solver, control=quiet, cache_dir=cache_dir)
    return Resolution(
        alpha_star=alpha_star,
        q_final=q_star.tolist(),
        cost_vs_alpha=[[a, costs[a]] for a in sorted(costs)],
        admissible_fraction=float(np.mean(ok)),
        screening=screen,
        evaluations=len(costs),
        cancelled=cancelled,
        seconds=time.monotonic() - start_time,
        spec=final,
        solution=solution,
        status=status,
    )
