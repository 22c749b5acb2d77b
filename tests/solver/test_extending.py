"""A model, a cost and a basis added from outside the package (tests/toys.py,
tests/toy_cost.py) work in a solve, in the catalog and in a projection, against the analytic
solutions of the toy problems."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from solver.catalog import catalog
from solver.contract.spec import ProblemSpec
from solver.expansion.projection import project_trajectory
from solver.pipeline import solve_spec, validate_spec
from tests.toys import SineBasis

ROOT = Path(__file__).resolve().parents[2]

START, END = np.array([0.3, 0.1]), np.array([0.1, 0.35])
SPEC: dict[str, Any] = {
    "model": {"type": "polar", "mass": 2.0},
    "cost": {"type": "geodesic"},
    "duration": 0.8,
    "boundary": {
        "type": "discrete",
        "start": {"hand": START.tolist()},
        "end": {"hand": END.tolist()},
    },
    "solver": {"basis": "sine", "order_max": 12},
    "output": {"samples": 41},
}
#: The geodesic of a point mass: the straight line at constant speed, kinetic energy
#: integrated over T: mass |x(T) - x(0)|^2 / (2 T).
COST = 2.0 * float(np.sum((END - START) ** 2)) / (2 * 0.8)


def _with(**changes: Any) -> dict[str, Any]:
    spec = copy.deepcopy(SPEC)
    for path, value in changes.items():
        *head, last = path.split("__")
        node = spec
        for key in head:
            node = node[key]
        node[last] = value
    return spec


@pytest.fixture(scope="module")
def solved() -> dict[str, Any]:
    return solve_spec(SPEC).to_json()


def test_a_toy_model_in_a_toy_basis_solves_to_the_straight_line(solved: dict[str, Any]) -> None:
    assert solved["status"] == "converged", solved["message"]
    assert solved["cost"] == pytest.approx(COST, rel=1e-10)
    t, hand = np.array(solved["analysis"]["t"]), np.array(solved["analysis"]["hand"])
    line = START + np.outer(t / 0.8, END - START)
    np.testing.assert_allclose(hand, line, atol=1e-9)
    # the parameter optimization ran in the sine basis: its cost bounds the minimum above
    paramopt = solved["stages"]["paramopt"]
    assert paramopt["status"] == "converged" and paramopt["order"] == 12
    assert COST <= paramopt["cost"] < COST * (1 + 1e-4)
    block = solved["coefficients"]
    assert block["basis"] == "sine" and block["signature"] == "sine/m1/N10/n2/v1"
    assert len(block["values"][0]) == SineBasis.size_of(10)


def test_the_default_basis_reaches_the_same_minimum(solved: dict[str, Any]) -> None:
    spec = copy.deepcopy(SPEC)
    del spec["solver"]["basis"]
    jacobi = solve_spec(spec).to_json()
    assert jacobi["coefficients"]["basis"] == "jacobi"
    assert jacobi["cost"] == pytest.approx(solved["cost"], rel=1e-10)
    np.testing.assert_allclose(jacobi["analysis"]["hand"], solved["analysis"]["hand"], atol=1e-9)


def test_the_result_draws_the_toy_arm(solved: dict[str, Any]) -> None:
    arm = solved["analysis"]["arm"]
    points = np.array(arm["points"])  # (instants, joints, dim)
    assert points.shape == (5, 2, 2)
    np.testing.assert_allclose(points[:, 0], 0.0)
    line = START + np.outer(np.array(arm["t"]) / 0.8, END - START)
    np.testing.assert_allclose(points[:, -1], line, atol=1e-9)


def test_the_catalog_derives_the_toy_models_costs_and_lists_the_basis() -> None:
    cat = catalog()
    polar = next(m for m in cat.models if m.type == "polar")
    assert polar.capabilities == ["dynamics", "hand"]
    assert polar.costs == ["msd", "geodesic", "expression", "sum"]  # no torques, no path
    assert polar.coordinates == ["r", "phi"] and polar.coordinate_units == ["m", "rad"]
    assert [(p.name, p.default, p.unit) for p in polar.parameters] == [("mass", 1.0, "kg")]
    assert "polar" in next(c for c in cat.costs if c.type == "geodesic").models
    assert "polar" not in next(c for c in cat.costs if c.type == "mctc").models
    sine = next(b for b in cat.bases if b.type == "sine")
    assert sine.boundary == ["discrete"]


def test_the_spec_schema_and_its_errors_know_the_toy() -> None:
    schema = ProblemSpec.model_json_schema()
    assert "PolarSpec" in schema["$defs"]
    with pytest.raises(ValueError, match=r"model\.polar\.mass"):
        ProblemSpec.model_validate(_with(model__mass=-1.0))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"cost": {"type": "msd", "m": 3}},
            r"solver\.basis: the sine basis expands costs of order m = 1 only",
        ),
        (
            {"solver__basis": "fourier"},
            r"solver\.basis: basis 'fourier' expands rhythmic, periodic movements",
        ),
        (
            {"solver__basis": "nosuch"},
            r"solver\.basis: unknown basis 'nosuch'; known: jacobi, fourier",
        ),
        ({"cost": {"type": "mctc"}}, r"cost: 'mctc' is not defined for model 'polar'"),
    ],
)
def test_bad_choices_name_the_field(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        validate_spec(_with(**changes))


def test_samples_project_on_the_toy_basis() -> None:
    """Samples of a known expansion in the sine basis give back its coefficients."""
    t = np.linspace(0.0, 2.0, 201)
    tau = t / 2.0
    c = np.array([[0.3, -0.1, 0.05, 0.02], [0.0, 0.2, 0.0, -0.04]])
    values = np.array([[0.1], [-0.2]]) * (1 - tau) + np.array([[0.5], [0.4]]) * tau
    values = values + c @ SineBasis(3).matrix(tau).T
    projection = project_trajectory(t, values, basis="sine", m=1, order=3)
    np.testing.assert_allclose(projection.values, c, atol=1e-12)
    assert projection.signature == "sine/m1/N3/n2/v1"


#: Run in a process of its own (tests/toy_cost.py): the toy cost on planar2 and on the toy
#: model, and the catalog's models for it, as JSON.
_COST_SCRIPT = """
import json
import tests.toy_cost, tests.toys
from solver.catalog import catalog
from solver.pipeline import solve_spec
out = {"models": next(c.models for c in catalog().costs if c.type == "joint_jerk"), "runs": []}
for model, start, end in (("planar2", [0.0, 1.0], [0.8, 1.6]), ("polar", [0.3, 0.1], [0.2, 0.9])):
    doc = solve_spec({"model": {"type": model}, "cost": {"type": "joint_jerk"}, "duration": 1.0,
                      "boundary": {"type": "discrete", "start": {"q": start}, "end": {"q": end}},
                      "output": {"samples": 11}})
    out["runs"].append([start, end, doc.status, doc.cost, doc.trajectory.t, doc.trajectory.q])
print(json.dumps(out))
"""


def test_a_toy_cost_solves_to_the_quintic_on_every_model() -> None:
    """``joint_jerk`` (tests/toy_cost.py) on planar2 and on the toy model: each coordinate
    follows eq. 118's quintic, the cost is ``720 |dq|^2 / T^5``."""
    out = subprocess.run(
        [sys.executable, "-c", _COST_SCRIPT],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    answer = json.loads(out.stdout.splitlines()[-1])
    assert {"planar2", "arm4", "free", "polar"} <= set(answer["models"])  # requires nothing
    for start, end, status, cost, t, q in answer["runs"]:
        dq = np.subtract(end, start)
        assert status == "converged" and cost == pytest.approx(720 * dq @ dq, rel=1e-12)
        s = 10 * np.asarray(t) ** 3 - 15 * np.asarray(t) ** 4 + 6 * np.asarray(t) ** 5
        np.testing.assert_allclose(q, start + np.outer(s, dq), atol=1e-12)
