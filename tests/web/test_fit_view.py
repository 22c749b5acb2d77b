"""The dashboard's fit view: reached from the jobs list, it draws the weights, the d_AB
landscape and the measured movement overlaid with the prediction."""

from __future__ import annotations

import time
import uuid
from typing import Any

import pytest

from tests.fit_subjects import HAND_JERK, JOINT_JERK, subject, task
from tests.web.conftest import LiveServer
from tests.web.test_dashboard import traces, wait_plot


def test_fit_view(page: Any, live_server: LiveServer) -> None:
    t, q = subject("msd-m3", [(0.8, HAND_JERK), (0.2, JOINT_JERK)], noise=0.003)
    label = f"view-{uuid.uuid4().hex[:6]}"
    response = live_server.client.post("/v1/fits", json={
        "label": label, "model": task("msd-m3")["model"], "method": "residual",
        "samples": {"t": t.tolist(), "values": q.tolist()},
        "terms": [{"cost": HAND_JERK}, {"cost": JOINT_JERK}]})
    assert response.status_code == 202, response.text
    fit_id = response.json()["id"]
    deadline = time.monotonic() + 300
    while (fit := live_server.client.get(f"/v1/fits/{fit_id}").json())["state"] not in (
            "succeeded", "failed", "cancelled"):
        assert time.monotonic() < deadline, fit
        time.sleep(0.3)
    assert fit["state"] == "succeeded", fit

    page.goto("/")
    page.click("#jobs-fits-link")
    page.wait_for_selector(f"#fits-table tr[data-id='{fit_id}']")
    # the verdict is the list's first column
    first = page.inner_text(f"#fits-table tr[data-id='{fit_id}'] td:first-child")
    assert first == "explained"
    page.click(f"#fits-table tr[data-id='{fit_id}'] a")
    page.wait_for_selector("#fit-results:not([hidden])")
    wait_plot(page, "plot-fit-weights")
    assert traces(page, "plot-fit-weights") == ["raw weight", "share of effort"]
    shown = page.evaluate("() => document.getElementById('plot-fit-weights').data[0].y")
    assert shown == pytest.approx(fit["result"]["raw_weights"])
    wait_plot(page, "plot-fit-landscape")
    assert traces(page, "plot-fit-landscape") == ["grid d_AB", "fit"]
    wait_plot(page, "plot-fit-joints", count=4)
    assert traces(page, "plot-fit-joints") == [
        "measured q1", "predicted q1", "measured q2", "predicted q2"]
    wait_plot(page, "plot-fit-hand", count=2)
    wait_plot(page, "plot-fit-speed", count=2)
    summary = page.inner_text("#fit-summary")
    assert "d_AB" in summary and "hand" in summary
    # the verdict first, the title not "Fit fit ..."
    assert summary.splitlines()[0].startswith("verdict explained")
    assert page.inner_text("#fit-title") == f"Fit {label}"
