"""Browser tests of the cost builder: an expression Lagrangian or a weighted sum of terms in
the submit form, the 422 shown next to the field (a term's own field inside a sum), and the
terms' values in the job view."""

from __future__ import annotations

import math
import re
import uuid
from typing import Any

from tests.web.conftest import DOCS, LiveServer


def _fast(page: Any) -> None:
    page.fill("[name='label']", f"cost builder {uuid.uuid4().hex[:6]}")
    page.fill("[name='solver.order_max']", "6")
    page.fill("[name='solver.intervals']", "20")


def test_expression_on_a_free_model_through_the_form(page: Any, live_server: LiveServer) -> None:
    page.goto("/#/submit")
    page.select_option("[name='model.type']", "free")
    assert page.input_value("[name='cost.type']") == "expression"
    assert page.is_visible("[name='model.coordinates']") and page.is_hidden("[name='model.l1']")
    page.fill("[name='cost.lagrangian']", "dq1**2 + x")
    page.fill("[name='cost.m']", "1")
    page.click("#submit-form")
    error = page.locator(".field[data-field='cost.lagrangian'] .field-error")
    error.wait_for()
    assert "unknown name" in error.inner_text() and "'x' at position 10" in error.inner_text()
    assert "#/submit" in page.url

    page.fill("[name='cost.lagrangian']", "dq1**2 - 25*q1**2")
    page.fill("[name='duration']", "0.5")
    page.fill("[name='boundary.end']", "1")  # the form starts a model without examples at 0 -> 0
    _fast(page)
    page.click("#submit-form")
    page.wait_for_url(re.compile(r"#/job/[0-9a-f-]+$"))
    job_id = page.url.rsplit("/", 1)[1]
    spec = live_server.client.get(f"/v1/jobs/{job_id}").json()["spec"]
    assert (spec["model"]["type"], spec["model"]["coordinates"]) == ("free", 1)
    assert spec["cost"] == {
        "type": "expression",
        "lagrangian": "dq1**2 - 25*q1**2",
        "m": 1,
        "plane": "horizontal",
        "viscosity": None,
        "g": 9.81,
    }
    page.wait_for_selector("#job-state.state-succeeded", timeout=120_000)
    result = live_server.client.get(f"/v1/jobs/{job_id}/result").json()
    assert math.isclose(result["cost"], 5 / math.tan(2.5), rel_tol=1e-9)
    assert "free / expression" in page.inner_text("#job-summary")
    assert page.is_hidden("#job-terms")


def test_weighted_sum_through_the_form_shows_its_terms(page: Any, live_server: LiveServer) -> None:
    page.goto("/#/submit")
    page.select_option("[name='cost.type']", "sum")
    rows = page.locator("#cost-terms .term")
    assert rows.count() == 2  # msd(3) + 0.2 angle jerk to start from
    rows.nth(0).locator("[name='weight']").fill("-1")
    rows.nth(1).locator("[name='lagrangian']").fill("d3q1**2 + q1.real")
    page.click("#submit-form")
    weight = page.locator(".field[data-field='cost.terms[0].weight'] .field-error")
    weight.wait_for()
    assert "greater than or equal to 0" in weight.inner_text()
    lagrangian = page.locator(".field[data-field='cost.terms[1].cost.lagrangian'] .field-error")
    assert "attribute access is not allowed '.real' at position 13" in lagrangian.inner_text()

    rows.nth(0).locator("[name='weight']").fill("1")
    rows.nth(0).locator("[name='m']").fill("1")
    rows.nth(1).locator("[name='lagrangian']").fill("dq1**2 + dq2**2")
    rows.nth(1).locator("[name='m']").fill("1")
    page.click("#add-term")
    assert rows.count() == 3
    rows.nth(2).locator("[name='type']").select_option("geodesic")
    assert rows.nth(2).locator("[name='lagrangian']").is_hidden()
    rows.nth(2).locator("[name='weight']").fill("0")
    _fast(page)
    DOCS.mkdir(exist_ok=True)
    page.screenshot(path=str(DOCS / "dashboard-cost-builder.png"), full_page=True)
    page.click("#submit-form")
    page.wait_for_url(re.compile(r"#/job/[0-9a-f-]+$"))
    job_id = page.url.rsplit("/", 1)[1]
    spec = live_server.client.get(f"/v1/jobs/{job_id}").json()["spec"]
    terms = spec["cost"]["terms"]
    assert [(t["weight"], t["cost"]["type"]) for t in terms] == [
        (1, "msd"),
        (0.2, "expression"),
        (0, "geodesic"),
    ]
    assert terms[0]["cost"]["m"] == 1 and terms[1]["cost"]["m"] == 1
    assert terms[1]["cost"]["lagrangian"] == "dq1**2 + dq2**2"
    page.wait_for_selector("#job-state.state-succeeded", timeout=120_000)
    page.wait_for_selector("#job-terms table.terms")
    table = page.inner_text("#job-terms")
    assert "msd, m = 1" in table and "F = dq1**2 + dq2**2" in table and "geodesic" in table
    terms = live_server.client.get(f"/v1/jobs/{job_id}/result").json()["analysis"]["terms"]
    assert page.locator("#job-terms tr").count() == 1 + len(terms) == 4
    page.screenshot(path=str(DOCS / "dashboard-cost-terms.png"), full_page=True)
