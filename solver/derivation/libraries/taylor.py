"""Compiled Taylor mode: time series of F's gradient along a jet, from a straight-line tape.

The Euler-Lagrange residual (eq. 2), the canonical momenta and the jets of a canonical state
(:mod:`solver.derivation.euler_lagrange`) need the truncated Taylor series in ``s`` of every
``dF/dq^(j)_i`` at ``t + s`` along a jet ``q^(0..2m)``. :mod:`solver.derivation.kernels` records the
gradient of F (SymPy, common subexpressions eliminated) as a *tape* of elementary
operations on rows of Taylor coefficients; :func:`gradient_series` runs a tape for a batch
of points. The interpreter is the same for every Lagrangian, so a Lagrangian adds no
compilation: like :mod:`solver.derivation.libraries.canonical`, :mod:`solver.derivation.kernels`
loads this source into the
kernel cache directory (``CACHE`` true) or compiles it in memory, and only reads the
operation codes from the module itself. The recurrences are those of
:class:`solver.derivation.autodiff.TaylorDual` (the reference of the tests).

Tape layout: int64 rows ``(op, dst, a, b)`` and a float64 constant per row. Rows ``0..K-1``
of the workspace hold the input series ``x_k(s)``, row ``K`` the time ``t + s``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

CACHE = True

CONST, ADD, ADDC, SCALE, MUL, DIV, POW, EXP, LOG, SINCOS, ATAN, TANH = range(12)


@njit(cache=CACHE, error_model="numpy")
def _run(ops: np.ndarray, consts: np.ndarray, w: np.ndarray, tmp: np.ndarray) -> None:
    """Execute the tape on one point's workspace ``w`` (rows, L); ``tmp`` (2, L) scratch."""
    n_coef = w.shape[1]
    for p in range(ops.shape[0]):
        op, d, a, b = ops[p, 0], ops[p, 1], ops[p, 2], ops[p, 3]
        c = consts[p]
        if op == CONST:
            w[d, 0] = c
            for k in range(1, n_coef):
                w[d, k] = 0.0
        elif op == ADD:
            for k in range(n_coef):
                w[d, k] = w[a, k] + w[b, k]
        elif op == ADDC:
            for k in range(n_coef):
                w[d, k] = w[a, k]
            w[d, 0] += c
        elif op == SCALE:
            for k in range(n_coef):
                w[d, k] = c * w[a, k]
        elif op == MUL:
            for k in range(n_coef):
                s = 0.0
                for j in range(k + 1):
                    s += w[a, j] * w[b, k - j]
                tmp[0, k] = s
            for k in range(n_coef):
                w[d, k] = tmp[0, k]
        elif op == DIV:  # d = a / b
            for k in range(n_coef):
                s = w[a, k]
                for j in range(1, k + 1):
                    s -= w[b, j] * tmp[0, k - j]
                tmp[0, k] = s / w[b, 0]
            for k in range(n_coef):
                w[d, k] = tmp[0, k]
        elif op == POW:  # d = a ** c, a_0 != 0
            a0 = w[a, 0]
            tmp[0, 0] = a0**c
            for k in range(1, n_coef):
                s = 0.0
                for j in range(1, k + 1):
                    s += ((c + 1.0) * j - k) * w[a, j] * tmp[0, k - j]
                tmp[0, k] = s / (k * a0)
            for k in range(n_coef):
                w[d, k] = tmp[0, k]
        elif op == EXP:
            tmp[0, 0] = math.exp(w[a, 0])
            for k in range(1, n_coef):
                s = 0.0
                for j in range(1, k + 1):
                    s += j * w[a, j] * tmp[0, k - j]
                tmp[0, k] = s / k
            for k in range(n_coef):
                w[d, k] = tmp[0, k]
        elif op == LOG or op == ATAN:  # u' = h a', h = w[b] (1 / a, 1 / (1 + a^2))
            tmp[0, 0] = math.log(w[a, 0]) if op == LOG else math.atan(w[a, 0])
            for k in range(1, n_coef):
                s = 0.0
                for j in range(1, k + 1):
                    s += j * w[a, j] * w[b, k - j]
                tmp[0, k] = s / k
            for k in range(n_coef):
                w[d, k] = tmp[0, k]
        elif op == SINCOS:  # sin into d, cos into b
            tmp[0, 0] = math.sin(w[a, 0])
            tmp[1, 0] = math.cos(w[a, 0])
            for k in range(1, n_coef):
                s = 0.0
                q = 0.0
                for j in range(1, k + 1):
                    s += j * w[a, j] * tmp[1, k - j]
                    q -= j * w[a, j] * tmp[0, k - j]
                tmp[0, k] = s / k
                tmp[1, k] = q / k
            for k in range(n_coef):
                w[d, k] = tmp[0, k]
                w[b, k] = tmp[1, k]
        elif op == TANH:  # y' = (1 - y^2) a'; tmp[1] holds 1 - y^2
            tmp[0, 0] = math.tanh(w[a, 0])
            for k in range(n_coef):
                if k > 0:
                    s = 0.0
                    for j in range(1, k + 1):
                        s += j * w[a, j] * tmp[1, k - j]
                    tmp[0, k] = s / k
                q = 1.0 if k == 0 else 0.0
                for j in range(k + 1):
                    q -= tmp[0, j] * tmp[0, k - j]
                tmp[1, k] = q
            for k in range(n_coef):
                w[d, k] = tmp[0, k]


@njit(cache=CACHE, error_model="numpy")
def gradient_series(
    ops: np.ndarray,
    consts: np.ndarray,
    outputs: np.ndarray,
    rows: int,
    x: np.ndarray,
    t: np.ndarray,
    out: np.ndarray,
) -> None:
    """Run the tape per point: inputs x (K, L, B) at times t (B,), outputs into (L, O, B)."""
    k_in, n_coef, n_b = x.shape
    w = np.zeros((rows, n_coef))
    tmp = np.zeros((2, n_coef))
    for b in range(n_b):
        for i in range(k_in):
            for k in range(n_coef):
                w[i, k] = x[i, k, b]
        w[k_in, 0] = t[b]
        if n_coef > 1:
            w[k_in, 1] = 1.0
        for k in range(2, n_coef):
            w[k_in, k] = 0.0
        _run(ops, consts, w, tmp)
        for i in range(outputs.shape[0]):
            for k in range(n_coef):
                out[k, i, b] = w[outputs[i], k]
