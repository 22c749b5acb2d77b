"""When an iterative stage must stop early: cancel, time limit, and a cost running away.

:class:`IterationMonitor` is the per-iteration callback of the minimizers of eq. 23 (SciPy's
``minimize(callback=...)`` and the damped Newton of :mod:`solver.method.paramopt`): it raises
``StopIteration`` when the solve is cancelled, past its deadline, or when the coefficients
grow without bound, and records why. :func:`unbounded_direction` confirms that a cost is
unbounded below: negative curvature of eq. 23 along which the cost keeps falling
quadratically, as for a stationary point beyond a conjugate point (the second variation
is indefinite).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from solver.support.control import Control

__all__ = ["Iterate", "IterationMonitor", "unbounded_direction", "RUNAWAY"]

#: Coefficients this many times larger than their scale at the start of an order count as
#: running away (no trajectory the method can represent has them).
RUNAWAY = 1e6


class Iterate(Protocol):
    """What a minimizer's callback receives: the current point and cost (SciPy's
    ``OptimizeResult`` and :class:`solver.method.paramopt.NewtonResult` both have them)."""

    x: np.ndarray
    fun: float


class _CostFunction(Protocol):
    def __call__(self, u: np.ndarray) -> tuple[float, np.ndarray]: ...

    def hessian(self, u: np.ndarray) -> np.ndarray: ...


class IterationMonitor:
    """Callback that stops a minimizer; ``reason`` says why (``""`` if it did not).

    Parameters
    ----------
    control : Control
        The solve's cancel check and deadline.
    """

    def __init__(self, control: Control) -> None:
        self.control = control
        self.reason = ""
        self.scale = 1.0

    def start(self, u: np.ndarray) -> None:
        """Reset the runaway scale (and the reason) for a new order started at ``u``."""
        self.reason = ""
        self.scale = max(1.0, float(np.max(np.abs(u))) if u.size else 1.0)

    def check(self) -> str:
        """``"cancelled"``, ``"time_limit"`` or ``""`` (:meth:`Control.stop_reason`)."""
        return self.control.stop_reason()

    def __call__(self, intermediate_result: Iterate) -> None:
        self.reason = self.check()
        x, f = intermediate_result.x, intermediate_result.fun
        if not self.reason and (not np.isfinite(f) or np.max(np.abs(x)) > RUNAWAY * self.scale):
            self.reason = "runaway"
        if self.reason:
            raise StopIteration


def unbounded_direction(fun: _CostFunction, u: np.ndarray) -> tuple[bool, float]:
    """Whether the cost falls without bound from ``u`` along its most negative curvature.

    Parameters
    ----------
    fun : ExpansionCost
        Eq. 23 with its exact Hessian.
    u : ndarray
        Flat coefficients.

    Returns
    -------
    unbounded : bool
        The Hessian has a negative eigenvalue ``lambda``, and along its eigenvector ``v``
        (oriented downhill) the cost keeps falling at ``u + a v`` and ``u + 2 a v``, with
        ``a`` ten times the coefficient scale, and with the same negative curvature there:
        the second difference is ``lambda a^2`` within a factor 2.
    min_eigenvalue : float
        Smallest eigenvalue of the Hessian at ``u``.
    """
    hess = fun.hessian(u)
    vals, vecs = np.linalg.eigh(0.5 * (hess + hess.T))
    lam = float(vals[0])
    if not lam < -1e-9 * max(1.0, float(np.max(np.abs(vals)))):
        return False, lam
    a = 10.0 * max(1.0, float(np.max(np.abs(u))))
    c0, g0 = fun(u)
    v = vecs[:, 0] if float(np.dot(g0, vecs[:, 0])) <= 0 else -vecs[:, 0]
    c1 = fun(u + a * v)[0] - c0
    c2 = fun(u + 2.0 * a * v)[0] - c0
    curvature = (c2 - 2.0 * c1) / (lam * a * a)
    return bool(c1 < 0 and c2 < c1 and 0.5 < curvature < 2.0), lam
