"""Variational problems of the form of eq. 1: jet symbols, boundary conditions, Problem.

A *jet* of order ``r`` is the tuple ``(t, q, q', ..., q^(r))`` of an ``n``-coordinate
trajectory. The Lagrangian ``F`` of eq. 1 is a SymPy expression in the jet symbols of
order ``m`` (see :class:`JetSymbols`); everything numerical is derived from it. A
:class:`Derivation` carries what the numerical solver needs of ``F`` without SymPy.

References
----------
Biess A, Nagurka M, Flash T (2006) Simulating discrete and rhythmic multi-joint human arm
movements by optimization of nonlinear performance indices. Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

import enum
import pickle
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from solver.support import budget

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = [
    "JetSymbols",
    "BoundaryKind",
    "Boundary",
    "Derivation",
    "Problem",
    "check_symbols",
    "total_derivative",
]


@dataclass(frozen=True)
class JetSymbols:
    """SymPy symbols of the jet ``(t, q, q', ..., q^(order))`` of ``n`` coordinates.

    Parameters
    ----------
    n : int
        Number of generalized coordinates.
    order : int
        Highest derivative represented.

    Attributes
    ----------
    t : sympy.Symbol
        Time (physical, seconds).
    q : tuple of tuple of sympy.Symbol
        ``q[k][i]`` is the k-th time derivative of coordinate i, named ``q{i}_{k}``.
    """

    n: int
    order: int
    t: sp.Symbol = field(init=False)
    q: tuple[tuple[sp.Symbol, ...], ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", sp.Symbol("t", real=True))
        q = tuple(
            tuple(sp.Symbol(f"q{i}_{k}", real=True) for i in range(self.n))
            for k in range(self.order + 1)
        )
        object.__setattr__(self, "q", q)

    def flat(self, upto: int | None = None) -> list[sp.Symbol]:
        """Jet symbols ``q[0][0..n-1], q[1][0..n-1], ...`` up to derivative ``upto``."""
        upto = self.order if upto is None else upto
        return [s for k in range(upto + 1) for s in self.q[k]]


def total_derivative(expr: sp.Expr, jet: JetSymbols, times: int = 1) -> sp.Expr:
    """Total time derivative ``D = d/dt = d/dt|explicit + sum_k q^(k+1) d/dq^(k)``.

    Parameters
    ----------
    expr : sympy.Expr
        Expression in ``jet.t`` and the jet symbols.
    jet : JetSymbols
        The jet; ``expr`` may contain derivatives up to ``jet.order - times``.
    times : int
        How many derivatives to take.

    Returns
    -------
    sympy.Expr

    Raises
    ------
    solver.support.budget.BudgetExceeded
        The budget of the running context (:func:`solver.support.budget.limited`) is spent,
        checked before each partial derivative.
    """
    for _ in range(times):
        out = sp.diff(expr, jet.t)
        for k in range(jet.order):
            for i in range(jet.n):
                budget.check()
                d = sp.diff(expr, jet.q[k][i])
                if d != 0:
                    out += d * jet.q[k + 1][i]
        if any(expr.has(s) for s in jet.q[jet.order]):
            raise ValueError("total_derivative: the jet is too short for this expression")
        expr = out
    return expr


class BoundaryKind(enum.StrEnum):
    """Boundary conditions: eq. 3 (``discrete``) or eq. 4 (``rhythmic``)."""

    DISCRETE = "discrete"
    RHYTHMIC = "rhythmic"


@dataclass(frozen=True)
class Boundary:
    """Boundary values of a movement.

    Parameters
    ----------
    kind : BoundaryKind
        ``discrete`` (eq. 3) or ``rhythmic`` (eq. 4; a periodic movement is the rhythmic
        case with ``end == start``).
    start, end : ndarray, shape (m, n) for discrete, (1, n) for rhythmic
        ``start[k]`` is ``q^(k)(0)`` in SI units / radians (per second^k); likewise ``end``
        at ``t = T``.
    """

    kind: BoundaryKind
    start: np.ndarray
    end: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", np.atleast_2d(np.asarray(self.start, dtype=float)))
        object.__setattr__(self, "end", np.atleast_2d(np.asarray(self.end, dtype=float)))
        if self.start.shape != self.end.shape:
            raise ValueError(f"boundary: start has shape {self.start.shape}, end {self.end.shape}")
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.end))):
            raise ValueError("boundary: values must be finite")

    @classmethod
    def discrete(cls, start: ArrayLike, end: ArrayLike) -> Boundary:
        """Rest-or-moving point-to-point boundary values (eq. 3)."""
        return cls(
            BoundaryKind.DISCRETE, np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        )

    @classmethod
    def rhythmic(cls, q0: ArrayLike, qf: ArrayLike) -> Boundary:
        """``q(0) = q0``, ``q(T) = qf`` and periodic derivatives (eq. 4)."""
        return cls(BoundaryKind.RHYTHMIC, np.atleast_2d(q0), np.atleast_2d(qf))


def check_symbols(expr: sp.Expr, jet: JetSymbols, m: int) -> None:
    """Raise ``ValueError`` if ``expr`` has symbols outside ``t`` and the jet of order ``m``."""
    allowed = {jet.t, *jet.flat(m)}
    extra = expr.free_symbols - allowed
    if extra:
        names = ", ".join(sorted(str(s) for s in extra))
        raise ValueError(f"lagrangian has symbols outside the jet of order {m}: {names}")


@dataclass(frozen=True)
class Derivation:
    """A Lagrangian as the numerical solver uses it, read without SymPy
    (:mod:`solver.derivation.cache` keeps these across processes).

    Parameters
    ----------
    key : str
        :func:`solver.derivation.kernels.expression_key` of ``F`` (the name of its numba kernels).
    n, m : int
        Number of coordinates and highest derivative in ``F``.
    source : str
        Python source of ``F(t, q0_0, ..., q{n-1}_m)`` as lambdified
        (:class:`solver.derivation.euler_lagrange.CompiledLagrangian`).
    payload : bytes
        Pickle of ``(F, jet)``, unpickled on the first use of :attr:`expr` or :attr:`jet`.
    """

    key: str
    n: int
    m: int
    source: str
    payload: bytes = field(repr=False)

    @cached_property
    def _symbolic(self) -> tuple[sp.Expr, JetSymbols]:
        # unevaluated: the tree as pickled, identical (srepr), in ms instead of 0.1 s
        with sp.evaluate(False):
            expr, jet = pickle.loads(self.payload)
        return expr, jet

    @property
    def expr(self) -> sp.Expr:
        """``F`` in the symbols of :attr:`jet`."""
        return self._symbolic[0]

    @property
    def jet(self) -> JetSymbols:
        """The jet symbols of ``F`` (order ``2 m``)."""
        return self._symbolic[1]


class Problem:
    """A variational problem ``min C = int_0^T F(t, q, ..., q^(m)) dt`` (eq. 1).

    Parameters
    ----------
    lagrangian : sympy.Expr
        ``F`` in the symbols of ``jet`` (order at least ``m``), quadratic in ``q^(m)``.
    jet : JetSymbols
        Symbols used in ``lagrangian``.
    m : int
        Highest derivative in ``F``; the Euler-Lagrange equations (eq. 2) have order 2m.
    duration : float
        Movement time (or period) ``T`` in seconds.
    boundary : Boundary
        Boundary values.
    name : str
        Human-readable description, used in messages.

    Attributes
    ----------
    derivation : Derivation or None
        Set for a problem built by :meth:`derived`: ``lagrangian`` and ``jet`` then come
        from it on first use, and the solver compiles from it without them.
    """

    def __init__(
        self,
        lagrangian: sp.Expr,
        jet: JetSymbols,
        m: int,
        duration: float,
        boundary: Boundary,
        name: str = "problem",
    ) -> None:
        self._symbolic: tuple[sp.Expr, JetSymbols] | None = (lagrangian, jet)
        self._setup(jet.n, m, duration, boundary, name, None)

    @classmethod
    def derived(
        cls, derivation: Derivation, duration: float, boundary: Boundary, name: str = "problem"
    ) -> Problem:
        """The problem of ``derivation`` (its ``F`` passed :func:`check_symbols` when it
        was derived), without touching its SymPy expression."""
        problem = cls.__new__(cls)
        problem._symbolic = None
        problem._setup(derivation.n, derivation.m, duration, boundary, name, derivation)
        return problem

    def _setup(
        self,
        n: int,
        m: int,
        duration: float,
        boundary: Boundary,
        name: str,
        derivation: Derivation | None,
    ) -> None:
        self._n, self.m, self.duration, self.boundary = n, m, duration, boundary
        self.name, self.derivation = name, derivation
        if m < 1:
            raise ValueError(f"m must be >= 1, got {m}")
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration}")
        if self._symbolic is not None:
            check_symbols(*self._symbolic, m)
        rows = m if boundary.kind is BoundaryKind.DISCRETE else 1
        if boundary.start.shape != (rows, n):
            raise ValueError(
                f"boundary values must have shape ({rows}, {n}) for a "
                f"{boundary.kind.value} problem with m={m}, "
                f"got {boundary.start.shape}"
            )

    def __repr__(self) -> str:
        return f"Problem({self.name!r}, n={self.n}, m={self.m}, duration={self.duration})"

    @property
    def lagrangian(self) -> sp.Expr:
        """``F`` in the symbols of :attr:`jet`."""
        return self._symbols()[0]

    @property
    def jet(self) -> JetSymbols:
        """Symbols used in :attr:`lagrangian`."""
        return self._symbols()[1]

    def _symbols(self) -> tuple[sp.Expr, JetSymbols]:
        if self._symbolic is None:
            assert self.derivation is not None  # a derived problem
            self._symbolic = self.derivation.expr, self.derivation.jet
        return self._symbolic

    @property
    def n(self) -> int:
        """Number of generalized coordinates."""
        return self._n

    @property
    def state_dim(self) -> int:
        """Dimension ``D = 2 m n`` of the first-order system (eq. 25)."""
        return 2 * self.m * self.n
