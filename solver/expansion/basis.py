"""Expansion of generalized coordinates: Jacobi basis (discrete) and Fourier (rhythmic).

Discrete movements (eq. 5)::

    q_i(tau) = sum_{k<2m} p_ik tau^k + sum_{k=0}^{N} c_ik phi_k^(m)(tau)

with the boundary polynomial ``p`` (Appendix A, here for any m by Hermite interpolation)
and ``phi_k^(m)(tau) = C_k 2^(2m) tau^m (1 - tau)^m P_k^(2m,2m)(2 tau - 1)`` (eq. 10),
``C_k = h_k^(-1/2)`` (eqs 9, 11), orthogonal with ``int phi_i phi_j = delta_ij / 2`` (eq. 12).

Rhythmic movements (eq. 17)::

    q_i(tau) = q_i0 + (q_if - q_i0) tau
               + sum_{k=1}^{N} [a_ik sin(2 pi k tau) + b_ik (1 - cos(2 pi k tau))] / (2 pi k)

Coefficient vectors (eq. 21): ``[c_i0 ... c_iN]`` (discrete; the printed vectors run from
k = 0, docs/design.md section 6) and ``[a_i1, b_i1, ..., a_iN, b_iN]`` (rhythmic).

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from typing import ClassVar, Literal, Protocol, TypeVar, cast, runtime_checkable

import numpy as np
from numpy.polynomial import polynomial as P

__all__ = [
    "jacobi_table",
    "JacobiBasis",
    "FourierBasis",
    "Basis",
    "BASES",
    "register_basis",
    "basis_class",
    "basis_for",
    "LAYOUT_VERSION",
    "signature",
    "space_signature",
    "boundary_polynomial",
    "Expansion",
    "gauss_legendre",
    "distance",
]


#: Version of the flat layout of coefficient vectors (coordinate-major: all coefficients
#: of the first coordinate, then of the second, ...), the last part of a signature.
LAYOUT_VERSION = 1


def signature(basis: str, m: int, order: int, n: int, frame: str | None = None) -> str:
    """The basis signature of a coefficient vector, e.g. ``"jacobi/m3/N10/n2/v1"``.

    The one place the format is written: the result document's ``coefficients.signature``,
    the service's feature rows and the projections of measured movements all use it.

    Parameters
    ----------
    basis : str
        ``"jacobi"`` or ``"fourier"`` (a key of :data:`BASES`).
    m : int
        The cost's derivative order (Jacobi: the basis order ``m`` of eq. 10).
    order : int
        Expansion order N.
    n : int
        Number of coordinates.
    frame : str, optional
        ``"chord"`` for a hand path in the chord frame (``solver.expansion.handpath``): the
        signature
        ends in ``/chord`` (``jacobi/m1/N10/n1/v1/chord``), so that it is never compared with
        the paper's y(x) form of the same order.
    """
    base = f"{basis}/m{m}/N{order}/n{n}/v{LAYOUT_VERSION}"
    return base + "/chord" if frame == "chord" else base


def space_signature(basis: str, m: int, n: int, frame: str | None = None) -> str:
    """The search space of coefficient vectors of any order: :func:`signature` without
    ``N<order>``, e.g. ``"jacobi/m3/n2/v1"``. The coefficients are projections on an
    orthogonal basis (eqs 12-13, 18-19), so vectors of two orders are compared on their
    common leading coefficients (``service.domain.search``)."""
    return f"{basis}/m{m}/n{n}/v{LAYOUT_VERSION}" + (f"/{frame}" if frame else "")


@lru_cache(maxsize=64)
def gauss_legendre(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(points)
    return 0.5 * (x + 1.0), 0.5 * w


def jacobi_table(order: int, alpha: float, x: np.ndarray) -> np.ndarray:
    """Symmetric Jacobi polynomials ``P_k^(alpha,alpha)(x)``, ``k = 0..order``.

    Parameters
    ----------
    order : int
    alpha : float
        ``alpha = beta > -1``.
    x : ndarray, shape (K,)

    Returns
    -------
    ndarray, shape (K, order + 1)

    Notes
    -----
    Three-term recurrence (Abramowitz & Stegun 22.7.1) with ``alpha = beta``, where the
    ``x``-independent term vanishes.
    """
    out = np.empty((x.size, order + 1))
    out[:, 0] = 1.0
    if order >= 1:
        out[:, 1] = (alpha + 1.0) * x
    for k in range(2, order + 1):
        c = 2.0 * k + 2.0 * alpha
        a1 = 2.0 * k * (k + 2.0 * alpha) * (c - 2.0)
        a3 = (c - 2.0) * (c - 1.0) * c
        a4 = 2.0 * (k + alpha - 1.0) ** 2 * c
        out[:, k] = (a3 * x * out[:, k - 1] - a4 * out[:, k - 2]) / a1
    return out


def _weight_derivative(tau: np.ndarray, m: int, r: int) -> np.ndarray:
    """``d^r/dtau^r [tau^m (1 - tau)^m]`` in factored form (no cancellation near tau = 1)."""
    out = np.zeros_like(tau)
    for s in range(max(0, r - m), min(r, m) + 1):
        left = math.perm(m, s) * tau ** (m - s)
        right = math.perm(m, r - s) * (-1.0) ** (r - s) * (1.0 - tau) ** (m - r + s)
        out += math.comb(r, s) * left * right
    return out


@dataclass(frozen=True)
class JacobiBasis:
    """Basis ``phi_k^(m)``, ``k = 0..order`` (eq. 10) on normalized time [0, 1].

    Parameters
    ----------
    m : int
        Order of the highest derivative in the cost; ``phi`` and its first ``m - 1``
        derivatives vanish at both ends.
    order : int
        Expansion order N.
    """

    m: int
    order: int
    kind: Literal["jacobi"] = "jacobi"
    #: Boundary types this basis expands (eq. 5: point to point).
    boundary: ClassVar[tuple[str, ...]] = ("discrete",)
    #: The lowest order: N = 0 is one function per coordinate.
    first_order: ClassVar[int] = 0

    @classmethod
    def create(cls, m: int, order: int) -> JacobiBasis:
        """The basis ``phi_k^(m)``, ``k = 0..order``."""
        return cls(m, order)

    @staticmethod
    def size_of(order: int) -> int:
        """Coefficients per coordinate at ``order``: ``N + 1``."""
        return order + 1

    @staticmethod
    def order_of(size: int) -> int | None:
        """The order N of ``size`` coefficients per coordinate, ``size - 1``."""
        return size - 1 if size >= 1 else None

    @property
    def size(self) -> int:
        """Number of coefficients per coordinate, ``N + 1``."""
        return self.size_of(self.order)

    def normalization(self) -> np.ndarray:
        """``C_k = h_k^(-1/2)`` of eqs 9, 11 with ``alpha = beta = 2m``; shape (N + 1,)."""
        a = 2 * self.m
        # h_k = 2^(2a+1) / (2k+2a+1) (k+a)!^2 / (k! (k+2a)!), exact in rationals
        h = [
            Fraction(
                2 ** (2 * a + 1) * math.perm(k + a, a),
                (2 * k + 2 * a + 1) * math.perm(k + 2 * a, a),
            )
            for k in range(self.size)
        ]
        return cast("np.ndarray", 1.0 / np.sqrt(np.array([float(v) for v in h])))

    def matrix(self, tau: np.ndarray, deriv: int = 0) -> np.ndarray:
        """``d^r phi_k / d tau^r`` at ``tau``; shape (len(tau), N + 1).

        Leibniz's rule on ``tau^m (1 - tau)^m`` times ``P_k^(a,a)(2 tau - 1)``, with
        ``d/dtau P_k^(a,b)(2tau-1) = (k + a + b + 1) P_{k-1}^(a+1,b+1)(2tau-1)``; the Jacobi
        polynomials come from their three-term recurrence (:func:`jacobi_table`), which keeps
        full relative accuracy up to the ends of the interval for orders beyond 60.
        """
        tau = np.ascontiguousarray(tau, dtype=float).ravel()
        return _jacobi_matrix(self, tau.tobytes(), deriv)

    def signature(self, n: int, m: int | None = None) -> str:
        """:func:`signature` of ``n`` coordinates in this basis (``m`` is the basis's own)."""
        return signature(self.kind, self.m if m is None else m, self.order, n)

    def with_order(self, order: int) -> JacobiBasis:
        """The same basis at another expansion order."""
        return JacobiBasis(self.m, order)

    def min_samples(self) -> int:
        """Fewest samples a least-squares fit in this basis needs (coefficients plus the
        two ends of the particular part)."""
        return self.size + 2

    def project(self, residual: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """``c_ik = 2 int_0^1 Q_i(tau) phi_k(tau) dtau`` (eq. 13) of ``residual(tau)`` (shape
        (n, K)), by Gauss-Legendre quadrature; shape (n, N + 1)."""
        tau, w = gauss_legendre(max(4 * self.size + 8 * self.m, 64))
        return cast("np.ndarray", 2.0 * (residual(tau) * w) @ self.matrix(tau, 0))


def _rising(x: np.ndarray, j: int) -> np.ndarray:
    """The rising factorial ``x (x + 1) ... (x + j - 1)`` of integers ``x`` (exact in floats
    below 2^53; ``scipy.special.poch`` without importing scipy.special)."""
    out = np.ones(x.shape)
    for i in range(j):
        out *= x + i
    return out


@lru_cache(maxsize=256)
def _jacobi_matrix(basis: JacobiBasis, tau_bytes: bytes, deriv: int) -> np.ndarray:
    """:meth:`JacobiBasis.matrix`, computed once per basis, times and derivative (the same
    quadrature nodes and output times recur in every solve of a cost); read-only."""
    tau = np.frombuffer(tau_bytes)
    m, a = basis.m, 2 * basis.m
    x = 2.0 * tau - 1.0
    k = np.arange(basis.size)
    out = np.zeros((tau.size, basis.size))
    for j in range(max(0, deriv - 2 * m), deriv + 1):
        if j > basis.order:
            break
        wd = _weight_derivative(tau, m, deriv - j)
        pk = np.zeros((tau.size, basis.size))
        pk[:, j:] = _rising(k[j:] + 2 * a + 1, j) * jacobi_table(basis.order - j, a + j, x)
        out += math.comb(deriv, j) * wd[:, None] * pk
    out *= (4.0**m) * basis.normalization()
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class FourierBasis:
    """The periodic part of eq. 17: ``[sin(2 pi k tau), 1 - cos(2 pi k tau)] / (2 pi k)``.

    Parameters
    ----------
    order : int
        Number of harmonics N; coefficients ``[a_1, b_1, ..., a_N, b_N]``.
    """

    order: int
    kind: Literal["fourier"] = "fourier"
    #: Boundary types this basis expands (eq. 17).
    boundary: ClassVar[tuple[str, ...]] = ("rhythmic", "periodic")
    #: The lowest order: one harmonic.
    first_order: ClassVar[int] = 1

    @classmethod
    def create(cls, m: int, order: int) -> FourierBasis:
        """``order`` harmonics (the functions do not depend on the cost's order ``m``)."""
        return cls(order)

    @staticmethod
    def size_of(order: int) -> int:
        """Coefficients per coordinate at ``order``: ``2 N``."""
        return 2 * order

    @staticmethod
    def order_of(size: int) -> int | None:
        """The number of harmonics N of ``size = 2 N`` coefficients per coordinate (``None``
        for an odd or non-positive size)."""
        return size // 2 if size >= 2 and size % 2 == 0 else None

    @property
    def size(self) -> int:
        """Number of coefficients per coordinate, ``2 N``."""
        return self.size_of(self.order)

    def matrix(self, tau: np.ndarray, deriv: int = 0) -> np.ndarray:
        """``d^r / d tau^r`` of the basis functions; shape (len(tau), 2N)."""
        tau = np.asarray(tau, dtype=float)
        k = np.arange(1, self.order + 1)
        w = 2.0 * np.pi * k
        arg = w[None, :] * tau[:, None] + deriv * np.pi / 2
        scale = w ** (deriv - 1)
        out = np.empty((tau.size, self.size))
        out[:, 0::2] = np.sin(arg) * scale
        out[:, 1::2] = -np.cos(arg) * scale
        if deriv == 0:
            out[:, 1::2] += 1.0 / w
        return out

    def signature(self, n: int, m: int | None = None) -> str:
        """:func:`signature` of ``n`` coordinates (``m``: the cost's order, default 1)."""
        return signature(self.kind, 1 if m is None else m, self.order, n)

    def with_order(self, order: int) -> FourierBasis:
        """The same basis at another number of harmonics."""
        return FourierBasis(order)

    def min_samples(self) -> int:
        """Fewest samples a least-squares fit in this basis needs."""
        return self.size + 2

    def project(self, residual: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """``[a_1, b_1, ...]`` of eqs 18-19 of the periodic ``residual(tau)`` (shape (n, K));
        after an integration by parts ``a_k = 4 pi k int Qt sin``, ``b_k = -4 pi k int Qt
        cos``, by the trapezoidal rule (spectrally accurate for periodic integrands)."""
        points = max(8 * self.order + 64, 256)
        tau = np.arange(points) / points
        resid = residual(tau)
        k = np.arange(1, self.order + 1)
        arg = 2.0 * np.pi * k[None, :] * tau[:, None]
        out = np.empty((resid.shape[0], self.size))
        out[:, 0::2] = 4.0 * np.pi * k * (resid @ np.sin(arg)) / points
        out[:, 1::2] = -4.0 * np.pi * k * (resid @ np.cos(arg)) / points
        return out


@runtime_checkable
class Basis(Protocol):
    """What the solver, projections and search ask of an expansion basis.

    A new basis is one module with a class like :class:`JacobiBasis` and a call of
    :func:`register_basis` (docs/extending.md): the solver builds it by name
    (:func:`basis_class`, the spec's ``solver.basis``) or by boundary type
    (:func:`basis_for`), and projections, signatures and the service's search read its size
    arithmetic (:meth:`size_of`, :meth:`order_of`) from here.
    """

    #: Boundary types the basis expands (``discrete``: its functions and their first
    #: ``m - 1`` derivatives vanish at both ends; ``rhythmic``, ``periodic``: periodic).
    boundary: ClassVar[tuple[str, ...]]
    #: The lowest expansion order.
    first_order: ClassVar[int]

    @classmethod
    def create(cls, m: int, order: int) -> Basis:
        """The basis of expansion order ``order`` for a cost of order ``m``."""
        ...

    @staticmethod
    def size_of(order: int) -> int:
        """Coefficients per coordinate at expansion order ``order``."""
        ...

    @staticmethod
    def order_of(size: int) -> int | None:
        """The order of ``size`` coefficients per coordinate; ``None`` if no order has it."""
        ...

    @property
    def order(self) -> int:
        """The order N of the expansion."""
        ...

    @property
    def kind(self) -> str:
        """The basis name written in signatures (``jacobi``, ``fourier``)."""
        ...

    @property
    def size(self) -> int:
        """Coefficients per coordinate, ``size_of(order)``."""
        ...

    def matrix(self, tau: np.ndarray, deriv: int = 0) -> np.ndarray:
        """``d^r/dtau^r`` of the basis functions at ``tau``; shape (len(tau), size)."""
        ...

    def signature(self, n: int, m: int | None = None) -> str:
        """The :func:`signature` of ``n`` coordinates in this basis."""
        ...

    def with_order(self, order: int) -> Basis:
        """The same basis at another order."""
        ...

    def min_samples(self) -> int:
        """Fewest samples a fit in this basis needs."""
        ...

    def project(self, residual: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Coefficients of ``residual(tau)`` (shape (n, K)); shape (n, size)."""
        ...


#: Bases by name (the ``coefficients.basis`` of a result, the first part of a signature), in
#: the order :func:`basis_for` tries them.
BASES: dict[str, type[Basis]] = {}

B = TypeVar("B", bound=type[Basis])


def register_basis(cls: B) -> B:
    """Add a basis class to :data:`BASES` under its ``kind`` (usable as a class decorator).

    Raises
    ------
    ValueError
        Another class is registered under that name.
    """
    name = cls.create(1, cls.first_order).kind
    if BASES.get(name, cls) is not cls:
        raise ValueError(f"a basis named {name!r} is registered already: {BASES[name]!r}")
    BASES[name] = cls
    return cls


def basis_class(name: str) -> type[Basis]:
    """The registered basis called ``name``.

    Raises
    ------
    ValueError
        No basis has that name; the message lists the known ones.
    """
    try:
        return BASES[name]
    except KeyError:
        raise ValueError(f"unknown basis {name!r}; known: {', '.join(BASES)}") from None


def basis_for(boundary: str, name: str | None = None) -> type[Basis]:
    """The basis that expands movements of boundary type ``boundary``: ``name`` if given,
    else the first registered basis for that type (``jacobi`` for discrete movements,
    ``fourier`` for rhythmic and periodic ones).

    Raises
    ------
    ValueError
        ``name`` is unknown or does not expand ``boundary``, or no basis does.
    """
    if name is not None:
        cls = basis_class(name)
        if boundary not in cls.boundary:
            raise ValueError(
                f"basis {name!r} expands {', '.join(cls.boundary)} movements, not {boundary}"
            )
        return cls
    for cls in BASES.values():
        if boundary in cls.boundary:
            return cls
    raise ValueError(f"no registered basis expands {boundary} movements")


register_basis(JacobiBasis)
register_basis(FourierBasis)


def boundary_polynomial(start: np.ndarray, end: np.ndarray, duration: float) -> np.ndarray:
    """Coefficients ``p_ik`` of the polynomial part of eq. 5 (Appendix A, any m).

    Parameters
    ----------
    start, end : ndarray, shape (m, n)
        ``q^(j)(0)`` and ``q^(j)(T)`` for ``j = 0..m-1`` in physical time.
    duration : float
        T in seconds.

    Returns
    -------
    ndarray, shape (2m, n)
        ``p[k, i]``: coefficient of ``tau^k`` for coordinate i.

    Notes
    -----
    Hermite interpolation of degree 2m - 1 in ``tau = t / T``: the conditions are
    ``p^(j)(0) = T^j q^(j)(0)`` and ``p^(j)(1) = T^j q^(j)(T)``. For m = 1, 2, 3 this is
    eqs 116-118; eq. 118 with zero end derivatives is ``q0 + dq (10 tau^3 - 15 tau^4 + 6 tau^5)``.
    """
    start = np.atleast_2d(start)
    end = np.atleast_2d(end)
    m = start.shape[0]
    size = 2 * m
    a = np.zeros((size, size))
    rhs = np.zeros((size, start.shape[1]))
    for j in range(m):
        scale = duration**j
        for k in range(j, size):
            falling = math.perm(k, j)
            a[j, k] = falling if k == j else 0.0
            a[m + j, k] = falling
        rhs[j] = scale * start[j]
        rhs[m + j] = scale * end[j]
    return np.linalg.solve(a, rhs)


@dataclass(frozen=True)
class Expansion:
    """Trajectory of n coordinates as particular part plus basis expansion (eqs 5, 17).

    Parameters
    ----------
    basis : Basis
        The homogeneous part.
    particular : ndarray, shape (P, n)
        Polynomial coefficients in ``tau`` of the particular part (boundary polynomial,
        or ``[q0, qf - q0]`` for rhythmic movements).
    duration : float
        T in seconds.
    """

    basis: Basis
    particular: np.ndarray
    duration: float

    @property
    def n(self) -> int:
        return int(self.particular.shape[1])

    def particular_jet(self, tau: np.ndarray, upto: int) -> np.ndarray:
        """Derivatives in ``tau`` of the particular part; shape (upto + 1, n, K)."""
        out = np.empty((upto + 1, self.n, np.size(tau)))
        for r in range(upto + 1):
            coef = P.polyder(self.particular, r, axis=0) if r else self.particular
            out[r] = P.polyval(tau, coef).reshape(self.n, -1) if coef.size else 0.0
        return out

    def jet(self, t: np.ndarray, coefficients: np.ndarray, upto: int) -> np.ndarray:
        """Physical-time derivatives ``q^(r)(t)``, ``r = 0..upto``; shape (upto + 1, n, K).

        Parameters
        ----------
        t : ndarray, shape (K,)
            Times in [0, T].
        coefficients : ndarray, shape (n, basis.size)
        upto : int
        """
        t = np.asarray(t, dtype=float)
        tau = t / self.duration
        out = self.particular_jet(tau, upto)
        for r in range(upto + 1):
            out[r] += coefficients @ self.basis.matrix(tau, r).T
            out[r] /= self.duration**r
        return out

    def project(
        self, q: Callable[[np.ndarray], np.ndarray], order: int | None = None
    ) -> np.ndarray:
        """Coefficients of a trajectory, eqs 13-14 (discrete) or 18-20 (rhythmic).

        Parameters
        ----------
        q : callable
            ``q(t)`` for times ``t`` of shape (K,) returns shape (n, K).
        order : int, optional
            Projection order; default the expansion's own.

        Returns
        -------
        ndarray, shape (n, size)

        Notes
        -----
        Discrete: ``c_ik = 2 int_0^1 Q_i(tau) phi_k(tau) dtau`` by Gauss-Legendre quadrature.
        Rhythmic: with the periodic part ``Qt = q - q0 - (qf - q0) tau``, eqs 18-19 after an
        integration by parts read ``a_k = 4 pi k int Qt sin``, ``b_k = -4 pi k int Qt cos``,
        computed by the trapezoidal rule, which is spectrally accurate for periodic
        integrands.
        """
        basis = self.basis if order is None else self.basis.with_order(order)
        return basis.project(lambda tau: q(tau * self.duration) - self.particular_jet(tau, 0)[0])


def distance(u_a: np.ndarray, u_b: np.ndarray) -> float:
    """Euclidean distance in feature space, d_AB of eqs 22 and 73.

    Parameters
    ----------
    u_a, u_b : array_like
        Coefficient vectors (any shape, the same for both: e.g. (n, N + 1) for all
        coordinates, or one coordinate's vector).
    """
    u_a = np.asarray(u_a, dtype=float)
    u_b = np.asarray(u_b, dtype=float)
    if u_a.shape != u_b.shape:
        raise ValueError(
            f"feature vectors of different shapes cannot be compared: {u_a.shape} vs {u_b.shape}"
        )
    return float(np.sqrt(np.sum((u_a - u_b) ** 2)))
