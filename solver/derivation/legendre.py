"""The Legendre condition on a user-built Lagrangian, checked before a job is queued.

The hybrid method needs ``F`` quadratic in the highest derivative ``v = q^(m)`` with a
Hessian ``W = d^2F/dv^2`` that is nonsingular (eq. 24 is solved for ``q^(2m)`` with it) and,
for a minimum, positive definite (the Legendre condition). :func:`check_legendre` checks
both at sampled jets, on the Lagrangian compiled with the Dual-number backend, as
:func:`solver.pipeline.validate_spec` compiles it (no numba compile before queueing).
"""

from __future__ import annotations

import numpy as np

from solver.derivation.euler_lagrange import CompiledLagrangian

__all__ = ["check_legendre"]

_POINTS = 16


def check_legendre(
    compiled: CompiledLagrangian,
    q0: np.ndarray,
    qf: np.ndarray,
    duration: float,
    field: str,
    seed: int = 0,
) -> None:
    """Raise ``ValueError`` naming ``field`` unless ``W`` is constant in ``q^(m)`` and
    positive definite at sampled jets.

    Parameters
    ----------
    compiled : CompiledLagrangian
        F compiled with the Dual-number backend (as validation compiles it).
    q0, qf : ndarray, shape (n,)
        Start and end joint values: the sampled ``q`` lie near the segment between them,
        the derivatives are standard normal, ``t`` is uniform on ``[0, T]``.
    duration : float
    field : str
        Spec field named in the message (``cost``, ``cost.lagrangian``).
    seed : int

    Raises
    ------
    ValueError
        F is not finite at any sampled jet, not quadratic in ``q^(m)``, or ``W`` is not
        positive definite at some sampled jet (the message gives the jet).
    """
    m, n = compiled.m, compiled.n
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, duration, _POINTS)
    jet = rng.normal(size=(m + 1, n, _POINTS))
    u = rng.uniform(0.0, 1.0, _POINTS)
    jet[0] = q0[:, None] + np.outer(qf - q0, u) + 0.05 * rng.normal(size=(n, _POINTS))
    with np.errstate(all="ignore"):
        value = compiled.value(t, jet)
        w1 = compiled.weight(t, jet)
        moved = jet.copy()
        moved[m] = 3.0 * rng.normal(size=(n, _POINTS))
        w2 = compiled.weight(t, moved)
    ok = (
        np.isfinite(value)
        & np.all(np.isfinite(w1), axis=(0, 1))
        & np.all(np.isfinite(w2), axis=(0, 1))
    )
    if not np.any(ok):
        raise ValueError(
            f"{field}: F or its Hessian in q^({m}) is not finite at any of {_POINTS} sampled "
            f"jets near the boundary values (F = {value[0]:.3g} at the first); check the "
            f"domain of the functions used"
        )
    w1, w2 = w1[..., ok], w2[..., ok]
    scale = float(np.max(np.abs(w1)))
    if not np.allclose(w1, w2, rtol=1e-8, atol=1e-10 * max(scale, 1e-300)):
        raise ValueError(
            f"{field}: F is not quadratic in the highest derivatives q^({m}) (its Hessian "
            f"there changes with q^({m})); the method (eq. 24) solves for q^({2 * m}) with a "
            f"Hessian independent of q^({m})"
        )
    eig = np.linalg.eigvalsh(np.moveaxis(w1, -1, 0))
    worst = int(np.argmin(eig[:, 0]))
    if scale == 0.0 or eig[worst, 0] <= 1e-9 * float(np.max(np.abs(eig))):
        where = np.flatnonzero(ok)[worst]
        q = ", ".join(f"{v:.3g}" for v in jet[0, :, where])
        values = ", ".join(f"{v:.3g}" for v in eig[worst])
        raise ValueError(
            f"{field}: the Hessian of F in the highest derivatives q^({m}) is not positive "
            f"definite (eigenvalues {values} at t = {t[where]:.3g}, q = [{q}]); the "
            f"Euler-Lagrange equations need it nonsingular and a minimum needs it positive "
            f"(the Legendre condition)"
        )
