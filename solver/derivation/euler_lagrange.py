"""Euler-Lagrange equations of a compiled Lagrangian, derived automatically.

The Lagrangian ``F(t, q, ..., q^(m))`` is compiled once (SymPy -> straight-line Python,
see :mod:`solver.derivation.autodiff`) and cached by its expression. Everything else is automatic
differentiation of that one function:

- the EL residual ``E_i`` of eq. 2 and the canonical momenta ``P_k`` along a jet, from the
  time series of ``dF/dq^(j)`` (Taylor mode);
- the explicit first-order system of eqs 24-27 in the equivalent *Ostrogradsky canonical*
  variables ``y = (q, q', ..., q^(m-1), P_1, ..., P_m)`` of dimension ``D = 2mn``, with
  ``P_m = dF/dq^(m)`` and ``P_k = dF/dq^(k) - dP_{k+1}/dt``; its right-hand side needs the
  first and second derivatives of F only, and its exact Jacobian ``dG/dy`` the Hessian,
  so no symbolic total derivative is ever formed.

Notes
-----
Because ``F`` is quadratic in ``v = q^(m)`` with nonsingular Hessian ``W = d^2F/dv^2``,
``v`` follows from ``P_m = W v + dF/dv|_{v=0}``. The canonical equations are
``Q_k' = Q_{k+1}`` (k < m), ``Q_m' = v``, ``P_1' = dF/dq``, ``P_k' = dF/dq^(k-1) - P_{k-1}``;
they are equivalent to eq. 2 (the last one is ``E = 0``), and the boundary conditions
(30)-(35) translate to conditions on ``y`` (see :mod:`solver.method.shooting`).

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

import ast
import math
import pickle
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from solver.derivation.autodiff import (
    Dual,
    TaylorDual,
    lambdified,
    lambdify_source,
    unsupported_functions,
)
from solver.derivation.kernels import (
    CompileError,
    Kernels,
    available,
    compile_in_background,
    default_cache_dir,
    expression_key,
    generate_source,
    kernels_of,
    kernels_ready,
    store_kernels,
)
from solver.formulation.problem import JetSymbols, Problem

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = ["CompiledLagrangian", "compile_lagrangian", "compile_problem"]


@dataclass(frozen=True)
class _Source:
    n: int
    m: int
    code: str


def _compile_source(expr: sp.Expr, jet: JetSymbols, m: int) -> str:
    bad = unsupported_functions(expr)
    if bad:
        raise ValueError(f"lagrangian uses unsupported functions: {', '.join(bad)}")
    return lambdify_source([jet.t, *jet.flat(m)], expr, cse=True)


def _uses_first_argument(source: str) -> bool:
    """Whether the function in lambdified ``source`` reads its first argument (``t``)."""
    func = next(n for n in ast.walk(ast.parse(source)) if isinstance(n, ast.FunctionDef))
    name = func.args.args[0].arg
    return any(isinstance(n, ast.Name) and n.id == name for n in ast.walk(func))


class CompiledLagrangian:
    """A Lagrangian compiled for numerical evaluation with derivatives.

    Parameters
    ----------
    n : int
        Number of coordinates.
    m : int
        Highest derivative in F.
    source : str
        Python source of ``F(t, q0_0, q1_0, ..., q{n-1}_m)`` as produced by lambdify.
    key : str
        Cache key (hash of the expression).
    kernels : Kernels, optional
        The compiled backend (:mod:`solver.derivation.kernels`); F's derivatives and the canonical
        right-hand side then come from it, otherwise from :class:`Dual` numbers.

    Attributes
    ----------
    explicit_time : bool
        Whether F depends on t explicitly (then the integrator's fixed steps may miss
        features of F in t, which :mod:`solver.method.integration_error` samples for).

    Notes
    -----
    Jet arrays have shape ``(r + 1, n, B)``: derivative order, coordinate, batch.
    """

    def __init__(
        self, n: int, m: int, source: str, key: str, kernels: Kernels | None = None
    ) -> None:
        self.n, self.m, self.key, self.source, self.kernels = n, m, key, source, kernels
        self._f = lambdified(source, f"lagrangian {key[:12]}")
        self.explicit_time = _uses_first_argument(source)

    # --- plain, first and second derivatives --------------------------------------

    def _call(self, t: np.ndarray, jet_vars: list[Any]) -> Any:
        return self._f(t, *jet_vars)

    def value(self, t: np.ndarray, jet: np.ndarray) -> np.ndarray:
        """``F`` at a batch of jets; ``jet`` shape (>= m + 1, n, B); returns (B,)."""
        out = self._call(t, list(jet[: self.m + 1].reshape((self.m + 1) * self.n, -1)))
        return np.broadcast_to(out, jet.shape[-1:]).astype(float)

    def derivatives(
        self, t: np.ndarray, jet: np.ndarray, second_order: bool, directions: slice | None = None
    ) -> Dual:
        """F with gradient (and Hessian) w.r.t. the flat jet variables ``q^(k)_i``.

        Parameters
        ----------
        t : ndarray, shape (B,)
        jet : ndarray, shape (>= m + 1, n, B)
        second_order : bool
            Also propagate the Hessian.
        directions : slice, optional
            Differentiate only w.r.t. this slice of the flat jet (default: all ``(m+1) n``).

        Returns
        -------
        Dual
            ``.g`` has shape (k, B), ``.h`` (k, k, B).
        """
        flat = jet[: self.m + 1].reshape((self.m + 1) * self.n, -1)
        directions = directions or slice(0, flat.shape[0])
        if self.kernels is not None:
            v, g, h = self.kernels.fgh(t, flat)
            return Dual(v, g[directions], h[directions, directions] if second_order else None)
        duals = Dual.variables(flat[directions], second_order)
        args: list[Any] = list(flat)
        args[directions] = duals
        out = self._call(t, args)
        if not isinstance(out, Dual):  # F independent of the chosen variables
            k, b = len(duals), flat.shape[1]
            v = np.broadcast_to(out, (b,)).astype(float)
            return Dual(v, np.zeros((k, b)), np.zeros((k, k, b)) if second_order else None)
        return out

    # --- Taylor mode: EL residual and momenta --------------------------------------

    def gradient_series(self, t: np.ndarray, jet: np.ndarray) -> np.ndarray:
        """Time series of ``dF/dq^(j)_i`` along a jet of order 2m.

        Parameters
        ----------
        t : ndarray, shape (B,)
        jet : ndarray, shape (2m + 1, n, B)
            ``q^(0) .. q^(2m)`` at the points; unknown high derivatives may be zero.

        Returns
        -------
        ndarray, shape (m + 1, m + 1, n, B)
            ``out[r, j, i]``: r-th Taylor coefficient of ``dF/dq_i^(j)`` in ``s`` at ``t + s``.
        """
        m, n = self.m, self.n
        b = jet.shape[-1]
        k = (m + 1) * n
        coef = np.zeros((m + 1, m + 1, n, b))  # [j, r]: r-th coefficient of q^(j)
        for j in range(m + 1):
            for r in range(min(m + 1, jet.shape[0] - j)):
                coef[j, r] = jet[j + r] / math.factorial(r)
        if self.kernels is not None:
            x = coef.transpose(0, 2, 1, 3).reshape(k, m + 1, b)
            return self.kernels.series(t, x).reshape(m + 1, m + 1, n, b)
        args = []
        for j in range(m + 1):
            for i in range(n):
                c = np.zeros((m + 1, 1 + k, b))
                c[:, 0] = coef[j, :, i]
                c[0, 1 + j * n + i] = 1.0
                args.append(TaylorDual(c))
        tc = np.zeros((m + 1, 1 + k, b))
        tc[0, 0] = t
        if m >= 1:
            tc[1, 0] = 1.0
        out = self._f(TaylorDual(tc), *args)
        series = out.c[:, 1:] if isinstance(out, TaylorDual) else np.zeros((m + 1, k, b))
        return series.reshape(m + 1, m + 1, n, b)

    def momenta(self, t: np.ndarray, jet: np.ndarray) -> np.ndarray:
        """Canonical momenta ``P_k = sum_{j>=k} (-1)^(j-k) D^(j-k) dF/dq^(j)``.

        Returns
        -------
        ndarray, shape (m + 1, n, B)
            ``P_0`` is the Euler-Lagrange residual E of eq. 2; ``P_1..P_m`` the momenta.
        """
        s = self.gradient_series(t, jet)
        m = self.m
        out = np.zeros((m + 1,) + s.shape[2:])
        for k in range(m + 1):
            for j in range(k, m + 1):
                r = j - k
                out[k] += (-1) ** r * math.factorial(r) * s[r, j]
        return out

    def residual(self, t: np.ndarray, jet: np.ndarray) -> np.ndarray:
        """Euler-Lagrange residual ``E_i(t)`` (eq. 2); jet (2m + 1, n, B) -> (n, B)."""
        return cast("np.ndarray", self.momenta(t, jet)[0])

    def residual_scale(self, t: np.ndarray, jet: np.ndarray) -> np.ndarray:
        """Magnitude of the terms of eq. 2, ``sum_r |D^r dF/dq_i^(r)|``; (2m + 1, n, B) -> (n, B).

        ``E_i`` is their alternating sum; ``E`` divided by this is the relative residual.
        """
        s = self.gradient_series(t, jet)
        scale: np.ndarray = sum(math.factorial(r) * np.abs(s[r, r]) for r in range(self.m + 1))
        return scale

    def weight(self, t: np.ndarray, jet: np.ndarray) -> np.ndarray:
        """``W = d^2 F / d(q^(m))^2``, shape (n, n, B) (independent of ``q^(m)``)."""
        n, m = self.n, self.m
        return self.derivatives(t, jet, True, slice(m * n, (m + 1) * n)).hessian

    # --- Ostrogradsky canonical system --------------------------------------------

    def highest(self, t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``v = q^(m)`` from a canonical state: returns ``(jet, v, W)``.

        ``y`` shape (2mn, B) -> jet (m + 1, n, B) with ``jet[m] = v``; W (n, n, B).
        """
        n, m = self.n, self.m
        b = y.shape[-1]
        jet = np.zeros((m + 1, n, b))
        jet[:m] = y[: m * n].reshape(m, n, b)
        d = self.derivatives(t, jet, True, slice(m * n, (m + 1) * n))
        w = d.hessian
        rhs = y[(2 * m - 1) * n :] - d.g
        v = np.linalg.solve(np.moveaxis(w, -1, 0), np.moveaxis(rhs, -1, 0)[..., None])[..., 0].T
        jet[m] = v
        return jet, v, w

    def rhs(
        self, t: np.ndarray, y: np.ndarray, jacobian: bool
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Right-hand side ``G(t, y)`` of the canonical system, optionally ``dG/dy``, and F.

        Parameters
        ----------
        t : ndarray, shape (B,)
        y : ndarray, shape (D, B), ``D = 2mn``
        jacobian : bool

        Returns
        -------
        g : ndarray, shape (D, B)
        jac : ndarray, shape (D, D, B) or None
        lagrangian : ndarray, shape (B,)
            F on the trajectory through ``y`` (for the cost integral).
        """
        if self.kernels is not None:
            return self.kernels.canonical(t, y, jacobian)
        n, m = self.n, self.m
        mn = m * n
        jet, v, w = self.highest(t, y)
        d = self.derivatives(t, jet, jacobian)
        b = y.shape[-1]
        g = np.empty_like(y)
        g[: mn - n] = y[n:mn]
        g[mn - n : mn] = v
        grad = d.g  # ((m+1)n, B)
        p = y[mn:]
        g[mn : mn + n] = grad[:n]
        if m > 1:
            g[mn + n :] = grad[n:mn] - p[: mn - n]
        if not jacobian:
            return g, None, d.v
        hess = d.hessian
        winv = np.moveaxis(np.linalg.inv(np.moveaxis(w, -1, 0)), 0, -1)  # (n, n, B)
        dim = 2 * mn
        jac = np.zeros((dim, dim, b))
        idx = np.arange(mn - n)
        jac[idx, idx + n] = 1.0
        # dv/dx = -W^-1 F_vx ; dv/dP_m = W^-1
        f_vx = hess[mn:, :mn]  # (n, mn, B)
        dv_dx = -np.einsum("abk,bck->ack", winv, f_vx)
        jac[mn - n : mn, :mn] = dv_dx
        jac[mn - n : mn, dim - n :] = winv
        # P_k' = F_{q^(k-1)} (- P_{k-1}); F evaluated at v(x, P_m)
        f_xx = hess[:mn, :mn]
        f_xv = hess[:mn, mn:]
        jac[mn:, :mn] = f_xx + np.einsum("abk,bck->ack", f_xv, dv_dx)
        jac[mn:, dim - n :] = np.einsum("abk,bck->ack", f_xv, winv)
        if m > 1:
            idx = np.arange(mn - n)
            jac[mn + n + idx, mn + idx] -= 1.0
        return g, jac, d.v

    def rhs_tangent(
        self, t: np.ndarray, y: np.ndarray, pi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``G(t, y)``, the product ``(dG/dy) Pi`` and F, for the variational equations.

        Parameters
        ----------
        t : ndarray, shape (B,)
        y : ndarray, shape (D, B)
        pi : ndarray, shape (D, S, B)
            S sensitivity directions per point.

        Returns
        -------
        g : ndarray, shape (D, B)
        product : ndarray, shape (D, S, B)
        lagrangian : ndarray, shape (B,)
        """
        if self.kernels is not None:
            return self.kernels.tangent(t, y, pi)
        g, jac, f = self.rhs(t, y, True)
        assert jac is not None  # asked for
        product = np.matmul(np.moveaxis(jac, -1, 0), np.moveaxis(pi, -1, 0))
        return g, np.moveaxis(product, 0, -1), f

    def canonical_from_jet(self, t: np.ndarray, jet: np.ndarray) -> np.ndarray:
        """Canonical state ``y`` from a jet of order >= 2m - 1; returns (2mn, B)."""
        m, n = self.m, self.n
        full = np.zeros((2 * m + 1, n, jet.shape[-1]))
        full[: jet.shape[0]] = jet[: 2 * m + 1]
        full[2 * m] = 0.0  # the momenta P_1..P_m do not depend on q^(2m)
        p = self.momenta(t, full)
        return np.concatenate([full[:m].reshape(m * n, -1), p[1:].reshape(m * n, -1)])

    def jet_from_canonical(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The jet ``q^(0) .. q^(2m)`` of the trajectory through a canonical state.

        ``q^(m)`` follows from ``P_m``; ``q^(m+r)`` (r = 1..m) from ``P_{m-r}`` (with
        ``P_0 = E = 0``), each linear in the new derivative with matrix ``(-1)^r W``.
        Returns shape (2m + 1, n, B).
        """
        m, n = self.m, self.n
        b = y.shape[-1]
        low, _, w = self.highest(t, y)
        jet = np.zeros((2 * m + 1, n, b))
        jet[: m + 1] = low
        target = np.concatenate([np.zeros((1, n, b)), y[m * n :].reshape(m, n, b)])
        w_b = np.moveaxis(w, -1, 0)
        for r in range(1, m + 1):
            p = self.momenta(t, jet)[m - r]
            rhs = (-1) ** r * (target[m - r] - p)
            jet[m + r] = np.linalg.solve(w_b, np.moveaxis(rhs, -1, 0)[..., None])[..., 0].T
        return jet


@lru_cache(maxsize=128)
def _cached(n: int, m: int, key: str, source: str) -> CompiledLagrangian:
    return CompiledLagrangian(n, m, source, key)


_SOURCES: dict[str, str] = {}
_COMPILED: dict[str, CompiledLagrangian] = {}


def compile_lagrangian(
    expr: sp.Expr, jet: JetSymbols, m: int, cache_dir: str | None = None, backend: str = "auto"
) -> CompiledLagrangian:
    """Compile a Lagrangian, reusing an in-process compilation.

    Parameters
    ----------
    expr : sympy.Expr
        F in the symbols of ``jet``.
    jet : JetSymbols
    m : int
    cache_dir : str, optional
        Directory for derived artefacts shared across processes: the numba backend's
        generated kernels (content-addressed, verified on load, see
        :mod:`solver.derivation.kernels`);
        default :func:`solver.derivation.kernels.default_cache_dir`.
        The lambdified source of F is never read from it (regenerated per process).
    backend : {"auto", "lazy", "numba", "dual"}
        ``numba``: the compiled kernels of :mod:`solver.derivation.kernels`, compiled once per
        expression and process (and cached in ``cache_dir``); ``dual``: automatic
        differentiation only (the reference); ``auto``: numba when it is installed;
        ``lazy`` (what a solve uses): the kernels if compiling them costs nothing (in this
        process, or ready in ``cache_dir``), else the Dual path now while a background
        process compiles them into ``cache_dir`` for the next solve (without a cache
        directory: the Dual path the first time, compiled in memory from the second).

    Returns
    -------
    CompiledLagrangian
    """
    _check_backend(backend)
    key = expression_key(expr, jet.n, m)
    source = _SOURCES.get(key)
    if source is None:
        source = _SOURCES[key] = _compile_source(expr, jet, m)
    return _compile(
        key,
        jet.n,
        m,
        source,
        lambda: (expr, jet),
        lambda: pickle.dumps((expr, jet)),
        cache_dir,
        backend,
    )


def compile_problem(
    problem: Problem, cache_dir: str | None = None, backend: str = "auto"
) -> CompiledLagrangian:
    """:func:`compile_lagrangian` of a problem's F; a problem built from a
    :class:`~solver.formulation.problem.Derivation` compiles from its key and lambdified source, and
    touches its SymPy expression only if its kernels are not in ``cache_dir``."""
    d = problem.derivation
    if d is None:
        return compile_lagrangian(problem.lagrangian, problem.jet, problem.m, cache_dir, backend)
    _check_backend(backend)
    _SOURCES.setdefault(d.key, d.source)
    return _compile(
        d.key, d.n, d.m, d.source, lambda: (d.expr, d.jet), lambda: d.payload, cache_dir, backend
    )


BACKENDS = ("auto", "lazy", "numba", "dual")


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(
            f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}"
        )


#: Expressions answered once by the Dual path in this process for want of a cache directory.
_INTERPRETED: set[str] = set()


def _interpret_now(
    key: str, n: int, m: int, payload: Callable[[], bytes], cache_dir: str | None
) -> bool:
    """Whether a ``lazy`` compilation of ``key`` answers with the Dual path this time.

    Not if its kernels are ready in ``cache_dir`` (loading them compiles nothing). Else yes
    while they are queued for, or being compiled by, the background process
    (:func:`solver.derivation.kernels.compile_in_background`); without a cache directory
    (or once the background process failed on them), yes the first time and no after: the
    second use in this process compiles them in memory.
    """
    if kernels_ready(key, cache_dir):
        return False
    if compile_in_background(key, n, m, payload, cache_dir):
        return True
    first = key not in _INTERPRETED
    _INTERPRETED.add(key)
    return first


def _compile(
    key: str,
    n: int,
    m: int,
    source: str,
    symbolic: Callable[[], tuple[sp.Expr, JetSymbols]],
    payload: Callable[[], bytes],
    cache_dir: str | None,
    backend: str,
) -> CompiledLagrangian:
    """The compilation of expression ``key``; ``symbolic()`` gives F and its jet, asked
    only when the numba kernels must be generated, ``payload()`` their pickle (for a
    background compilation)."""

    def generate() -> str:
        expr, jet = symbolic()
        return generate_source(expr, jet.flat(m), jet.t, n, m, key)

    cache_dir = cache_dir or default_cache_dir()
    if backend == "dual" or (backend in ("auto", "lazy") and not available()):
        return _cached(n, m, key, source)
    compiled = _COMPILED.get(key)
    if compiled is None:
        if backend == "lazy" and _interpret_now(key, n, m, payload, cache_dir):
            return _cached(n, m, key, source)
        try:
            kernels = kernels_of(key, n, m, generate, cache_dir)
        except CompileError:
            if backend == "numba":
                raise
            return _cached(n, m, key, source)
        compiled = _COMPILED[key] = CompiledLagrangian(n, m, source, key, kernels)
    elif cache_dir and compiled.kernels is not None:
        store_kernels(compiled.kernels, cache_dir)
    return compiled
