"""Browser tests of the dashboard (web/): Playwright driving headless Debian Chromium against a
live API with a real worker (fixtures in conftest.py)."""

from __future__ import annotations

import json
import math
import re
import uuid
from typing import Any

import pytest

from tests.service.conftest import SLOW_SPEC
from tests.web.conftest import WEB_FAST_SPEC, LiveServer, screenshot

TRACES = ".scatterlayer .trace"


def traces(page: Any, plot: str) -> list[str]:
    """Names of the traces Plotly drew into ``#plot`` (from the graph div's data)."""
    return page.evaluate(f"() => (document.getElementById('{plot}').data || []).map(t => t.name)")


def wait_plot(page: Any, plot: str, selector: str = TRACES, count: int | None = None) -> None:
    page.wait_for_selector(f"#{plot} .main-svg")
    if count is not None:
        page.wait_for_function(
            "([s, n]) => document.querySelectorAll(s).length === n",
            arg=[f"#{plot} {selector}", count],
        )


def load_example(page: Any, name: str) -> None:
    """Click an example chip and wait until the form holds it."""
    page.click(f"button[data-example='{name}']")
    page.wait_for_selector(f"button[data-example='{name}'].active")


def unique(spec: dict[str, Any], **changes: Any) -> dict[str, Any]:
    return {**spec, "label": f"{spec.get('label', 'job')} {uuid.uuid4().hex[:6]}", **changes}


def test_plotly_and_examples_are_served_locally(live_server: LiveServer) -> None:
    js = live_server.client.get("/static/plotly.min.js")
    assert js.status_code == 200 and "javascript" in js.headers["content-type"]
    assert len(js.content) > 1_000_000
    index = live_server.client.get("/")
    assert index.status_code == 200 and "/static/plotly.min.js" in index.text
    names = [e["name"] for e in live_server.client.get("/v1/examples").json()["items"]]
    assert "msd-m1" in names and "cloverleaf" in names and len(names) >= 29
    assert live_server.client.get("/v1/examples/msd-m1").json()["cost"] == {"type": "msd", "m": 1}
    assert live_server.client.get("/v1/examples/nope").status_code == 404


def test_submit_through_form_and_job_view(
    page: Any, offline: list[str], live_server: LiveServer
) -> None:
    page.goto("/#/submit")
    load_example(page, "msd-m1")
    assert page.input_value("[name='cost.m']") == "1"
    label = f"form msd m=1 {uuid.uuid4().hex[:6]}"
    page.fill("[name='label']", label)
    page.fill("[name='solver.order_max']", "6")
    page.fill("[name='solver.intervals']", "20")
    page.click("#submit-form")
    page.wait_for_url(re.compile(r"#/job/[0-9a-f-]+$"))
    job_id = page.url.rsplit("/", 1)[1]
    job = live_server.client.get(f"/v1/jobs/{job_id}").json()
    assert job["label"] == label
    assert (job["spec"]["solver"]["order_max"], job["spec"]["solver"]["intervals"]) == (6, 20)
    assert job["spec"]["cost"] == {"type": "msd", "m": 1}

    page.wait_for_selector("#job-state.state-succeeded, #job-state.state-failed", timeout=120_000)
    assert live_server.client.get(f"/v1/jobs/{job_id}").json()["state"] == "succeeded", (
        live_server.client.get(f"/v1/jobs/{job_id}").json()
    )
    wait_plot(page, "plot-joints", count=6)
    assert traces(page, "plot-joints") == [
        f"{d}: {c}" for d in ("q", "dq", "ddq") for c in ("θ₁", "θ₂")
    ]
    wait_plot(page, "plot-hand")
    names = traces(page, "plot-hand")
    assert names[0] == "hand path" and names[-1] == "start / end" and names.count("arm") == 5
    wait_plot(page, "plot-speed", count=1)
    wait_plot(page, "plot-coefficients", ".barlayer .trace", count=2)
    assert page.is_hidden("#card-powerlaw")  # a discrete movement has no power law
    residuals = page.inner_text("#residuals")
    assert "multiple shooting" in residuals and "E_max" in residuals and "defect" in residuals
    assert "integration error (rad)" in residuals and re.search(r"verdict\s+minimum\b", residuals)
    assert "E_max (eq. 58)" in residuals and "relative residual (node jets)" in residuals
    assert "floor" in residuals
    assert "converged" in page.inner_text("#job-summary")
    assert page.get_attribute("#job-download-json", "href") == f"/v1/jobs/{job_id}/result"
    assert page.get_attribute("#job-download-csv", "href") == f"/v1/jobs/{job_id}/trajectory.csv"
    with page.expect_download() as download:
        page.click("#job-download-csv")
    assert download.value.suggested_filename.endswith(".csv")
    screenshot(page, "dashboard-job.png")

    page.click("nav a[data-nav='jobs']")
    row = page.locator(f"tr[data-id='{job_id}']")
    row.wait_for()
    assert row.get_attribute("data-state") == "succeeded"
    assert label in row.inner_text() and "planar2" in row.inner_text()
    assert not offline, f"requests left the server: {offline}"


def test_422_is_shown_next_to_the_field(page: Any, live_server: LiveServer) -> None:
    page.goto("/#/submit")
    load_example(page, "msd-m1")
    page.fill("[name='cost.m']", "9")
    page.fill("[name='duration']", "-1")
    page.click("#submit-form")
    error = page.locator(".field[data-field='cost.m'] .field-error")
    error.wait_for()
    assert "cost.m" in error.inner_text() and "6" in error.inner_text()
    assert page.locator(".field[data-field='duration'] .field-error").is_visible()
    assert "422" in page.inner_text("#submit-errors")
    assert "#/submit" in page.url  # nothing was submitted
    screenshot(page, "dashboard-submit.png", field_errors=True)

    # A bad value in a list lands on its endpoint field.
    page.fill("[name='cost.m']", "1")
    page.fill("[name='duration']", "1")
    page.fill("[name='boundary.end']", "2.0, banana")
    page.click("#submit-form")
    page.locator(".field[data-field='boundary.end'] .field-error").wait_for()
    assert page.locator(".field.invalid").count() == 1

    # Raw JSON: an unknown field and a model/cost mismatch are listed with their field.
    page.click(".tabs [data-tab='raw']")
    page.fill(
        "#raw-spec",
        '{"model": {"type": "arm4"}, "cost": {"type": "mctc", "bogus": 1},'
        ' "boundary": {"type": "discrete", "start": {"q": [0,0,0,0]}, "end": {"q": [1,1,1,1]}}}',
    )
    page.click("#submit-raw")
    page.locator("#submit-errors li[data-for='cost.bogus']").wait_for()
    page.fill(
        "#raw-spec",
        '{"model": {"type": "arm4"}, "cost": {"type": "path_jerk"},'
        ' "boundary": {"type": "discrete", "start": {"q": [0,0,0,0]}, "end": {"q": [1,1,1,1]}}}',
    )
    page.click("#submit-raw")
    page.locator("#submit-errors li[data-for='cost']").wait_for()
    assert "not defined for model" in page.inner_text("#submit-errors")


def test_jobs_list_updates_live_and_cancel(page: Any, live_server: LiveServer) -> None:
    page.goto("/")
    page.wait_for_selector("#view-jobs:not([hidden])")
    job = live_server.submit(unique(SLOW_SPEC, label="slow", fresh=True))
    row = page.locator(f"tr[data-id='{job['id']}']")
    row.wait_for(timeout=10_000)  # appears without a reload
    page.wait_for_selector(
        f"tr[data-id='{job['id']}'][data-state='running'] progress", timeout=60_000
    )
    page.click(f"tr[data-id='{job['id']}'] a")
    page.click("#job-cancel")
    page.wait_for_selector("#job-state.state-cancelled", timeout=60_000)
    page.click("nav a[data-nav='jobs']")
    page.wait_for_selector(f"tr[data-id='{job['id']}'][data-state='cancelled']")


def _distance(a: dict[str, Any], b: dict[str, Any]) -> float:
    va = [x for row in a["coefficients"]["values"] for x in row]
    vb = [x for row in b["coefficients"]["values"] for x in row]
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(va, vb, strict=True)))


def test_compare_view(page: Any, offline: list[str], live_server: LiveServer) -> None:
    bent = {**WEB_FAST_SPEC["boundary"], "end": {"q": [1.8, 1.2]}}
    specs = [
        unique(WEB_FAST_SPEC, label="compare A"),
        unique(WEB_FAST_SPEC, label="compare B", boundary=bent),
        unique(WEB_FAST_SPEC, label="compare C", cost={"type": "msd", "m": 2}),
    ]
    ids = [live_server.submit(s)["id"] for s in specs]
    jobs = [live_server.wait(i) for i in ids]
    assert all(j["state"] == "succeeded" for j in jobs), jobs
    results = [live_server.client.get(f"/v1/jobs/{i}/result").json() for i in ids]

    # Pick A and B in the jobs list, then add C in the compare view.
    page.goto("/")
    for i in ids[:2]:
        page.check(f"tr[data-id='{i}'] input[type=checkbox]")
    page.click("#compare-selected")
    page.wait_for_url(re.compile(r"#/compare\?ids="))
    page.check(f"#compare-picker input[data-id='{ids[2]}']")
    page.wait_for_selector("#compare-distances tr[data-a] >> nth=2")

    wait_plot(page, "plot-compare-hand", count=3)
    wait_plot(page, "plot-compare-speed", count=3)
    assert traces(page, "plot-compare-hand") == [s["label"] for s in specs]

    ab = page.locator(f"#compare-distances tr[data-a='{ids[0]}'][data-b='{ids[1]}'] td.dab").first
    assert float(ab.inner_text()) == pytest.approx(_distance(results[0], results[1]), rel=1e-5)
    ac = page.inner_text(f"#compare-distances tr[data-a='{ids[0]}'][data-b='{ids[2]}']")
    assert "signatures differ" in ac and "jacobi/m1" in ac and "jacobi/m2" in ac

    page.select_option("#similar-job", ids[0])
    page.click("#similar-go")
    page.wait_for_selector("#similar-result table.similar")
    hits = page.inner_text("#similar-result table.similar")
    # the same-signature job is found; the m = 2 job (another signature) is not
    assert ids[1][:8] in hits and ids[2][:8] not in hits and ids[1] not in hits  # short ids
    link = page.locator(f"#similar-result tr[data-id='{ids[1]}'] a")
    assert link.get_attribute("href") == f"#/job/{ids[1]}" and link.inner_text() == ids[1][:8]
    assert "job_id" not in hits and "result_id" not in hits  # headings, not raw keys
    screenshot(page, "dashboard-compare.png")
    assert not offline, f"requests left the server: {offline}"


def _example(live_server: LiveServer, name: str, **solver: int) -> dict[str, Any]:
    spec = live_server.client.get(f"/v1/examples/{name}").json()
    return unique({**spec, "solver": {**spec["solver"], **solver}})


def test_rhythmic_job_shows_power_law(page: Any, live_server: LiveServer) -> None:
    job = live_server.submit(_example(live_server, "ellipse-eps0.5", order_max=6, intervals=20))
    assert live_server.wait(job["id"])["result"] is not None
    page.goto(f"/#/job/{job['id']}")
    wait_plot(page, "plot-powerlaw", count=2)
    names = traces(page, "plot-powerlaw")
    assert names[0] == "samples" and names[1].startswith("fit β = ")
    assert "β" in page.inner_text("#job-summary")
    assert traces(page, "plot-hand") == ["hand path", "start / end"]  # a path model has no arm
    wait_plot(page, "plot-joints", count=3)


def test_arm4_job_shows_arm_in_3d(page: Any, live_server: LiveServer) -> None:
    job = live_server.submit(_example(live_server, "geodesic-1-2", order_max=4, intervals=20))
    assert live_server.wait(job["id"])["result"] is not None
    page.goto(f"/#/job/{job['id']}")
    page.wait_for_selector("#plot-hand .gl-container, #plot-hand .main-svg")
    names = traces(page, "plot-hand")
    assert names[0] == "hand path" and len(names) == 6  # the path and the arm at five instants
    result = live_server.client.get(f"/v1/jobs/{job['id']}/result").json()
    elbow = page.evaluate("() => document.getElementById('plot-hand').data[1]")
    theta, eta = result["trajectory"]["q"][0][:2]
    l1 = 0.30
    expected = [
        -l1 * math.sin(eta) * math.sin(theta),
        l1 * math.cos(eta) * math.sin(theta),
        -l1 * math.cos(theta),
    ]
    assert [elbow["x"][1], elbow["y"][1], elbow["z"][1]] == pytest.approx(expected)
    assert [elbow["x"][2], elbow["y"][2], elbow["z"][2]] == pytest.approx(
        result["analysis"]["hand"][0]
    )
    wait_plot(page, "plot-joints", count=12)
    screenshot(page, "dashboard-arm4.png")


def test_every_example_round_trips_through_the_form(page: Any, live_server: LiveServer) -> None:
    """Loading a paper example into the form and building the spec gives the example back."""
    page.goto("/#/submit")
    page.wait_for_selector("button[data-example]")
    names = page.eval_on_selector_all(
        "button[data-example]", "bs => bs.map(b => b.dataset.example)"
    )
    assert len(names) >= 29
    for name in names:
        load_example(page, name)
        built = page.evaluate("() => armopt.buildSpec()")
        assert built == live_server.client.get(f"/v1/examples/{name}").json(), name
    # The raw tab shows the same spec the form would submit.
    page.click(".tabs [data-tab='raw']")
    assert json.loads(page.input_value("#raw-spec")) == built
