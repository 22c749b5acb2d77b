"""One status type for every stage and one message table (solver.contract.status).

Every block of the result document that reports a stage (paramopt, shooting, integration,
certificate, redundancy, the solve itself) carries a ``status`` of :class:`Status` that its
stage reports and the ``message`` of :data:`MESSAGES`; stored documents written before (the
parameter optimization's free-text status) are still read.
"""

from __future__ import annotations

import pydantic
import pytest
from conftest import table1_spec
from test_redundancy import _spec as redundancy_spec

from solver import solve_spec
from solver.applications.redundancy import resolve
from solver.cli import _summary
from solver.contract.result import Certificate, ParamOptStage, ResultDocument, ShootingStage
from solver.contract.status import MESSAGES, Stage, Status, message, status_of
from solver.pipeline import redundancy_document
from solver.support.control import Control


def _stage_blocks(doc: ResultDocument) -> list[tuple[Stage, object]]:
    blocks = [(Stage.SOLVE, doc), (Stage.PARAMOPT, doc.stages.paramopt)]
    for stage, block in (
        (Stage.SHOOTING, doc.stages.shooting),
        (Stage.INTEGRATION, doc.stages.integration),
        (Stage.CERTIFICATE, doc.certificate),
        (Stage.REDUNDANCY, doc.redundancy),
    ):
        if block is not None:
            blocks.append((stage, block))
    return blocks


def test_status_numbers_never_change() -> None:
    """The numbers 0-9 of the former solver.method.hybrid.Status (``status_code`` in stored
    results) are kept; new members are appended."""
    assert [(s.key, int(s)) for s in Status] == [
        ("converged", 0),
        ("max_iterations", 1),
        ("singular_jacobian", 2),
        ("diverged", 3),
        ("cancelled", 4),
        ("time_limit", 5),
        ("not_minimum", 6),
        ("paramopt_only", 7),
        ("too_coarse", 8),
        ("unbounded", 9),
        ("minimum", 10),
        ("undetermined", 11),
    ]


def test_every_stage_of_a_converged_solve_reports_from_the_one_table() -> None:
    doc = solve_spec(table1_spec(1))
    blocks = _stage_blocks(doc)
    assert [stage for stage, _ in blocks] == [
        Stage.SOLVE,
        Stage.PARAMOPT,
        Stage.SHOOTING,
        Stage.INTEGRATION,
        Stage.CERTIFICATE,
    ]
    for stage, block in blocks:
        status = Status[block.status.upper()]
        assert status in MESSAGES[stage]
        assert block.message.startswith(MESSAGES[stage][status])
    assert doc.status == "converged" and doc.status_code == 0
    assert doc.message == MESSAGES[Stage.SOLVE][Status.CONVERGED]
    assert doc.stages.integration.status == "converged"
    assert "rad" in doc.stages.integration.message  # the error reached, after the table's words
    assert doc.certificate.status == doc.certificate.verdict == "minimum"
    again = ResultDocument.model_validate(doc.to_json())
    assert again.stages.integration.message == doc.stages.integration.message


def test_paramopt_iteration_limit_is_its_own_status() -> None:
    """Formerly ``status`` held SciPy's text; now the status, the text in ``message``."""
    doc = solve_spec(table1_spec(3, bfgs_max_iter=2, order_max=8, shooting=False))
    po = doc.stages.paramopt
    assert po.status == "max_iterations"
    assert po.message == message(
        Status.MAX_ITERATIONS, Stage.PARAMOPT, " (Maximum number of iterations has been exceeded.)"
    )
    assert doc.status == "paramopt_only" and doc.status_code == 7
    assert "[max_iterations]" in _summary(doc)
    assert f"parameter optimization: {po.message}" in _summary(doc)


def test_cancelled_redundancy_search_reports_its_status() -> None:
    out = resolve(redundancy_spec(), control=Control(should_stop=lambda: True))
    assert out.status is Status.CANCELLED
    doc = redundancy_document(out)
    assert doc.redundancy.status == "cancelled"
    assert doc.redundancy.message == MESSAGES[Stage.REDUNDANCY][Status.CANCELLED]
    assert doc.status == "cancelled"


@pytest.mark.parametrize(
    ("written", "status"),
    [
        ("converged", "converged"),
        ("iteration limit", "max_iterations"),  # the damped Newton's words
        ("Maximum number of iterations has been exceeded.", "max_iterations"),  # SciPy's
        ("Desired error not necessarily achieved due to precision loss.", "diverged"),
        ("no descent step (Hessian damping exhausted)", "diverged"),
        ("the cost is unbounded below at order 4: ...", "unbounded"),
        ("time_limit", "time_limit"),
    ],
)
def test_stored_paramopt_status_of_earlier_documents_is_read(written: str, status: str) -> None:
    block = ParamOptStage.model_validate(
        {"cost": 1.0, "emax": 0.1, "order": 4, "iterations": 9, "seconds": 0.1, "status": written}
    )
    assert block.status == status
    assert block.message == ("" if written == status else written)


def test_a_status_a_stage_does_not_report_is_refused() -> None:
    figures = {
        "cost": 1.0,
        "emax": 0.1,
        "defect": 0.0,
        "boundary_residual": 0.0,
        "iterations": 1,
        "seconds": 0.1,
        "residual_history": [],
    }
    assert ShootingStage.model_validate({**figures, "status": "diverged"}).status == "diverged"
    assert ShootingStage.model_validate({**figures, "status": 2}).status == "singular_jacobian"
    for bad in ("unbounded", "bogus"):
        with pytest.raises(pydantic.ValidationError):
            ShootingStage.model_validate({**figures, "status": bad})
    with pytest.raises(ValueError, match="does not report"):
        status_of("minimum", Stage.SOLVE)


def test_a_stored_certificate_without_status_reads_its_verdict() -> None:
    cert = Certificate.model_validate(
        {
            "verdict": "undetermined",
            "legendre": {"holds": True, "min_eigenvalue": 0.1},
            "conjugate_point": {"found": False},
            "hessian": {"min_eigenvalue": None, "order": None},
            "message": "undetermined: the end t = T is a conjugate point",
        }
    )
    assert cert.status == "undetermined"
