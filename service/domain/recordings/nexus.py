"""Vicon Nexus CSV exports: the ``Trajectories`` block.

The block starts with a row ``Trajectories``, then the rate (Hz), a row of marker labels
(``Subject:NAME`` above each marker's X column), a row ``Frame, Sub Frame, X, Y, Z, ...``,
a row of units (``mm``), then one row per frame until a blank row or the file's end; other
blocks (``Devices``, ``Model Outputs``) are skipped. Columns are mapped by these header
rows; blank cells are missing samples. Times are ``(Frame - first Frame) / rate``.
"""

from __future__ import annotations

import csv
import io

from service.domain.movements import MovementError

from .capture import Capture
from .text import numbers
from .units import LENGTH_UNITS, length_unit_of

__all__ = ["is_nexus_csv", "read_nexus_csv"]

BLOCKS = ("trajectories", "devices", "model outputs", "joints", "segments")


def _first_cell(line: str) -> str:
    return line.split(",", 1)[0].strip().strip('"').lower()


def is_nexus_csv(head: bytes) -> bool:
    """Whether a file starts like a Nexus CSV export (a ``Trajectories`` or ``Devices`` row)."""
    first = head.lstrip(b"\xef\xbb\xbf").split(b"\n", 1)[0].decode("latin-1")
    return _first_cell(first) in BLOCKS


def read_nexus_csv(text: str) -> Capture:
    """The capture of the ``Trajectories`` block of a Nexus CSV export (module notes).

    Raises
    ------
    MovementError
        No ``Trajectories`` block, header rows that cannot be mapped, a unit that is not
        one unit, a cell that is not a number (line and column).
    """
    table = list(csv.reader(io.StringIO(text.lstrip("\ufeff"))))
    start = next(
        (i for i, row in enumerate(table) if row and row[0].strip().lower() == "trajectories"),
        None,
    )
    if start is None or start + 5 > len(table):
        raise MovementError(
            "the Nexus CSV file has no Trajectories block (a row 'Trajectories', the rate, "
            "marker labels, 'Frame, Sub Frame, X, Y, Z', units)"
        )
    try:
        rate = float(table[start + 1][0])
    except (ValueError, IndexError):
        raise MovementError(
            f"line {start + 2}: the Trajectories rate {table[start + 1][:1]} is not a number"
        ) from None
    labels, axes, units = table[start + 2], table[start + 3], table[start + 4]
    lower = [a.strip().lower() for a in axes]
    if "frame" not in lower:
        raise MovementError(
            f"line {start + 4} is {axes[:5]}...; expected Frame, Sub Frame, X, Y, Z, ..."
        )
    frame_column = lower.index("frame")
    markers: dict[str, list[int]] = {}
    for i, label in enumerate(labels):
        name = label.strip()
        if not name:
            continue
        cols = [i, i + 1, i + 2]
        found = [lower[c].upper() if c < len(lower) else "" for c in cols]
        if found != ["X", "Y", "Z"]:
            raise MovementError(
                f"line {start + 4}, column {i + 1}: marker {name!r} has axes {found}; "
                "expected X, Y, Z"
            )
        if name in markers:
            raise MovementError(f"line {start + 3} names marker {name!r} twice")
        markers[name] = cols
    if not markers:
        raise MovementError(f"line {start + 3}: the Trajectories block names no marker")
    found_units = {units[c].strip() for cols in markers.values() for c in cols if c < len(units)}
    if len(found_units) != 1:
        raise MovementError(
            f"line {start + 5}: the Trajectories units are {sorted(found_units)}; one length "
            "unit is needed"
        )
    unit = length_unit_of(found_units.pop(), f"line {start + 5} (units)")
    rows = []
    for n in range(start + 5, len(table)):
        row = table[n]
        if not any(cell.strip() for cell in row):
            break
        rows.append((n + 1, row))
    if not rows:
        raise MovementError("the Trajectories block has no frames")
    frames = numbers(rows, [frame_column], ["Frame"], blank_ok=False)[:, 0]
    values = numbers(
        rows,
        [c for cols in markers.values() for c in cols],
        [f"{m} {a}" for m in markers for a in "XYZ"],
        blank_ok=True,
    )
    scale = LENGTH_UNITS[unit]
    announced = int(frames[-1] - frames[0]) + 1
    return Capture(
        format="nexus_csv",
        reader="armopt",
        t=(frames - frames[0]) / rate,
        markers={m: values[:, 3 * k : 3 * k + 3] * scale for k, m in enumerate(markers)},
        rate=rate,
        vendor="Vicon Nexus",
        length_unit=unit,
        unit_source="units row",
        frames_announced=announced,
        frames_read=len(rows),
        columns=tuple(markers),
        notes=()
        if announced == len(rows)
        else (f"frames {int(frames[0])}-{int(frames[-1])}: {announced - len(rows)} rows missing",),
    )
