"""numba kernels of the canonical system (eqs 24-27) from F's derivatives, for any Lagrangian.

The right-hand side ``G`` of the Ostrogradsky canonical system and the product
``(dG/dy) Pi`` of its exact Jacobian with sensitivity matrices (see
:mod:`solver.derivation.euler_lagrange`) need only F's gradient and Hessian in the flat jet
``x = (q, ..., q^(m))``, which the generated module of each Lagrangian evaluates
(:mod:`solver.derivation.kernels`). This code is the same for every Lagrangian, so it is compiled
once
and cached: :mod:`solver.derivation.kernels` never imports this file as a module but loads its
source
into the kernel cache directory (``CACHE`` true, numba's machine code beside it) or compiles
it in memory without a cache directory. Batch axes are trailing.
"""

from __future__ import annotations

import numpy as np
from numba import njit

CACHE = True


@njit(cache=CACHE, error_model="numpy")
def _solve(a: np.ndarray, b: np.ndarray) -> None:
    """Solve a x = b in place (Gaussian elimination, partial pivoting); b (n, r)."""
    n = a.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if p != c:
            for j in range(n):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            for j in range(b.shape[1]):
                b[c, j], b[p, j] = b[p, j], b[c, j]
        for r in range(c + 1, n):
            f = a[r, c] / a[c, c]
            for j in range(c, n):
                a[r, j] -= f * a[c, j]
            for j in range(b.shape[1]):
                b[r, j] -= f * b[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(b.shape[1]):
            s = b[c, j]
            for k in range(c + 1, n):
                s -= a[c, k] * b[k, j]
            b[c, j] = s / a[c, c]


@njit(cache=CACHE, error_model="numpy")
def highest(
    n: int,
    m: int,
    y: np.ndarray,
    g: np.ndarray,
    h: np.ndarray,
    x: np.ndarray,
    winv: np.ndarray,
) -> None:
    """``v = q^(m)`` and ``W^-1`` from F's derivatives at ``(q .. q^(m-1), v = 0)``.

    F is quadratic in v: ``P_m = W v + F_v(0)`` with ``W = F_vv``. Writes v into
    ``x[mn:]`` (x (K, B) holds the jet) and ``W^-1`` into winv (n, n, B).
    """
    mn = m * n
    dim = 2 * mn
    w = np.empty((n, n))
    sol = np.empty((n, n + 1))
    for b in range(y.shape[1]):
        for i in range(n):
            for j in range(n):
                w[i, j] = h[mn + i, mn + j, b]
                sol[i, 1 + j] = 1.0 if i == j else 0.0
            sol[i, 0] = y[dim - n + i, b] - g[mn + i, b]
        _solve(w, sol)
        for i in range(n):
            x[mn + i, b] = sol[i, 0]
            for j in range(n):
                winv[i, j, b] = sol[i, 1 + j]


@njit(cache=CACHE, error_model="numpy")
def rhs(
    n: int,
    m: int,
    y: np.ndarray,
    x: np.ndarray,
    g: np.ndarray,
    h: np.ndarray,
    winv: np.ndarray,
    pi: np.ndarray,
    gout: np.ndarray,
    kout: np.ndarray,
    tangent: bool,
) -> None:
    """``G`` (D, B) into gout from F's derivatives at the jet x; with ``tangent`` also
    ``(dG/dy) pi`` into kout for pi (D, S, B)."""
    mn = m * n
    dim = 2 * mn
    jac = np.zeros((dim, dim))
    for b in range(y.shape[1]):
        for i in range(mn - n):
            gout[i, b] = y[n + i, b]
        for i in range(n):
            gout[mn - n + i, b] = x[mn + i, b]
            gout[mn + i, b] = g[i, b]
        for i in range(n, mn):
            gout[mn + i, b] = g[i, b] - y[mn + i - n, b]
        if not tangent:
            continue
        for i in range(mn - n):
            jac[i, i + n] = 1.0
        # dv/dx = -W^-1 F_vx, dv/dP_m = W^-1
        for a in range(n):
            for c in range(mn):
                s = 0.0
                for e in range(n):
                    s -= winv[a, e, b] * h[mn + e, c, b]
                jac[mn - n + a, c] = s
            for c in range(n):
                jac[mn - n + a, dim - n + c] = winv[a, c, b]
        # rows of P': F_xx + F_xv dv/dx, F_xv W^-1, and -1 on P_{k-1}
        for a in range(mn):
            for c in range(mn):
                s = h[a, c, b]
                for e in range(n):
                    s += h[a, mn + e, b] * jac[mn - n + e, c]
                jac[mn + a, c] = s
            for c in range(n):
                s = 0.0
                for e in range(n):
                    s += h[a, mn + e, b] * winv[e, c, b]
                jac[mn + a, dim - n + c] = s
        for i in range(mn - n):
            jac[mn + n + i, mn + i] = -1.0
        for i in range(dim):
            for s in range(pi.shape[1]):
                kout[i, s, b] = 0.0
            for j in range(dim):
                a = jac[i, j]
                if a != 0.0:
                    for s in range(pi.shape[1]):
                        kout[i, s, b] += a * pi[j, s, b]
