"""Acceptance sweep: coarse shooting grids never give a confident wrong answer.

For ``intervals`` 2, 3 and 5 on an MCTC, an MSD (with boundary velocities), an arm4
geodesic with gravity and an ellipse case, every result either reaches the cost of a fine
grid (100 intervals, checked accurate by its own integration error) within 1e-8 relative,
or is not ``success``.
"""

from __future__ import annotations

import copy
import json
from functools import cache

import pytest
from conftest import EXAMPLES

from solver import solve_spec
from solver.method.hybrid import STIFF_SENSITIVITY

MCTC = {
    "label": "MCTC T = 1 s, (0.3, 0.1) -> (-0.3, 0.3)",
    "model": {"type": "planar2"},
    "cost": {"type": "mctc", "plane": "horizontal"},
    "duration": 1.0,
    "boundary": {"type": "discrete", "start": {"hand": [0.3, 0.1]}, "end": {"hand": [-0.3, 0.3]}},
    "solver": {"order_max": 8},
}
MSD = {
    "label": "MSD m = 3 with boundary velocities",
    "model": {"type": "planar2", "l1": 0.3, "l2": 0.32},
    "cost": {"type": "msd", "m": 3},
    "duration": 0.8,
    "boundary": {
        "type": "discrete",
        "start": {"q": [0.2, 1.2], "dq": [0.5, -0.3]},
        "end": {"q": [1.4, 0.7], "dq": [0.0, 0.4], "ddq": [1.0, 0.0]},
    },
    "solver": {"order_max": 8},
}


def _example(name: str, order_max: int) -> dict:
    spec = json.loads((EXAMPLES / f"{name}.json").read_text())
    spec["solver"] = dict(spec.get("solver", {}), order_max=order_max)
    return spec


CASES = {
    "mctc": MCTC,
    "msd": MSD,
    "geodesic": _example("geodesic-w1-1-2", 6),
    "ellipse": _example("ellipse-eps0.5", 8),
}


def _with_intervals(spec: dict, intervals: int) -> dict:
    out = copy.deepcopy(spec)
    out["solver"] = dict(out.get("solver", {}), intervals=intervals)
    return out


@cache
def _fine(case: str) -> dict:
    result = solve_spec(_with_intervals(CASES[case], 100))
    assert result["success"], result["message"]
    return result


@pytest.mark.parametrize("intervals", [2, 3, 5])
@pytest.mark.parametrize("case", sorted(CASES))
def test_coarse_grid_reaches_the_fine_cost_or_is_not_success(case: str, intervals: int) -> None:
    fine = _fine(case)
    result = solve_spec(_with_intervals(CASES[case], intervals))
    sh = result["stages"]["shooting"]
    if result["success"]:
        assert result["cost"] == pytest.approx(fine["cost"], rel=1e-8)
        assert sh["integration_error"] <= 1e-10
        assert result["certificate"]["verdict"] == "minimum"
    else:
        assert (
            result["status"] != "not_minimum" or result["certificate"]["verdict"] == "not_minimum"
        )
    # the grid that was finally integrated is reported, with the refinements that led to it
    assert sh["intervals"] * sh["substeps"] >= intervals
    # each refinement had a reason: an integration error above the tolerance, or a shooting
    # run that failed on intervals over which the flow amplifies errors too much
    tol = CASES[case]["solver"].get("tol", 1e-10)
    for r in sh["refinements"]:
        if "integration_error" in r:
            assert r["integration_error"] > tol or r["cost_error"] > tol * max(
                1.0, abs(fine["cost"])
            )
        else:
            assert r["shooting"] in ("diverged", "max_iterations"), r
            assert r["sensitivity"] > STIFF_SENSITIVITY, r
