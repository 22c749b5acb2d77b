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
    response = live_server.client.post(
        "/v1/fits",
        json={
            "label": label,
            "model": task("msd-m3")["model"],
            "method": "residual",
            "samples": {"t": t.tolist(), "values": q.tolist()},
            "terms": [{"cost": HAND_JERK}, {"cost": JOINT_JERK}],
        },
    )
    assert response.status_code == 202, response.text
    fit_id = response.json()["id"]
    deadline = time.monotonic() + 300
    while (fit := live_server.client.get(f"/v1/fits/{fit_id}").json())["state"] not in (
        "succeeded",
        "failed",
        "cancelled",
    ):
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
        "measured q1",
        "predicted q1",
        "measured q2",
        "predicted q2",
    ]
    wait_plot(page, "plot-fit-hand", count=2)
    wait_plot(page, "plot-fit-speed", count=2)
    summary = page.inner_text("#fit-summary")
    assert "d_AB" in summary and "hand" in summary
    # the verdict first, the title not "Fit fit ..."
    assert summary.splitlines()[0].startswith("verdict explained")
    assert page.inner_text("#fit-title") == f"Fit {label}"


def test_fit_view_of_an_arm4_recording_draws_the_arm_in_3d(
    page: Any, live_server: LiveServer
) -> None:
    """A markers CSV (mm) uploaded with model arm4, fitted with two joint-space terms: the
    hand plot is 3-D (measured markers, predicted path, the arm at start, middle and end)
    with its axes in metres."""
    import numpy as np

    from solver.formulation.models import arm4

    t = np.linspace(0.0, 1.0, 101)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    q0, q1 = np.array([0.9, -0.4, 0.5, 1.5]), np.array([1.8, 0.2, 0.1, 0.7])
    q = q0[:, None] + np.outer(q1 - q0, s)
    shoulder = np.array([[100.0], [200.0], [1400.0]])
    elbow = shoulder + 1e3 * arm4.elbow_position(q)
    hand = shoulder + 1e3 * arm4.forward_kinematics(q)
    lines = ["t,shoulder_x,shoulder_y,shoulder_z,elbow_x,elbow_y,elbow_z,hand_x,hand_y,hand_z"]
    for j in range(t.size):
        row = [t[j], *shoulder[:, 0], *elbow[:, j], *hand[:, j]]
        lines.append(",".join(f"{v:.6f}" for v in row))
    response = live_server.client.post(
        "/v1/movements:upload",
        content="\n".join(lines).encode(),
        params={
            "model": "arm4",
            "length_unit": "mm",
            "m": 3,
            "label": f"arm4-{uuid.uuid4().hex[:6]}",
        },
        headers={"content-type": "text/csv"},
    )
    assert response.status_code == 201, response.text
    (movement,) = response.json()["items"]
    assert movement["details"]["lengths_from_markers"] == pytest.approx([0.30, 0.32], abs=1e-6)
    terms = [
        {
            "cost": {
                "type": "expression",
                "m": 3,
                "lagrangian": "d3q1**2 + d3q2**2 + d3q3**2 + d3q4**2",
            }
        },
        {
            "cost": {
                "type": "expression",
                "m": 3,
                "lagrangian": "d3q1**2 + 2*d3q2**2 + d3q3**2 + d3q4**2",
            }
        },
    ]
    started = live_server.client.post(
        "/v1/fits", json={"movement_id": movement["id"], "terms": terms, "method": "residual"}
    )
    assert started.status_code == 202, started.text
    fit_id = started.json()["id"]
    deadline = time.monotonic() + 900
    # the worker compiles the arm4 terms (a minute or more on a loaded machine): long polls
    while (fit := live_server.client.get(f"/v1/fits/{fit_id}", timeout=300).json())[
        "state"
    ] not in ("succeeded", "failed", "cancelled"):
        assert time.monotonic() < deadline, fit
        time.sleep(0.5)
    assert fit["state"] == "succeeded", fit

    page.goto(f"/#/fit/{fit_id}")
    page.wait_for_selector("#fit-results:not([hidden])")
    page.wait_for_function(
        "() => (document.getElementById('plot-fit-hand').data || []).length === 5"
    )
    assert traces(page, "plot-fit-hand") == [
        "measured",
        "predicted",
        "arm at start",
        "arm at middle",
        "arm at end",
    ]
    kinds = page.evaluate("() => document.getElementById('plot-fit-hand').data.map(d => d.type)")
    assert kinds == ["scatter3d"] * 5
    scene = page.evaluate("() => document.getElementById('plot-fit-hand').layout.scene")
    assert [scene[a]["title"]["text"] for a in ("xaxis", "yaxis", "zaxis")] == [
        "x (m)",
        "y (m)",
        "z (m)",
    ]
    # the measured hand is the marker's, relative to the shoulder: (x, y, z) of eqs 104-106
    first = page.evaluate(
        "() => { const d = document.getElementById('plot-fit-hand').data[0];"
        " return [d.x[0], d.y[0], d.z[0]]; }"
    )
    assert first == pytest.approx((hand[:, 0] - shoulder[:, 0]) / 1e3, abs=1e-6)
    wait_plot(page, "plot-fit-speed", count=2)
