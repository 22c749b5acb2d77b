"""Second-variation certificate of a converged shooting solution: is the stationary point a minimum?

A solution of eq. 2 with its boundary conditions is a stationary point of eq. 1. It is a
(weak, strict) local minimum of the discrete problem (eq. 3) if

1. the *strengthened Legendre condition* holds: ``W = d^2F/d(q^(m))^2`` is positive
   definite along the trajectory, and
2. the *Jacobi condition* holds: there is no point conjugate to ``t = 0`` in ``(0, T]``.

The accessory (variational) equation along the trajectory is the linearization of the
canonical system, whose fundamental matrix over each shooting interval is the sensitivity
``dY/ds_k`` that multiple shooting already integrates. With ``Phi(t)`` its product from 0 to
``t``, a variation with ``dQ(0) = 0`` (the fixed boundary values ``q .. q^(m-1)``) is
``(dQ, dP)(t) = Phi(t) (0, dP(0))``; ``t*`` is conjugate to 0 when such a variation has
``dQ(t*) = 0`` as well, i.e. ``det Phi_QP(t*) = 0``. Sign changes of that determinant at
the nodes (of an orthonormalized basis of that solution subspace, the determinant
itself over- and underflows) are located by Brent's method on partial intervals.

As corroboration (and the deciding test for rhythmic movements, eq. 4, whose admissible
variations need not vanish at the ends), the Hessian of eq. 23, the second variation on the
expansion of sec. 2.2, is evaluated at the projection of the solution at the parameter
optimization's final order. A conjugate point of the fixed-end problem in ``(0, T)``
disproves a minimum for rhythmic movements too, since variations vanishing with all their
derivatives at both ends are admissible there.

References
----------
Gelfand IM, Fomin SV (1963) Calculus of variations, ch. 5 and sec. 29 (higher derivatives).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from solver.contract.status import Stage, Status, message
from solver.derivation.euler_lagrange import CompiledLagrangian
from solver.expansion.basis import Expansion
from solver.formulation.problem import BoundaryKind
from solver.method.paramopt import ExpansionCost, pack
from solver.method.shooting import flow

__all__ = ["Certificate", "certify", "legendre", "conjugate_point"]


class FlowTrajectory(Protocol):
    """The shooting trajectory the certificate reads
    (:class:`~solver.method.hybrid.FlowTrajectory`)."""

    times: np.ndarray
    nodes: np.ndarray
    substeps: int

    def states(self, t: np.ndarray) -> np.ndarray: ...

    def __call__(self, t: np.ndarray) -> np.ndarray: ...


#: Eigenvalues below this fraction of the largest count as zero.
_RELATIVE_ZERO = 1e-10
#: Condition number of the propagated solution basis above which it is orthonormalized.
_REORTHONORMALIZE = 1e6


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
            "conjugate_point": {"found": self.conjugate_found, "time": self.conjugate_time},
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


def _det_equilibrated(a: np.ndarray) -> float:
    """``det`` of ``a`` after positive row and column scaling (its sign is ``a``'s).

    Near ``t = 0`` the entries of ``Phi_QP`` are graded like ``t^(i + j)``; equilibration
    removes the grading so that the sign is not round-off.
    """
    for _ in range(2):
        a = a / np.maximum(np.max(np.abs(a), axis=1, keepdims=True), 1e-300)
        a = a / np.maximum(np.max(np.abs(a), axis=0, keepdims=True), 1e-300)
    return float(np.linalg.det(a))


def conjugate_point(
    lagrangian: CompiledLagrangian,
    times: np.ndarray,
    nodes: np.ndarray,
    phi: np.ndarray,
    substeps: int,
) -> float | None:
    """First point conjugate to ``t = 0`` in ``(0, T]`` for fixed ``q .. q^(m-1)`` at 0, or None.

    Parameters
    ----------
    times : ndarray, shape (p + 1,)
    nodes : ndarray, shape (p + 1, D)
    phi : ndarray, shape (D, D, p)
        ``dY/ds_k`` over each interval (the accessory equation).
    substeps : int
        DOP853 steps per interval used for ``phi``.

    Notes
    -----
    ``X = Phi(t) (0, I)`` is propagated with its columns scaled to unit max-norm. Near
    ``t = 0`` its Q block is graded like ``t^(i + j)``, which row and column equilibration
    undo (:func:`_det_equilibrated`). Later the columns align with the fastest-growing
    solutions; when ``X`` becomes ill-conditioned it is replaced by an orthonormal basis of
    the same subspace (QR), with the sign of the discarded triangular factor accumulated:
    ``sign det Phi_QP = sign det X_Q * prod sign det R``.
    """
    mn = lagrangian.m * lagrangian.n
    dim = nodes.shape[1]
    basis = np.eye(dim)[:, mn:]
    sign = 1.0
    reference = 0.0
    for k in range(phi.shape[2]):
        new = phi[:, :, k] @ basis
        new = new / np.max(np.abs(new), axis=0, keepdims=True)
        new_sign = sign
        if np.linalg.cond(new) > _REORTHONORMALIZE:
            new, r = np.linalg.qr(new)
            new_sign = sign * float(np.sign(np.prod(np.diag(r))))
        current = new_sign * float(np.sign(_det_equilibrated(new[:mn])))
        if k == 0:
            reference = current
        elif current != reference:
            return _locate(
                lagrangian,
                times[k],
                times[k + 1] - times[k],
                nodes[k],
                basis,
                mn,
                substeps,
                reference * sign,
            )
        basis, sign = new, new_sign
    return None


def _locate(
    lagrangian: CompiledLagrangian,
    t0: float,
    h: float,
    s0: np.ndarray,
    basis: np.ndarray,
    mn: int,
    substeps: int,
    reference: float,
) -> float:
    """Zero of ``det Phi_QP`` in ``(t0, t0 + h]`` by Brent's method on partial-interval flows.

    ``basis`` spans ``Phi(t0) (0, I)``; ``reference`` is the sign that makes the determinant
    positive before the conjugate point.
    """

    def det(tau: float) -> float:
        steps = max(1, int(np.ceil(substeps * tau / h)))
        _, part, _, _ = flow(lagrangian, np.array([t0]), tau, s0[:, None], steps, True)
        assert part is not None  # asked for
        return reference * _det_equilibrated((part[:, :, 0] @ basis)[:mn])

    lo = 1e-9 * h
    if det(h) >= 0.0 or det(lo) <= 0.0:  # the determinant touches zero at t0 or t0 + h
        return float(t0 + h)
    from scipy.optimize import brentq  # only when a conjugate point is bracketed

    return float(t0 + brentq(det, lo, h, xtol=1e-14 * max(1.0, t0 + h), rtol=1e-14))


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
        Its shooting sensitivities at the nodes.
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
    t_conj = conjugate_point(lagrangian, times, trajectory.nodes, phi, trajectory.substeps)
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
    if t_conj is not None and t_conj < T * (1.0 - 1e-9):
        failed.append(f"a conjugate point at t = {t_conj:.10g} s lies inside (0, T)")
    elif t_conj is not None:
        doubts.append(f"the end t = T = {T:.6g} s is a conjugate point")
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
    )
