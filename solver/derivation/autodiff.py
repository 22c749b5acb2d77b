"""Forward-mode automatic differentiation for compiled Lagrangians.

The Lagrangian ``F`` of eq. 1 is compiled once from SymPy into a straight-line Python
function (``sympy.lambdify`` with common-subexpression elimination) whose elementary
operations dispatch on the type of their arguments. Evaluating it on

- ``numpy`` arrays gives ``F`` at a batch of points;
- :class:`Dual` numbers gives ``F``, its gradient and (optionally) its Hessian with
  respect to chosen jet variables, batched: what the parameter optimization (gradient of
  eq. 23) and the shooting Jacobian (second derivatives of F) need;
- :class:`TaylorDual` numbers, i.e. truncated time series of the jet with a tangent part,
  gives the time series of every partial derivative ``dF/dq_i^(j)`` along a trajectory,
  from which the Euler-Lagrange residual (eq. 2) and the canonical momenta follow without
  any symbolic total derivative (those blow up: a symbolic eq. 24 for minimum jerk in joint
  space has hundreds of thousands of operations).

Batch axes are trailing; derivative axes are leading.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

import numpy as np

__all__ = [
    "Dual",
    "TaylorDual",
    "NAMESPACE",
    "lambdified",
    "lambdify_source",
    "unsupported_functions",
]


# --- second-order dual numbers --------------------------------------------------------


class Dual:
    """Value, gradient and optionally Hessian with respect to ``k`` directions.

    Parameters
    ----------
    v : ndarray, shape (B,)
        Value.
    g : ndarray, shape (k, B)
        Gradient.
    h : ndarray, shape (k, k, B) or None
        Hessian; ``None`` for first-order propagation only.
    """

    __slots__ = ("v", "g", "h")
    __array_priority__ = 1000

    def __init__(self, v: np.ndarray, g: np.ndarray, h: np.ndarray | None) -> None:
        self.v = v
        self.g = g
        self.h = h

    @property
    def hessian(self) -> np.ndarray:
        """The Hessian of a Dual propagated to second order."""
        if self.h is None:
            raise ValueError("this Dual was propagated to first order only")
        return self.h

    @classmethod
    def variables(cls, values: np.ndarray, second_order: bool) -> list[Dual]:
        """Independent variables: ``values`` has shape (k, B); returns k Duals."""
        k, b = values.shape
        eye = np.eye(k)[:, :, None] * np.ones((1, 1, b))
        zero = np.zeros((k, k, b)) if second_order else None
        return [cls(values[i], eye[i], zero) for i in range(k)]

    def _chain(self, f0: Any, f1: Any, f2: Any) -> Dual:
        """``f(self)`` given ``f, f', f''`` evaluated at the value."""
        h = None
        if self.h is not None:
            h = f1 * self.h + f2 * (self.g[:, None] * self.g[None, :])
        return Dual(f0, f1 * self.g, h)

    def __add__(self, o: Any) -> Dual:
        if isinstance(o, Dual):
            h = None if self.h is None else self.h + o.h
            return Dual(self.v + o.v, self.g + o.g, h)
        return Dual(self.v + o, self.g, self.h)

    __radd__ = __add__

    def __neg__(self) -> Dual:
        return Dual(-self.v, -self.g, None if self.h is None else -self.h)

    def __sub__(self, o: Any) -> Dual:
        return cast("Dual", self + (-o))

    def __rsub__(self, o: Any) -> Dual:
        return cast("Dual", (-self) + o)

    def __mul__(self, o: Any) -> Dual:
        if isinstance(o, Dual):
            g = self.g * o.v
            g += o.g * self.v
            h = None
            if self.h is not None:
                h = self.h * o.v
                h += o.h * self.v
                cross = self.g[:, None] * o.g[None, :]
                h += cross
                h += cross.transpose(1, 0, 2)
            return Dual(self.v * o.v, g, h)
        return Dual(self.v * o, self.g * o, None if self.h is None else self.h * o)

    __rmul__ = __mul__

    def reciprocal(self) -> Dual:
        r = 1.0 / self.v
        return self._chain(r, -r * r, 2.0 * r * r * r)

    def __truediv__(self, o: Any) -> Dual:
        if isinstance(o, Dual):
            return self * o.reciprocal()
        return cast("Dual", self * (1.0 / o))

    def __rtruediv__(self, o: Any) -> Dual:
        return cast("Dual", self.reciprocal() * o)

    def __pow__(self, c: Any) -> Dual:
        if isinstance(c, Dual):
            return (c * self.log()).exp()
        c = float(c)
        if c == 2.0:
            return self * self
        if c == 1.0:
            return self
        if c == -1.0:
            return self.reciprocal()
        p2 = self.v ** (c - 2.0)
        p1 = p2 * self.v
        return self._chain(p1 * self.v, c * p1, c * (c - 1.0) * p2)

    def __rpow__(self, base: Any) -> Dual:
        return (self * math.log(base)).exp()

    def sin(self) -> Dual:
        s, c = np.sin(self.v), np.cos(self.v)
        return self._chain(s, c, -s)

    def cos(self) -> Dual:
        s, c = np.sin(self.v), np.cos(self.v)
        return self._chain(c, -s, -c)

    def tan(self) -> Dual:
        t = np.tan(self.v)
        d = 1.0 + t * t
        return self._chain(t, d, 2.0 * t * d)

    def exp(self) -> Dual:
        e = np.exp(self.v)
        return self._chain(e, e, e)

    def log(self) -> Dual:
        r = 1.0 / self.v
        return self._chain(np.log(self.v), r, -r * r)

    def sqrt(self) -> Dual:
        s = np.sqrt(self.v)
        return self._chain(s, 0.5 / s, -0.25 / (s * self.v))

    def atan(self) -> Dual:
        d = 1.0 / (1.0 + self.v * self.v)
        return self._chain(np.arctan(self.v), d, -2.0 * self.v * d * d)

    def tanh(self) -> Dual:
        t = np.tanh(self.v)
        d = 1.0 - t * t
        return self._chain(t, d, -2.0 * t * d)


# --- truncated time series with a tangent part ----------------------------------------


class TaylorDual:
    """Truncated time series ``sum_r c_r s^r`` whose coefficients are dual numbers.

    Parameters
    ----------
    c : ndarray, shape (R + 1, 1 + k, B)
        ``c[r, 0]`` is the r-th Taylor coefficient of the value, ``c[r, 1 + a]`` that of
        the derivative in direction ``a``.

    Notes
    -----
    Elementary functions use the classical recurrences of automatic Taylor expansion
    (e.g. ``e_r = (1/r) sum_j j a_j e_{r-j}`` for ``e = exp(a)``); the coefficient
    algebra is that of dual numbers, ``(x0 + x' eps)(y0 + y' eps) = x0 y0 + (x0 y' + x' y0) eps``.
    """

    __slots__ = ("c",)
    __array_priority__ = 1000

    def __init__(self, c: np.ndarray) -> None:
        self.c = c

    @property
    def degree(self) -> int:
        return int(self.c.shape[0] - 1)

    # coefficient (dual) algebra on arrays of shape (..., 1 + k, B)
    @staticmethod
    def _dmul(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = x[..., :1, :] * y
        out[..., 1:, :] += x[..., 1:, :] * y[..., :1, :]
        return cast("np.ndarray", out)

    @staticmethod
    def _ddiv(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        inv = 1.0 / y[..., :1, :]
        out = x * inv
        out[..., 1:, :] -= out[..., :1, :] * y[..., 1:, :] * inv
        return out

    def _const(self, value: Any) -> np.ndarray:
        out = np.zeros_like(self.c)
        out[0, 0] = value
        return out

    def __add__(self, o: Any) -> TaylorDual:
        if isinstance(o, TaylorDual):
            return TaylorDual(self.c + o.c)
        c = self.c.copy()
        c[0, 0] += o
        return TaylorDual(c)

    __radd__ = __add__

    def __neg__(self) -> TaylorDual:
        return TaylorDual(-self.c)

    def __sub__(self, o: Any) -> TaylorDual:
        return cast("TaylorDual", self + (-o))

    def __rsub__(self, o: Any) -> TaylorDual:
        return cast("TaylorDual", (-self) + o)

    def __mul__(self, o: Any) -> TaylorDual:
        if not isinstance(o, TaylorDual):
            return TaylorDual(self.c * o)
        a, b = self.c, o.c
        r = a.shape[0]
        out = np.empty_like(a)
        for k in range(r):
            out[k] = np.sum(self._dmul(a[: k + 1], b[k::-1]), axis=0)
        return TaylorDual(out)

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> TaylorDual:
        if not isinstance(o, TaylorDual):
            return TaylorDual(self.c / o)
        a, b = self.c, o.c
        out = np.empty_like(a)
        for k in range(a.shape[0]):
            acc = a[k].copy()
            for j in range(1, k + 1):
                acc -= self._dmul(b[j], out[k - j])
            out[k] = self._ddiv(acc, b[0])
        return TaylorDual(out)

    def __rtruediv__(self, o: Any) -> TaylorDual:
        return TaylorDual(self._const(o)) / self

    def _integrate_product(self, f0: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Series ``u`` with ``u_0 = f0`` and ``u' = h a'``, ``h`` a known series."""
        a = self.c
        out = np.empty_like(a)
        out[0] = f0
        for k in range(1, a.shape[0]):
            acc = np.zeros_like(a[0])
            for j in range(1, k + 1):
                acc += j * self._dmul(a[j], h[k - j])
            out[k] = acc / k
        return out

    def _dual_value(self, f0: np.ndarray, f1: np.ndarray) -> np.ndarray:
        """Dual coefficient ``f(a0)`` given ``f(a0)`` and ``f'(a0)`` of the value part."""
        out = np.empty_like(self.c[0])
        out[0] = f0
        out[1:] = f1 * self.c[0, 1:]
        return cast("np.ndarray", out)

    def exp(self) -> TaylorDual:
        a = self.c
        out = np.empty_like(a)
        e0 = np.exp(a[0, 0])
        out[0] = self._dual_value(e0, e0)
        for k in range(1, a.shape[0]):
            acc = np.zeros_like(a[0])
            for j in range(1, k + 1):
                acc += j * self._dmul(a[j], out[k - j])
            out[k] = acc / k
        return TaylorDual(out)

    def _sincos(self) -> tuple[np.ndarray, np.ndarray]:
        a = self.c
        s = np.empty_like(a)
        c = np.empty_like(a)
        s0, c0 = np.sin(a[0, 0]), np.cos(a[0, 0])
        s[0] = self._dual_value(s0, c0)
        c[0] = self._dual_value(c0, -s0)
        for k in range(1, a.shape[0]):
            acc_s = np.zeros_like(a[0])
            acc_c = np.zeros_like(a[0])
            for j in range(1, k + 1):
                acc_s += j * self._dmul(a[j], c[k - j])
                acc_c -= j * self._dmul(a[j], s[k - j])
            s[k] = acc_s / k
            c[k] = acc_c / k
        return s, c

    def sin(self) -> TaylorDual:
        return TaylorDual(self._sincos()[0])

    def cos(self) -> TaylorDual:
        return TaylorDual(self._sincos()[1])

    def tan(self) -> TaylorDual:
        s, c = self._sincos()
        return TaylorDual(s) / TaylorDual(c)

    def log(self) -> TaylorDual:
        a0 = self.c[0, 0]
        h = (TaylorDual(self._const(1.0)) / self).c
        return TaylorDual(self._integrate_product(self._dual_value(np.log(a0), 1.0 / a0), h))

    def __pow__(self, p: Any) -> TaylorDual:
        if isinstance(p, TaylorDual):
            return (p * self.log()).exp()
        p = float(p)
        if p == 2.0:
            return self * self
        if p == 1.0:
            return self
        if p == int(p) and p > 0:
            half = self ** (p // 2)
            sq = half * half
            return cast("TaylorDual", sq * self if p % 2 else sq)
        a = self.c
        out = np.empty_like(a)
        a0 = a[0, 0]
        out[0] = self._dual_value(a0**p, p * a0 ** (p - 1.0))
        for k in range(1, a.shape[0]):
            acc = np.zeros_like(a[0])
            for j in range(1, k + 1):
                acc += ((p + 1.0) * j - k) * self._dmul(a[j], out[k - j])
            out[k] = self._ddiv(acc / k, a[0])
        return TaylorDual(out)

    def __rpow__(self, base: Any) -> TaylorDual:
        return (self * math.log(base)).exp()

    def sqrt(self) -> TaylorDual:
        return self**0.5

    def atan(self) -> TaylorDual:
        a0 = self.c[0, 0]
        h = (TaylorDual(self._const(1.0)) / (self * self + 1.0)).c
        f0 = self._dual_value(np.arctan(a0), 1.0 / (1.0 + a0 * a0))
        return TaylorDual(self._integrate_product(f0, h))

    def tanh(self) -> TaylorDual:
        """``tanh a = s (1 - e) / (1 + e)`` with ``e = exp(-2 s a)``, ``s = sign(a_0)``:
        the exponential never overflows."""
        s = np.where(self.c[0, 0] < 0, -1.0, 1.0)
        e = (self * (-2.0 * s)).exp()
        return (1.0 - e) / (e + 1.0) * s


# --- the namespace a compiled Lagrangian runs in ---------------------------------------


def _dispatch(name: str, numpy_func: Callable[[Any], Any]) -> Callable[[Any], Any]:
    def f(x: Any) -> Any:
        if isinstance(x, (Dual, TaylorDual)):
            return getattr(x, name)()
        return numpy_func(x)

    f.__name__ = name
    return f


#: Functions a Lagrangian may use; ``sympy.lambdify`` is given this as its module.
NAMESPACE: dict[str, Any] = {
    "sin": _dispatch("sin", np.sin),
    "cos": _dispatch("cos", np.cos),
    "tan": _dispatch("tan", np.tan),
    "exp": _dispatch("exp", np.exp),
    "log": _dispatch("log", np.log),
    "sqrt": _dispatch("sqrt", np.sqrt),
    "atan": _dispatch("atan", np.arctan),
    "tanh": _dispatch("tanh", np.tanh),
    "pi": math.pi,
    "E": math.e,
}

_SUPPORTED = {"sin", "cos", "tan", "exp", "log", "atan", "tanh"}


def unsupported_functions(expr: Any) -> list[str]:
    """Names of functions in a SymPy expression that the compiled Lagrangian cannot run.

    ``sqrt`` and powers are SymPy ``Pow`` nodes and are always supported.
    """
    import sympy as sp

    names = {type(f).__name__.lower() for f in expr.atoms(sp.Function)}
    return sorted(names - _SUPPORTED)


def lambdify_source(args: list[Any], expr: Any, cse: bool = False) -> str:
    """Source of ``sympy.lambdify(args, expr)`` over :data:`NAMESPACE` (a function
    ``_lambdifygenerated``), for :func:`lambdified` in any later process."""
    import inspect

    import sympy as sp

    return inspect.getsource(sp.lambdify(args, expr, modules=[NAMESPACE], cse=cse))


def lambdified(source: str, label: str) -> Callable[..., Any]:
    """The function :func:`lambdify_source` wrote, run over :data:`NAMESPACE` (no SymPy)."""
    scope: dict[str, Any] = dict(NAMESPACE)
    exec(compile(source, f"<{label}>", "exec"), scope)
    return cast("Callable[..., Any]", scope["_lambdifygenerated"])
