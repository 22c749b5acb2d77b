"""Gaps in sampled coordinates filled by a cubic spline.

A gap is a run of samples in which any coordinate is NaN. Its length is its missing samples
times the median step of the times. A gap no longer than ``max_gap`` with samples on both
sides is filled by the not-a-knot cubic spline through all the samples present (one spline
per coordinate); a longer gap, one at an end (nothing to fill it from on that side), or
fewer than four samples present, raises :class:`GapError` naming the gap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ["Gap", "GapError", "missing_runs", "fill_gaps"]


@dataclass(frozen=True)
class Gap:
    """A run of missing samples: indices ``first..last`` (inclusive), times, length in s."""

    first: int
    last: int
    start: float
    end: float
    length: float

    @property
    def samples(self) -> int:
        """Missing samples in the run."""
        return self.last - self.first + 1


class GapError(ValueError):
    """A gap that cannot be filled; ``gap`` is it (None: too few samples) and ``reason`` why."""

    def __init__(self, gap: Gap | None, reason: str) -> None:
        super().__init__(reason)
        self.gap = gap
        self.reason = reason


def missing_runs(t: np.ndarray, values: np.ndarray) -> list[Gap]:
    """The gaps of ``values`` (shape (K, d); NaN where missing) at times ``t`` (shape (K,))."""
    missing = np.isnan(values).any(axis=1)
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return [
        Gap(int(a), int(b), float(t[a]), float(t[b]), (int(b) - int(a) + 1) * step)
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True)
    ]


def fill_gaps(t: np.ndarray, values: np.ndarray, max_gap: float) -> tuple[np.ndarray, list[Gap]]:
    """``values`` with every gap filled (module notes), and the gaps filled.

    Raises
    ------
    GapError
        A gap longer than ``max_gap`` s or at an end of the samples, or fewer than four
        samples present.
    """
    gaps = missing_runs(t, values)
    if not gaps:
        return values, []
    for gap in gaps:
        if gap.first == 0 or gap.last == t.size - 1:
            raise GapError(gap, "at the start" if gap.first == 0 else "at the end")
        if gap.length > max_gap * (1 + 1e-9):
            raise GapError(gap, f"longer than max_gap = {max_gap:g} s")
    missing = np.isnan(values).any(axis=1)
    if int((~missing).sum()) < 4:
        raise GapError(None, f"only {int((~missing).sum())} samples present")
    filled = values.copy()
    filled[missing] = CubicSpline(t[~missing], values[~missing], axis=0)(t[missing])
    return filled, gaps
