"""Tests of the Lagrangian builders: F evaluated on jets of smooth trajectories against
independent numpy computations (finite differences of hand paths and torques)."""

from __future__ import annotations

import json
from math import factorial

import numpy as np
import pytest
import sympy as sp
from numpy.polynomial import Polynomial

from solver.contract.spec import (
    COST_SPECS,
    MODEL_SPECS,
    Arm4Spec,
    ExpressionSpec,
    GeodesicSpec,
    MctcSpec,
    MsdSpec,
    PathJerkSpec,
    PathSpec,
    Planar2Spec,
    Viscosity,
)
from solver.formulation.costs import COSTS, MODELS, Lagrangian, build_lagrangian
from solver.formulation.models import arm4
from solver.formulation.problem import Boundary, Problem

PLANAR_T1 = Planar2Spec(type="planar2", l1=0.30, l2=0.32)  # the arm of Table 1
TABLE2 = Planar2Spec(type="planar2")
ARM4 = Arm4Spec(type="arm4")
ELLIPSE = PathSpec(type="path", shape="ellipse", a=0.15, eps=0.7)
CLOVER = PathSpec(type="path", shape="cloverleaf", a=0.15)
TIMES = np.array([0.13, 0.5, 0.81])


# --- helpers ----------------------------------------------------------------------------


def _trajectory(n: int, seed: int) -> list[Polynomial]:
    """A smooth joint trajectory q(t), one degree-5 polynomial per coordinate."""
    rng = np.random.default_rng(seed)
    return [Polynomial(rng.uniform(-1, 1, 6) * [0.5, 1, 1, 1, 0.5, 0.3]) for _ in range(n)]


def _jet_values(traj: list[Polynomial], t: np.ndarray, order: int) -> list[np.ndarray]:
    """Values of q[0][0..n-1], q[1][0..n-1], ..., q[order][...] at times t."""
    return [p.deriv(k)(t) if k else p(t) for k in range(order + 1) for p in traj]


def _evaluate(lag: Lagrangian, traj: list[Polynomial], t: np.ndarray) -> np.ndarray:
    f = sp.lambdify([lag.jet.t, *lag.jet.flat(lag.m)], lag.expr, "numpy")
    return np.broadcast_to(f(t, *_jet_values(traj, t, lag.m)), t.shape)


def _fd_derivative(f, t: np.ndarray, order: int, h: float = 0.02, half: int = 6) -> np.ndarray:
    """Central finite difference of order 2*half of ``d^order f/dt^order`` at t; f maps an
    array of times (K,) to values (dim, K)."""
    s = np.arange(-half, half + 1)
    A = np.array([s**k / factorial(k) for k in range(s.size)], dtype=float)
    w = np.linalg.solve(A, np.eye(s.size)[order])
    return sum(wj * f(t + sj * h) for wj, sj in zip(w, s, strict=True)) / h**order


def _hand_along(model, traj):
    return lambda t: MODELS[model.type].hand(model, np.stack([p(t) for p in traj]))


# --- msd / path_jerk --------------------------------------------------------------------


@pytest.mark.parametrize("m", [1, 2, 3])
def test_msd_planar2_is_the_squared_hand_derivative(m):
    lag = build_lagrangian(PLANAR_T1, MsdSpec(type="msd", m=m))
    assert (lag.m, lag.n, lag.jet.n, lag.jet.order) == (m, 2, 2, 2 * m)
    traj = _trajectory(2, seed=m)
    l1, l2 = PLANAR_T1.l1, PLANAR_T1.l2

    def hand(t):  # eqs 54-55, written out independently
        a, b = traj[0](t), traj[1](t)
        return np.stack([l1 * np.cos(a) + l2 * np.cos(a + b), l1 * np.sin(a) + l2 * np.sin(a + b)])

    ref = np.sum(_fd_derivative(hand, TIMES, m) ** 2, axis=0)
    np.testing.assert_allclose(_evaluate(lag, traj, TIMES), ref, rtol=1e-8)


def test_arm4_hand_acceleration_expression_is_the_squared_hand_acceleration():
    """msd on arm4 (offered inside a sum: alone W is singular, 3 hand coordinates, 4 joints)
    and the same integrand of eq. 47 written as an expression are the squared hand
    acceleration."""
    msd = build_lagrangian(ARM4, MsdSpec(type="msd", m=2))
    lag = build_lagrangian(
        ARM4, ExpressionSpec(type="expression", m=2, lagrangian="ddx**2 + ddy**2 + ddz**2")
    )
    assert (lag.m, lag.n) == (2, 4)
    traj = _trajectory(4, seed=7)
    ref = np.sum(_fd_derivative(_hand_along(ARM4, traj), TIMES, 2) ** 2, axis=0)
    np.testing.assert_allclose(_evaluate(lag, traj, TIMES), ref, rtol=1e-8)
    np.testing.assert_allclose(_evaluate(msd, traj, TIMES), ref, rtol=1e-8)


@pytest.mark.parametrize("model", [ELLIPSE, CLOVER])
def test_path_jerk_is_the_squared_hand_jerk(model):
    lag = build_lagrangian(model, PathJerkSpec(type="path_jerk"))
    assert (lag.m, lag.n, lag.jet.order) == (3, 1, 6)
    traj = [Polynomial([0.1, 2 * np.pi, 0.4, -0.3])]
    ref = np.sum(_fd_derivative(_hand_along(model, traj), TIMES, 3, h=0.005) ** 2, axis=0)
    np.testing.assert_allclose(_evaluate(lag, traj, TIMES), ref, rtol=1e-8)
    msd = build_lagrangian(model, MsdSpec(type="msd", m=3))
    np.testing.assert_allclose(_evaluate(msd, traj, TIMES), ref, rtol=1e-8)


def test_path_jerk_ellipse_is_eq80_in_physical_time():
    """F = a^2 ([-p1^3 s + 3 p1 p2 c + p3 s]^2 + (1 - eps)[p1^3 c + 3 p1 p2 s - p3 c]^2);
    eq. 80's a^2/T^5 belongs to normalized time."""
    lag = build_lagrangian(ELLIPSE, PathJerkSpec(type="path_jerk"))
    f = sp.lambdify(lag.jet.flat(3), lag.expr)
    rng = np.random.default_rng(3)
    p0, p1, p2, p3 = rng.uniform(-7, 7, (4, 20))
    s, c = np.sin(p0), np.cos(p0)
    a, eps = ELLIPSE.a, ELLIPSE.eps
    ref = a**2 * (
        (-(p1**3) * s + 3 * p1 * p2 * c + p3 * s) ** 2
        + (1 - eps) * (p1**3 * c + 3 * p1 * p2 * s - p3 * c) ** 2
    )
    np.testing.assert_allclose(f(p0, p1, p2, p3), ref, rtol=1e-12)


# --- mctc -------------------------------------------------------------------------------


def _torque_eq60(spec: Planar2Spec, B: np.ndarray, g: float, traj, t: np.ndarray) -> np.ndarray:
    """tau(t) of eqs 60-63 with the constants of eqs 65-69, written out independently."""
    s = spec
    alpha = s.I1 + s.I2 + s.m1 * s.r1**2 + s.m2 * (s.l1**2 + s.r2**2)
    beta = s.m2 * s.l1 * s.r2
    delta = s.I2 + s.m2 * s.r2**2
    gamma = s.m1 * s.r1 + s.m2 * s.l1
    rho = s.m2 * s.r2
    (a, b), (da, db), (dda, ddb) = ([p.deriv(k)(t) if k else p(t) for p in traj] for k in range(3))
    c2, s2 = np.cos(b), np.sin(b)
    tau1 = (
        (alpha + 2 * beta * c2) * dda
        + (delta + beta * c2) * ddb
        - beta * db * s2 * da
        - beta * (da + db) * s2 * db
        + B[0, 0] * da
        + B[0, 1] * db
        + g * (gamma * np.cos(a) + rho * np.cos(a + b))
    )
    tau2 = (
        (delta + beta * c2) * dda
        + delta * ddb
        + beta * da * s2 * da
        + B[1, 0] * da
        + B[1, 1] * db
        + g * rho * np.cos(a + b)
    )
    return np.stack([tau1, tau2])


@pytest.mark.parametrize(
    "cost, B, g",
    [
        (MctcSpec(type="mctc", plane="horizontal"), [[0.74, 0.10], [0.10, 0.82]], 0.0),
        (MctcSpec(type="mctc", plane="vertical"), [[0.90, 0.27], [0.27, 1.0]], 9.81),
        (MctcSpec(type="mctc", plane="vertical", g=3.7), [[0.90, 0.27], [0.27, 1.0]], 3.7),
        (
            MctcSpec(
                type="mctc", plane="horizontal", viscosity=Viscosity(b11=0.5, b12=-0.2, b22=0.3)
            ),
            [[0.5, -0.2], [-0.2, 0.3]],
            0.0,
        ),
    ],
    ids=["horizontal", "vertical", "vertical-g", "viscosity-override"],
)
def test_mctc_is_the_squared_torque_rate(cost, B, g):
    lag = build_lagrangian(TABLE2, cost)
    assert (lag.m, lag.n, lag.jet.order) == (3, 2, 6)
    traj = _trajectory(2, seed=11)
    B = np.array(B)
    dtau = _fd_derivative(lambda t: _torque_eq60(TABLE2, B, g, traj, t), TIMES, 1, h=0.01)
    np.testing.assert_allclose(_evaluate(lag, traj, TIMES), np.sum(dtau**2, axis=0), rtol=1e-8)


# --- geodesic ---------------------------------------------------------------------------


@pytest.mark.parametrize("w", [0.0, 0.4, 1.0])
def test_geodesic_arm4_is_kinetic_plus_weighted_potential(w):
    lag = build_lagrangian(ARM4, GeodesicSpec(type="geodesic", gravity_weight=w))
    assert (lag.m, lag.n, lag.jet.order) == (1, 4, 2)
    f = sp.lambdify(lag.jet.flat(1), lag.expr)
    rng = np.random.default_rng(5)
    for _ in range(4):
        q, dq = rng.uniform(-3, 3, 4), rng.uniform(-3, 3, 4)
        ref = dq @ arm4.inertia_matrix(q) @ dq / 2 + w * arm4.potential(q, g=9.81)
        assert float(f(*q, *dq)) == pytest.approx(float(ref), rel=1e-12, abs=1e-14)


def test_geodesic_planar2_uses_eq61_and_the_vertical_potential():
    w = 0.5
    lag = build_lagrangian(TABLE2, GeodesicSpec(type="geodesic", gravity_weight=w, g=9.81))
    f = sp.lambdify(lag.jet.flat(1), lag.expr)
    s = TABLE2
    alpha = s.I1 + s.I2 + s.m1 * s.r1**2 + s.m2 * (s.l1**2 + s.r2**2)
    beta, delta = s.m2 * s.l1 * s.r2, s.I2 + s.m2 * s.r2**2
    gamma, rho = s.m1 * s.r1 + s.m2 * s.l1, s.m2 * s.r2
    q, dq = np.array([0.4, 1.1]), np.array([-0.7, 2.0])
    M = np.array(
        [
            [alpha + 2 * beta * np.cos(q[1]), delta + beta * np.cos(q[1])],
            [delta + beta * np.cos(q[1]), delta],
        ]
    )
    V = 9.81 * (gamma * np.sin(q[0]) + rho * np.sin(q[0] + q[1]))
    assert float(f(*q, *dq)) == pytest.approx(dq @ M @ dq / 2 + w * V, rel=1e-13)


# --- registry, errors, key --------------------------------------------------------------


@pytest.mark.parametrize(
    "model, cost",
    [
        (PLANAR_T1, PathJerkSpec(type="path_jerk")),
        (ARM4, PathJerkSpec(type="path_jerk")),
        (ELLIPSE, GeodesicSpec(type="geodesic")),
        (CLOVER, MctcSpec(type="mctc")),
    ],
)
def test_incompatible_pairs_raise(model, cost):
    message = rf"cost '{cost.type}' is not defined for model '{model.type}'"
    with pytest.raises(ValueError, match=message):
        build_lagrangian(model, cost)


def test_registries_cover_the_spec_types():
    # the built-in ones first, then any registered from outside (tests/toys.py)
    assert list(MODELS)[:5] == ["planar2", "arm4", "path", "planar", "free"]
    assert set(COSTS) == {"msd", "path_jerk", "mctc", "geodesic", "expression", "sum"}
    assert set(COST_SPECS.classes()) == set(COSTS)
    assert {name: entry.spec for name, entry in COSTS.items()} == COST_SPECS.classes()
    assert set(MODEL_SPECS.classes()) == set(MODELS)
    assert {k: (e.n(e.default()), e.dim) for k, e in list(MODELS.items())[:5]} == {
        "planar2": (2, 2),
        "arm4": (4, 3),
        "path": (1, 2),
        "planar": (2, 2),
        "free": (1, 0),
    }


@pytest.mark.parametrize("model", [PLANAR_T1, ARM4, ELLIPSE, CLOVER])
def test_model_hand_symbolic_matches_numeric(model):
    entry = MODELS[model.type]
    q = sp.symbols(f"x0:{entry.n(model)}", real=True)
    expr = entry.hand_expr(model, q)
    assert len(expr) == entry.dim
    Q = np.random.default_rng(2).uniform(-2, 2, (entry.n(model), 9))
    out = entry.hand(model, Q)
    assert out.shape == (entry.dim, 9)
    np.testing.assert_allclose(np.array(sp.lambdify([q], expr)(Q)), out, atol=1e-15)


def test_key_is_canonical_json_of_both_specs():
    a = build_lagrangian(PLANAR_T1, MsdSpec(type="msd", m=2))
    b = build_lagrangian(Planar2Spec(type="planar2", l2=0.32, l1=0.30), MsdSpec(type="msd", m=2))
    c = build_lagrangian(PLANAR_T1, MsdSpec(type="msd", m=1))
    d = build_lagrangian(Planar2Spec(type="planar2", l1=0.30, l2=0.33), MsdSpec(type="msd", m=2))
    assert a.key == b.key
    assert len({a.key, c.key, d.key}) == 3
    data = json.loads(a.key)
    assert data["model"]["l1"] == 0.30 and data["model"]["m1"] == 1.50
    assert data["cost"] == {"type": "msd", "m": 2}


def test_lagrangian_makes_a_problem():
    lag = build_lagrangian(TABLE2, MctcSpec(type="mctc", plane="vertical"))
    assert lag.expr.free_symbols <= {lag.jet.t, *lag.jet.flat(lag.m)}
    zeros = np.zeros((3, 2))
    problem = Problem(lag.expr, lag.jet, lag.m, 1.0, Boundary.discrete(zeros, zeros))
    assert problem.state_dim == 12
