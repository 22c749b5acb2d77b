"""Two-point Hermite interpolation of jets, vectorized over intervals and coordinates.

Used for a representation of the shooting trajectory that depends on the node jets only,
not on the flow between the nodes (the flow-independent E_max of eq. 58, see
:class:`solver.method.hybrid.NodeJetTrajectory`).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import cast

import numpy as np

__all__ = ["hermite_derivative"]


@lru_cache(maxsize=32)
def _inverse(k: int) -> np.ndarray:
    """Inverse of the map from monomial coefficients of degree ``2k - 1`` on [0, 1] to the
    derivatives ``0..k-1`` at both ends."""
    deg = 2 * k - 1
    mat = np.zeros((2 * k, deg + 1))
    for i in range(k):
        mat[i, i] = math.factorial(i)
        for j in range(i, deg + 1):
            mat[k + i, j] = math.factorial(j) / math.factorial(j - i)
    return np.linalg.inv(mat)


def hermite_derivative(
    left: np.ndarray, right: np.ndarray, h: np.ndarray, s: np.ndarray, nder: int
) -> np.ndarray:
    """``nder``-th time derivative of the two-point Hermite interpolant at ``t_k + s h_k``.

    Parameters
    ----------
    left, right : ndarray, shape (k, n, P)
        Derivatives ``0..k-1`` (in time) of a function at the left and right ends of P
        intervals.
    h : ndarray, shape (P,)
        Interval lengths.
    s : ndarray, shape (P,)
        Local abscissae in [0, 1].
    nder : int
        Derivative order of the result.

    Returns
    -------
    ndarray, shape (n, P)
    """
    k = left.shape[0]
    scale = h[None, None, :] ** np.arange(k)[:, None, None]
    data = np.concatenate([left * scale, right * scale])
    coef = np.einsum("ji,ink->jnk", _inverse(k), data)
    out = np.zeros(left.shape[1:])
    for j in range(nder, 2 * k):
        out += coef[j] * (math.factorial(j) / math.factorial(j - nder)) * s ** (j - nder)
    return cast("np.ndarray", out / h**nder)
