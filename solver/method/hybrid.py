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
import time
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple, cast

import numpy as np

from solver.contract.spec import LIMITS, SolverOptions
from solver.contract.status import Stage, Status, message
from solver.derivation.euler_lagrange import CompiledLagrangian, compile_problem
from solver.expansion.basis import Expansion, basis_for, boundary_polynomial
from solver.formulation.problem import Boundary, BoundaryKind, Problem
from solver.method.certificate import Certificate, certify
from solver.method.dense_output import DenseFlow
from solver.method.hermite import hermite_derivative
from solver.method.integration_error import (
    IntegrationError,
    cost_quadrature,
    integration_error,
    refinement,
)
from solver.method.paramopt import ParamOptResult, make_expansion_factory, optimize_coefficients
from solver.method.shooting import (
    BoundaryConditions,
    ShootingResult,
    interval_sensitivity,
    multiple_shooting,
)
from solver.support import budget
from solver.support.control import Control
from solver.support.threads import one_blas_thread

__all__ = [
    "Status",
    "Trajectory",
    "SeriesTrajectory",
    "FlowTrajectory",
    "StageReport",
    "Solution",
    "solve",
    "check_problem",
    "check_postures",
    "emax",
    "relative_residual",
    "final_status",
]


class Trajectory(abc.ABC):
    """A trajectory with its derivatives at any time (the interface of both stages)."""

    @abc.abstractmethod
    def jet(self, t: np.ndarray, upto: int) -> np.ndarray:
        """``q^(r)(t)`` for ``r = 0..upto``; shape (upto + 1, n, K)."""

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """``q(t)``; shape (n, K)."""
        return cast("np.ndarray", self.jet(t, 0)[0])


class SeriesTrajectory(Trajectory):
    """The parameter-optimization trajectory: an expansion (eq. 5 or 17) and coefficients.

    Derivatives are term-by-term derivatives of the series (sec. 2.2).
    """

    def __init__(self, expansion: Expansion, coefficients: np.ndarray) -> None:
        self.expansion, self.coefficients = expansion, coefficients

    def jet(self, t: np.ndarray, upto: int) -> np.ndarray:
        return self.expansion.jet(
            np.atleast_1d(np.asarray(t, dtype=float)), self.coefficients, upto
        )


class FlowTrajectory(Trajectory):
    """The shooting trajectory: the canonical flow from the converged node states (eq. 41).

    ``q(t)`` for ``t`` in ``[t_k, t_k+1)`` is the flow from ``s_k``, sampled by the
    integrator's continuous extension (:class:`solver.method.dense_output.DenseFlow`); the jet up to
    ``q^(2m)`` follows from the canonical state (:meth:`CompiledLagrangian.jet_from_canonical`).
    """

    def __init__(
        self, lagrangian: CompiledLagrangian, times: np.ndarray, nodes: np.ndarray, substeps: int
    ) -> None:
        self.lagrangian, self.times, self.nodes, self.substeps = lagrangian, times, nodes, substeps
        self._dense: DenseFlow | None = None

    @property
    def dense(self) -> DenseFlow:
        """The continuous extension of the flow (built on first use)."""
        if self._dense is None:
            self._dense = DenseFlow(self.lagrangian, self.times, self.nodes, self.substeps)
        return self._dense

    def states(self, t: np.ndarray) -> np.ndarray:
        """Canonical states at ``t``; shape (D, K), from DOP853's continuous extension."""
        return self.dense(t)

    def jet(self, t: np.ndarray, upto: int) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        y = self.states(t)
        n, m = self.lagrangian.n, self.lagrangian.m
        if upto < m:  # q .. q^(m-1) are components of the canonical state
            return y[: (upto + 1) * n].reshape(upto + 1, n, -1)
        return self.lagrangian.jet_from_canonical(t, y)[: upto + 1]


class NodeJetTrajectory(Trajectory):
    """The shooting solution represented by its node jets only, independent of the flow.

    At the nodes, the jets ``q^(0..2m)`` of the node states
    (:meth:`CompiledLagrangian.jet_from_canonical`), with the prescribed boundary values of
    eqs 3-4 in place of the flow's at ``t = 0`` and ``T`` (rhythmic: ``q(T) = q_f`` and the
    derivatives of ``t = 0``). Between the nodes, ``q^(d)`` for ``d < 2m`` is the two-point
    Hermite interpolant of the derivatives ``d..2m``, and ``q^(2m)`` the second derivative of
    the Hermite interpolant of ``q^(2m-2..2m)``. Eq. 58 on this representation is small only
    if the node jets fit together as one solution of eq. 2 that meets the boundary
    conditions; it grows with node defects, boundary violations and integration error.
    """

    def __init__(
        self,
        lagrangian: CompiledLagrangian,
        times: np.ndarray,
        nodes: np.ndarray,
        boundary: Boundary,
    ) -> None:
        m = lagrangian.m
        jets = lagrangian.jet_from_canonical(times, nodes.T)
        if boundary.kind is BoundaryKind.DISCRETE:
            jets[:m, :, 0], jets[:m, :, -1] = boundary.start, boundary.end
        else:
            jets[1:, :, -1] = jets[1:, :, 0]
            jets[0, :, 0], jets[0, :, -1] = boundary.start[0], boundary.end[0]
        self.m, self.times, self.jets = m, times, jets

    def jet(self, t: np.ndarray, upto: int) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        h = self.times[k + 1] - self.times[k]
        s = (t - self.times[k]) / h
        left, right = self.jets[:, :, k], self.jets[:, :, k + 1]
        top = 2 * self.m
        low = top - 2
        out = np.empty((upto + 1,) + left.shape[1:])
        for d in range(upto + 1):
            if d < top:
                out[d] = hermite_derivative(left[d:], right[d:], h, s, 0)
            else:
                out[d] = hermite_derivative(left[low:], right[low:], h, s, d - low)
        return out


@dataclass
class StageReport:
    """Figures of one stage of Fig. 1, with its :class:`Status` and message
    (:data:`solver.contract.status.MESSAGES`); the shooting report also carries the status of the
    integration-error control (``integration``, ``None`` if shooting did not converge).

    ``emax`` is eq. 58 on the stage's own trajectory (the series; the shooting flow, as in
    Table 1 of the paper); ``emax_flow`` repeats the shooting value under its former name
    (deprecated). ``relative_residual`` is the flow-independent check of the shooting
    solution (:func:`relative_residual`) and ``relative_residual_floor`` the part of it that
    interpolation alone explains. ``quadrature_error`` (parameter optimization) is the error
    of the optimizer's cost quadrature against :func:`cost_quadrature`."""

    cost: float
    emax: float
    seconds: float
    iterations: int
    order: int | None = None
    defect: float | None = None
    boundary_residual: float | None = None
    status: Status = Status.CONVERGED
    message: str = ""
    history: list[Any] = field(default_factory=list)
    emax_flow: float | None = None
    relative_residual: float | None = None
    relative_residual_floor: float | None = None
    quadrature_error: float | None = None
    integration_error: float | None = None
    cost_error: float | None = None
    intervals: int | None = None
    substeps: int | None = None
    refinements: list[dict[str, Any]] = field(default_factory=list)
    integration: Status | None = None
    integration_message: str = ""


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
    certificate : Certificate or None
        Second-variation certificate (:mod:`solver.method.certificate`) of a converged,
        accurately integrated shooting solution.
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
    certificate: Certificate | None = None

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


def relative_residual(
    lagrangian: CompiledLagrangian, trajectory: Trajectory, flow: Trajectory, times: np.ndarray
) -> tuple[float, float]:
    """Eq. 58 relative to the size of the terms of eq. 2, and its interpolation floor.

    Parameters
    ----------
    trajectory : Trajectory
        The representation checked (the node jets, :class:`NodeJetTrajectory`).
    flow : Trajectory
        The shooting flow, whose ``q^(2m)`` the floor compares with.
    times : ndarray

    Returns
    -------
    relative : float
        ``max_t sum_i |E_i| / max_t sum_i sum_r |D^r dF/dq_i^(r)|`` on ``trajectory``
        (:meth:`CompiledLagrangian.residual_scale`): dimensionless, about 1e-16 for an exact
        solution represented exactly.
    floor : float
        ``max_t sum_i |(W (q^(2m) - q_flow^(2m)))_i|`` over the same scale: what the
        interpolation of the highest derivative alone contributes (``E`` depends on
        ``q^(2m)`` through ``(-1)^m W q^(2m)``). ``relative`` near ``floor`` is the
        representation's limit, not a defect of the solution.
    """
    m = lagrangian.m
    jet = trajectory.jet(times, 2 * m)
    scale = float(np.max(np.sum(lagrangian.residual_scale(times, jet), axis=0)))
    scale = scale if scale > 0.0 else 1.0
    e = float(np.max(np.sum(np.abs(lagrangian.residual(times, jet)), axis=0)))
    exact = flow.jet(times, 2 * m)
    w = lagrangian.weight(times, exact)
    gap = np.einsum("ijk,jk->ik", w, jet[2 * m] - exact[2 * m])
    return e / scale, float(np.max(np.sum(np.abs(gap), axis=0))) / scale


def final_status(
    shooting_status: Status, shooting_cost: float, paramopt_cost: float, error: float = 0.0
) -> Status:
    """Status of a solve from the shooting outcome and both stages' costs.

    A converged shooting solution is a stationary point of the cost; if it costs more than
    the (feasible) parameter-optimization trajectory it cannot be the minimum
    (docs/design.md section 6 on Table 3), and the solve says so (``NOT_MINIMUM``). Both
    costs must be accurate (:func:`solve` passes the parameter-optimization trajectory's
    cost by :func:`cost_quadrature`, not the optimizer's quadrature); ``error`` is their
    estimated error, added to the relative slack 1e-9 (of ``|cost|``: costs of user
    Lagrangians may be negative).
    """
    status = shooting_status
    slack = 1e-9 * abs(paramopt_cost) + 1e-12 + error
    if status is Status.CONVERGED and shooting_cost > paramopt_cost + slack:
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
    if problem.boundary.kind is BoundaryKind.RHYTHMIC and m == 1:
        raise ValueError(
            "boundary.type: a rhythmic movement needs a cost with m >= 2. With m = 1, eq. 4 "
            "fixes q(0) and q(T) only; the Euler-Lagrange equations (order 2) take no further "
            "condition, so the velocity cannot also be made periodic and the movement would "
            "jump in velocity at t = 0 = T. Use a discrete boundary or a cost with m >= 2"
        )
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
    check_postures(problem, lagrangian)


def check_postures(problem: Problem, lagrangian: CompiledLagrangian) -> None:
    """Reject start or end postures where ``W = d^2F/d(q^(m))^2`` is singular.

    There eq. 24 cannot be solved for the highest derivative (for a hand-space cost on
    planar2: ``q2 = 0`` or ``pi``, the stretched or folded arm). ``W`` is evaluated at the
    boundary values (``q^(m)`` and unknown derivatives zero; W does not depend on
    ``q^(m)``).

    Raises
    ------
    ValueError
        Naming ``boundary.start.q`` or ``boundary.end.q``.
    """
    m, n = problem.m, problem.n
    for where, rows, t in (
        ("start", problem.boundary.start, 0.0),
        ("end", problem.boundary.end, problem.duration),
    ):
        jet = np.zeros((m + 1, n, 1))
        jet[: rows.shape[0], :, 0] = rows
        w = lagrangian.weight(np.array([t]), jet)[:, :, 0]
        if not np.all(np.isfinite(w)):
            raise ValueError(
                f"boundary.{where}: d^2F/d(q^({m}))^2 is not finite at the {where} (its values or "
                "derivatives are too large for this cost to be evaluated)"
            )
        cond = np.linalg.cond(w)
        if cond > 1e12:
            raise ValueError(
                f"boundary.{where}.q: the posture {np.round(rows[0], 12).tolist()} is singular for "
                f"this cost: d^2F/d(q^({m}))^2 there has condition number {cond:.3g}, so eq. 24 "
                f"cannot be solved for q^({2 * m}) (for a hand-space cost on planar2: q2 = 0 or pi)"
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
    control: Control | None = None,
    cache_dir: str | None = None,
) -> Solution:
    """Solve a variational problem by the hybrid method (Fig. 1).

    The stages: the Lagrangian is compiled and checked (:func:`check_problem`), the
    parameter optimization minimizes eq. 23 (:func:`_parameter_optimization`), multiple
    shooting solves the Euler-Lagrange boundary-value problem from its trajectory, refining
    the grid until the integration error is within ``options.tol``
    (:func:`_shoot_accurately`), and the second variation certifies the stationary point
    (:func:`_verdict`).

    Parameters
    ----------
    problem : Problem
    options : SolverOptions, optional
    control : Control, optional
        Progress reports (``{"stage": ..., "order": N}`` or ``{"stage": ..., "iteration": k,
        "residual": r}`` between iterations), cancel (status CANCELLED) and deadline; the
        deadline is the earlier of its own and ``options.time_limit`` from now.
    cache_dir : str, optional
        Where compiled Lagrangians are kept across processes (default: the per-user cache,
        :func:`solver.derivation.kernels.default_cache_dir`). A Lagrangian whose numba
        kernels are not compiled yet is solved by the Dual-number path while they compile
        in the background (``backend="lazy"`` of
        :func:`solver.derivation.euler_lagrange.compile_lagrangian`).

    Returns
    -------
    Solution

    Raises
    ------
    solver.support.budget.BudgetExceeded
        The generation of the compiled kernels was cancelled (``control``) or ran past
        ``options.time_limit`` (the solve had not started).

    Notes
    -----
    BLAS runs on one thread during the solve (:func:`solver.support.threads.one_blas_thread`).

    Examples
    --------
    See ``examples/msd-m3.json`` and :func:`solver.pipeline.solve_spec`.
    """
    with one_blas_thread():
        return _solve(problem, options or SolverOptions(), control or Control(), cache_dir)


def _solve(
    problem: Problem, options: SolverOptions, control: Control, cache_dir: str | None
) -> Solution:
    """:func:`solve`, its options and control given."""
    run = _Run(problem, time.monotonic())
    control = control.with_time_limit(options.time_limit)
    with budget.limited(control.remaining(), control.should_stop):  # kernel generation
        lagrangian = compile_problem(problem, cache_dir, backend="lazy")
    check_problem(problem, lagrangian, options.seed)
    run.seconds["compile"] = time.monotonic() - run.start
    stage = _parameter_optimization(problem, lagrangian, options, control)
    po, po_report = stage.paramopt, stage.paramopt_report
    run.seconds["paramopt"] = po_report.seconds
    po_traj = SeriesTrajectory(po.expansion, po.coefficients)
    if po.stopped:  # cancelled, time_limit or unbounded: the solve ends with that status
        detail = f" ({po.message})" if po.status is Status.UNBOUNDED else ""
        return run.finish(stage, po.status, po_traj, po.cost, po_report.emax, None, detail)
    if not options.shooting:
        return run.finish(stage, Status.PARAMOPT_ONLY, po_traj, po.cost, po_report.emax, None)
    return _shooting(run, stage, po_traj, options, control)


@dataclass
class _Run:
    """The problem of a solve, when it started and the seconds of its stages."""

    problem: Problem
    start: float
    seconds: dict[str, float] = field(default_factory=dict)

    def finish(
        self,
        stage: _Stages,
        status: Status,
        traj: Trajectory,
        cost: float,
        e: float,
        sh: StageReport | None,
        detail: str = "",
        cert: Certificate | None = None,
    ) -> Solution:
        """The :class:`Solution` of the stages run so far."""
        self.seconds["total"] = time.monotonic() - self.start
        return Solution(
            success=status is Status.CONVERGED,
            status=status,
            message=message(status, Stage.SOLVE, detail),
            cost=cost,
            emax=e,
            paramopt=stage.paramopt_report,
            shooting=sh,
            trajectory=traj,
            expansion=stage.paramopt.expansion,
            problem=self.problem,
            lagrangian=stage.lagrangian,
            seconds=self.seconds,
            emax_times=stage.emax_times,
            certificate=cert,
        )


class _Stages(NamedTuple):
    """What the parameter optimization hands to the later stages."""

    lagrangian: CompiledLagrangian
    paramopt: ParamOptResult
    paramopt_report: StageReport
    emax_times: np.ndarray
    paramopt_cost: float
    paramopt_cost_error: float


def _parameter_optimization(
    problem: Problem, lagrangian: CompiledLagrangian, options: SolverOptions, control: Control
) -> _Stages:
    """Eq. 23 minimized over increasing orders in the solve's basis (sec. 2.2), with its
    stage report, the times its eq. 58 was evaluated at and its trajectory's accurate cost
    (:func:`~solver.method.integration_error.cost_quadrature`)."""
    started = time.monotonic()
    kind = problem.boundary.kind.value
    make = make_expansion_factory(
        kind, problem.m, _particular(problem), problem.duration, options.basis
    )
    po = optimize_coefficients(
        lagrangian,
        make,
        order_min=min(basis_for(kind, options.basis).first_order, options.order_max),
        order_max=options.order_max,
        order_step=options.order_step,
        max_iter=options.bfgs_max_iter,
        seed=options.seed,
        method=options.paramopt,
        quadrature_points=options.quadrature_points,
        control=control,
    )
    traj = SeriesTrajectory(po.expansion, po.coefficients)
    times = emax_times(problem.duration, options.intervals)
    cost, cost_error = cost_quadrature(lagrangian, traj.jet, problem.duration)
    report = StageReport(
        cost=po.cost,
        emax=emax(lagrangian, traj, times),
        seconds=time.monotonic() - started,
        iterations=po.iterations,
        order=po.order,
        status=po.status,
        message=message(
            po.status, Stage.PARAMOPT, "" if po.status is Status.CONVERGED else f" ({po.message})"
        ),
        history=po.history,
        quadrature_error=abs(po.cost - cost) + cost_error,
    )
    return _Stages(lagrangian, po, report, times, cost, cost_error)


def _shooting(
    run: _Run, stage: _Stages, start: Trajectory, options: SolverOptions, control: Control
) -> Solution:
    """Multiple shooting from the parameter-optimization trajectory ``start`` (eq. 46) to
    the accuracy of ``options.tol``, its stage report, and the solve's verdict."""
    problem, lagrangian = run.problem, stage.lagrangian
    sh_start = time.monotonic()
    bc = BoundaryConditions.build(
        problem.boundary.kind, problem.m, problem.n, problem.boundary.start, problem.boundary.end
    )
    shot = _shoot_accurately(lagrangian, problem.duration, bc, start, options, control)
    sh, traj, ierr = shot.result, shot.trajectory, shot.error
    p, substeps = len(traj.times) - 1, traj.substeps
    times = emax_times(problem.duration, p)
    cost = sh.cost
    e = emax(lagrangian, traj, times)
    nodejets = NodeJetTrajectory(lagrangian, traj.times, sh.nodes, problem.boundary)
    rel, floor = relative_residual(lagrangian, nodejets, traj, times)
    sh_report = StageReport(
        cost=cost,
        emax=e,
        seconds=time.monotonic() - sh_start,
        iterations=shot.iterations,
        defect=sh.defect,
        boundary_residual=sh.boundary_residual,
        status=sh.status,
        message=message(sh.status, Stage.SHOOTING, f": {sh.reason}" if sh.reason else ""),
        history=shot.history,
        emax_flow=e,
        relative_residual=rel,
        relative_residual_floor=floor,
        integration_error=None if ierr is None else ierr.q,
        cost_error=None if ierr is None else ierr.cost,
        intervals=p,
        substeps=substeps,
        refinements=shot.refinements,
    )
    status, detail, cert = _verdict(stage, problem.boundary.kind, shot, sh_report, options.tol)
    sh_report.seconds = time.monotonic() - sh_start
    run.seconds["shooting"] = sh_report.seconds
    if cert is not None:
        run.seconds["certificate"] = cert.seconds
    return run.finish(stage, status, traj, cost, e, sh_report, detail, cert)


def _verdict(
    stage: _Stages, kind: BoundaryKind, shot: _Shot, report: StageReport, tol: float
) -> tuple[Status, str, Certificate | None]:
    """Status, message detail and certificate of a solve that reached shooting: the
    shooting status against the parameter-optimization cost (:func:`final_status`), then
    the integration-error control (``report.integration``), then the second variation
    (:func:`~solver.method.certificate.certify`, :func:`_reconcile`)."""
    sh, ierr = shot.result, shot.error
    p, substeps = len(shot.trajectory.times) - 1, shot.trajectory.substeps
    error = stage.paramopt_cost_error + (ierr.cost if ierr is not None else 0.0)
    status = final_status(sh.status, sh.cost, stage.paramopt_cost, error)
    detail = f": {sh.reason}" if sh.reason else ""
    cert: Certificate | None = None
    integration = Status.CONVERGED
    if shot.timed_out:
        integration = status = Status.TIME_LIMIT
        detail = " (while refining a grid too coarse for the tolerance)"
    elif ierr is not None and not ierr.within(tol, sh.cost):
        integration = status = Status.TOO_COARSE
        detail = (
            f": estimated global integration error {ierr.q:.3g} rad ({ierr.relative_q():.3g} of "
            f"its scale {ierr.scale:.3g} rad for the amplitude {ierr.amplitude:.3g} rad), "
            f"cost error {ierr.cost:.3g} with {p} intervals x {substeps} substeps (relative "
            f"tolerance {tol:g}); raise solver.intervals"
        )
    elif ierr is not None:
        cert = certify(stage.lagrangian, kind, shot.trajectory, ierr.phi, stage.paramopt.expansion)
        status, detail, cert = _reconcile(status, cert)
    if ierr is not None:  # the error is estimated once shooting has converged
        report.integration = integration
        report.integration_message = message(
            integration,
            Stage.INTEGRATION,
            f": {ierr.q:.3g} rad ({ierr.relative_q():.3g} of its scale "
            f"{ierr.scale:.3g} rad), cost {ierr.cost:.3g} with {p} intervals x {substeps} "
            f"substeps (relative tolerance {tol:g})",
        )
    return status, detail, cert


class _Shot(NamedTuple):
    """Outcome of :func:`_shoot_accurately`: the last Newton run and how it was reached."""

    result: ShootingResult
    trajectory: FlowTrajectory
    error: IntegrationError | None
    iterations: int
    history: list[float]
    refinements: list[dict[str, Any]]
    timed_out: bool


def _shoot_accurately(
    lagrangian: CompiledLagrangian,
    duration: float,
    bc: BoundaryConditions,
    start: Trajectory,
    options: SolverOptions,
    control: Control,
) -> _Shot:
    """Multiple shooting from ``start`` (eq. 46), refined until the integration error is
    within ``options.tol`` (:mod:`solver.method.integration_error`) or the grid is at its limits."""
    m, T = lagrangian.m, duration
    p, substeps = options.intervals, options.substeps
    t_nodes = np.linspace(0.0, T, p + 1)
    guess = lagrangian.canonical_from_jet(t_nodes, start.jet(t_nodes, 2 * m - 1)).T
    refinements: list[dict[str, Any]] = []
    iterations, history = 0, list[float]()
    while True:
        sh = multiple_shooting(
            lagrangian,
            T,
            bc,
            guess,
            substeps=substeps,
            tol=options.tol,
            max_iter=options.newton_max_iter,
            control=control,
        )
        iterations, history = iterations + sh.iterations, history + sh.history
        traj = FlowTrajectory(lagrangian, t_nodes, sh.nodes, substeps)
        if sh.status is not Status.CONVERGED:
            growth = interval_sensitivity(sh.sensitivities)
            if not _stiff(sh.status, growth, p):
                return _Shot(sh, traj, None, iterations, history, refinements, False)
            # the flow amplifies errors too much over one interval: halve the intervals
            refinements.append(
                {
                    "substeps": substeps,
                    "intervals": p,
                    "shooting": sh.status.key,
                    "sensitivity": growth,
                }
            )
            p, t_nodes = 2 * p, np.linspace(0.0, T, 2 * p + 1)
            guess = lagrangian.canonical_from_jet(t_nodes, start.jet(t_nodes, 2 * m - 1)).T
            continue
        ierr = integration_error(
            lagrangian,
            t_nodes,
            bc,
            sh.nodes,
            substeps=substeps,
            cost=sh.cost,
            dense=traj.dense,
            phi=sh.sensitivities,
        )
        if ierr.within(options.tol, sh.cost):
            return _Shot(sh, traj, ierr, iterations, history, refinements, False)
        finer = refinement(
            ierr.relative_q(),
            options.tol,
            substeps=substeps,
            intervals=p,
            max_substeps=int(LIMITS["substeps"]),
            max_intervals=int(LIMITS["intervals"]),
        )
        refinements.append(
            {
                "substeps": substeps,
                "intervals": p,
                "integration_error": ierr.q,
                "cost_error": ierr.cost,
            }
        )
        timed_out = control.past_deadline()
        if timed_out or finer is None:
            return _Shot(sh, traj, ierr, iterations, history, refinements, timed_out)
        substeps, p_new = finer
        if p_new != p:
            p, t_nodes = p_new, np.linspace(0.0, T, p_new + 1)
            guess = traj.states(t_nodes).T
        else:
            guess = sh.nodes


#: Interval sensitivity ``max_k ||dY/ds_k||`` above which a Newton run that failed is run
#: again on twice as many intervals (the 4-link arm's MCTC: 1e7 on 100 intervals, where
#: Newton diverges; it converges on 200). The examples' and the 3-link arm's converging runs
#: measured up to 758.
STIFF_SENSITIVITY = 1e5


def _stiff(status: Status, growth: float, intervals: int) -> bool:
    """Whether a failed shooting run is retried on twice as many intervals: it diverged or
    ran out of iterations with interval sensitivities above :data:`STIFF_SENSITIVITY`, and
    the grid may still double (``LIMITS["intervals"]``)."""
    return (
        status in (Status.DIVERGED, Status.MAX_ITERATIONS)
        and growth > STIFF_SENSITIVITY
        and 2 * intervals <= int(LIMITS["intervals"])
    )


def _reconcile(status: Status, cert: Certificate) -> tuple[Status, str, Certificate]:
    """Status, message detail and certificate of a converged solve, consistent with each other.

    The second variation says whether the stationary point is a local minimum; a stationary
    point that costs more than the parameter-optimization trajectory (``NOT_MINIMUM`` from
    :func:`final_status`) is not the minimum whatever its second variation says.
    """
    if status is Status.NOT_MINIMUM:
        why = ": its cost exceeds that of the parameter-optimization trajectory"
        if cert.status is Status.MINIMUM:
            text = message(
                Status.NOT_MINIMUM,
                Stage.CERTIFICATE,
                f": a local minimum by the second variation, but not the least cost{why}",
            )
        else:
            text = f"{cert.message}; and{why}"
        return status, why, replace(cert, verdict=Status.NOT_MINIMUM.key, message=text)
    if cert.status is Status.NOT_MINIMUM:
        return Status.NOT_MINIMUM, f": {cert.message}", cert
    if cert.status is Status.UNDETERMINED:
        return status, f"; second variation {cert.message}", cert
    return status, "", cert
