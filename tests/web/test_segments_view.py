"""Browser test of segmented uploads (#/movements): the synthetic 3-D trial of four reaches
as a C3D file, uploaded with segment auto and plane auto through the form, lists its four
segments (each opens its movement), the movement shows its plane report with the
out-of-plane figure and the arm's lengths; the whole trial shows its warning next to it."""

from __future__ import annotations

import uuid
from typing import Any

import pytest

from tests import recording_subjects as subjects
from tests.web.conftest import LiveServer, screenshot
from tests.web.test_dashboard import traces, wait_plot


def _fill(page: Any, path: str, subject: str, **selects: str) -> None:
    page.goto("/#/movements")
    page.set_input_files("#movement-upload input[type=file]", path)
    page.fill("#movement-upload [data-param=subject]", subject)
    for name, value in (("hand", "RWRA"), ("shoulder", "RSHO"), ("elbow", "RELB")):
        page.fill(f"#movement-upload [data-param={name}]", value)
    page.fill("#movement-upload [data-param=order]", "6")
    for name, value in selects.items():
        if name in ("l1", "l2"):
            page.fill(f"#movement-upload [data-param={name}]", value)
        else:
            page.select_option(f"#movement-upload [data-param={name}]", value)


def test_segments_plane_report_and_warnings(
    page: Any, live_server: LiveServer, tmp_path: Any
) -> None:
    path = tmp_path / "reaches.c3d"
    path.write_bytes(subjects.to_c3d(subjects.trial(seed=0, gaps=False)))
    subject = f"seg-{uuid.uuid4().hex[:6]}"
    _fill(
        page,
        str(path),
        subject,
        segment="auto",
        plane="auto",
        model="planar2",
        ik="auto",
        l1="0.32",
    )
    page.click("#movement-upload-go")
    page.wait_for_url("**/#/movement/*")
    rows = page.locator("#movement-segments tr[data-movement]")
    rows.first.wait_for()
    assert rows.count() == 4
    windows = [rows.nth(i).locator("td").nth(2).inner_text() for i in range(4)]
    for text, (start, end) in zip(windows, subjects.trial(seed=0, gaps=False).windows, strict=True):
        low, high = (float(v) for v in text.split("–"))
        assert low == pytest.approx(start, abs=0.02) and high == pytest.approx(end, abs=0.02)
    assert "4 found" in page.inner_text("#movement-segments")

    # segment 2 opens its movement: the plane report and its figure, no warnings
    movement_id = rows.nth(2).get_attribute("data-movement")
    rows.nth(2).locator("a").click()
    page.wait_for_url(f"**/#/movement/{movement_id}")
    page.wait_for_function(
        "() => document.querySelector('#movement-title').textContent.includes('#2')"
    )
    page.wait_for_selector("#movement-plane:not([hidden])")
    table = page.inner_text("#movement-plane-table")
    assert "closest file plane xz" in table
    tilt = float(table.split("xz, ")[1].split("°")[0])
    assert tilt == pytest.approx(20.0, abs=1.0)
    assert "l1 0.32 m (given)" in table and "(measured)" in table
    assert "elbow_down (100 % of samples)" in table
    wait_plot(page, "plot-movement-plane", count=3)
    assert traces(page, "plot-movement-plane")[0] == "hand's distance from the plane (mm)"
    assert page.locator("#movement-warnings").is_hidden()
    page.wait_for_selector("#movement-siblings a[data-segment]")
    assert page.locator("#movement-siblings a[data-segment]").count() == 3
    assert page.inner_text("#movement-siblings strong").strip() == "#2"
    screenshot(page, "dashboard-segments.png")

    # the whole trial as one movement: its warning next to it, and in the stored list
    _fill(page, str(path), subject, segment="none", plane="auto")
    page.click("#movement-upload-go")
    page.wait_for_selector("#movement-warnings li[data-code=several_peaks]")
    assert "4 peaks" in page.inner_text("#movement-warnings")
    whole = page.url.rsplit("/", 1)[1]
    row = page.locator(f"#movements-table tr[data-id='{whole}']")
    assert row.locator("td.warn-codes").inner_text() == "several_peaks"
