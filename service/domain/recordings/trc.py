"""OpenSim TRC marker files (``PathFileType 4 (X/Y/Z)``), tab- or comma-separated.

Line 2 names the fields of line 3 (``DataRate``, ``NumFrames``, ``NumMarkers``, ``Units``,
...), read by name; line 4 holds ``Frame#``, ``Time`` and each marker's name above its
three columns, line 5 their axes (``X1 Y1 Z1``); the samples follow (blank cells are
missing). The unit is the file's ``Units``; times are the ``Time`` column, s.
"""

from __future__ import annotations

from service.domain.movements import MovementError

from .capture import Capture
from .text import numbers
from .units import LENGTH_UNITS, length_unit_of

__all__ = ["is_trc", "read_trc"]


def is_trc(head: bytes) -> bool:
    """Whether a file starts like a TRC file (``PathFileType``)."""
    return head.lstrip(b"\xef\xbb\xbf").startswith(b"PathFileType")


def read_trc(text: str) -> Capture:
    """The capture of a TRC file (module notes).

    Raises
    ------
    MovementError
        Header rows that are missing or cannot be mapped (naming the names expected), an
        unknown unit, a cell that is not a number (line and column).
    """
    lines = text.lstrip("\ufeff").splitlines()
    delimiter = "\t" if "\t" in lines[0] else ","
    table = [[cell.strip() for cell in line.split(delimiter)] for line in lines]
    if len(table) < 6:
        raise MovementError(f"the TRC file has {len(table)} lines; 5 header lines are needed")
    fields = {name.lower(): i for i, name in enumerate(table[1]) if name}
    missing = [n for n in ("datarate", "numframes", "units") if n not in fields]
    if missing:
        raise MovementError(
            f"TRC line 2 is {table[1]}; expected DataRate, CameraRate, NumFrames, NumMarkers, "
            f"Units, ... (missing {missing})"
        )
    meta = table[2]

    def field(name: str) -> str:
        i = fields[name]
        return meta[i] if i < len(meta) else ""

    unit = length_unit_of(field("units"), "the TRC file's Units")
    try:
        rate = float(field("datarate"))
        announced = int(float(field("numframes")))
    except ValueError:
        raise MovementError(
            f"TRC line 3: DataRate {field('datarate')!r} and NumFrames "
            f"{field('numframes')!r} must be numbers"
        ) from None
    names, axes = table[3], table[4]
    lower = [n.lower() for n in names]
    if "time" not in lower:
        raise MovementError(f"TRC line 4 is {names[:6]}...; expected Frame#, Time, then markers")
    time_column = lower.index("time")
    markers: dict[str, list[int]] = {}
    for i, name in enumerate(names):
        if not name or i == time_column or lower[i] == "frame#":
            continue
        cols = [i, i + 1, i + 2]
        found = [axes[c][:1].upper() if c < len(axes) else "" for c in cols]
        if found != ["X", "Y", "Z"]:
            raise MovementError(
                f"TRC marker {name!r} (line 4, column {i + 1}) has axes {found} on line 5; "
                "expected X, Y, Z"
            )
        if name in markers:
            raise MovementError(f"TRC line 4 names marker {name!r} twice")
        markers[name] = cols
    if not markers:
        raise MovementError(f"TRC line 4 is {names}: no marker columns")
    rows = [(n + 1, table[n]) for n in range(5, len(table)) if any(table[n])]
    if not rows:
        raise MovementError("the TRC file has no samples after its 5 header lines")
    t = numbers(rows, [time_column], ["Time"], blank_ok=False)[:, 0]
    values = numbers(
        rows,
        [c for cols in markers.values() for c in cols],
        [f"{n} {a}" for n in markers for a in "XYZ"],
        blank_ok=True,
    )
    scale = LENGTH_UNITS[unit]
    notes: tuple[str, ...] = ()
    if announced != len(rows):
        notes = (f"the TRC file announces {announced} frames (NumFrames) and holds {len(rows)}",)
    return Capture(
        format="trc",
        reader="armopt",
        t=t - t[0],
        markers={n: values[:, 3 * k : 3 * k + 3] * scale for k, n in enumerate(markers)},
        rate=rate,
        length_unit=unit,
        unit_source="Units",
        frames_announced=announced,
        frames_read=len(rows),
        columns=tuple(markers),
        notes=notes,
    )
