"""Measured movements from files: C3D, OpenSim TRC, Vicon Nexus CSV, marker and plain CSV.

Reading a file is two steps. A reader turns the file into :class:`Capture` objects (the one
data structure of a read recording, in SI units, with what the file said: its reader, vendor,
units and where they came from, frames announced and read; docs/recordings.md):

- **C3D** (:mod:`.c3d`): read by ezc3d after the file is checked against its own header
  (:mod:`.c3d_header`): no points, a rate outside [1, 100000] Hz, a body without frames are
  refused before a frame is read; a body shorter than announced is read as far as it goes.
- **TRC** (:mod:`.trc`), **Vicon Nexus CSV** (:mod:`.nexus`, the ``Trajectories`` block):
  header rows read by name; units from the file.
- **CSV** (:mod:`.csvfile`): columns mapped by their header names (:mod:`.columns`): ``t``,
  optional ``trial/subject/session``, then ``x, y``, ``q1..qn`` or ``NAME_x, NAME_y[, NAME_z]``.

Then :func:`~.assemble.movement_of` makes the measured movements
(:class:`~service.domain.movements.Recording`) of each capture: markers matched by name
(:mod:`.matching`), the window cut, gaps filled, units checked; markers then become movements
by :func:`~service.domain.movements.movements_of_markers` (segmentation, the movement plane,
segment lengths in 3-D, the elbow's branch).

Every refusal is a :class:`~service.domain.movements.MovementError` whose message says what
is in the file (the API answers 422).
"""

from __future__ import annotations

from pathlib import Path

from service.domain.movements import PLANES, Recording

from .assemble import check_ranges, movement_of
from .c3d_header import RATE_RANGE, C3DLayout, inspect_c3d, is_c3d
from .capture import Capture, GapFill
from .columns import ColumnError, Columns, map_columns
from .files import FORMATS, FileOptions, detect_format, read_captures
from .matching import bare, find_marker
from .units import ANGLE_UNITS, LENGTH_UNITS, TIME_UNITS

__all__ = [
    "ANGLE_UNITS",
    "FORMATS",
    "LENGTH_UNITS",
    "PLANES",
    "RATE_RANGE",
    "TIME_UNITS",
    "C3DLayout",
    "Capture",
    "ColumnError",
    "Columns",
    "FileOptions",
    "GapFill",
    "bare",
    "check_ranges",
    "detect_format",
    "find_marker",
    "inspect_c3d",
    "is_c3d",
    "map_columns",
    "movement_of",
    "read_captures",
    "read_file",
]


def read_file(path: Path, options: FileOptions) -> list[Recording]:
    """The measured movements of the file at ``path``: those of each capture (each CSV
    trial), one per movement found with ``segment: "auto"``."""
    return [
        movement
        for capture in read_captures(path, options)
        for movement in movement_of(capture, options)
    ]
