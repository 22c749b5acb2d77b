"""Browser tests of what a new user meets first and of the dashboard built from
GET /v1/catalog: Playwright driving headless Debian Chromium."""

from __future__ import annotations

import gzip
import importlib.metadata
import re
import uuid
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.api.web import plotly_js_path
from service.core.config import ROOT
from tests.web.conftest import WEB_FAST_SPEC, LiveServer
from tests.web.test_dashboard import traces, unique, wait_plot

WEB = ROOT / "web"


@pytest.fixture(scope="module")
def fast_jobs(live_server: LiveServer) -> list[dict[str, Any]]:
    """Three succeeded fast jobs (two share a signature)."""
    bent = {**WEB_FAST_SPEC["boundary"], "end": {"q": [1.8, 1.2]}}
    specs = [
        unique(WEB_FAST_SPEC, label="first-hour"),
        unique(WEB_FAST_SPEC, label="first-hour", boundary=bent),
        unique(WEB_FAST_SPEC, label="first-hour", cost={"type": "msd", "m": 2}),
    ]
    jobs = [live_server.wait(live_server.submit(s)["id"]) for s in specs]
    assert all(j["state"] == "succeeded" for j in jobs), jobs
    return jobs


def catalog(live_server: LiveServer) -> dict[str, Any]:
    response = live_server.client.get("/v1/catalog")
    assert response.status_code == 200, response.text
    return response.json()


# ------------------------------------------------------------------ catalog-driven forms --


def test_the_catalog_has_the_keys_the_dashboard_reads(live_server: LiveServer) -> None:
    """The contract of GET /v1/catalog the dashboard is built on (keys extended, never renamed)."""
    contract = catalog(live_server)
    assert set(contract) >= {"models", "costs", "bases", "limits"}
    for model in contract["models"]:
        assert set(model) >= {
            "type",
            "title",
            "coordinates",
            "coordinate_units",
            "hand",
            "parameters",
            "costs",
            "boundary",
        }
        assert len(model["coordinates"]) == len(model["coordinate_units"])
    for cost in contract["costs"]:
        assert set(cost) >= {"type", "title", "models", "parameters"}


def test_the_form_is_built_from_the_catalog(page: Any, live_server: LiveServer) -> None:
    cat = catalog(live_server)
    page.goto("/#/submit")
    page.wait_for_selector("button[data-example]")
    options = page.eval_on_selector_all("[name='model.type'] option", "os => os.map(o => o.value)")
    assert options == [m["type"] for m in cat["models"]]
    costs = page.eval_on_selector_all("[name='cost.type'] option", "os => os.map(o => o.value)")
    assert costs == [c["type"] for c in cat["costs"]]
    for model in cat["models"]:
        page.select_option("[name='model.type']", model["type"])
        page.wait_for_function(
            "t => document.querySelector('[name=\"cost.type\"]').value !== '' "
            "&& document.querySelector('#model-fields [name]') !== null",
            arg=model["type"],
        )
        names = page.eval_on_selector_all("#model-fields [name]", "xs => xs.map(x => x.name)")
        assert names == [f"model.{p['name']}" for p in model["parameters"]], model["type"]
        for p in model["parameters"]:
            label = page.inner_text(
                f"#model-fields .field[data-field='model.{p['name']}'] label span"
            )
            assert label == (f"{p['name']} ({p['unit']})" if p["unit"] else p["name"])
        enabled = page.eval_on_selector_all(
            "[name='cost.type'] option:not([disabled])", "os => os.map(o => o.value)"
        )
        assert enabled == model["costs"], model["type"]
        assert page.input_value("[name='cost.type']") == model["costs"][0]
        boundary = page.eval_on_selector_all(
            "[name='boundary.type'] option", "os => os.map(o => o.value)"
        )
        assert boundary == model["boundary"]
        # Endpoints have one value per coordinate of the model.
        start = page.input_value("[name='boundary.start']")
        assert len(start.split(",")) == len(model["coordinates"]), (model["type"], start)
    cost = next(c for c in cat["costs"] if c["type"] == "mctc")
    page.select_option("[name='model.type']", "planar2")
    page.select_option("[name='cost.type']", "mctc")
    names = page.eval_on_selector_all("#cost-fields [name]", "xs => xs.map(x => x.name)")
    assert names == [f"cost.{p['name']}" for p in cost["parameters"]]
    plane = next(p for p in cost["parameters"] if p["name"] == "plane")
    values = page.eval_on_selector_all("[name='cost.plane'] option", "os => os.map(o => o.value)")
    assert values == ["", *plane["choices"]]  # "" = the default, left out of the spec
    hint = page.inner_text("#endpoint-hint")
    assert "θ₁, θ₂" in hint and "x, y" in hint


def test_no_model_or_cost_tables_in_the_dashboard(live_server: LiveServer) -> None:
    """Neither cost nor model names appear in web/ (the arm is drawn from the result's
    analysis.arm, whatever the model)."""
    cat = catalog(live_server)
    sources = {
        p.name: p.read_text() for p in [WEB / "index.html", *sorted((WEB / "js").glob("*.js"))]
    }
    for cost in cat["costs"]:
        hits = [name for name, text in sources.items() if re.search(rf"\b{cost['type']}\b", text)]
        assert not hits, f"cost {cost['type']!r} named in {hits}"
    for model in cat["models"]:
        hits = [
            name
            for name, text in sources.items()
            if re.search(rf"[\"'`]{model['type']}[\"'`]", text)
        ]
        assert not hits, f"model {model['type']!r} named in {hits}"


def test_solve_again_applies_to_one_submission(page: Any, live_server: LiveServer) -> None:
    page.goto("/#/submit")
    page.wait_for_selector("button[data-example='msd-m1'].chip")
    page.click("button[data-example='msd-m1']")
    page.fill("[name='solver.order_max']", "6")
    page.fill("[name='solver.intervals']", "20")
    page.fill("[name='label']", f"fresh once {uuid.uuid4().hex[:6]}")
    page.check("[name='fresh']")
    page.click("#submit-form")
    page.wait_for_url(re.compile(r"#/job/[0-9a-f-]+$"))
    job = live_server.client.get(f"/v1/jobs/{page.url.rsplit('/', 1)[1]}").json()
    assert job["spec"].get("fresh") is True or job.get("fresh") is True
    page.click("nav a[data-nav='submit']")
    page.wait_for_selector("#view-submit:not([hidden])")
    assert not page.is_checked("[name='fresh']")


# --------------------------------------------------------------------------- job view --


def test_job_view_labels_ticks_and_titles(
    page: Any, live_server: LiveServer, fast_jobs: list[dict[str, Any]]
) -> None:
    job = fast_jobs[0]
    page.goto(f"/#/job/{job['id']}")
    wait_plot(page, "plot-joints", count=6)
    wait_plot(page, "plot-residual-history")
    titles = page.evaluate(
        "() => document.getElementById('plot-joints')._fullLayout.yaxis.title.text"
    )
    assert titles == "q (rad)"
    # Residual ticks: one per decade, written 1e−5 (never "1, 5, 2, 0.1, 5").
    ticks = page.eval_on_selector_all(
        "#plot-residual-history .ytick text", "ts => ts.map(t => t.textContent)"
    )
    assert ticks and all(re.fullmatch(r"1e[+−-]?\d+", t) for t in ticks), ticks
    exponents = [int(t[2:].replace("−", "-")) for t in ticks]
    steps = {b - a for a, b in zip(exponents, exponents[1:], strict=False)}
    assert len(steps) == 1 and steps.pop() >= 1 and len(ticks) <= 8, f"whole, even decades: {ticks}"
    assert page.is_hidden("#job-warning")
    _assert_titles_not_clipped(page)


def _assert_titles_not_clipped(page: Any) -> None:
    """Every axis and plot title lies inside its plot's box."""
    clipped = page.evaluate("""() => {
      const out = [];
      for (const plot of document.querySelectorAll('.plot')) {
        if (plot.offsetParent === null) continue;
        const box = plot.getBoundingClientRect();
        for (const t of plot.querySelectorAll('.xtitle, .ytitle, .gtitle, [class*="xtitle"], [class*="ytitle"]')) {
          const r = t.getBoundingClientRect();
          if (!r.width) continue;
          if (r.left < box.left - 1 || r.right > box.right + 1 || r.top < box.top - 1 || r.bottom > box.bottom + 1)
            out.push(`${plot.id}: ${t.textContent}`);
        }
      }
      return out;
    }""")
    assert not clipped, f"clipped titles: {clipped}"


def test_a_failed_job_warns_over_its_plots(
    page: Any, live_server: LiveServer, fast_jobs: list[dict[str, Any]]
) -> None:
    """The same result, as the API would show it for a job that failed after writing it."""
    job = fast_jobs[0]
    error = "multiple shooting did not converge (defect 3.1e-02 after 40 iterations)"

    def as_failed(route: Any) -> None:
        body = route.fetch().json()
        route.fulfill(json={**body, "state": "failed", "error": error})

    page.route(f"**/v1/jobs/{job['id']}", as_failed)
    page.goto(f"/#/job/{job['id']}")
    wait_plot(page, "plot-joints", count=6)
    warning = page.locator("#job-warning")
    warning.wait_for()
    assert warning.inner_text() == (
        f"This job failed: {error}. The plots show the solver's last iterate, "
        "not an optimal movement."
    )


def test_fourier_coefficients_are_a_k_and_b_k_by_harmonic(
    page: Any, live_server: LiveServer
) -> None:
    spec = live_server.client.get("/v1/examples/ellipse-eps0.5").json()
    job = live_server.wait(
        live_server.submit(
            unique({**spec, "solver": {**spec["solver"], "order_max": 6, "intervals": 20}})
        )["id"]
    )
    result = live_server.client.get(f"/v1/jobs/{job['id']}/result").json()
    values = result["coefficients"]["values"][0]
    page.goto(f"/#/job/{job['id']}")
    wait_plot(page, "plot-coefficients", ".barlayer .trace", count=2)
    assert traces(page, "plot-coefficients") == ["φ: a_k", "φ: b_k"]
    data = page.evaluate(
        "() => document.getElementById('plot-coefficients').data.map(t => [t.x, t.y])"
    )
    n = len(values) // 2
    assert data[0] == [list(range(1, n + 1)), values[0::2]]
    assert data[1] == [list(range(1, n + 1)), values[1::2]]
    assert (
        page.evaluate(
            "() => document.getElementById('plot-coefficients')._fullLayout.yaxis.title.text"
        )
        == "a_k, b_k"
    )


def test_arm4_3d_axes_carry_units(page: Any, live_server: LiveServer) -> None:
    spec = live_server.client.get("/v1/examples/geodesic-1-2").json()
    job = live_server.wait(
        live_server.submit(
            unique({**spec, "solver": {**spec["solver"], "order_max": 4, "intervals": 20}})
        )["id"]
    )
    page.goto(f"/#/job/{job['id']}")
    page.wait_for_selector("#plot-hand .gl-container, #plot-hand .main-svg")
    page.wait_for_function(
        "() => document.getElementById('plot-hand')._fullLayout.scene !== undefined"
    )
    axes = page.evaluate(
        "() => ['xaxis', 'yaxis', 'zaxis'].map(a => "
        "document.getElementById('plot-hand')._fullLayout.scene[a].title.text)"
    )
    assert axes == ["x (m)", "y (m)", "z (m)"]
    names = page.evaluate(
        "() => document.getElementById('plot-joints').data.slice(0, 4).map(t => t.name)"
    )
    assert names == ["q: θ", "q: η", "q: ζ", "q: φ"]


# ---------------------------------------------------------------------------- compare --


def test_compare_count_picker_and_hand_path_message(
    page: Any, live_server: LiveServer, fast_jobs: list[dict[str, Any]]
) -> None:
    ids = [j["id"] for j in fast_jobs]
    page.goto(f"/#/compare?ids={ids[2]},{ids[0]}")
    page.wait_for_selector(f"#compare-picker input[data-id='{ids[0]}']")
    picked = page.eval_on_selector_all(
        "#compare-picker label.pick", "ls => ls.map(l => l.dataset.id)"
    )
    assert picked[:2] == [ids[2], ids[0]], "the compared jobs come first, in their order"
    labels = page.eval_on_selector_all(
        "#compare-picker label.pick", "ls => ls.map(l => l.textContent)"
    )
    assert len(set(labels)) == len(labels), "labels tell jobs apart (short id and date)"
    assert page.inner_text("#compare-count") == "2 selected"
    height = page.evaluate(
        "() => document.getElementById('compare-picker').getBoundingClientRect().height"
    )
    assert height > 200 or len(picked) < 8, f"a {height} px picker for {len(picked)} jobs"
    page.fill("#compare-filter", ids[1][:8])
    shown = page.eval_on_selector_all(
        "#compare-picker label.pick:not([hidden])", "ls => ls.map(l => l.dataset.id)"
    )
    assert set(shown) == {ids[0], ids[1], ids[2]}, "the filter keeps the ticked jobs and the match"

    # The jobs list counts only what is ticked there.
    page.click("nav a[data-nav='jobs']")
    for job_id in ids[:2]:
        page.check(f"tr[data-id='{job_id}'] input[type=checkbox]")
    assert page.inner_text("#compare-selected") == "Compare selected (2)"

    message = page.evaluate("""async () => {
      const { handPathDistance } = await import('/js/compare.js');
      const r = (abscissa, order) => ({ analysis: { hand_path: { abscissa, order, coefficients: [] } } });
      return [handPathDistance(r('x', 10), r('y', 10)).why, handPathDistance(r('x', 10), r('x', 8)).why];
    }""")
    assert message[0] == (
        "not comparable: A's hand path is expanded as a function of x, B's of y "
        "(eq. 73 needs the same abscissa; it follows the larger hand displacement)"
    )
    assert (
        message[1]
        == "not comparable: the hand paths are expanded to different orders (A N=10, B N=8)"
    )


# ------------------------------------------------------------------ assets and layout --


def test_plotly_is_pinned_compressed_and_cached(page: Any, live_server: LiveServer) -> None:
    assert importlib.metadata.version("plotly").split(".")[0] == "7"
    raw = plotly_js_path().read_bytes()
    header = re.search(rb"plotly\.js v(\d+)\.(\d+)\.(\d+)", raw[:300])
    assert header and header.group(1) == b"4", "plotly 7 ships plotly.js 4"
    page.goto("/")
    page.wait_for_selector("body[data-ready='1']")
    served = page.evaluate("() => Plotly.version")
    assert served == ".".join(g.decode() for g in header.groups())

    with httpx.Client(base_url=live_server.url, timeout=30) as client:
        response = client.get("/static/plotly.min.js", headers={"Accept-Encoding": "gzip"})
        assert response.headers["content-encoding"] == "gzip"
        wire = int(response.headers["content-length"])
        assert wire < 0.4 * len(raw), (wire, len(raw))
        assert response.content == raw  # httpx decompresses
        assert gzip.decompress(gzip.compress(raw)) == raw
        assert "max-age=86400" in response.headers["cache-control"]
        etag = response.headers["etag"]
        assert etag == f'"plotly.js-{served}"'
        assert (
            client.get("/static/plotly.min.js", headers={"If-None-Match": etag}).status_code == 304
        )
        plain = client.get("/static/plotly.min.js", headers={"Accept-Encoding": "identity"})
        assert "content-encoding" not in plain.headers and plain.content == raw


def test_favicon_and_no_404_on_load(page: Any, live_server: LiveServer) -> None:
    missing: list[str] = []
    page.on("response", lambda r: missing.append(r.url) if r.status >= 400 else None)
    page.goto("/")
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_load_state("networkidle")
    assert not missing, missing
    icon = live_server.client.get("/favicon.svg")
    assert icon.status_code == 200 and icon.headers["content-type"].startswith("image/svg+xml")
    assert page.get_attribute("link[rel=icon]", "href") == "favicon.svg"


@pytest.mark.parametrize("route", ["#/", "#/submit", "#/job/{id}", "#/compare?ids={id},{id2}"])
def test_a_420_px_screen_has_no_horizontal_overflow(
    browser: Any, live_server: LiveServer, fast_jobs: list[dict[str, Any]], route: str
) -> None:
    context = browser.new_context(viewport={"width": 420, "height": 900}, base_url=live_server.url)
    page = context.new_page()
    try:
        page.goto("/" + route.format(id=fast_jobs[0]["id"], id2=fast_jobs[1]["id"]))
        page.wait_for_selector("body[data-ready='1']")
        if "job" in route:
            wait_plot(page, "plot-joints", count=6)
        if "compare" in route:
            wait_plot(page, "plot-compare-hand", count=2)
        page.wait_for_load_state("networkidle")
        width = page.evaluate("() => document.documentElement.scrollWidth")
        assert width <= 420, f"{route}: the page is {width} px wide"
        if "job" in route:
            _assert_titles_not_clipped(page)
    finally:
        context.close()


# ------------------------------------------------------------------------- API docs --


@pytest.mark.parametrize(
    ("path", "selector"),
    [("/docs", ".swagger-ui .info .title"), ("/redoc", "redoc h1, .api-info h1")],
)
def test_api_docs_render_offline(page: Any, offline: list[str], path: str, selector: str) -> None:
    page.goto(path)
    title = page.locator(selector).first
    title.wait_for(timeout=30_000)
    assert "armopt" in title.inner_text()
    assert not offline, f"requests left the server: {offline}"


def test_docs_assets_come_from_the_python_package(live_server: LiveServer) -> None:
    import fastapi_offline

    html = live_server.client.get("/docs").text
    assert "/static/docs/swagger-ui-bundle.js" in html and "cdn" not in html.lower()
    assert "/static/docs/redoc.standalone.js" in live_server.client.get("/redoc").text
    bundle = live_server.client.get("/static/docs/swagger-ui-bundle.js")
    shipped = Path(fastapi_offline.__file__).parent / "static" / "swagger-ui-bundle.js"
    assert bundle.status_code == 200 and bundle.content == shipped.read_bytes()
    assert live_server.client.get("/static/docs/nope.js").status_code == 404
