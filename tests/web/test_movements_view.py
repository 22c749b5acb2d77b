"""Browser test of the measured-movement view (#/movements): a CSV of a computed movement's
hand path with noise is uploaded through the page; the samples, the projection, its residual
and the nearest computed movement (the source) are shown, also for the stored movement."""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np

from tests.web.conftest import LiveServer
from tests.web.test_dashboard import traces, wait_plot


def test_upload_csv_shows_projection_residual_and_nearest(
    page: Any, live_server: LiveServer, tmp_path: Any
) -> None:
    label = f"movement source {uuid.uuid4().hex[:6]}"
    # a curved hand path (MCTC, Table 3) that no other browser test computes, so that the
    # source is the nearest movement (minimum-jerk paths are all straight: the null vector)
    spec = live_server.client.get("/v1/examples/mctc-h-T1-T4").json()
    spec = {**spec, "label": label, "fresh": True, "solver": {"order_max": 10, "intervals": 40}}
    job = live_server.wait(live_server.submit(spec)["id"])
    assert job["state"] == "succeeded"
    result = live_server.client.get(f"/v1/jobs/{job['id']}/result").json()
    t = np.asarray(result["trajectory"]["t"])
    hand = np.asarray(result["analysis"]["hand"]).T
    noisy = hand + np.random.default_rng(2).normal(scale=1e-3, size=hand.shape)
    rows = ["trial,t,x,y"] + [
        f"A,{a},{x * 1e3},{y * 1e3}" for a, x, y in zip(t, *noisy, strict=True)
    ]
    path = tmp_path / "reach.csv"
    path.write_text("\n".join(rows) + "\n")

    page.goto("/#/movements")
    page.set_input_files("#movement-upload input[type=file]", str(path))
    subject = f"web-{uuid.uuid4().hex[:6]}"
    page.fill("#movement-upload [data-param=subject]", subject)
    page.select_option("#movement-upload [data-param=length_unit]", "mm")
    page.fill("#movement-upload [data-param=order]", "10")
    page.click("#movement-upload-go")
    page.wait_for_url("**/#/movement/*")
    wait_plot(page, "plot-movement-samples", count=2)
    assert traces(page, "plot-movement-samples") == ["samples", "projection (chord frame, N=10)"]
    wait_plot(page, "plot-movement-residual", count=1)
    page.wait_for_selector("#movement-nearest table.nearest")
    first = page.locator("#movement-nearest tr[data-job]").first
    assert first.get_attribute("data-job") == job["id"]
    wait_plot(page, "plot-movement-nearest")
    names = traces(page, "plot-movement-nearest")
    assert names[0] == "measured" and names[1].startswith(label)
    assert page.locator("#movement-projections tr[data-kind=hand_chord]").count() == 1
    assert subject in page.inner_text("#movement-title")

    # the stored movement from the list, and a refused file says what it holds
    movement_id = page.url.rsplit("/", 1)[1]
    page.goto("/#/movements")
    page.click(f"#movements-table tr[data-id='{movement_id}'] a")
    page.wait_for_selector("#movement-nearest table.nearest")
    bad = tmp_path / "bad.csv"
    bad.write_text("time,wrist\n0,1\n1,2\n")
    page.set_input_files("#movement-upload input[type=file]", str(bad))
    page.click("#movement-upload-go")
    page.wait_for_selector(".upload-error")
    assert "['time', 'wrist']" in page.inner_text(".upload-error")
