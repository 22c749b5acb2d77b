"""The planar n-link arm (solver.formulation.models.planar): equal to planar2 at n = 2, its dynamics
checked against an independent derivation, its geodesic against scipy's solve_bvp."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from pydantic import ValidationError
from scipy.integrate import solve_bvp

from solver import solve_spec, validate_spec
from solver.contract.spec import GeodesicSpec, MctcSpec, MsdSpec, Planar2Spec, PlanarSpec
from solver.formulation.costs import build_lagrangian
from solver.formulation.models import MODELS, planar, planar2

ARM2 = Planar2Spec(
    type="planar2", l1=0.30, l2=0.33, m1=1.9, m2=1.2, r1=0.13, r2=0.15, I1=0.031, I2=0.041
)
LINKS2 = PlanarSpec.model_validate(
    {
        "type": "planar",
        "links": [
            {"l": 0.30, "m": 1.9, "r": 0.13, "I": 0.031},
            {"l": 0.33, "m": 1.2, "r": 0.15, "I": 0.041},
        ],
    }
)
LINKS3 = PlanarSpec.model_validate(
    {
        "type": "planar",
        "links": [
            {"l": 0.30, "m": 2.0, "r": 0.14, "I": 0.030},
            {"l": 0.27, "m": 1.3, "r": 0.12, "I": 0.020},
            {"l": 0.18, "m": 0.5, "r": 0.08, "I": 0.004},
        ],
    }
)
LINKS4 = PlanarSpec.model_validate(
    {
        "type": "planar",
        "links": [
            {"l": 0.30, "m": 2.0, "r": 0.14, "I": 0.030},
            {"l": 0.27, "m": 1.3, "r": 0.12, "I": 0.020},
            {"l": 0.12, "m": 0.4, "r": 0.05, "I": 0.002},
            {"l": 0.08, "m": 0.2, "r": 0.04, "I": 0.001},
        ],
    }
)


def _values(lag, points: np.ndarray) -> np.ndarray:
    f = sp.lambdify(lag.jet.flat(lag.m), lag.expr)
    return np.array([f(*p) for p in points])


@pytest.mark.parametrize(
    "cost",
    [
        MsdSpec(type="msd", m=3),
        MctcSpec(type="mctc", plane="horizontal"),
        MctcSpec(type="mctc", plane="vertical"),
        MctcSpec(type="mctc", viscosity={"b11": 0.5, "b12": 0.2, "b22": 0.7}),
        GeodesicSpec(type="geodesic", gravity_weight=1.0),
    ],
)
def test_two_links_is_planar2(cost) -> None:
    a, b = build_lagrangian(ARM2, cost), build_lagrangian(LINKS2, cost)
    assert (a.m, a.n) == (b.m, b.n) == (cost.m if cost.type == "msd" else a.m, 2)
    points = np.random.default_rng(3).normal(size=(25, len(a.jet.flat(a.m))))
    fa, fb = _values(a, points), _values(b, points)
    np.testing.assert_allclose(fb, fa, rtol=1e-12, atol=1e-12 * np.max(np.abs(fa)))


def test_two_links_kinematics_and_inertia_are_planar2() -> None:
    q = np.random.default_rng(4).uniform(-3, 3, (2, 50))
    np.testing.assert_allclose(
        planar.forward_kinematics(q, LINKS2), planar2.forward_kinematics(q, ARM2), atol=1e-15
    )
    np.testing.assert_allclose(
        planar.inertia_matrix(q, LINKS2), planar2.inertia_matrix(q, ARM2), rtol=1e-13, atol=1e-15
    )
    hand = planar2.forward_kinematics(np.array([0.4, 1.3]), ARM2)
    np.testing.assert_allclose(
        MODELS["planar"].inverse_kinematics(LINKS2, hand), [0.4, 1.3], atol=1e-12
    )


def test_two_links_solve_equals_planar2() -> None:
    base = {
        "cost": {"type": "geodesic", "gravity_weight": 1.0},
        "duration": 1.0,
        "boundary": {"type": "discrete", "start": {"q": [0.2, 1.4]}, "end": {"q": [1.1, 0.7]}},
        "solver": {"order_max": 8, "intervals": 40},
    }
    a = solve_spec({**base, "model": ARM2.model_dump()})
    b = solve_spec({**base, "model": LINKS2.model_dump()})
    assert a.success and b.success
    assert b.cost == pytest.approx(a.cost, rel=1e-10)
    np.testing.assert_allclose(b.trajectory.q, a.trajectory.q, atol=1e-9)


# --- an independent derivation of the n-link dynamics -----------------------------------


def _chain_dynamics(spec: PlanarSpec):
    """``M(q)`` and ``q'' = f(q, q')`` of the free arm, by SymPy from the centres of mass found
    by walking the chain (no formula shared with the model): ``T = sum 1/2 m_i |c_i'|^2 +
    1/2 I_i phi_i'^2`` and the Euler-Lagrange equations ``d/dt dT/dq' - dT/dq = 0``."""
    n = len(spec.links)
    t = sp.Symbol("t")
    q = [sp.Function(f"q{i}")(t) for i in range(n)]
    joint, angle, T = sp.Matrix([0, 0]), 0, 0
    for qi, link in zip(q, spec.links, strict=True):
        angle += qi
        e = sp.Matrix([sp.cos(angle), sp.sin(angle)])
        c = joint + link.r * e
        T += link.m * (c.diff(t).T * c.diff(t))[0, 0] / 2 + link.I * angle.diff(t) ** 2 / 2
        joint = joint + link.l * e
    dq = [qi.diff(t) for qi in q]
    el = [sp.diff(T.diff(v), t) - T.diff(qi) for qi, v in zip(q, dq, strict=True)]
    Q, V, A = sp.symbols(f"Q0:{n}"), sp.symbols(f"V0:{n}"), sp.symbols(f"A0:{n}")
    sub = {
        **{qi.diff(t, 2): a for qi, a in zip(q, A, strict=True)},
        **{v: b for v, b in zip(dq, V, strict=True)},
        **{qi: x for qi, x in zip(q, Q, strict=True)},
    }
    el = [e.subs(sub) for e in el]
    M = sp.Matrix(n, n, lambda i, j: el[i].diff(A[j]))
    rest = sp.Matrix([e.subs({a: 0 for a in A}) for e in el])
    mass = sp.lambdify([Q], M)
    force = sp.lambdify([Q, V], rest)
    return (
        lambda x: np.array(mass(x), dtype=float),
        lambda x, v: np.linalg.solve(mass(x), -np.array(force(x, v), dtype=float).ravel()),
    )


@pytest.mark.parametrize("spec", [LINKS3, LINKS4])
def test_inertia_matrix_matches_an_independent_derivation(spec: PlanarSpec) -> None:
    mass, _ = _chain_dynamics(spec)
    for q in np.random.default_rng(5).uniform(-2.5, 2.5, (6, len(spec.links))):
        np.testing.assert_allclose(planar.inertia_matrix(q, spec), mass(q), rtol=1e-12, atol=1e-14)


@pytest.mark.slow
def test_three_link_geodesic_matches_solve_bvp() -> None:
    """The hybrid method's geodesic of the 3-link arm against a collocation solve (scipy's
    solve_bvp) of the Euler-Lagrange equations derived independently above."""
    q0, qf, T, n = np.array([0.3, 1.2, 0.5]), np.array([1.3, 0.5, -0.3]), 1.0, 3
    result = solve_spec(
        {
            "model": LINKS3.model_dump(),
            "cost": {"type": "geodesic"},
            "duration": T,
            "boundary": {
                "type": "discrete",
                "start": {"q": q0.tolist()},
                "end": {"q": qf.tolist()},
            },
            "solver": {"order_max": 12, "intervals": 60},
            "output": {"samples": 21},
        }
    )
    assert result.success, result.message
    mass, accel = _chain_dynamics(LINKS3)

    def rhs(_t: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.vstack(
            [y[n:], np.column_stack([accel(y[:n, k], y[n:, k]) for k in range(y.shape[1])])]
        )

    t = np.linspace(0, T, 11)
    line = q0[:, None] + (qf - q0)[:, None] * t / T
    guess = np.vstack([line, np.repeat((qf - q0)[:, None] / T, t.size, 1)])
    bvp = solve_bvp(rhs, lambda ya, yb: np.r_[ya[:n] - q0, yb[:n] - qf], t, guess, tol=1e-9)
    assert bvp.success, bvp.message
    ts = np.asarray(result.trajectory.t)
    np.testing.assert_allclose(np.asarray(result.trajectory.q), bvp.sol(ts)[:n].T, atol=1e-6)
    # kinetic energy is conserved on a geodesic, so C = T * E
    y0 = bvp.sol(0.0)
    assert result.cost == pytest.approx(T * 0.5 * y0[n:] @ mass(y0[:n]) @ y0[n:], rel=1e-6)


@pytest.mark.slow
def test_three_link_mctc_converges() -> None:
    result = solve_spec(
        {
            "model": LINKS3.model_dump(),
            "cost": {"type": "mctc"},
            "duration": 0.8,
            "boundary": {
                "type": "discrete",
                "start": {"q": [0.3, 1.2, 0.5]},
                "end": {"q": [1.0, 0.7, 0.1]},
            },
            "solver": {"order_max": 6, "intervals": 30},
        }
    )
    assert result.success, result.message
    sh = result.stages.shooting
    assert sh is not None and sh.emax_flow < 1e-6 and sh.integration_error <= 1e-10
    assert result.certificate is not None and result.certificate.verdict == "minimum"
    assert 0 < result.cost <= result.stages.paramopt.cost * (1 + 1e-9)


def test_links_and_targets_are_validated() -> None:
    with pytest.raises(ValidationError, match="links"):
        PlanarSpec.model_validate(
            {"type": "planar", "links": [{"l": 0.3, "m": 1, "r": 0.1, "I": 0.01}]}
        )
    spec = {
        "model": LINKS3.model_dump(),
        "cost": {"type": "geodesic"},
        "boundary": {"type": "discrete", "start": {"q": [0, 0, 0]}, "end": {"hand": [0.3, 0.3]}},
    }
    with pytest.raises(
        ValueError, match=r"boundary\.end\.hand: a planar arm of 3 links is redundant"
    ):
        validate_spec(spec)
    spec["boundary"]["end"] = {"q": [0.1, 0.2]}
    with pytest.raises(ValueError, match=r"boundary\.end\.q: model 'planar' has 3 coordinates"):
        validate_spec(spec)
    with pytest.raises(ValueError, match="cost.viscosity"):
        build_lagrangian(
            LINKS3, MctcSpec(type="mctc", viscosity={"b11": 0.5, "b12": 0.2, "b22": 0.7})
        )


def test_singular_postures() -> None:
    model = MODELS["planar"]
    # postures are columns; all links collinear (stretched or folded back) is singular
    postures = np.array([[0.3, 0.0, 0.0], [0.3, 1.0, 0.5], [0.3, 0.0, np.pi], [0.3, 0.0, 1.0]])
    assert model.singular(LINKS3, postures.T).tolist() == [True, False, True, False]
    two = np.array([[0.2, 0.0], [0.2, 1.0], [0.2, np.pi]]).T
    assert MODELS["planar2"].singular(ARM2, two).tolist() == [True, False, True]
