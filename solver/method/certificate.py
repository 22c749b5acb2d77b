"""Second-variation certificate of a converged shooting solution: is the stationary point a minimum?

A solution of eq. 2 with its boundary conditions is a stationary point of eq. 1. It is a
(weak, strict) local minimum of the discrete problem (eq. 3) if

1. the *strengthened Legendre condition* holds: ``W = d^2F/d(q^(m))^2`` is positive
   definite along the trajectory, and
2. the *Jacobi condition* holds: there is no point conjugate to ``t = 0`` in ``(0, T]``.

The accessory (variational) equation along the trajectory is the linearization of the
canonical system. The Jacobi test counts conjugate points instead of watching a sign: the
second variation with ``dQ = 0`` at both ends (the fixed ``q .. q^(m-1)``), restricted to
variations that solve the accessory equation on every step of the integrator (broken Jacobi
fields), is a block-tridiagonal quadratic form in the values ``dQ_j`` at the step points
(Morse's finite-dimensional reduction). Its number of negative eigenvalues, the Morse index,
is the number of points conjugate to 0 in ``(0, t)`` counted with multiplicity, provided no
single step contains a point conjugate to its own start (a step that long could not be an
accurate DOP853 step). By Sylvester's law of inertia on the block LDL^T factorization of
that form, the index rises over each step by the number of negative eigenvalues of one
symmetric matrix of the Jacobi-field frame (Kratz's multiplicity of focal points), so a
conjugate point of any multiplicity, or several of them between two nodes, raises the
count; each is then located by bisection on the count over partial steps.

As corroboration (and the deciding test for rhythmic movements, eq. 4, whose admissible
variations need not vanish at the ends), the Hessian of eq. 23, the second variation on the
expansion of sec. 2.2, is evaluated at the projection of the solution at the parameter
optimization's final order. A conjugate point of the fixed-end problem in ``(0, T)``
disproves a minimum for rhythmic movements too, since variations vanishing with all their
derivatives at both ends are admissible there.

References
----------
Gelfand IM, Fomin SV (1963) Calculus of variations, ch. 5 and sec. 29 (higher derivatives).
Dosly O, Elyseeva J, Simon Hilscher R (2019) Symplectic difference systems: oscillation
and spectral theory. Birkhauser (multiplicities of focal points).
Morse M (1934) The calculus of variations in the large, ch. IV (broken extremals).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, cast

import numpy as np

from solver.contract.status import Stage, Status, message
from solver.derivation.euler_lagrange import CompiledLagrangian
from solver.expansion.basis import Expansion
from solver.formulation.problem import BoundaryKind
from solver.method.dense_output import DenseFlow
from solver.method.paramopt import ExpansionCost, pack
from solver.method.shooting import flow

__all__ = ["Certificate", "ConjugatePoints", "certify", "legendre", "conjugate_points"]


class FlowTrajectory(Protocol):
    """The shooting trajectory the certificate reads
    (:class:`~solver.method.hybrid.FlowTrajectory`)."""

    times: np.ndarray
    nodes: np.ndarray
    substeps: int

    @property
    def dense(self) -> DenseFlow: ...

    def states(self, t: np.ndarray) -> np.ndarray: ...

    def __call__(self, t: np.ndarray) -> np.ndarray: ...


#: Eigenvalues below this fraction of the largest count as zero.
_RELATIVE_ZERO = 1e-10


@dataclass(frozen=True)
class Certificate:
    """Verdict of the second-variation tests (keys of ``result["certificate"]``).

    Attributes
    ----------
    verdict : str
        ``minimum``, ``not_minimum`` or ``undetermined``.
    legendre_holds : bool
    legendre_min_eigenvalue : float
        Smallest eigenvalue of ``W`` along the trajectory, at ``legendre_time``.
    legendre_time : float
    conjugate_found : bool
    conjugate_time : float or None
        First conjugate point in ``(0, T]`` (seconds).
    hessian_min_eigenvalue : float or None
        Smallest eigenvalue of the Hessian of eq. 23 at ``hessian_order``.
    hessian_order : int or None
    message : str
    seconds : float
        Time the certificate took.
    conjugate_times : tuple of float
        Every conjugate point found in ``(0, T]`` (within :data:`END_TOLERANCE` of T).
    conjugate_multiplicities : tuple of int
        Multiplicity of each.
    """

    verdict: str
    legendre_holds: bool
    legendre_min_eigenvalue: float
    legendre_time: float
    conjugate_found: bool
    conjugate_time: float | None
    hessian_min_eigenvalue: float | None
    hessian_order: int | None
    message: str
    seconds: float
    conjugate_times: tuple[float, ...] = ()
    conjugate_multiplicities: tuple[int, ...] = ()

    @property
    def status(self) -> Status:
        """The verdict as a status of the ``certificate`` stage (:mod:`solver.contract.status`)."""
        return Status[self.verdict.upper()]

    def to_json(self) -> dict[str, Any]:
        """The ``certificate`` object of the result JSON."""
        return {
            "verdict": self.verdict,
            "status": self.status.key,
            "legendre": {
                "holds": self.legendre_holds,
                "min_eigenvalue": self.legendre_min_eigenvalue,
                "time": self.legendre_time,
            },
            "conjugate_point": {
                "found": self.conjugate_found,
                "time": self.conjugate_time,
                "times": list(self.conjugate_times),
                "multiplicities": list(self.conjugate_multiplicities),
                "count": sum(self.conjugate_multiplicities),
            },
            "hessian": {"min_eigenvalue": self.hessian_min_eigenvalue, "order": self.hessian_order},
            "message": self.message,
            "seconds": self.seconds,
        }


def legendre(
    lagrangian: CompiledLagrangian, t: np.ndarray, jet: np.ndarray
) -> tuple[float, float, float]:
    """Smallest eigenvalue of ``W(t)`` over the samples, where it occurs, and the largest
    |eigenvalue|.

    Parameters
    ----------
    t : ndarray, shape (K,)
    jet : ndarray, shape (>= m + 1, n, K)
    """
    w = np.moveaxis(lagrangian.weight(t, jet), -1, 0)
    vals = np.linalg.eigvalsh(0.5 * (w + np.swapaxes(w, 1, 2)))
    k = int(np.argmin(vals[:, 0]))
    return float(vals[k, 0]), float(t[k]), float(np.max(np.abs(vals)))


#: A conjugate point within this fraction of T from the end counts as the end itself.
END_TOLERANCE = 1e-9
#: Conjugate points are located to this fraction of ``max(1, T)``.
LOCATION_TOLERANCE = 1e-13


@dataclass(frozen=True)
class ConjugatePoints:
    """Points conjugate to ``t = 0`` found in ``(0, T (1 + END_TOLERANCE)]``.

    Attributes
    ----------
    times : tuple of float
        Distinct conjugate points, ascending (seconds).
    multiplicities : tuple of int
        Dimension of the Jacobi fields vanishing at each (rises of the Morse index).
    """

    times: tuple[float, ...]
    multiplicities: tuple[int, ...]

    def inside(self, duration: float) -> list[tuple[float, int]]:
        """The points in ``(0, T)`` beyond the end tolerance."""
        limit = duration * (1.0 - END_TOLERANCE)
        return [(t, k) for t, k in zip(self.times, self.multiplicities, strict=True) if t < limit]


def _symmetric(a: np.ndarray) -> np.ndarray:
    return cast("np.ndarray", 0.5 * (a + a.T))


def _index(a: np.ndarray) -> int:
    """Number of negative eigenvalues of the symmetric part of ``a`` (after diagonal
    equilibration, a congruence, which keeps the inertia and removes the grading of the
    entries: ``h^(i + j + 1)`` for m > 1)."""
    s = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(a)), 1e-300))
    return int(np.sum(np.linalg.eigvalsh(_symmetric(a * s[:, None] * s[None, :])) < 0.0))


class _Frame(NamedTuple):
    """A basis ``(x, y)`` of the Jacobi fields with ``dQ(0) = 0`` in scaled coordinates
    ``(sq dQ, dP / sq)`` (a symplectic diagonal scaling), with ``x`` and ``y`` balanced row by
    row: at high orders m the Q components of the fields are graded like ``t^(2m - 1 - r)``
    and would be lost to round-off beside the P components."""

    x: np.ndarray
    y: np.ndarray
    sq: np.ndarray

    @classmethod
    def balanced(cls, x: np.ndarray, y: np.ndarray, sq: np.ndarray) -> _Frame:
        f = np.sqrt(
            np.maximum(np.linalg.norm(y, axis=1), 1e-300)
            / np.maximum(np.linalg.norm(x, axis=1), 1e-300)
        )
        q, _ = np.linalg.qr(np.vstack([x * f[:, None], y / f[:, None]]))
        mn = x.shape[0]
        return cls(q[:mn], q[mn:], sq * f)

    def step(self, phi: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        """Conjugate points over a step with sensitivity ``phi``, and the frame after it.

        With ``Phi = [[A, B], [C, D]]`` (scaled) and ``x' = A x + B y``, the number is the
        index of the symmetric ``x x'^-1 B`` (Kratz's multiplicity of focal points of a
        symplectic step, for an invertible ``x'``); the congruence by the scaling keeps it.
        """
        mn = self.x.shape[0]
        scale = np.concatenate([self.sq, 1.0 / self.sq])
        scaled = phi * (scale[:, None] / scale[None, :])
        new = scaled @ np.vstack([self.x, self.y])
        return _index(self.x @ np.linalg.solve(new[:mn], scaled[:mn, mn:])), new[:mn], new[mn:]


def conjugate_points(
    lagrangian: CompiledLagrangian,
    starts: np.ndarray,
    steps: np.ndarray,
    states: np.ndarray,
    phi: np.ndarray,
    duration: float,
) -> ConjugatePoints:
    """Points conjugate to ``t = 0`` for fixed ``q .. q^(m-1)`` at 0, by the Morse index.

    Parameters
    ----------
    starts, steps : ndarray, shape (S,)
        Start and length of every integrator step, ascending, covering ``[0, T]``.
    states : ndarray, shape (D, S)
        Canonical state at each step's start.
    phi : ndarray, shape (D, D, S)
        Sensitivity ``dY/dy`` over each step (the accessory equation).
    duration : float
        T; the last step is extended by ``END_TOLERANCE * T`` so that a conjugate point at
        ``T`` is found.

    Returns
    -------
    ConjugatePoints

    Notes
    -----
    The Jacobi fields with ``dQ(0) = 0`` span the frame ``(X, Y) = Phi(t) (0, I)``, kept
    balanced and orthonormal (:class:`_Frame`; neither changes the subspace or the counts).
    The Morse index of the broken-extremal form rises over step j by the index of
    ``X_j X_(j+1)^-1 B_j`` (:meth:`_Frame.step`), the pivot of the block LDL^T factorization
    of that form. Replacing step j by its part of length ``tau`` gives the count up to
    ``t_j + tau``, a nondecreasing step function of ``tau`` whose jumps are located by
    bisection. The first step contributes nothing (``X_0 = 0``).
    """
    mn = lagrangian.m * lagrangian.n
    xtol = LOCATION_TOLERANCE * max(1.0, duration)
    found: list[tuple[float, int]] = []
    frame = _Frame.balanced(phi[:mn, mn:, 0], phi[mn:, mn:, 0], np.ones(mn))
    last = len(starts) - 1
    for j in range(1, len(starts)):

        def count(tau: float, j: int = j, frame: _Frame = frame) -> int:
            _, part, _, _ = flow(
                lagrangian, starts[j : j + 1], tau, states[:, j : j + 1], 1, jacobian=True
            )
            assert part is not None  # asked for
            return frame.step(part[:, :, 0])[0]

        if j == last:
            h = steps[j] + END_TOLERANCE * duration
            found += _bisect(count, 0.0, h, 0, count(h), xtol, starts[j])
            break
        rises, x, y = frame.step(phi[:, :, j])
        if rises:
            found += _bisect(count, 0.0, steps[j], 0, rises, xtol, starts[j])
        frame = _Frame.balanced(x, y, frame.sq)
    return ConjugatePoints(tuple(t for t, _ in found), tuple(k for _, k in found))


def _bisect(
    count: Callable[[float], int],
    lo: float,
    hi: float,
    c_lo: int,
    c_hi: int,
    xtol: float,
    t0: float,
) -> list[tuple[float, int]]:
    """Jumps of the nondecreasing ``count`` in ``(lo, hi]`` as ``(t0 + tau, rise)``."""
    if c_hi <= c_lo:
        return []
    if hi - lo <= xtol:
        return [(float(t0 + 0.5 * (lo + hi)), c_hi - c_lo)]
    mid = 0.5 * (lo + hi)
    c_mid = count(mid)
    return _bisect(count, lo, mid, c_lo, c_mid, xtol, t0) + _bisect(
        count, mid, hi, c_mid, c_hi, xtol, t0
    )


def _hessian(
    lagrangian: CompiledLagrangian, expansion: Expansion, trajectory: FlowTrajectory
) -> tuple[float, float]:
    """Smallest and largest |eigenvalue| of the Hessian of eq. 23 at ``trajectory``'s projection."""
    fun = ExpansionCost(lagrangian, expansion)
    hess = fun.hessian(pack(expansion.project(trajectory)))
    vals = np.linalg.eigvalsh(0.5 * (hess + hess.T))
    return float(vals[0]), float(np.max(np.abs(vals)))


def certify(
    lagrangian: CompiledLagrangian,
    kind: BoundaryKind,
    trajectory: FlowTrajectory,
    phi: np.ndarray,
    expansion: Expansion,
) -> Certificate:
    """Legendre, Jacobi and Hessian tests of a converged shooting solution.

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    kind : BoundaryKind
    trajectory : FlowTrajectory
        The converged trajectory (``times``, ``nodes``, ``substeps``, ``jet``).
    phi : ndarray, shape (D, D, p)
        Its shooting sensitivities at the nodes (the step sensitivities of the Jacobi test
        when there is one substep per interval).
    expansion : Expansion
        Expansion whose Hessian (eq. 23) corroborates the verdict.

    Returns
    -------
    Certificate
    """
    start = time.monotonic()
    times, m = trajectory.times, lagrangian.m
    T = float(times[-1])
    t = np.linspace(0.0, T, 4 * (len(times) - 1) + 1)
    jet = np.zeros((m + 1, lagrangian.n, t.size))  # W depends on q .. q^(m-1), the state's Q
    jet[:m] = trajectory.states(t)[: m * lagrangian.n].reshape(m, lagrangian.n, -1)
    lam, t_lam, w_scale = legendre(lagrangian, t, jet)
    leg_holds = lam > _RELATIVE_ZERO * w_scale
    dense = trajectory.dense
    steps = phi
    if trajectory.substeps > 1:
        _, per_step, _, _ = flow(lagrangian, dense.t_old, dense.dt, dense.y_old, 1, True)
        assert per_step is not None  # asked for
        steps = per_step
    conj = conjugate_points(lagrangian, dense.t_old, dense.dt, dense.y_old, steps, T)
    t_conj = conj.times[0] if conj.times else None
    inside = conj.inside(T)
    h_min, h_scale = _hessian(lagrangian, expansion, trajectory)
    h_negative = h_min < -1e-8 * h_scale
    order = expansion.basis.order

    failed, doubts = [], []
    if lam < -_RELATIVE_ZERO * w_scale:
        failed.append(
            f"the Legendre condition fails: d^2F/d(q^({m}))^2 has the eigenvalue "
            f"{lam:.4g} at t = {t_lam:.6g} s"
        )
    elif not leg_holds:
        doubts.append(f"d^2F/d(q^({m}))^2 is singular at t = {t_lam:.6g} s")
    if inside:
        where = ", ".join(
            f"t = {t:.10g} s" + (f" (multiplicity {k})" if k > 1 else "") for t, k in inside
        )
        several = "s" if sum(k for _, k in inside) > 1 else ""
        failed.append(f"conjugate point{several} at {where} inside (0, T)")
    elif t_conj is not None:
        doubts.append(
            f"the end t = T = {T:.6g} s is a conjugate point (t = {t_conj:.12g} s, within "
            f"{END_TOLERANCE:g} T): the second variation is singular there"
        )
    if h_negative:
        text = f"the Hessian of eq. 23 at order {order} has the eigenvalue {h_min:.4g}"
        (failed if kind is BoundaryKind.RHYTHMIC or failed else doubts).append(text)
    if failed:
        status, detail = Status.NOT_MINIMUM, ": " + "; ".join(failed)
    elif doubts:
        status, detail = Status.UNDETERMINED, ": " + "; ".join(doubts)
    else:
        status = Status.MINIMUM
        checks = (
            f"the strengthened Legendre condition holds (min eigenvalue {lam:.4g}) and "
            "there is no conjugate point in (0, T]"
        )
        if kind is BoundaryKind.RHYTHMIC:
            checks += (
                f" for fixed ends, and the Hessian of eq. 23 at order {order} is positive "
                f"definite (min eigenvalue {h_min:.4g})"
            )
        detail = f": {checks}"
    return Certificate(
        verdict=status.key,
        legendre_holds=bool(leg_holds),
        legendre_min_eigenvalue=lam,
        legendre_time=t_lam,
        conjugate_found=t_conj is not None,
        conjugate_time=t_conj,
        hessian_min_eigenvalue=h_min,
        hessian_order=order,
        message=message(status, Stage.CERTIFICATE, detail),
        seconds=time.monotonic() - start,
        conjugate_times=conj.times,
        conjugate_multiplicities=conj.multiplicities,
    )
