"""The one data structure of a read recording: :class:`Capture` (and its :class:`GapFill`).

Every reader (C3D, TRC, Vicon Nexus CSV, marker or plain CSV) returns captures; the
movements of an upload are made from them (:mod:`.assemble`). A capture is pure data in
SI units: times in s, marker positions in m (the file's unit converted, the unit and where
it was read recorded), joint angles in rad.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Capture", "GapFill"]


@dataclass(frozen=True)
class GapFill:
    """One filled gap: a run of frames in which a marker (or a CSV column) was missing.

    Attributes
    ----------
    marker : str
        The marker's label (or the CSV column's name).
    start, end : float
        Times of the first and last missing frame, s.
    frames : int
        Missing frames filled by the cubic spline.
    """

    marker: str
    start: float
    end: float
    frames: int

    def as_dict(self) -> dict[str, Any]:
        """The JSON form stored in a movement's ``details.gaps_filled``."""
        return {"marker": self.marker, "start": self.start, "end": self.end, "frames": self.frames}


@dataclass(frozen=True)
class Capture:
    """A recording read from a file, before any window, marker choice or projection.

    Attributes
    ----------
    format : str
        ``"c3d"``, ``"trc"``, ``"nexus_csv"`` (Vicon Nexus "Trajectories" export),
        ``"marker_csv"`` (``t, NAME_x, NAME_y[, NAME_z]``) or ``"csv"`` (``t, x, y`` or
        ``t, q1..qn``).
    reader : str
        What read it: ``"ezc3d 1.7.2"`` for C3D, ``"armopt"`` for the text formats.
    t : ndarray, shape (N,)
        Frame times, s: from the first frame for motion capture (frame k at k / rate), as
        written in the file for CSV.
    markers : mapping of str to ndarray, shape (N, dims)
        Marker positions by label as written in the file (``Subject:NAME`` included), m;
        NaN where the marker is missing. A plain CSV's ``x, y`` is the marker ``"hand"``.
    dims : int
        3 for 3-D markers, 2 for planar ones (CSV ``NAME_x, NAME_y``; ``x, y``).
    joints : ndarray, shape (n, N), or None
        Joint angles ``q1..qn`` of a CSV, rad (NaN where a cell is blank).
    rate : float or None
        Frame rate, Hz (None for CSV times that are not evenly spaced).
    vendor : str
        Who wrote the file, when it says (C3D ``MANUFACTURER``), else ``""``.
    length_unit, angle_unit : str
        The units the file's numbers were in (converted here to m and rad).
    unit_source : str
        Where the length (or, for joints, angle) unit came from: ``"POINT:UNITS"``,
        ``"Units"`` (TRC), ``"units row"`` (Nexus), ``"length_unit"`` / ``"angle_unit"``
        (stated by the request), ``"assumed"`` (not stated: checked for plausibility when the
        movement is made).
    frames_announced, frames_read : int
        Frames the file says it holds, and frames read.
    labels : mapping of str to str
        ``trial``, ``subject``, ``session`` of CSV label columns.
    columns : tuple of str
        The header names the reader mapped (CSV, TRC, Nexus).
    notes : tuple of str
        What the reader found worth saying (frames missing from the body, ...).
    gaps_filled : tuple of GapFill
        Gaps filled when the movement was made (empty as read).
    timed : bool
        False for a CSV hand path without a ``t`` column (``t`` is then the row index).
    """

    format: str
    reader: str
    t: np.ndarray
    markers: Mapping[str, np.ndarray] = field(default_factory=dict)
    dims: int = 3
    joints: np.ndarray | None = None
    rate: float | None = None
    vendor: str = ""
    length_unit: str = "m"
    angle_unit: str = "rad"
    unit_source: str = ""
    frames_announced: int = 0
    frames_read: int = 0
    labels: Mapping[str, str] = field(default_factory=dict)
    columns: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    gaps_filled: tuple[GapFill, ...] = ()
    timed: bool = True

    def describe(self) -> str:
        """One line of what is in the capture, for messages: markers, frames, rate, units."""
        names = list(self.markers)
        shown = names if len(names) <= 60 else [*names[:60], f"... ({len(names)} in all)"]
        span = float(self.t[-1] - self.t[0]) if self.t.size else 0.0
        rate = f" at {self.rate:g} Hz" if self.rate else ""
        what = f"markers {shown}" if names else f"columns {list(self.columns)}"
        return (
            f"the file has {what}, {self.t.size} frames{rate} ({span:g} s), "
            f"units {self.length_unit!r}"
        )
