"""Plain and marker CSV files: a header row naming the columns (:mod:`.columns`), then samples.

One capture per trial (the distinct values of a ``trial`` column, in the order they appear).
Blank cells are missing samples (gaps, filled or refused later); any other cell that is not
a number is refused with its line and column. Lengths are in the stated ``length_unit``
(else assumed m and checked when the movement is made), angles in ``angle_unit`` (else
assumed rad and checked), times in ``time_unit``.
"""

from __future__ import annotations

import csv
import io
from dataclasses import replace

import numpy as np

from service.domain.movements import MovementError

from .capture import Capture
from .columns import ColumnError, map_columns
from .text import numbers
from .units import ANGLE_UNITS, LENGTH_UNITS, TIME_UNITS, unit_factor

__all__ = ["read_csv"]


def _rows(text: str) -> list[tuple[int, list[str]]]:
    """Non-blank rows with their 1-based line numbers."""
    out = []
    for number, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        if any(cell.strip() for cell in row):
            out.append((number, row))
    return out


def read_csv(
    text: str,
    *,
    time_unit: str = "s",
    length_unit: str | None = None,
    angle_unit: str | None = None,
) -> list[Capture]:
    """The captures of a plain or marker CSV file, one per trial (module notes).

    Raises
    ------
    MovementError
        A header that cannot be mapped (naming the names expected), a row with more cells
        than the header, a cell that is not a number (line and column), times missing.
    """
    rows = _rows(text)
    if len(rows) < 2:
        raise MovementError(
            f"the CSV file has {len(rows)} non-empty rows; a header and samples are needed"
        )
    try:
        columns = map_columns(rows[0][1])
    except ColumnError as exc:
        raise MovementError(str(exc)) from None
    header = columns.header
    if columns.time is None and columns.kind != "hand_path":
        raise MovementError(f"the CSV header {list(header)} has no time column t")
    trials: dict[str, list[tuple[int, list[str]]]] = {}
    trial_column = columns.labels.get("trial")
    for line, row in rows[1:]:
        if len(row) > len(header) and any(c.strip() for c in row[len(header) :]):
            raise MovementError(f"line {line} has {len(row)} fields, the header {len(header)}")
        key = row[trial_column].strip() if trial_column is not None else ""
        trials.setdefault(key, []).append((line, row))
    scale_t = unit_factor(TIME_UNITS, time_unit, "time_unit")
    out = []
    for trial, trial_rows in trials.items():
        t = (
            numbers(trial_rows, [columns.time], [header[columns.time]], blank_ok=False)[:, 0]
            * scale_t
            if columns.time is not None
            else np.arange(len(trial_rows), dtype=float)
        )
        labels = {"trial": trial} if trial_column is not None else {}
        for name in ("subject", "session"):
            if name in columns.labels:
                labels[name] = trial_rows[0][1][columns.labels[name]].strip()
        values = numbers(trial_rows, columns.data, [header[i] for i in columns.data], blank_ok=True)
        base = Capture(
            format="csv",
            reader="armopt",
            t=t,
            rate=_rate(t) if columns.time is not None else None,
            frames_announced=len(trial_rows),
            frames_read=len(trial_rows),
            labels=labels,
            columns=tuple(header[i] for i in columns.data),
            timed=columns.time is not None,
        )
        if columns.kind == "trajectory":
            unit = angle_unit or "rad"
            out.append(
                replace(
                    base,
                    joints=values.T * unit_factor(ANGLE_UNITS, unit, "angle_unit"),
                    angle_unit=unit,
                    unit_source="angle_unit" if angle_unit else "assumed",
                )
            )
            continue
        unit = length_unit or "m"
        scale = unit_factor(LENGTH_UNITS, unit, "length_unit")
        markers = {}
        if columns.kind == "hand_path":
            markers["hand"] = values * scale
        at = 0
        for name, axes in columns.markers.items():
            markers[name] = values[:, at : at + len(axes)] * scale
            at += len(axes)
        out.append(
            replace(
                base,
                format="csv" if columns.kind == "hand_path" else "marker_csv",
                markers=markers,
                dims=2
                if columns.kind == "hand_path"
                else len(next(iter(columns.markers.values()))),
                length_unit=unit,
                unit_source="length_unit" if length_unit else "assumed",
            )
        )
    return out


def _rate(t: np.ndarray) -> float | None:
    """The frame rate of evenly spaced times (steps within 1 % of their median), else None."""
    if t.size < 2:
        return None
    steps = np.diff(t)
    step = float(np.median(steps))
    if step <= 0 or np.any(np.abs(steps - step) > 0.01 * step):
        return None
    return 1.0 / step
