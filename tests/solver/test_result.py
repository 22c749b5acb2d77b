"""The typed result document: what solve_spec returns, its JSON form, its extension rule."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from solver import ResultDocument, solve_spec
from solver.contract.result import ShootingStage
from solver.expansion.basis import signature

SPEC = {
    "model": {"type": "planar2"},
    "cost": {"type": "msd", "m": 2},
    "duration": 1.0,
    "boundary": {"type": "discrete", "start": {"q": [0.2, 1.0]}, "end": {"q": [1.0, 0.6]}},
    "solver": {"order_max": 4, "intervals": 10},
    "output": {"samples": 11, "order": 4},
}


@pytest.fixture(scope="module")
def document() -> ResultDocument:
    return solve_spec(SPEC)


def test_solve_spec_returns_a_typed_document(document: ResultDocument) -> None:
    assert isinstance(document, ResultDocument)
    assert document.success and document.status == "converged" and document.status_code == 0
    assert document.stages.paramopt.order == 4
    assert document.stages.shooting is not None and document.stages.shooting.iterations >= 1
    assert document.coefficients.signature == signature("jacobi", 2, 4, 2) == "jacobi/m2/N4/n2/v1"
    assert np.shape(document.coefficients.values) == (2, 5)
    assert document.boundary.start[0] == [0.2, 1.0] and document.boundary.end[0] == [1.0, 0.6]
    assert len(document.trajectory.t) == 11 and document.trajectory.q[0] == pytest.approx(
        [0.2, 1.0]
    )
    assert document.analysis is not None and document.analysis.hand_path is not None
    assert document.redundancy is None
    # key access reads the same values (scripts written against the JSON)
    assert document["stages"]["paramopt"]["cost"] == document.stages.paramopt.cost
    assert "analysis" in document and "redundancy" not in document


def test_json_round_trip_and_absent_blocks(document: ResultDocument) -> None:
    data = json.loads(document.model_dump_json())
    assert "redundancy" not in data and "analysis" in data
    assert (
        data["stages"]["shooting"]["residual_history"] == document.stages.shooting.residual_history
    )
    again = ResultDocument.model_validate(data)
    assert again == document
    assert set(document.keys()) == set(data)


def test_non_finite_numbers_are_null(document: ResultDocument) -> None:
    bad = document.model_copy(update={"cost": math.nan, "emax": math.inf})
    assert json.loads(bad.model_dump_json())["cost"] is None
    assert bad.to_json()["emax"] is None
    assert ResultDocument.of(bad.to_json()).cost is None


def test_extra_keys_are_kept_not_dropped(document: ResultDocument) -> None:
    """A key added by another stage before it has a typed field survives validation and JSON."""
    data = document.to_json()
    data["fit"] = {"kind": "inverse_optimal_control", "positive": True}
    data["stages"]["shooting"]["jacobian_condition"] = 1.5e11
    data["analysis"]["smoothness"] = {"jerk": 1.0}
    doc = ResultDocument.of(data)
    assert doc["fit"] == {"kind": "inverse_optimal_control", "positive": True}
    assert doc.stages.shooting is not None
    assert doc.stages.shooting.model_extra == {"jacobian_condition": 1.5e11}
    out = json.loads(doc.model_dump_json())
    assert out["fit"]["positive"] is True
    assert out["stages"]["shooting"]["jacobian_condition"] == 1.5e11
    assert out["analysis"]["smoothness"] == {"jerk": 1.0}


def test_missing_required_keys_are_rejected(document: ResultDocument) -> None:
    data = document.to_json()
    del data["coefficients"]
    with pytest.raises(ValueError, match="coefficients"):
        ResultDocument.of(data)
    with pytest.raises(ValueError, match="iterations"):
        ShootingStage.model_validate(
            {
                "cost": 1.0,
                "emax": 0.0,
                "defect": 0.0,
                "boundary_residual": 0.0,
                "seconds": 0.1,
                "status": "converged",
                "residual_history": [],
            }
        )


def test_one_signature_function() -> None:
    import service.domain.features
    import solver.expansion.projection

    assert solver.expansion.projection.signature is signature
    assert service.domain.features.signature is signature
    assert solver.expansion.basis.JacobiBasis(3, 10).signature(2) == "jacobi/m3/N10/n2/v1"
    assert solver.expansion.basis.FourierBasis(6).signature(2, m=3) == "fourier/m3/N6/n2/v1"
