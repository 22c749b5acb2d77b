"""The dashboard's "fit cost mixture" action of a stored measured movement (candidate
terms chosen in forms built from GET /v1/catalog, the fit submitted with the movement's id,
the fit view opened and linked back to the movement, the movement's fits listed; a refused
fit says which term is wrong."""

from __future__ import annotations

import re
import uuid
from typing import Any

import pytest

from tests.fit_subjects import HAND_JERK, JOINT_JERK, subject, task
from tests.web.conftest import LiveServer
from tests.web.test_dashboard import traces, wait_plot


def _set_term(page: Any, k: int, cost: dict[str, Any]) -> None:
    row = page.locator("#movement-fit-terms .fit-term").nth(k)
    row.locator("select[name=type]").select_option(cost["type"])
    for name, value in cost.items():
        if name != "type":
            row.locator(f".term-params [name={name}]").fill(str(value))


def test_fit_cost_mixture_from_a_stored_movement(page: Any, live_server: LiveServer) -> None:
    t, q = subject("msd-m3", [(0.8, HAND_JERK), (0.2, JOINT_JERK)], noise=0.003)
    label = f"measured-{uuid.uuid4().hex[:6]}"
    response = live_server.client.post(
        "/v1/movements",
        json={
            "label": label,
            "model": task("msd-m3")["model"],
            "trajectory": {"t": t.tolist(), "values": q.tolist(), "m": 3},
        },
    )
    assert response.status_code == 201, response.text
    movement_id = response.json()["id"]

    page.goto(f"/#/movement/{movement_id}")
    page.wait_for_selector("#movement-fit-terms .fit-term")
    assert page.locator("#movement-fit-terms .fit-term").count() == 2
    # every cost the model offers (but the term-built sum), from the catalog
    catalog = live_server.client.get("/v1/catalog").json()
    offered = next(m for m in catalog["models"] if m["type"] == "planar2")["costs"]
    options = page.eval_on_selector_all(
        "#movement-fit-terms .fit-term:first-child select[name=type] option",
        "xs => xs.map(x => x.value)",
    )
    assert options == [
        c["type"] for c in catalog["costs"] if c["type"] in offered and c["type"] != "sum"
    ]
    assert page.is_disabled("#movement-fit-terms .fit-term:first-child .term-remove")  # 2 at least
    page.click("#movement-fit-add")
    assert page.locator("#movement-fit-terms .fit-term").count() == 3
    page.click("#movement-fit-terms .fit-term:nth-child(3) .term-remove")
    _set_term(page, 0, HAND_JERK)
    _set_term(page, 1, {**JOINT_JERK, "lagrangian": "zz"})  # refused: names the term
    page.select_option("#movement-fit-method", "residual")
    page.click("#movement-fit-go")
    page.wait_for_selector("#movement-fit-terms .fit-term.invalid")
    assert "lagrangian" in page.inner_text("#movement-fit-error")
    assert page.get_attribute("#movement-fit-terms .fit-term.invalid", "data-field") == "terms[1]"

    _set_term(page, 1, JOINT_JERK)
    page.click("#movement-fit-go")
    page.wait_for_url(re.compile(r"#/fit/[0-9a-f-]+$"))
    fit_id = page.url.rsplit("/", 1)[1]
    page.wait_for_selector("#fit-results:not([hidden])", timeout=300_000)
    fit = live_server.client.get(f"/v1/fits/{fit_id}").json()
    assert fit["state"] == "succeeded" and fit["movement_id"] == movement_id
    assert fit["terms"] == [{"cost": HAND_JERK}, {"cost": JOINT_JERK}]
    assert fit["result"]["raw_weights"] == pytest.approx([0.8, 0.2], abs=0.05)
    wait_plot(page, "plot-fit-weights")
    assert traces(page, "plot-fit-weights") == ["raw weight", "share of effort"]

    page.click("#fit-movement-link")  # back to the movement, which lists its fit
    page.wait_for_url(f"**/#/movement/{movement_id}")
    page.wait_for_selector(f"#movement-fits li[data-fit='{fit_id}'] a")
    page.click(f"#movement-fits li[data-fit='{fit_id}'] a")
    page.wait_for_url(f"**/#/fit/{fit_id}")
    page.goto("/")  # and the jobs list reaches the fits, with their movement
    page.click("#jobs-fits-link")
    page.wait_for_selector(f"#fits-table tr[data-id='{fit_id}'] a[href='#/movement/{movement_id}']")
