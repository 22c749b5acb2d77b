"""Files to captures: the format told or recognised, the reader that reads it.

Formats: ``c3d`` (binary, byte 2 is 0x50), ``trc`` (first line ``PathFileType``),
``nexus_csv`` (first cell ``Trajectories`` or another Nexus block name), ``csv`` (plain or
marker CSV, any other UTF-8 text). Uploads arrive as files on disk (the API streams the body
there); every reader reads from a path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from service.domain.movements import MovementError
from solver.measurement import SegmentationOptions

from .c3d import read_c3d
from .c3d_header import RATE_RANGE, is_c3d
from .capture import Capture
from .csvfile import read_csv
from .nexus import is_nexus_csv, read_nexus_csv
from .trc import is_trc, read_trc

__all__ = ["FORMATS", "FileOptions", "detect_format", "read_captures"]

#: The formats a file may be read as.
FORMATS = ("csv", "c3d", "trc", "nexus_csv")


@dataclass
class FileOptions:
    """How to read a file into movements (the query parameters of the upload route).

    ``length_unit`` / ``angle_unit`` ``None``: not stated (CSV numbers assumed m / rad and
    checked, :mod:`.units`). ``shoulder_position``: where the shoulder is (m, the file's
    axes, as many coordinates as its markers) when no shoulder marker is recorded.
    ``max_gap``: longest gap filled, s. ``segment``: ``none``, the window is one movement;
    ``auto``, the movements found in it (``segmentation``'s thresholds). ``given``: the model
    lengths the request gave (they win over those measured from markers).
    """

    format: str | None = None
    label: str = ""
    subject: str = ""
    session: str = ""
    model: dict[str, Any] | None = None
    time_unit: str = "s"
    angle_unit: str | None = None
    length_unit: str | None = None
    hand: str | None = None
    shoulder: str | None = None
    elbow: str | None = None
    shoulder_position: tuple[float, ...] | None = None
    plane: str = "xy"
    start: float | None = None
    end: float | None = None
    max_gap: float = 0.1
    ik: str = "none"
    joint: dict[str, Any] = field(default_factory=dict)
    hand_options: dict[str, Any] = field(default_factory=dict)
    filename: str = ""
    segment: str = "none"
    segmentation: SegmentationOptions = field(default_factory=SegmentationOptions)
    given: tuple[str, ...] = ()


def detect_format(head: bytes) -> str:
    """The format of a file from its first bytes (module notes)."""
    if is_c3d(head):
        return "c3d"
    if is_trc(head):
        return "trc"
    if is_nexus_csv(head):
        return "nexus_csv"
    return "csv"


def _text(path: Path) -> str:
    try:
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise MovementError(
            "the file is neither a C3D file (no C3D header) nor UTF-8 text (CSV, TRC)"
        ) from None


def read_captures(path: Path, options: FileOptions) -> list[Capture]:
    """The captures of the file at ``path``: one, or one per trial of a CSV.

    Raises
    ------
    MovementError
        An unknown format, a file its reader refuses, a motion-capture frame rate outside
        [1, 100000] Hz.
    """
    with path.open("rb") as f:
        head = f.read(4096)
    if not head:
        raise MovementError("the file is empty; send the CSV, TRC or C3D file as the body")
    fmt = options.format or detect_format(head)
    if fmt == "c3d":
        captures = [read_c3d(path)]
    elif fmt == "trc":
        captures = [read_trc(_text(path))]
    elif fmt == "nexus_csv":
        captures = [read_nexus_csv(_text(path))]
    elif fmt == "csv":
        captures = read_csv(
            _text(path),
            time_unit=options.time_unit,
            length_unit=options.length_unit,
            angle_unit=options.angle_unit,
        )
    else:
        raise MovementError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    low, high = RATE_RANGE
    for capture in captures:  # a CSV's times are checked as the JSON routes' (span, range)
        rate = capture.rate if capture.format not in ("csv", "marker_csv") else None
        if rate is not None and not low <= rate <= high:
            raise MovementError(
                f"the {capture.format} file's frame rate is {rate:g} Hz, outside "
                f"[{low:g}, {high:g}] Hz"
            )
    return captures
