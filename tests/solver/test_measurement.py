"""Gaps filled by a cubic spline (solver.measurement): exact on cubics, refused when long or
at an end."""

from __future__ import annotations

import numpy as np
import pytest

from solver.measurement import GapError, fill_gaps, missing_runs


def test_a_not_a_knot_spline_fills_a_cubic_exactly() -> None:
    t = np.linspace(0.0, 1.0, 101)
    values = np.stack([1 - 2 * t + 3 * t**3, 0.5 * t**2], axis=1)
    holed = values.copy()
    holed[20:25, 0] = np.nan
    holed[60:67] = np.nan
    filled, gaps = fill_gaps(t, holed, max_gap=0.08)
    np.testing.assert_allclose(filled, values, atol=1e-12)
    assert [(g.first, g.last, g.samples) for g in gaps] == [(20, 24, 5), (60, 66, 7)]
    assert gaps[1].start == pytest.approx(0.6) and gaps[1].length == pytest.approx(0.07)


def test_long_or_end_gaps_and_too_few_samples_are_refused() -> None:
    t = np.linspace(0.0, 1.0, 101)
    values = np.sin(t)[:, None].repeat(3, axis=1)
    long = values.copy()
    long[30:45] = np.nan  # 15 samples: 0.15 s
    with pytest.raises(GapError) as refused:
        fill_gaps(t, long, max_gap=0.1)
    assert refused.value.reason == "longer than max_gap = 0.1 s"
    assert refused.value.gap is not None and refused.value.gap.length == pytest.approx(0.15)
    start = values.copy()
    start[:3] = np.nan
    with pytest.raises(GapError, match="at the start"):
        fill_gaps(t, start, max_gap=0.1)
    sparse = np.full_like(values, np.nan)
    sparse[[0, 50, 100]] = 1.0
    with pytest.raises(GapError, match="only 3 samples present"):
        fill_gaps(t, sparse, max_gap=1.0)
    assert missing_runs(t, values) == []
