"""Cells of text recordings (CSV, TRC, Nexus CSV) read as numbers, with line and column."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from service.domain.movements import MovementError

__all__ = ["numbers", "number"]


def number(cell: str, line: int, column: int, name: str, blank_ok: bool) -> float:
    """The number in ``cell`` (NaN for a blank one when ``blank_ok``).

    Raises
    ------
    MovementError
        Naming the line, the column and its header name.
    """
    text = cell.strip()
    if not text or text.lower() == "nan":
        if blank_ok:
            return math.nan
        raise MovementError(f"line {line}, column {column} ({name}): a value is needed here")
    try:
        value = float(text)
    except ValueError:
        raise MovementError(
            f"line {line}, column {column} ({name}): {text[:40]!r} is not a number"
        ) from None
    if not math.isfinite(value):
        raise MovementError(f"line {line}, column {column} ({name}): {text!r} is not finite")
    return value


def numbers(
    rows: Sequence[tuple[int, Sequence[str]]],
    columns: Sequence[int],
    names: Sequence[str],
    blank_ok: bool,
) -> np.ndarray:
    """The cells of ``columns`` of ``rows`` (``(line, cells)``) as an array (rows, columns).

    A row shorter than a column reads that cell as blank.
    """
    out = np.empty((len(rows), len(columns)))
    for r, (line, cells) in enumerate(rows):
        for c, (index, name) in enumerate(zip(columns, names, strict=True)):
            cell = cells[index] if index < len(cells) else ""
            out[r, c] = number(cell, line, index + 1, name, blank_ok)
    return out
