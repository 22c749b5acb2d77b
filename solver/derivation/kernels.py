"""Compiled evaluation backend: numba kernels generated from the SymPy Lagrangian.

For a Lagrangian ``F(t, x)`` in the flat jet variables ``x = (q^(0), ..., q^(m))`` (eq. 1)
this module generates, once, straight-line Python source for ``F``, its gradient and its
Hessian with respect to ``x`` (SymPy derivatives with common-subexpression elimination),
and fixed driver code that evaluates, for a batch of points,

- ``F``, ``dF/dx`` and ``d^2F/dx^2`` (the gradient and Hessian of eq. 23 in the parameter
  optimization, :mod:`solver.method.paramopt`);
- the right-hand side ``G`` of the Ostrogradsky canonical system (eqs 24-27, see
  :mod:`solver.derivation.euler_lagrange`), optionally with the product ``(dG/dy) Pi`` of its exact
  Jacobian with a batch of sensitivity matrices (the variational equations of multiple
  shooting, :mod:`solver.method.shooting`).

The source is compiled by numba. It depends only on the canonical expression, so it is
keyed by :func:`expression_key` and never by the name of a cost: every Lagrangian,
built-in or user expression, goes through the same path.

Cache across processes: with a cache directory the source is written there under a
content-addressed name ``armopt_<key>_<sha256 of the source>.py`` and compiled with
numba's ``cache=True`` (machine code in ``__pycache__`` beside it). A file is loaded only
if its content hashes to its name and carries the expression key, and only from a
directory owned by this user and writable by nobody else; otherwise the source is
regenerated (and compiled in memory when the directory is not trusted). The derivation
records of :mod:`solver.derivation.cache` (what a solve needs of a spec's Lagrangian without SymPy)
live in the same directory under the same rules.

The automatic-differentiation path (:class:`solver.derivation.autodiff.Dual`) stays the fallback
(numba missing) and the reference of the tests.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import pickle
import stat
import subprocess
import sys
import types
from collections.abc import Callable, Iterator
from functools import lru_cache
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from solver.support import budget
from solver.support.cachedir import user_cache_dir

if TYPE_CHECKING:
    import sympy as sp
    from sympy.printing.pycode import PythonCodePrinter
else:
    from solver.support.lazy import sympy as sp

__all__ = [
    "CompileError",
    "Kernels",
    "available",
    "compile_in_background",
    "compile_jobs",
    "compiling",
    "default_cache_dir",
    "expression_key",
    "generate_source",
    "kernels_of",
    "kernels_ready",
    "libraries_cached",
    "load_kernels",
    "set_default_cache_dir",
    "store_kernels",
    "using_cache_dir",
]

_PREFIX = "armopt_"


class CompileError(RuntimeError):
    """numba could not compile the generated kernels (the Dual path is used instead)."""


@lru_cache(maxsize=1)
def available() -> bool:
    """Whether numba can be imported (else the Dual path is used)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


#: Version of the generated module's layout (part of every key: a new layout never loads
#: an old file). 2: the Taylor tape of :mod:`solver.derivation.libraries.taylor`.
FORMAT = 2


@lru_cache(maxsize=1)
def _libraries_key() -> str:
    """Hash of the libraries' sources: a kernel module's tape and entry points are written
    for one version of them (an edited interpreter never runs an old tape)."""
    return hashlib.sha256(
        "|".join(_library_source(n)[0] for n in _LIBRARY_NAMES).encode()
    ).hexdigest()


@lru_cache(maxsize=256)
def expression_key(expr: sp.Expr, n: int, m: int) -> str:
    """SHA-256 of the canonical expression (its ``srepr``), its sizes, :data:`FORMAT` and
    the libraries' version, computed once per expression and process."""
    text = f"{FORMAT}|{_libraries_key()}|{n}|{m}|{sp.srepr(expr)}"
    return hashlib.sha256(text.encode()).hexdigest()


# --- the Taylor tape (solver.derivation.libraries.taylor)
# ---------------------------------------------------


class _Tape:
    """Builds the tape of :mod:`solver.derivation.libraries.taylor` for SymPy expressions (memoized
    by node)."""

    def __init__(self, symbols: list[sp.Symbol], t: sp.Symbol) -> None:
        # the operation codes of the interpreter as loaded (never imported from solver/)
        self.op = _library("taylor", None)
        self.rows: dict[sp.Basic, int] = {s: i for i, s in enumerate(symbols)}
        self.rows[t] = len(symbols)
        self.count = len(symbols) + 1
        self.ops: list[tuple[int, int, int, int]] = []
        self.consts: list[float] = []
        self.trig: dict[int, tuple[int, int]] = {}

    def _emit(self, op: int, a: int = 0, b: int = 0, c: float = 0.0) -> int:
        """Append an operation writing a new row; returns the row."""
        dst, self.count = self.count, self.count + 1
        self.ops.append((op, dst, a, b))
        self.consts.append(float(c))
        return dst

    def const(self, value: float) -> int:
        key = sp.Float(value)
        if key not in self.rows:
            self.rows[key] = self._emit(self.op.CONST, c=value)
        return self.rows[key]

    def bind(self, symbol: sp.Symbol, expr: sp.Expr) -> None:
        """Give a common subexpression its row."""
        self.rows[symbol] = self.row(expr)

    def row(self, e: sp.Basic) -> int:
        """The workspace row holding the series of ``e``."""
        if e in self.rows:
            return self.rows[e]
        if e.is_number:
            return self.const(float(e))
        out = self._node(e)
        self.rows[e] = out
        return out

    def _product(self, rows: list[int]) -> int:
        acc = rows[0]
        for r in rows[1:]:
            acc = self._emit(self.op.MUL, acc, r)
        return acc

    def _power(self, base: int, k: int) -> int:
        """``base ** k`` for an integer k >= 1 by squaring (no division by the value)."""
        if k == 1:
            return base
        half = self._power(base, k // 2)
        sq = self._emit(self.op.MUL, half, half)
        return self._emit(self.op.MUL, sq, base) if k % 2 else sq

    def _node(self, e: sp.Basic) -> int:
        op = self.op
        if isinstance(e, sp.Add):
            number = sum((a for a in e.args if a.is_number), sp.Integer(0))
            rows = [self.row(a) for a in e.args if not a.is_number]
            acc = rows[0]
            for r in rows[1:]:
                acc = self._emit(op.ADD, acc, r)
            return self._emit(op.ADDC, acc, c=float(number)) if number != 0 else acc
        if isinstance(e, sp.Mul):
            coeff, factors = e.as_coeff_mul()
            num = [f for f in factors if not (f.is_Pow and f.exp.is_number and f.exp < 0)]
            den = [1 / f for f in factors if f not in num]
            acc = self._product([self.row(f) for f in num]) if num else self.const(1.0)
            if den:
                acc = self._emit(op.DIV, acc, self._product([self.row(f) for f in den]))
            return self._emit(op.SCALE, acc, c=float(coeff)) if coeff != 1 else acc
        if isinstance(e, sp.Pow):
            base, p = self.row(e.base), e.exp
            if not p.is_number:  # b ** p = exp(p log b)
                return self._emit(op.EXP, self._emit(op.MUL, self.row(p), self._log(base)))
            if p.is_integer and p > 0:
                return self._power(base, int(p))
            if p.is_integer:
                return self._emit(op.DIV, self.const(1.0), self._power(base, -int(p)))
            return self._emit(op.POW, base, c=float(p))
        if isinstance(e, sp.Function) and len(e.args) == 1:
            a = self.row(e.args[0])
            name = type(e).__name__
            if name in ("sin", "cos", "tan"):
                sin, cos = self._sincos(a)
                if name == "tan":
                    return self._emit(op.DIV, sin, cos)
                return sin if name == "sin" else cos
            if name == "exp":
                return self._emit(op.EXP, a)
            if name == "log":
                return self._log(a)
            if name == "atan":
                h = self._emit(op.ADDC, self._emit(op.MUL, a, a), c=1.0)
                return self._emit(op.ATAN, a, self._emit(op.DIV, self.const(1.0), h))
            if name == "tanh":
                return self._emit(op.TANH, a)
        raise CompileError(f"no Taylor-mode rule for {type(e).__name__}")

    def _log(self, a: int) -> int:
        return self._emit(self.op.LOG, a, self._emit(self.op.DIV, self.const(1.0), a))

    def _sincos(self, a: int) -> tuple[int, int]:
        """Rows of ``sin a`` and ``cos a`` (one SINCOS operation fills both)."""
        if a not in self.trig:
            cos = self.count
            self.count += 1
            self.trig[a] = (self._emit(self.op.SINCOS, a, cos), cos)
        return self.trig[a]

    def build(self, exprs: list[sp.Expr]) -> str:
        """Source lines defining the tape of ``exprs`` (after :meth:`bind` of their CSE)."""
        outputs = [self.row(e) for e in exprs]
        flat = [v for row in self.ops for v in row]
        return "\n".join(
            [
                f"TAPE_OPS = np.array({flat}, dtype=np.int64).reshape(-1, 4)",
                f"TAPE_CONSTS = np.array([{', '.join(map(repr, self.consts))}], dtype=np.float64)",
                f"TAPE_OUT = np.array({outputs}, dtype=np.int64)",
                f"TAPE_ROWS = {self.count}",
            ]
        )


# --- code generation -------------------------------------------------------------------

_DRIVER = '''

@njit(cache=CACHE, error_model="numpy")
def fgh(t, z, v, g, h):
    """F (B,), gradient (K, B) and Hessian (K, K, B) at flat jets z (K, B)."""
    xb = np.empty(K)
    gb = np.empty(K)
    hb = np.empty((K, K))
    for b in range(t.shape[0]):
        for i in range(K):
            xb[i] = z[i, b]
        v[b] = _point(t[b], xb, gb, hb)
        for i in range(K):
            g[i, b] = gb[i]
            for j in range(K):
                h[i, j, b] = hb[i, j]
'''


def _printer() -> PythonCodePrinter:
    """A printer of Python code with ``math`` functions, valid in numba's nopython mode."""
    from sympy.printing.pycode import PythonCodePrinter

    return PythonCodePrinter({"standard": "python3", "fully_qualified_modules": True})


def generate_source(
    expr: sp.Expr, symbols: list[sp.Symbol], t: sp.Symbol, n: int, m: int, key: str
) -> str:
    """Straight-line source of F, its gradient and Hessian, plus the batch drivers.

    Parameters
    ----------
    expr : sympy.Expr
        F in ``t`` and the flat jet ``symbols`` (``q^(0)_0 .. q^(m)_{n-1}``).
    symbols : list of sympy.Symbol
        The ``K = (m + 1) n`` flat jet variables, in order.
    t : sympy.Symbol
    n, m : int
    key : str
        :func:`expression_key`, written into the header (checked on load).

    Returns
    -------
    str
        A module whose entry point ``fgh`` evaluates F and its derivatives for a batch,
        with the Taylor tape of the gradient (:mod:`solver.derivation.libraries.taylor`); its
        ``@njit``
        decorators read the module constant ``CACHE``. The canonical system is
        assembled from ``fgh`` by :mod:`solver.derivation.libraries.canonical`, compiled once for
        all.

    Raises
    ------
    solver.support.budget.BudgetExceeded
        The running budget (:func:`solver.support.budget.limited`: the solve's cancel check
        and time limit) is spent, checked before each derivative and around the
        elimination of common subexpressions.
    """
    k = len(symbols)
    grad = []
    for s in symbols:
        budget.check()
        grad.append(sp.diff(expr, s))
    pairs = [(i, j) for i in range(k) for j in range(i, k)]
    hess = []
    for i, j in pairs:
        budget.check()
        hess.append(sp.diff(grad[i], symbols[j]))
    budget.check()
    replacements, reduced = sp.cse([expr, *grad, *hess], symbols=sp.numbered_symbols("_c"))
    budget.check()
    printer = _printer()
    lines = [
        f"# armopt compiled Lagrangian, key {key}",
        "import math",
        "import numpy as np",
        "from numba import njit",
        "",
        "CACHE = True",
        f"N, M, K = {n}, {m}, {k}",
        "",
        "",
        '@njit(cache=CACHE, error_model="numpy")',
        "def _point(t, x, g, h):",
        '    """F at one point; fills its gradient g (K,) and Hessian h (K, K)."""',
    ]
    lines += [f"    {s.name} = x[{i}]" for i, s in enumerate(symbols)]
    lines += [f"    {lhs.name} = {printer.doprint(rhs)}" for lhs, rhs in replacements]
    value, grad_r, hess_r = reduced[0], reduced[1 : 1 + k], reduced[1 + k :]
    lines += [f"    g[{i}] = {printer.doprint(e)}" for i, e in enumerate(grad_r)]
    for (i, j), e in zip(pairs, hess_r, strict=True):
        lines.append(f"    h[{i}, {j}] = {printer.doprint(e)}")
        if i != j:
            lines.append(f"    h[{j}, {i}] = h[{i}, {j}]")
    lines.append(f"    return {printer.doprint(value)} + 0.0 * t")
    tape = _Tape(symbols, t)
    shared, outputs = sp.cse(grad, symbols=sp.numbered_symbols("_g"))
    for symbol, sub in shared:
        tape.bind(symbol, sub)
    lines += [
        "",
        "",
        "# Taylor tape of the gradient (solver.derivation.libraries.taylor)",
        tape.build(outputs),
    ]
    return "\n".join(lines) + "\n" + _DRIVER


# --- loading ---------------------------------------------------------------------------


def _trusted(directory: str) -> bool:
    """A directory we may load code from: ours, and writable by nobody else."""
    try:
        st = os.stat(directory)
    except OSError:
        return False
    return (
        stat.S_ISDIR(st.st_mode)
        and st.st_uid == os.getuid()
        and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    )


def _verified(path: str, key: str, prefix: str = _PREFIX, suffix: str = ".py") -> str | None:
    """The text in ``path`` if it hashes to its name and its first line carries ``key``."""
    try:
        with open(path, encoding="utf-8") as fh:
            source = fh.read()
    except OSError:
        return None
    digest = hashlib.sha256(source.encode()).hexdigest()
    name = os.path.basename(path)
    if (
        name != f"{prefix}{key[:32]}_{digest[:32]}{suffix}"
        or f"key {key}\n" not in source.split("\n", 1)[0] + "\n"
    ):
        return None
    return source


def _find(cache_dir: str, key: str, prefix: str = _PREFIX, suffix: str = ".py") -> str | None:
    """A verified cached file for ``key`` in ``cache_dir``."""
    head = f"{prefix}{key[:32]}_"
    try:
        names = sorted(
            f for f in os.listdir(cache_dir) if f.startswith(head) and f.endswith(suffix)
        )
    except OSError:
        return None
    for name in names:
        path = os.path.join(cache_dir, name)
        if _verified(path, key, prefix, suffix) is not None:
            return path
    return None


def _write(
    cache_dir: str, key: str, source: str, prefix: str = _PREFIX, suffix: str = ".py"
) -> str:
    """Write ``source`` under its content-addressed name (replacing a corrupted file)."""
    digest = hashlib.sha256(source.encode()).hexdigest()
    path = os.path.join(cache_dir, f"{prefix}{key[:32]}_{digest[:32]}{suffix}")
    if _verified(path, key, prefix, suffix) != source:
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(source)
        os.replace(tmp, path)
    return path


def _import_file(path: str) -> types.ModuleType:
    name = os.path.basename(path)[:-3]
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _in_memory(source: str, key: str) -> types.ModuleType:
    module = types.ModuleType(f"{_PREFIX}{key[:32]}")
    code = source.replace("CACHE = True", "CACHE = False", 1)
    exec(compile(code, f"<armopt compiled {key[:12]}>", "exec"), module.__dict__)
    return module


def _usable(cache_dir: str | None) -> str | None:
    """``cache_dir`` (created with mode 0700 if missing) if we may load code from it; None
    if it cannot be created (a read-only home: the solve goes on without a cache)."""
    if not cache_dir:
        return None
    try:
        os.makedirs(cache_dir, mode=0o700, exist_ok=True)
    except OSError:
        return None
    return cache_dir if _trusted(cache_dir) else None


class _UserDefault:
    """The initial default: :func:`user_cache_dir`, read when first asked."""


_DEFAULT_CACHE_DIR: list[str | None | _UserDefault] = [_UserDefault()]


def set_default_cache_dir(cache_dir: str | None) -> None:
    """The cache directory of calls that name none; None: no cache (compile in memory,
    write nothing), as ``armopt solve --no-cache``.

    Initially the per-user cache (:func:`user_cache_dir`). For a host process whose solves
    should all share another cross-process cache without passing it to every call (the
    test suite shares one per session with its subprocesses).
    """
    _DEFAULT_CACHE_DIR[0] = cache_dir or None


def default_cache_dir() -> str | None:
    """The directory :func:`set_default_cache_dir` set, else the per-user cache."""
    current = _DEFAULT_CACHE_DIR[0]
    return user_cache_dir() if isinstance(current, _UserDefault) else current


@contextlib.contextmanager
def using_cache_dir(cache_dir: str | None) -> Iterator[None]:
    """:func:`set_default_cache_dir` inside the block, the former default restored after
    (``armopt solve --cache-dir D`` and ``--no-cache``: every step of the command, the
    analysis' derivation records included, reads or writes D, or nothing)."""
    former = _DEFAULT_CACHE_DIR[0]
    set_default_cache_dir(cache_dir)
    try:
        yield
    finally:
        _DEFAULT_CACHE_DIR[0] = former


#: The Lagrangian-independent numba code, loaded once per process.
_LIBRARIES: dict[str, types.ModuleType] = {}
_LIB_PREFIX = "armoptlib_"


def _library_source(name: str) -> tuple[str, str]:
    """Key and source (with its header) of the library ``solver/derivation/libraries/<name>.py``."""
    text = (Path(__file__).parent / "libraries" / f"{name}.py").read_text(encoding="utf-8")
    key = hashlib.sha256(f"{FORMAT}|{name}|{text}".encode()).hexdigest()
    return key, f"# armopt library {name}, key {key}\n{text}"


def libraries_cached(cache_dir: str | None) -> bool:
    """Whether ``cache_dir`` holds verified copies of both libraries of this version (a
    process that loads them from there compiles nothing but its Lagrangians' kernels)."""
    directory = _usable(cache_dir)
    return directory is not None and all(
        _find(directory, _library_source(name)[0], _LIB_PREFIX) for name in _LIBRARY_NAMES
    )


_LIBRARY_NAMES = ("canonical", "taylor")


def _library(name: str, cache_dir: str | None) -> types.ModuleType:
    """The module ``solver/derivation/libraries/<name>.py``
    (:mod:`solver.derivation.libraries.canonical`, :mod:`solver.derivation.libraries.taylor`)
    loaded from a verified copy in ``cache_dir`` (numba's machine code cached beside it),
    or compiled in memory without a usable cache directory."""
    key, source = _library_source(name)
    directory = _usable(cache_dir)
    path = None
    if directory:
        path = _find(directory, key, _LIB_PREFIX) or _write(directory, key, source, _LIB_PREFIX)
    if name not in _LIBRARIES:
        _LIBRARIES[name] = _import_file(path) if path else _in_memory(source, key)
    return _LIBRARIES[name]


class Kernels:
    """Compiled F derivatives and canonical right-hand side of one Lagrangian.

    Parameters
    ----------
    module : module
        The generated module (see :func:`generate_source`).
    n, m : int
    key, source : str
        The expression key and the module's source.
    canonical, taylor : module
        :mod:`solver.derivation.libraries.canonical` and :mod:`solver.derivation.libraries.taylor`
        as loaded by :func:`_library`.

    Notes
    -----
    Shapes follow :class:`solver.derivation.euler_lagrange.CompiledLagrangian`: batch axes trailing.
    """

    def __init__(
        self,
        module: types.ModuleType,
        n: int,
        m: int,
        key: str,
        source: str,
        canonical: types.ModuleType,
        taylor: types.ModuleType,
    ) -> None:
        self.module, self.n, self.m, self.key, self.source = module, n, m, key, source
        self.lib, self.taylor = canonical, taylor
        self.k = (m + 1) * n
        self.dim = 2 * m * n

    def fgh(self, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """F (B,), gradient (K, B) and Hessian (K, K, B) at flat jets ``x`` (K, B)."""
        b = x.shape[1]
        v, g, h = np.empty(b), np.empty((self.k, b)), np.empty((self.k, self.k, b))
        self.module.fgh(_times(t, b), _c(x), v, g, h)
        return v, g, h

    def _system(
        self, t: np.ndarray, y: np.ndarray, pi: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """G, ``(dG/dy) pi`` (empty without pi) and F: F's derivatives at ``v = 0`` give
        ``v`` and ``W^-1`` (F is quadratic in v), then at the jet with v."""
        n, m, b, k = self.n, self.m, y.shape[1], self.k
        y, times = _c(y), _times(t, b)
        x = np.zeros((k, b))
        x[: m * n] = y[: m * n]
        f, g, h = np.empty(b), np.empty((k, b)), np.empty((k, k, b))
        self.module.fgh(times, x, f, g, h)
        winv = np.empty((n, n, b))
        self.lib.highest(n, m, y, g, h, x, winv)
        self.module.fgh(times, x, f, g, h)
        gout = np.empty((self.dim, b))
        if pi is None:
            self.lib.rhs(n, m, y, x, g, h, winv, _NONE3, gout, _NONE3, False)
            return gout, _NONE3, f
        kout = np.empty((self.dim, pi.shape[1], b))
        self.lib.rhs(n, m, y, x, g, h, winv, _c(pi), gout, kout, True)
        return gout, kout, f

    def canonical(
        self, t: np.ndarray, y: np.ndarray, jacobian: bool
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """``G`` (D, B), ``dG/dy`` (D, D, B) or None, and F (B,) at states ``y`` (D, B)."""
        if jacobian:
            eye = np.broadcast_to(np.eye(self.dim)[:, :, None], (self.dim, self.dim, y.shape[1]))
            return self.tangent(t, y, eye)
        g, _, f = self._system(t, y, None)
        return g, None, f

    def series(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Taylor series of the gradient ``dF/dx_k`` along input series (Taylor mode).

        Parameters
        ----------
        t : ndarray, shape (B,)
            The series of time is ``t + s``.
        x : ndarray, shape (K, L, B)
            Taylor coefficients in ``s`` of the K flat jet variables.

        Returns
        -------
        ndarray, shape (L, K, B)
        """
        mod = self.module
        out = np.empty((x.shape[1], mod.TAPE_OUT.shape[0], x.shape[2]))
        self.taylor.gradient_series(
            mod.TAPE_OPS,
            mod.TAPE_CONSTS,
            mod.TAPE_OUT,
            mod.TAPE_ROWS,
            _c(x),
            _times(t, x.shape[2]),
            out,
        )
        return out

    def tangent(
        self, t: np.ndarray, y: np.ndarray, pi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``G`` (D, B), ``(dG/dy) Pi`` (D, S, B) and F (B,) for sensitivities ``pi`` (D, S, B)."""
        return self._system(t, y, pi)


_NONE3 = np.empty((0, 0, 0))


def _c(a: np.ndarray) -> np.ndarray:
    """C-contiguous, writable float64 (one numba signature for every call)."""
    if not (a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable):
        a = np.ascontiguousarray(a, dtype=float)
        a = a if a.flags.writeable else a.copy()
    return a


def _times(t: np.ndarray | float, b: int) -> np.ndarray:
    """Times as a writable float64 array of shape (b,)."""
    if isinstance(t, np.ndarray) and t.shape == (b,) and t.dtype == np.float64:
        return _c(t)
    return _c(np.broadcast_to(np.asarray(t, dtype=float), (b,)))


#: ``(key, directory)`` of the kernels :func:`store_kernels` has left, once per process.
_STORED: set[tuple[str, str]] = set()


def store_kernels(kernels: Kernels, cache_dir: str) -> None:
    """Leave the source of kernels compiled in memory in ``cache_dir`` for other processes
    (with the libraries they run on); once per kernels and directory in a process (every
    warm solve asks: the checks read the directory)."""
    if (kernels.key, cache_dir) in _STORED:
        return
    directory = _usable(cache_dir)
    if directory and _find(directory, kernels.key) is None:
        _write(directory, kernels.key, kernels.source)
    for name in _LIBRARY_NAMES:
        _library(name, directory)
    _STORED.add((kernels.key, cache_dir))


def load_kernels(
    expr: sp.Expr, symbols: list[sp.Symbol], t: sp.Symbol, n: int, m: int, cache_dir: str | None
) -> Kernels:
    """Compile (or load from ``cache_dir``) the kernels of a Lagrangian and warm them up.

    Parameters
    ----------
    expr, symbols, t, n, m
        As in :func:`generate_source`.
    cache_dir : str, optional
        Directory of the cross-process cache (created with mode 0700 if missing).

    Returns
    -------
    Kernels
    """
    key = expression_key(expr, n, m)
    return kernels_of(key, n, m, lambda: generate_source(expr, symbols, t, n, m, key), cache_dir)


def kernels_of(
    key: str, n: int, m: int, generate: Callable[[], str], cache_dir: str | None
) -> Kernels:
    """The kernels of expression ``key`` (see :func:`load_kernels`): loaded from a verified
    file in ``cache_dir``, else compiled from ``generate()`` (:func:`generate_source`,
    called only then: a cached Lagrangian needs no SymPy)."""
    # the libraries first: generate_source reads the tape's operation codes from them
    libraries = _library("canonical", cache_dir), _library("taylor", cache_dir)
    module = source = None
    directory = _usable(cache_dir)
    if directory:
        path = _find(directory, key)
        if path is None:
            source = generate()
            try:
                path = _write(directory, key, source)
            except OSError:  # a full disk: compiled in memory below
                directory = path = None
        if path is not None:
            module = _import_file(path)
            source = source or _verified(path, key)
    if module is None or source is None:
        source = generate()
        module = _in_memory(source, key)
    from numba.core.errors import NumbaError

    dim = 2 * m * n
    try:  # compile (or load) now, not inside a solve
        kernels = Kernels(module, n, m, key, source, *libraries)
        kernels.tangent(np.zeros(1), np.ones((dim, 1)), np.ones((dim, 1, 1)))
        kernels.series(np.zeros(1), np.ones((kernels.k, m + 1, 1)))
    except NumbaError as exc:
        raise CompileError(f"numba could not compile the Lagrangian {key[:12]}: {exc}") from exc
    cached = directory if hasattr(module, "__file__") else None
    if cached and _find(cached, key, _READY, ".txt") is None:
        with contextlib.suppress(OSError):  # not marked: compiled again by the next process
            _write(cached, key, f"# armopt kernels ready, key {key}\n", _READY, ".txt")
    return kernels


#: Prefix of the marker of kernels whose machine code numba has cached (written once every
#: entry point has been compiled from, or loaded from, the cache directory).
_READY = "armoptready_"


def kernels_ready(key: str, cache_dir: str | None) -> bool:
    """Whether loading the kernels of ``key`` from ``cache_dir`` compiles nothing: their
    source and the libraries are there, verified, with numba's machine code (the marker
    :func:`kernels_of` leaves after compiling from the directory)."""
    directory = _usable(cache_dir)
    return (
        directory is not None
        and _find(directory, key, _READY, ".txt") is not None
        and _find(directory, key) is not None
        and libraries_cached(directory)
    )


#: Seconds of symbolic work a background compilation may spend on one Lagrangian (the solve
#: it serves ran on the interpreted path meanwhile; the next solve does too if it stops).
BACKGROUND_BUDGET = 3600.0
#: ``(cache directory, expression key)`` of the jobs this process handed to background
#: processes, and the background process of each cache directory.
_JOBS: set[tuple[str, str]] = set()
_WORKERS: dict[str, subprocess.Popen[bytes]] = {}

_CHILD = (
    "import sys; from solver.derivation import kernels; "
    "kernels.compile_jobs(sys.argv[1], int(sys.argv[2]))"
)


def _job(directory: str, key: str, pid: int) -> str:
    return os.path.join(directory, f"armoptjob_{key[:32]}_{pid}.pickle")


def compile_in_background(
    key: str, n: int, m: int, payload: Callable[[], bytes], cache_dir: str | None
) -> bool:
    """Have the kernels of ``key`` compiled into ``cache_dir`` by a background process, for
    the next solve of this process or another; returns whether they are queued or being
    compiled (never without a usable cache directory, nor once their job has failed).

    One background process per cache directory and process at a time compiles the jobs in
    turn (the libraries once), so that a run of new Lagrangians (``armopt reproduce``) does
    not start one compilation each. A job is the pickle of ``(key, n, m, payload())``,
    ``payload()`` that of ``(F, jet)`` (:class:`solver.formulation.problem.Derivation`), in a
    file of the cache directory; the process runs at a lower priority, detached (its output
    discarded), and marks the kernels it compiled ready (:func:`kernels_ready`).
    """
    directory = _usable(cache_dir)
    if directory is None:
        return False
    job = _job(directory, key, os.getpid())
    try:
        if (directory, key) not in _JOBS:
            with open(job, "wb") as fh:
                fh.write(pickle.dumps((key, n, m, payload())))
            _JOBS.add((directory, key))
        elif not os.path.exists(job):
            return compiling(key, directory)  # taken: being compiled, or failed
        if background_process(directory) is None:
            _WORKERS[directory] = subprocess.Popen(
                [sys.executable, "-c", _CHILD, directory, str(os.getpid())],
                start_new_session=True,
            )
    except OSError:
        return False
    return True


def background_process(cache_dir: str | None) -> subprocess.Popen[bytes] | None:
    """This process's background compilation into ``cache_dir``, while it runs."""
    directory = _usable(cache_dir)
    worker = None if directory is None else _WORKERS.get(directory)
    return worker if worker is not None and worker.poll() is None else None


def compiling(key: str, cache_dir: str | None) -> bool:
    """Whether this process's background process of ``cache_dir`` is alive and was given
    the job of ``key``."""
    directory = _usable(cache_dir)
    return (
        directory is not None
        and (directory, key) in _JOBS
        and background_process(directory) is not None
    )


def compile_jobs(directory: str, parent: int) -> None:
    """The background process of :func:`compile_in_background`: takes the jobs of process
    ``parent`` from ``directory`` one by one (reads, removes, compiles; nothing for kernels
    that are ready or that another process is compiling) until there are none."""
    for fd, flags in ((0, os.O_RDONLY), (1, os.O_WRONLY), (2, os.O_WRONLY)):
        os.dup2(os.open(os.devnull, flags), fd)  # detached: no input, nobody reads its output
    if _usable(directory) is None:
        return
    if hasattr(os, "nice"):
        os.nice(5)
    while jobs := sorted(Path(directory).glob(f"armoptjob_*_{parent}.pickle")):
        with open(jobs[0], "rb") as fh:
            key, n, m, payload = pickle.loads(fh.read())
        os.unlink(jobs[0])
        with open(os.path.join(directory, f"armoptlock_{key[:32]}"), "w") as lock:
            if _locked(lock) and not kernels_ready(key, directory):
                # the parent compiles it, or not
                with contextlib.suppress(CompileError, budget.BudgetExceeded):
                    with budget.limited(BACKGROUND_BUDGET):
                        _compile_job(key, n, m, payload, directory)


def _compile_job(key: str, n: int, m: int, payload: bytes, directory: str) -> None:
    with sp.evaluate(False):  # the tree as pickled (Derivation)
        expr, jet = pickle.loads(payload)
    symbols = jet.flat(m)
    kernels_of(key, n, m, lambda: generate_source(expr, symbols, jet.t, n, m, key), directory)


def _locked(fh: IO[str]) -> bool:
    """Take an exclusive lock on an open file without waiting (POSIX; elsewhere: yes)."""
    try:
        import fcntl
    except ImportError:
        return True
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True
