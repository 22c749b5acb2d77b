"""The hybrid method (Fig. 1): parameter optimization, then multiple shooting.

``solve(problem, options)`` never raises for non-convergence: it returns a
:class:`Solution` whose ``success``, ``status`` and ``message`` say what happened, with
every residual. Exceptions are for misuse (a Lagrangian that is not quadratic in its
highest derivative, a singular Hessian, a rhythmic problem whose Lagrangian is not periodic).

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

import abc
import enum
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .basis import Expansion, boundary_polynomial
from .euler_lagrange import CompiledLagrangian, compile_lagrangian
from .paramopt import ParamOptResult, make_expansion_factory, optimize_coefficients
from .problem import BoundaryKind, Problem
from .shooting import BoundaryConditions, flow, multiple_shooting
from .spec import SolverOptions

__all__ = [
    "Status",
    "MESSAGES",
    "Trajectory",
    "SeriesTrajectory",
    "FlowTrajectory",
    "StageReport",
    "Solution",
    "solve",
    "check_problem",
    "emax",
    "final_status",
]


class Status(enum.IntEnum):
    """Termination status of :func:`solve`."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    SINGULAR_JACOBIAN = 2
    DIVERGED = 3
    CANCELLED = 4
    TIME_LIMIT = 5
    NOT_MINIMUM = 6
    PARAMOPT_ONLY = 7


#: The one table of termination messages.
MESSAGES: dict[Status, str] = {
    Status.CONVERGED: "converged: the Euler-Lagrange equations and boundary conditions hold",
    Status.MAX_ITERATIONS: "not converged: multiple shooting reached its Newton iteration limit",
    Status.SINGULAR_JACOBIAN: "not converged: the shooting Jacobian is singular",
    Status.DIVERGED: "not converged: the Newton iteration diverged (no descent step found)",
    Status.CANCELLED: "cancelled before convergence",
    Status.TIME_LIMIT: "stopped at the time limit before convergence",
    Status.NOT_MINIMUM: (
        "the shooting solution is a stationary point whose cost exceeds that of the "
        "parameter-optimization trajectory, so it is not the minimum"
    ),
    Status.PARAMOPT_ONLY: "parameter optimization only (shooting disabled): E_max is not small",
}

_SHOOTING_STATUS = {
    "converged": Status.CONVERGED,
    "max_iterations": Status.MAX_ITERATIONS,
    "singular_jacobian": Status.SINGULAR_JACOBIAN,
    "diverged": Status.DIVERGED,
    "cancelled": Status.CANCELLED,
    "time_limit": Status.TIME_LIMIT,
}


class Trajectory(abc.ABC):
    """A trajectory with its derivatives at any time (the interface of both stages)."""

    @abc.abstractmethod
    def jet(self, t: np.ndarray, upto: int) -> np.ndarray:
        """``q^(r)(t)`` for ``r = 0..upto``; shape (upto + 1, n, K)."""

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """``q(t)``; shape (n, K)."""
        return self.jet(t, 0)[0]


class SeriesTrajectory(Trajectory):
    """The parameter-optimization trajectory: an expansion (eq. 5 or 17) and coefficients.

    Derivatives are term-by-term derivatives of the series (sec. 2.2).
    """

    def __init__(self, expansion: Expansion, coefficients: np.ndarray) -> None:
        self.expansion, self.coefficients = expansion, coefficients

    def jet(self, t: np.ndarray, upto: int) -> np.ndarray:
        return self.expansion.jet(np.atleast_1d(np.asarray(t, dtype=float)), self.coefficients, upto)


class FlowTrajectory(Trajectory):
    """The shooting trajectory: the canonical flow from the converged node states (eq. 41).

    ``q(t)`` for ``t`` in ``[t_k, t_k+1)`` is integrated from ``s_k``; the jet up to
    ``q^(2m)`` follows from the canonical state (:meth:`CompiledLagrangian.jet_from_canonical`).
    """

    def __init__(
        self, lagrangian: CompiledLagrangian, times: np.ndarray, nodes: np.ndarray, substeps: int
    ) -> None:
        self.lagrangian, self.times, self.nodes, self.substeps = lagrangian, times, nodes, substeps

    def states(self, t: np.ndarray) -> np.ndarray:
        """Canonical states at ``t``; shape (D, K)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        dt = t - self.times[k]
        y, _, _, _ = flow(self.lagrangian, self.times[k], dt, self.nodes[k].T, self.substeps, False)
        return y

    def jet(self, t: np.ndarray, upto: int) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        y = self.states(t)
        n, m = self.lagrangian.n, self.lagrangian.m
        if upto < m:  # q .. q^(m-1) are components of the canonical state
            return y[: (upto + 1) * n].reshape(upto + 1, n, -1)
        return self.lagrangian.jet_from_canonical(t, y)[: upto + 1]


@dataclass
class StageReport:
    """Figures of one stage of Fig. 1."""

    cost: float
    emax: float
    seconds: float
    iterations: int
    order: int | None = None
    defect: float | None = None
    boundary_residual: float | None = None
    status: str = ""
    history: list = field(default_factory=list)


@dataclass
class Solution:
    """Result of :func:`solve`.

    Attributes
    ----------
    success : bool
    status : Status
    message : str
    cost : float
        Cost (eq. 1) of the returned trajectory.
    emax : float
        Eq. 58 on the returned trajectory.
    paramopt, shooting : StageReport
        Figures after each stage (``shooting`` is None when disabled).
    trajectory : Trajectory
        The returned trajectory (shooting if it ran, else parameter optimization).
    expansion : Expansion
        The parameter-optimization expansion (its basis and particular part are used
        for projections, eqs 13 and 18-19).
    problem : Problem
    lagrangian : CompiledLagrangian
    seconds : dict
        Wall seconds per stage ("compile", "paramopt", "shooting", "total").
    emax_times : ndarray
        Times at which eq. 58 was evaluated.
    """

    success: bool
    status: Status
    message: str
    cost: float
    emax: float
    paramopt: StageReport
    shooting: StageReport | None
    trajectory: Trajectory
    expansion: Expansion
    problem: Problem
    lagrangian: CompiledLagrangian
    seconds: dict[str, float]
    emax_times: np.ndarray

    def coefficients(self, order: int) -> np.ndarray:
        """Coefficient vectors of the returned trajectory up to ``order`` (eqs 13, 18-19).

        Returns
        -------
        ndarray, shape (n, order + 1) for Jacobi, (n, 2 order) for Fourier.
        """
        return self.expansion.project(self.trajectory, order)

    def emax_of(self, trajectory: Trajectory, times: np.ndarray | None = None) -> float:
        """Eq. 58 for any trajectory: ``max_t sum_i |E_i(t)|`` at ``times``."""
        return emax(self.lagrangian, trajectory, self.emax_times if times is None else times)


def emax(lagrangian: CompiledLagrangian, trajectory: Trajectory, times: np.ndarray) -> float:
    """``E_max = max_t sum_i |E_i(t)|`` (eq. 58) on a trajectory's jet at ``times``.

    ``E_i`` (eq. 2) is computed by Taylor-mode differentiation of F along the jet
    ``q^(0..2m)`` of the trajectory itself.
    """
    jet = trajectory.jet(times, 2 * lagrangian.m)
    e = lagrangian.residual(times, jet)
    return float(np.max(np.sum(np.abs(e), axis=0)))


def final_status(shooting_status: str, shooting_cost: float, paramopt_cost: float) -> Status:
    """Status of a solve from the shooting outcome and both stages' costs.

    A converged shooting solution is a stationary point of the cost; if it costs more than
    the (feasible) parameter-optimization trajectory it cannot be the minimum
    (docs/design.md section 6 on Table 3), and the solve says so (``NOT_MINIMUM``). The relative
    slack 1e-9 absorbs the quadrature error of the parameter-optimization cost.
    """
    status = _SHOOTING_STATUS[shooting_status]
    if status is Status.CONVERGED and shooting_cost > paramopt_cost * (1.0 + 1e-9) + 1e-12:
        return Status.NOT_MINIMUM
    return status


def emax_times(duration: float, intervals: int) -> np.ndarray:
    """Where eq. 58 is evaluated: the shooting nodes and the midpoints between them."""
    return np.linspace(0.0, duration, 2 * intervals + 1)


def check_problem(problem: Problem, lagrangian: CompiledLagrangian, seed: int = 0) -> None:
    """Reject Lagrangians the method does not apply to, with a clear message.

    Checks at random jets near the boundary values: F is quadratic in ``q^(m)`` (its
    Hessian there does not depend on ``q^(m)``), that Hessian is nonsingular, and for
    rhythmic problems F is invariant under ``q -> q + (qf - q0)``.
    """
    rng = np.random.default_rng(seed)
    n, m = problem.n, problem.m
    points = 8
    t = rng.uniform(0.0, problem.duration, points)
    jet = rng.normal(size=(m + 1, n, points))
    jet[0] += problem.boundary.start[0][:, None]
    w1 = lagrangian.weight(t, jet)
    jet2 = jet.copy()
    jet2[m] = rng.normal(size=(n, points)) * 3.0
    w2 = lagrangian.weight(t, jet2)
    scale = max(1.0, float(np.max(np.abs(w1))))
    if not np.allclose(w1, w2, rtol=1e-8, atol=1e-10 * scale):
        raise ValueError(
            f"the Lagrangian of {problem.name!r} is not quadratic in its highest derivative "
            f"q^({m}); the method (eq. 24) requires it"
        )
    cond = np.linalg.cond(np.moveaxis(w1, -1, 0))
    if not np.all(np.isfinite(cond)) or np.max(cond) > 1e12:
        raise ValueError(
            f"the Hessian of the Lagrangian of {problem.name!r} in q^({m}) is singular "
            f"(condition number {np.max(cond):.3g}); eq. 24 cannot be solved for q^({2 * m})"
        )
    if problem.boundary.kind is BoundaryKind.RHYTHMIC:
        shifted = jet.copy()
        shifted[0] += (problem.boundary.end[0] - problem.boundary.start[0])[:, None]
        f1, f2 = lagrangian.value(t, jet), lagrangian.value(t, shifted)
        if not np.allclose(f1, f2, rtol=1e-9, atol=1e-12 * max(1.0, float(np.max(np.abs(f1))))):
            raise ValueError(
                f"rhythmic problem {problem.name!r}: the Lagrangian is not invariant under "
                "q -> q + (q_f - q_0), so periodic boundary conditions do not define a "
                "periodic movement"
            )


def _particular(problem: Problem) -> np.ndarray:
    b = problem.boundary
    if b.kind is BoundaryKind.DISCRETE:
        return boundary_polynomial(b.start, b.end, problem.duration)
    return np.stack([b.start[0], b.end[0] - b.start[0]])


def solve(
    problem: Problem,
    options: SolverOptions | None = None,
    *,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    cache_dir: str | None = None,
) -> Solution:
    """Solve a variational problem by the hybrid method (Fig. 1).

    Parameters
    ----------
    problem : Problem
    options : SolverOptions, optional
    progress : callable, optional
        Receives dicts ``{"stage": ..., "order": N}`` or ``{"stage": ..., "iteration": k,
        "residual": r}`` between iterations.
    should_stop : callable, optional
        Polled between iterations; True ends the solve with status CANCELLED.
    cache_dir : str, optional
        Where compiled Lagrangians are kept across processes.

    Returns
    -------
    Solution

    Examples
    --------
    See ``examples/msd-m3.json`` and :func:`solver.pipeline.solve_spec`.
    """
    options = options or SolverOptions()
    start = time.monotonic()
    deadline = start + options.time_limit if options.time_limit else None
    lagrangian = compile_lagrangian(problem.lagrangian, problem.jet, problem.m, cache_dir)
    check_problem(problem, lagrangian, options.seed)
    compiled = time.monotonic()
    m, n, T = problem.m, problem.n, problem.duration
    kind = problem.boundary.kind
    make = make_expansion_factory(kind.value, m, _particular(problem), T)
    order_min = 0 if kind is BoundaryKind.DISCRETE else 1
    po: ParamOptResult = optimize_coefficients(
        lagrangian, make,
        order_min=min(order_min, options.order_max), order_max=options.order_max,
        order_step=options.order_step, max_iter=options.bfgs_max_iter, seed=options.seed,
        method=options.paramopt, quadrature_points=options.quadrature_points,
        progress=progress, should_stop=should_stop,
    )
    po_traj = SeriesTrajectory(po.expansion, po.coefficients)
    po_times = emax_times(T, options.intervals)
    po_report = StageReport(
        cost=po.cost, emax=emax(lagrangian, po_traj, po_times),
        seconds=time.monotonic() - compiled, iterations=po.iterations, order=po.order,
        status="converged" if po.converged else po.message, history=po.history,
    )
    seconds = {"compile": compiled - start, "paramopt": po_report.seconds}

    def finish(status: Status, traj: Trajectory, cost: float, e: float, sh: StageReport | None) -> Solution:
        seconds["total"] = time.monotonic() - start
        return Solution(
            success=status is Status.CONVERGED, status=status, message=MESSAGES[status],
            cost=cost, emax=e, paramopt=po_report, shooting=sh, trajectory=traj,
            expansion=po.expansion, problem=problem, lagrangian=lagrangian, seconds=seconds,
            emax_times=po_times,
        )

    if po.cancelled:
        return finish(Status.CANCELLED, po_traj, po.cost, po_report.emax, None)
    if not options.shooting:
        return finish(Status.PARAMOPT_ONLY, po_traj, po.cost, po_report.emax, None)

    sh_start = time.monotonic()
    p = options.intervals
    t_nodes = np.linspace(0.0, T, p + 1)
    guess = lagrangian.canonical_from_jet(t_nodes, po_traj.jet(t_nodes, 2 * m - 1))
    bc = BoundaryConditions.build(kind, m, n, problem.boundary.start, problem.boundary.end)
    sh = multiple_shooting(
        lagrangian, T, bc, guess.T, substeps=options.substeps, tol=options.tol,
        max_iter=options.newton_max_iter, progress=progress, should_stop=should_stop,
        deadline=deadline,
    )
    traj = FlowTrajectory(lagrangian, t_nodes, sh.nodes, options.substeps)
    times = emax_times(T, p)
    cost = sh.cost
    e = emax(lagrangian, traj, times)
    sh_report = StageReport(
        cost=cost, emax=e, seconds=time.monotonic() - sh_start, iterations=sh.iterations,
        defect=sh.defect, boundary_residual=sh.boundary_residual, status=sh.status,
        history=sh.history,
    )
    seconds["shooting"] = sh_report.seconds
    return finish(final_status(sh.status, cost, po.cost), traj, cost, e, sh_report)
