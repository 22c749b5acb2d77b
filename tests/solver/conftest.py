"""Shared references for the solver tests: the Table-1 problem (sec. 2.4) and its analytic
solution, computed here independently of the solver.

- ``f_m`` (eq. 50) and the exact minimal cost ``C*_m = |x_f - x_0|^2 int (f_m^(m))^2 / T^(2m-1)``
  come from SymPy (hypergeometric closed form, exact integration).
- The analytic joint solution ``theta*(t)`` (eqs 49, 56, 57) is evaluated in 40-digit
  arithmetic (mpmath), and its time derivatives (up to order 2m) by mpmath's
  high-precision numerical differentiation, then rounded to double.
"""

from __future__ import annotations

import copy
import json
import math
import sys
from functools import cache
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest
import sympy as sp

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"

L1, L2 = 0.30, 0.32
T = 1.0
THETA0 = (0.0, math.pi / 6)
THETAF = (2 * math.pi / 3, math.pi / 3)


def table1_spec(m: int, **solver: object) -> dict:
    """The Table-1 spec for cost order m (from examples/msd-m3.json, cost replaced)."""
    spec = json.loads((EXAMPLES / "msd-m3.json").read_text())
    spec = copy.deepcopy(spec)
    spec["cost"] = {"type": "msd", "m": m}
    spec["label"] = f"Table 1, m={m}"
    if solver:
        spec["solver"] = dict(solver)
    return spec


@cache
def f_m_poly(m: int) -> sp.Expr:
    """f_m(tau) of eq. 50, expanded to a polynomial."""
    tau = sp.Symbol("tau")
    f = (
        sp.factorial(2 * m - 1)
        * tau**m
        / (sp.factorial(m - 1) ** 2 * m)
        * sp.hyper([m, 1 - m], [1 + m], tau)
    )
    return sp.expand(sp.hyperexpand(f))


def _fk(th1, th2, lib):
    return (
        L1 * lib.cos(th1) + L2 * lib.cos(th1 + th2),
        L1 * lib.sin(th1) + L2 * lib.sin(th1 + th2),
    )


def hand_start_end() -> tuple[np.ndarray, np.ndarray]:
    x0 = np.array(_fk(THETA0[0], THETA0[1], np))
    xf = np.array(_fk(THETAF[0], THETAF[1], np))
    return x0, xf


@cache
def exact_cost(m: int, duration: float = T) -> float:
    """C*_m of Table 1: |x_f - x_0|^2 int_0^1 (f_m^(m))^2 dtau / T^(2m-1)."""
    tau = sp.Symbol("tau")
    integral = sp.integrate(sp.diff(f_m_poly(m), tau, m) ** 2, (tau, 0, 1))
    x0, xf = hand_start_end()
    return float(np.sum((xf - x0) ** 2)) * float(integral) / duration ** (2 * m - 1)


def _theta_mp(t, m: int):
    """theta*(t) by eqs 49, 56, 57 in mpmath arithmetic (elbow branch theta2 in (0, pi))."""
    coeffs = [float(c) for c in sp.Poly(f_m_poly(m), sp.Symbol("tau")).all_coeffs()]
    s = t / T
    f = mp.mpf(0)
    for c in coeffs:
        f = f * s + c
    x0 = _fk(mp.mpf(THETA0[0]), mp.mpf(THETA0[1]), mp)
    xf = _fk(mp.mpf(THETAF[0]), mp.mpf(THETAF[1]), mp)
    x = x0[0] + f * (xf[0] - x0[0])
    y = x0[1] + f * (xf[1] - x0[1])
    r2 = x * x + y * y
    th2 = mp.pi - mp.acos((L1**2 + L2**2 - r2) / (2 * L1 * L2))
    th1 = mp.atan2(y, x) - mp.acos((r2 + L1**2 - L2**2) / (2 * L1 * mp.sqrt(r2)))
    return th1, th2


def analytic_theta(times: np.ndarray, m: int) -> np.ndarray:
    """theta*(t), shape (2, K)."""
    with mp.workdps(30):
        vals = [_theta_mp(mp.mpf(float(t)), m) for t in np.ravel(times)]
    return np.array([[float(v[0]) for v in vals], [float(v[1]) for v in vals]])


def analytic_jet(times: np.ndarray, m: int, order: int) -> np.ndarray:
    """theta*^(r)(t) for r = 0..order, shape (order + 1, 2, K)."""
    times = np.ravel(times)
    out = np.empty((order + 1, 2, times.size))
    with mp.workdps(40):
        for k, t in enumerate(times):
            for i in range(2):
                d = mp.diffs(lambda s, i=i: _theta_mp(s, m)[i], mp.mpf(float(t)), order)
                out[:, i, k] = [float(v) for v in d]
    return out


# --- recording the files the process writes (audit hook, installed once) ---------------

_WRITES: list[str] | None = None


def _hook(event: str, args: tuple) -> None:
    if _WRITES is None:
        return
    if event == "open":
        path, mode, flags = args[0], args[1], args[2]
        writing = (mode is not None and any(c in str(mode) for c in "wax+")) or (
            mode is None and isinstance(flags, int) and flags & 0o3  # O_WRONLY | O_RDWR
        )
        if writing and isinstance(path, (str, bytes, Path)):
            _WRITES.append(str(path))
    elif event in ("os.rename", "os.mkdir", "os.remove", "os.rmdir", "shutil.copyfile"):
        _WRITES.extend(str(a) for a in args[:2] if isinstance(a, (str, bytes, Path)))


sys.addaudithook(_hook)


@pytest.fixture
def record_writes():
    """List of paths opened for writing / created / renamed while the fixture is active."""
    global _WRITES
    _WRITES = []
    try:
        yield _WRITES
    finally:
        _WRITES = None
