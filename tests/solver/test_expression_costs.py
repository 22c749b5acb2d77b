"""Expression Lagrangians and the free model, end to end, against analytic values:

- ``dq1**2 - 25 q1**2`` (m = 1, q: 0 -> 1): the stationary path is ``sin(5t)/sin(5T)`` with
  ``C = 5 cot(5T)``; it is a minimum for T < pi/5 only (Jacobi's conjugate point at pi/5);
- ``d3q1**2 + d3q2**2`` (q: (0, 0) -> (1, 2), T = 1): the quintic, ``C = 720 |dq|^2 = 3600``;
- ``d3x**2 + d3y**2`` on the Table-1 arm: the built-in msd(3), ``C* = 796.6359937596``;
- ``dtau1**2 + dtau2**2``: the built-in MCTC of examples/mctc-{h,v}-T1-T2.json;
- symbol errors, the Legendre check and the derivation cache.
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest
import sympy as sp
from conftest import EXAMPLES, exact_cost, table1_spec

from solver import Boundary, JetSymbols, Problem, Status, build_problem, solve_spec, validate_spec
from solver.catalog import catalog
from solver.contract.spec import (
    ExpressionSpec,
    FreeSpec,
    MctcSpec,
    MsdSpec,
    Planar2Spec,
    ProblemSpec,
)
from solver.derivation.euler_lagrange import compile_lagrangian
from solver.expansion.basis import Expansion, JacobiBasis, boundary_polynomial
from solver.formulation.costs import build_lagrangian, expression_symbols
from solver.formulation.problem import BoundaryKind
from solver.method.certificate import Certificate, certify
from solver.method.hybrid import FlowTrajectory
from solver.method.integration_error import integration_error
from solver.method.shooting import BoundaryConditions, multiple_shooting

TABLE1_ARM = Planar2Spec(type="planar2", l1=0.30, l2=0.32)


def _free(text: str, m: int, q0: list, qf: list, duration: float = 1.0, **model) -> dict:
    return {
        "model": {"type": "free", "coordinates": len(q0), **model},
        "cost": {"type": "expression", "lagrangian": text, "m": m},
        "duration": duration,
        "boundary": {"type": "discrete", "start": {"q": q0}, "end": {"q": qf}},
    }


@functools.cache
def _solve(spec_json: str) -> dict:
    return solve_spec(json.loads(spec_json))


def solve(spec: dict) -> dict:
    return _solve(json.dumps(spec, sort_keys=True))


def _assert_minimum(result: dict) -> None:
    po, sh = result["stages"]["paramopt"], result["stages"]["shooting"]
    assert result["success"], result["message"]
    assert sh["status"] == "converged" and sh["cost"] <= po["cost"] + 1e-12 * abs(po["cost"])


# --- analytic cases -------------------------------------------------------------------------


def test_harmonic_lagrangian_before_the_conjugate_point():
    """T = 0.5 < pi/5: C = 5 cot(2.5) and q(t) = sin(5t)/sin(2.5)."""
    result = solve(_free("dq1**2 - 25*q1**2", 1, [0.0], [1.0], 0.5))
    _assert_minimum(result)
    assert result["model"] == "free" and result["cost_type"] == "expression"
    assert result["cost"] == pytest.approx(5.0 / math.tan(2.5), rel=1e-9)
    t = np.asarray(result["trajectory"]["t"])
    q = np.asarray(result["trajectory"]["q"])[:, 0]
    np.testing.assert_allclose(q, np.sin(5 * t) / np.sin(2.5), atol=1e-9)
    assert result.analysis.hand is None and result.analysis.speed is None  # no hand
    assert result.certificate is not None and result.certificate.verdict == "minimum"
    assert not result.certificate.conjugate_point.found


def _stationary_certificate(problem: Problem) -> Certificate:
    """The certificate of the exact stationary path sin(5t)/sin(5T) of ``problem`` (the
    oscillator q: 0 -> 1 on [0, T]), refined by multiple shooting as a solve would."""
    T, p = problem.duration, 50
    lag = compile_lagrangian(problem.lagrangian, problem.jet, problem.m)
    t = np.linspace(0.0, T, p + 1)
    exact = np.stack([np.sin(5 * t), 10 * np.cos(5 * t)]) / np.sin(5 * T)  # (q, P = 2 q')
    bc = BoundaryConditions.build(
        BoundaryKind.DISCRETE, 1, 1, problem.boundary.start, problem.boundary.end
    )
    sh = multiple_shooting(lag, T, bc, (exact * 1.01).T, substeps=2)
    assert sh.status is Status.CONVERGED and sh.cost == pytest.approx(
        5 / math.tan(5 * T), rel=1e-10
    )
    err = integration_error(lag, t, bc, sh.nodes, substeps=2, cost=sh.cost)
    expansion = Expansion(
        JacobiBasis(1, 10), boundary_polynomial(problem.boundary.start, problem.boundary.end, T), T
    )
    return certify(
        lag, BoundaryKind.DISCRETE, FlowTrajectory(lag, t, sh.nodes, 2), err.phi, expansion
    )


def test_harmonic_lagrangian_past_the_conjugate_point_is_not_a_minimum():
    """T = 1 > pi/5: the stationary path exists (C = 5 cot 5) but the functional is
    unbounded below, so the solve must not call it a minimum; the certificate of the
    stationary path finds Jacobi's conjugate point at pi/5, as for the same Lagrangian
    written with the Python API (tests/solver/test_certificate.py)."""
    spec = _free("dq1**2 - 25*q1**2", 1, [0.0], [1.0], 1.0)
    result = solve(spec)
    assert not result["success"]
    assert result["status"] != "converged"
    assert result.certificate is None or result.certificate.verdict != "minimum"

    cert = _stationary_certificate(build_problem(spec))
    assert cert.verdict == "not_minimum" and cert.legendre_holds  # W = 2: Jacobi fails
    assert cert.conjugate_found and cert.conjugate_time == pytest.approx(math.pi / 5, abs=2e-3)
    jet = JetSymbols(1, 1)
    api = Problem(
        jet.q[1][0] ** 2 - 25 * jet.q[0][0] ** 2,
        jet,
        1,
        1.0,
        Boundary.discrete([[0.0]], [[1.0]]),
        "oscillator",
    )
    same = _stationary_certificate(api)
    assert (cert.verdict, cert.legendre_holds, cert.conjugate_found) == (
        same.verdict,
        same.legendre_holds,
        same.conjugate_found,
    )
    assert cert.conjugate_time == pytest.approx(same.conjugate_time, abs=1e-12)
    assert cert.hessian_min_eigenvalue == pytest.approx(same.hessian_min_eigenvalue, rel=1e-9)
    assert cert.hessian_min_eigenvalue < 0


def test_third_derivative_on_free_coordinates_is_the_quintic():
    result = solve(_free("d3q1**2 + d3q2**2", 3, [0.0, 0.0], [1.0, 2.0]))
    _assert_minimum(result)
    assert result["cost"] == pytest.approx(3600.0, rel=1e-9)
    t = np.asarray(result["trajectory"]["t"])
    quintic = 10 * t**3 - 15 * t**4 + 6 * t**5
    np.testing.assert_allclose(
        np.asarray(result["trajectory"]["q"]), np.stack([quintic, 2 * quintic], axis=1), atol=1e-9
    )


def test_hand_jerk_expression_is_min_jerk():
    spec = table1_spec(3)
    spec["cost"] = {"type": "expression", "lagrangian": "d3x**2 + d3y**2", "m": 3}
    result = solve(spec)
    _assert_minimum(result)
    assert result["cost"] == pytest.approx(796.6359937596, rel=1e-9)
    assert result["cost"] == pytest.approx(exact_cost(3), rel=1e-9)
    expr = build_lagrangian(TABLE1_ARM, ExpressionSpec.model_validate(spec["cost"]))
    msd = build_lagrangian(TABLE1_ARM, MsdSpec(type="msd", m=3))
    assert expr.expr == msd.expr  # the same SymPy Lagrangian, hence the same compiled code
    assert compile_lagrangian(expr.expr, expr.jet, 3) is compile_lagrangian(msd.expr, msd.jet, 3)


def test_min_jerk_plus_angle_jerk_is_a_minimum_above_min_jerk():
    spec = table1_spec(3)
    spec["cost"] = {
        "type": "sum",
        "terms": [
            {"weight": 1.0, "cost": {"type": "msd", "m": 3}},
            {
                "weight": 0.2,
                "cost": {"type": "expression", "lagrangian": "d3q1**2 + d3q2**2", "m": 3},
            },
        ],
    }
    result = solve(spec)
    _assert_minimum(result)
    assert result["cost"] >= 796.636
    jerk, angle = result["analysis"]["terms"]
    assert jerk["value"] > exact_cost(3)  # the sum trades hand jerk for angle jerk
    assert jerk["weighted"] + angle["weighted"] == pytest.approx(result["cost"], rel=1e-10)


@pytest.mark.parametrize("name", ["mctc-h-T1-T2", "mctc-v-T1-T2"])
def test_mctc_written_as_an_expression_reproduces_the_builtin(name):
    builtin = json.loads((EXAMPLES / f"{name}.json").read_text())
    plane = builtin["cost"]["plane"]
    spec = dict(
        builtin,
        cost={"type": "expression", "lagrangian": "dtau1**2 + dtau2**2", "m": 3, "plane": plane},
    )
    a, b = solve(builtin), solve(spec)
    _assert_minimum(a)
    _assert_minimum(b)
    assert b["cost"] == pytest.approx(a["cost"], rel=1e-10)
    np.testing.assert_allclose(b["trajectory"]["q"], a["trajectory"]["q"], rtol=0, atol=1e-10)


@pytest.mark.parametrize("plane", ["horizontal", "vertical"])
def test_torque_symbols_are_the_mctc_torques(plane):
    model = Planar2Spec(type="planar2")
    expr = build_lagrangian(
        model, ExpressionSpec(type="expression", m=3, plane=plane, lagrangian="dtau1**2 + dtau2**2")
    )
    assert expr.expr == build_lagrangian(model, MctcSpec(type="mctc", plane=plane)).expr


# --- the free model's names ----------------------------------------------------------------


def test_free_coordinate_names_are_aliases():
    a = build_lagrangian(
        FreeSpec(type="free", coordinates=2, names=["s", "phi"]),
        ExpressionSpec(type="expression", m=2, lagrangian="dds**2 + d2phi**2"),
    )
    b = build_lagrangian(
        FreeSpec(type="free", coordinates=2),
        ExpressionSpec(type="expression", m=2, lagrangian="ddq1**2 + ddq2**2"),
    )
    assert a.expr == b.expr


@pytest.mark.parametrize(
    "names, message",
    [
        (["s"], "one name per coordinate"),
        (["t", "u"], "'t' .* clashes with a reserved name"),
        (["s", "ds"], "'ds' .* clashes with 's'"),
        (["q2", "u"], "'q2' .* clashes with 'q2'"),
        (["s", "9a"], "String should match pattern"),
    ],
)
def test_bad_free_names_are_refused(names, message):
    with pytest.raises(ValueError, match=message):
        FreeSpec(type="free", coordinates=2, names=names)


def test_free_model_takes_no_hand_target_and_no_hand_cost():
    spec = _free("dq1**2", 1, [0.0], [1.0])
    spec["boundary"]["end"] = {"hand": [0.1, 0.2]}
    with pytest.raises(
        ValueError,
        match="boundary.end.hand: hand targets need a unique inverse kinematics, "
        "which model .free. does not have",
    ):
        validate_spec(spec)
    spec = _free("dq1**2", 1, [0.0], [1.0])
    spec["cost"] = {"type": "msd", "m": 3}
    with pytest.raises(ValueError, match="'msd' is not defined for model 'free'"):
        validate_spec(spec)


# --- errors (422 before queueing) ------------------------------------------------------------


@pytest.mark.parametrize(
    "spec, message",
    [
        (
            _free("dq1**2 + x", 1, [0.0], [1.0]),
            r"cost.lagrangian: unknown name \(symbols: q1, dq1, t, pi\) 'x' at position 10",
        ),
        (
            _free("d3q1**2 + d4q1", 3, [0.0], [1.0]),
            r"cost.lagrangian: derivative of order 4 above m = 3 'd4q1' at position 11",
        ),
        (
            _free("dq1**2", 2, [0.0], [1.0]),
            r"cost.lagrangian: the highest derivative in the Lagrangian must be m = 2; it has "
            r"order 1",
        ),
        (
            _free("-d3q1**2 - d3q2**2", 3, [0.0, 0.0], [1.0, 2.0]),
            r"cost.lagrangian: the Hessian of F in the highest derivatives q\^\(3\) is not "
            r"positive definite \(eigenvalues -2, -2",
        ),
        (
            _free("d3q1**2", 3, [0.0, 0.0], [1.0, 2.0]),
            r"cost.lagrangian: the Hessian of F .* is not positive definite",
        ),
        (
            _free("d3q1**4 + d3q2**2", 3, [0.0, 0.0], [1.0, 2.0]),
            r"cost.lagrangian: F is not quadratic in the highest derivatives q\^\(3\)",
        ),
        (
            _free("dq1**2 * sqrt(-1 - q1**2)", 1, [0.0], [1.0]),
            r"cost.lagrangian: F or its Hessian in q\^\(1\) is not finite",
        ),
        (
            _free("dq1**2 + sqrt(-1 - q1**2)", 1, [0.0], [1.0]),
            r"cost.lagrangian: F or its Hessian in q\^\(1\) is not finite .* \(F = nan at",
        ),
        (
            _free("dq1**2 + log(-1 - q1**2)", 1, [0.0], [1.0]),
            r"cost.lagrangian: F or its Hessian in q\^\(1\) is not finite .* \(F = nan at",
        ),
    ],
    ids=[
        "unknown",
        "above-m",
        "below-m",
        "negative",
        "semidefinite",
        "quartic",
        "domain",
        "nan-term-sqrt",
        "nan-term-log",
    ],
)
def test_expression_errors_name_the_field(spec, message):
    with pytest.raises(ValueError, match=message):
        validate_spec(spec)


def test_planar2_symbols_and_their_orders():
    spec = table1_spec(3)
    spec["cost"] = {"type": "expression", "lagrangian": "d3x**2 + d3y**2 + tau1", "m": 1}
    spec["boundary"] = {"type": "discrete", "start": {"q": [0.1, 0.5]}, "end": {"q": [0.2, 0.6]}}
    spec["cost"]["lagrangian"] = "dx**2 + dy**2 + tau1"
    with pytest.raises(
        ValueError, match=r"derivative of order 2 above m = 1 'tau1' at position 17"
    ):
        validate_spec(spec)
    spec["model"] = {"type": "arm4"}
    spec["boundary"] = {"type": "discrete", "start": {"q": [0.1] * 4}, "end": {"q": [0.2] * 4}}
    spec["cost"]["lagrangian"] = "dx**2 + dtau1"  # arm4's tau1 .. tau4 (its Lagrangian)
    with pytest.raises(ValueError, match=r"derivative of order 3 above m = 1 'dtau1'"):
        validate_spec(spec)
    spec["cost"]["lagrangian"] = "dx**2 + tau5"
    with pytest.raises(
        ValueError,
        match=r"unknown name \(symbols: q1, dq1, .*, z, dz, t, pi\) "
        r"'tau5'",
    ):
        validate_spec(spec)


def test_an_expression_term_of_a_sum_is_named_by_its_path():
    spec = table1_spec(3)
    spec["cost"] = {
        "type": "sum",
        "terms": [
            {"weight": 1.0, "cost": {"type": "msd", "m": 3}},
            {"weight": 0.5, "cost": {"type": "expression", "lagrangian": "d3q1**2 + w", "m": 3}},
        ],
    }
    with pytest.raises(
        ValueError,
        match=r"^cost.terms\[1\].cost.lagrangian: unknown name .* 'w' "
        r"at position 11",
    ):
        validate_spec(spec)


# --- derivation cache and catalog ------------------------------------------------------------


def test_equal_expressions_share_one_derivation():
    model = FreeSpec(type="free", coordinates=1)
    a = build_lagrangian(
        model, ExpressionSpec(type="expression", m=1, lagrangian="dq1**2 - 25*q1**2")
    )
    b = build_lagrangian(
        model, ExpressionSpec(type="expression", m=1, lagrangian="-25 * q1 ** 2 + (dq1)**2")
    )
    c = build_lagrangian(
        model, ExpressionSpec(type="expression", m=1, lagrangian="dq1**2 - 24*q1**2")
    )
    assert a is b and a.key == b.key
    assert c.key != a.key
    assert (
        "dq1**2" not in a.key
        and "Symbol('dq1', real=True)" in json.loads(a.key)["cost"]["lagrangian"]
    )


def test_the_catalog_lists_costs_and_symbols_per_model():
    costs = {c["type"]: c for c in catalog().model_dump(mode="json")["costs"]}
    assert set(costs) == {"msd", "path_jerk", "mctc", "geodesic", "expression", "sum"}
    # the built-in models first (a test's toy model may follow them)
    assert costs["msd"]["models"][:4] == ["planar2", "arm4", "path", "planar"]
    assert "J^T J has rank 3" in costs["msd"]["conditions"]["arm4"]  # alone: singular W
    assert costs["expression"]["models"][:5] == ["planar2", "arm4", "path", "planar", "free"]
    m = {p["name"]: p for p in costs["msd"]["parameters"]}["m"]
    assert (m["default"], m["unit"]) == (3, None)
    g = {p["name"]: p for p in costs["mctc"]["parameters"]}["g"]
    assert (g["default"], g["unit"]) == (9.81, "m/s^2")
    symbols = costs["expression"]["symbols"]
    assert symbols["planar2"] == expression_symbols("planar2")
    assert expression_symbols("planar2", 3) == [
        "q1",
        "dq1",
        "ddq1",
        "d3q1",
        "q2",
        "dq2",
        "ddq2",
        "d3q2",
        "x",
        "dx",
        "ddx",
        "d3x",
        "y",
        "dy",
        "ddy",
        "d3y",
        "tau1",
        "dtau1",
        "tau2",
        "dtau2",
        "t",
        "pi",
    ]
    assert {"z", "tau4", "dtau4"} <= set(symbols["arm4"])
    assert symbols["free"][:3] == ["q1", "dq1", "ddq1"] and "q8" in symbols["free"]
    assert "x" not in symbols["free"]
    assert ProblemSpec.model_validate(_free("dq1**2", 1, [0.0], [1.0])).model.coordinates == 1


def test_lagrangian_text_of_the_table_is_exactly_the_hand_derivative():
    """x, dx through forward kinematics: F = dx**2 equals the squared hand velocity."""
    lag = build_lagrangian(
        TABLE1_ARM, ExpressionSpec(type="expression", m=1, lagrangian="dx**2 + dy**2")
    )
    f = sp.lambdify(lag.jet.flat(1), lag.expr)
    a, b, da, db = 0.3, 1.1, 0.7, -0.4
    l1, l2 = TABLE1_ARM.l1, TABLE1_ARM.l2
    dx = -l1 * math.sin(a) * da - l2 * math.sin(a + b) * (da + db)
    dy = l1 * math.cos(a) * da + l2 * math.cos(a + b) * (da + db)
    assert f(a, b, da, db) == pytest.approx(dx**2 + dy**2, rel=1e-14)


def test_heavy_derivations_are_checked_before_queueing():
    """On arm4 with m > 3 the symbolic derivation takes from seconds to minutes; validate_spec
    derives it anyway (for check_problem, cached for the solve), so the Legendre check runs
    there too, as do the checks of names and orders."""
    spec = {
        "model": {"type": "arm4"},
        "cost": {
            "type": "expression",
            "lagrangian": "-d4q1**2 - d4q2**2 - d4q3**2 - d4q4**2",
            "m": 4,
        },
        "boundary": {
            "type": "discrete",
            "start": {"q": [0.1, 0.2, 0.3, 0.4]},
            "end": {"q": [0.5, 0.6, 0.7, 0.8]},
        },
    }
    with pytest.raises(ValueError, match=r"cost.lagrangian: the Hessian .* not positive definite"):
        validate_spec(spec)
    spec["cost"]["lagrangian"] = "d4x**2 + d5q1"
    with pytest.raises(ValueError, match=r"derivative of order 5 above m = 4 'd5q1'"):
        validate_spec(spec)
    spec["cost"]["lagrangian"] = "d3x**2 + d3q1**2"
    with pytest.raises(ValueError, match=r"must be m = 4; it has order 3"):
        validate_spec(spec)


def _cost_along_min_jerk(lagrangian, m: int, n: int) -> float:
    """``int_0^1 F dt`` along q(t) = q0 + dq (10 t^3 - 15 t^4 + 6 t^5) (Gauss-Legendre, 40
    points)."""
    compiled = compile_lagrangian(lagrangian.expr, lagrangian.jet, m, backend="dual")
    x, w = np.polynomial.legendre.leggauss(40)
    t = 0.5 * (x + 1.0)
    s = np.polynomial.Polynomial([0, 0, 0, 10, -15, 6])
    q0, dq = np.array([0.3, 1.2, 0.4][:n]), np.array([0.9, -0.5, 0.3][:n])
    jet = np.stack([dq[:, None] * s.deriv(k)(t)[None, :] for k in range(m + 1)])
    jet[0] += q0[:, None]
    return float(0.5 * np.sum(w * compiled.value(t, jet)))


@pytest.mark.parametrize(
    ("model", "plane"),
    [
        (Planar2Spec(type="planar2"), "horizontal"),
        (Planar2Spec(type="planar2"), "vertical"),
        (
            ProblemSpec.model_validate(
                {
                    "model": {"type": "planar"},
                    "cost": {"type": "mctc"},
                    "boundary": {"type": "discrete", "start": {"q": [0, 1]}, "end": {"q": [1, 1]}},
                }
            ).model,
            "horizontal",
        ),
    ],
)
def test_torque_symbols_use_the_cost_viscosity_and_g(model, plane):
    """The torques of an expression cost have the viscosity and g of its spec, as mctc: the
    same Lagrangian and the same cost along a trajectory (to 1e-12), and not those of the
    plane's default viscosity."""
    viscosity = {"b11": 0.4, "b12": 0.15, "b22": 0.9}
    mctc = build_lagrangian(model, MctcSpec(type="mctc", plane=plane, viscosity=viscosity, g=3.7))
    expr = build_lagrangian(
        model,
        ExpressionSpec(
            type="expression",
            m=3,
            plane=plane,
            viscosity=viscosity,
            g=3.7,
            lagrangian="dtau1**2 + dtau2**2",
        ),
    )
    assert sp.simplify(expr.expr - mctc.expr) == 0
    a, b = _cost_along_min_jerk(mctc, 3, 2), _cost_along_min_jerk(expr, 3, 2)
    assert b == pytest.approx(a, rel=1e-12, abs=0)
    default = _cost_along_min_jerk(
        build_lagrangian(model, MctcSpec(type="mctc", plane=plane)), 3, 2
    )
    assert abs(default - a) > 1e-3 * a
