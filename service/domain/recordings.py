"""Measured movements from files: CSV with several trials, C3D motion capture.

**CSV** (text, a header row, comma-separated): the columns ``t`` (or ``time``), an optional
``trial`` (one movement per distinct value, in the order they appear), optional ``subject``
and ``session``, and either the hand's ``x`` and ``y`` (a hand path) or joint angles
``q1, q2, ...`` (or ``theta1, theta2, ...``; a trajectory).

**C3D** (binary motion capture, read with the pure-Python ``c3d`` package): the 3-D marker
positions of the ``hand`` marker (and optionally ``shoulder``, the origin of the arm, and
``elbow``, from which the segment lengths l1, l2 are taken as median marker distances),
projected on a movement ``plane`` (``xy``, ``xz`` or ``yz`` of the file's axes), cut to the
trial window ``start``-``end`` (seconds from the first frame), in the file's ``POINT:UNITS``
(mm, cm or m). The hand path is kept, and with ``ik`` (``elbow_down`` or ``elbow_up``) and a
planar2 model also the joint angles by inverse kinematics.

A file that cannot be read, or options that do not fit it (a marker it does not have, a
window outside it, unknown columns) raise :class:`~service.domain.movements.MovementError` whose
message says what is in the file.
"""

from __future__ import annotations

import csv
import io
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from service.domain.movements import MarkerOptions, MovementError, Recording, movements_of_markers
from solver.measurement import SegmentationOptions

__all__ = [
    "FileOptions",
    "TIME_UNITS",
    "ANGLE_UNITS",
    "LENGTH_UNITS",
    "read_file",
    "read_csv",
    "read_c3d",
    "is_c3d",
    "marker_options",
]

#: Factors to SI of the units samples may come in.
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
ANGLE_UNITS = {"rad": 1.0, "deg": np.pi / 180}
LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
PLANES = ("auto", "xy", "xz", "yz")


@dataclass
class FileOptions:
    """How to read a file into recordings (the query parameters of the upload route)."""

    format: str | None = None
    label: str = ""
    subject: str = ""
    session: str = ""
    model: dict[str, Any] | None = None
    time_unit: str = "s"
    angle_unit: str = "rad"
    #: Length unit of CSV hand columns (a C3D file says its own).
    length_unit: str = "m"
    hand: str | None = None
    shoulder: str | None = None
    elbow: str | None = None
    plane: str = "xy"
    start: float | None = None
    end: float | None = None
    ik: str = "none"
    joint: dict[str, Any] = field(default_factory=dict)
    hand_options: dict[str, Any] = field(default_factory=dict)
    filename: str = ""
    #: ``none``: the window is one movement; ``auto``: the movements found in it.
    segment: str = "none"
    segmentation: SegmentationOptions = field(default_factory=SegmentationOptions)
    #: The model lengths the request gave (they win over those measured from markers).
    given: tuple[str, ...] = ()


def is_c3d(data: bytes) -> bool:
    """Whether ``data`` starts like a C3D file (parameter block pointer, then key 0x50)."""
    return len(data) >= 512 and data[1] == 0x50


def read_file(data: bytes, options: FileOptions) -> list[Recording]:
    """The recordings of a CSV or C3D file (``options.format``, else by its first bytes)."""
    fmt = options.format or ("c3d" if is_c3d(data) else "csv")
    if fmt == "c3d":
        return read_c3d(data, options)
    if fmt == "csv":
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise MovementError(
                "the file is neither a C3D file (no C3D header) nor UTF-8 text (CSV)"
            ) from None
        return read_csv(text, options)
    raise MovementError(f"format must be 'csv' or 'c3d', got {fmt!r}")


def _unit(table: dict[str, float], value: str, name: str) -> float:
    if value not in table:
        raise MovementError(f"{name} must be one of {', '.join(table)}, got {value!r}")
    return table[value]


def _recording(
    options: FileOptions,
    source: str,
    t: np.ndarray | None,
    values: np.ndarray,
    labels: dict[str, str],
    units: dict[str, str],
    details: dict[str, Any],
) -> Recording:
    return Recording(
        source=source,  # type: ignore[arg-type]
        t=t,
        values=values,
        model=options.model,
        ik=options.ik,
        joint=dict(options.joint),
        hand=dict(options.hand_options),
        labels={
            "label": options.label,
            "subject": options.subject,
            "session": options.session,
            **labels,
        },
        units=units,
        details={"file": options.filename, **details},
    )


def read_csv(text: str, options: FileOptions) -> list[Recording]:
    """One recording per trial of a CSV file (module notes)."""
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if any(cell.strip() for cell in r)]
    if len(rows) < 2:
        raise MovementError(
            f"the CSV file has {len(rows)} non-empty rows; a header and samples are needed"
        )
    header = [h.strip() for h in rows[0]]
    lower = [h.lower() for h in header]
    time_col = next((lower.index(n) for n in ("t", "time") if n in lower), None)
    label_cols = {n: lower.index(n) for n in ("trial", "subject", "session") if n in lower}
    joint_cols = [
        i
        for i, h in enumerate(lower)
        if h[:1] == "q" and h[1:].isdigit() or h[:5] == "theta" and h[5:].isdigit()
    ]
    hand_cols = [lower.index(n) for n in ("x", "y") if n in lower]
    known = {time_col, *label_cols.values(), *joint_cols, *hand_cols}
    unknown = [header[i] for i in range(len(header)) if i not in known]
    if unknown or (bool(joint_cols) == (len(hand_cols) == 2)):
        raise MovementError(
            f"the CSV header is {header}; expected t (or time), optional trial/subject/session, "
            "and either x, y (a hand path) or q1, q2, ... (joint angles)"
            + (f"; unknown columns {unknown}" if unknown else "")
        )
    source = "hand_path" if len(hand_cols) == 2 else "trajectory"
    if source == "trajectory" and time_col is None:
        raise MovementError(f"joint angles need a time column t; the CSV header is {header}")
    data_cols = hand_cols if source == "hand_path" else joint_cols
    trials: dict[str, list[list[str]]] = {}
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise MovementError(
                f"CSV line {number} has {len(row)} fields, the header {len(header)}"
            )
        key = row[label_cols["trial"]].strip() if "trial" in label_cols else ""
        trials.setdefault(key, []).append(row)
    scale_t = _unit(TIME_UNITS, options.time_unit, "time_unit")
    scale = (
        _unit(LENGTH_UNITS, options.length_unit, "length_unit")
        if source == "hand_path"
        else _unit(ANGLE_UNITS, options.angle_unit, "angle_unit")
    )
    out = []
    for trial, trial_rows in trials.items():
        try:
            numbers = np.array([[float(r[i]) for i in data_cols] for r in trial_rows]).T
            t = (
                np.array([float(r[time_col]) for r in trial_rows]) * scale_t
                if time_col is not None
                else None
            )
        except ValueError as exc:
            raise MovementError(f"trial {trial!r}: a value is not a number ({exc})") from None
        labels = {"trial": trial}
        for name in ("subject", "session"):
            if name in label_cols:
                labels[name] = trial_rows[0][label_cols[name]].strip()
        units = {
            "time": options.time_unit,
            ("length" if source == "hand_path" else "angle"): options.length_unit
            if source == "hand_path"
            else options.angle_unit,
        }
        out.append(
            _recording(
                options,
                source,
                t,
                numbers * scale,
                labels,
                units,
                {
                    "format": "csv",
                    "columns": [header[i] for i in data_cols],
                    "samples": len(trial_rows),
                },
            )
        )
    return out


def _c3d_reader(data: bytes) -> Any:
    import c3d  # type: ignore[import-untyped]  # the reader (extra "service")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return c3d.Reader(io.BytesIO(data))
        except Exception as exc:  # the reader raises struct/Value/Index errors on bad files
            raise MovementError(f"not a readable C3D file: {exc}") from None


def read_c3d(data: bytes, options: FileOptions) -> list[Recording]:
    """The recording of a C3D file (module notes); options name the markers and window."""
    reader = _c3d_reader(data)
    labels = [str(label).strip() for label in reader.point_labels]
    rate = float(reader.point_rate)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            frames = np.array([points for _, points, _ in reader.read_frames()])
        except Exception as exc:
            raise MovementError(f"the C3D file's frames cannot be read: {exc}") from None
    try:
        unit = reader.get("POINT:UNITS").string_value.strip() or "mm"
    except AttributeError:
        unit = "mm"
    what = (
        f"the file has markers {labels}, {frames.shape[0]} frames at {rate:g} Hz "
        f"({frames.shape[0] / rate if rate else 0:g} s), units {unit!r}"
    )
    if unit not in LENGTH_UNITS:
        raise MovementError(f"unknown POINT:UNITS {unit!r}; {what}")
    if options.hand is None:
        raise MovementError(f"name the hand marker ('hand'); {what}")
    if options.plane not in PLANES:
        raise MovementError(f"plane must be one of {', '.join(PLANES)}, got {options.plane!r}")
    t = np.arange(frames.shape[0]) / rate

    def marker(name: str | None, role: str) -> np.ndarray | None:
        if name is None:
            return None
        if name not in labels:
            raise MovementError(f"no marker {name!r} ({role}); {what}")
        points = frames[:, labels.index(name)]
        out = points[:, :3] * LENGTH_UNITS[unit]
        out[points[:, 3] < 0] = np.nan
        return np.asarray(out)

    markers = {
        name: points
        for name, points in (
            (options.hand, marker(options.hand, "hand")),
            (options.shoulder, marker(options.shoulder, "shoulder")),
            (options.elbow, marker(options.elbow, "elbow")),
        )
        if name is not None and points is not None
    }
    template = _recording(
        options,
        "hand_path",
        None,
        np.empty((2, 0)),
        {},
        {"time": "s", "length": unit},
        {"format": "c3d", "markers": labels, "rate": rate, "units": unit},
    )
    try:
        return movements_of_markers(t, markers, marker_options(options), template)
    except MovementError as exc:
        raise MovementError(f"{exc}; {what}", **exc.fields) from None


def marker_options(options: FileOptions) -> MarkerOptions:
    """The :class:`~service.domain.movements.MarkerOptions` of a file's options."""
    assert options.hand is not None
    return MarkerOptions(
        hand=options.hand,
        shoulder=options.shoulder,
        elbow=options.elbow,
        plane=options.plane,
        segment=options.segment,
        start=options.start,
        end=options.end,
        ik=options.ik,
        model=options.model,
        given=options.given,
        segmentation=options.segmentation,
    )
