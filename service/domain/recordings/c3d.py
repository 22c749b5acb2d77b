"""C3D motion capture read by ezc3d, after the file is checked against its own header.

:func:`~.c3d_header.inspect_c3d` reads the header and parameter section first and refuses a
file with no readable frame (:meth:`~.c3d_header.C3DLayout.check`). A file whose body holds
fewer whole frames than it announces is read from a copy whose frame count (header and
``POINT:FRAMES``) is set to the frames present, so that the reader reads exactly those; the
capture says how many were announced and read. Marker positions are converted from
``POINT:UNITS`` (``mm`` when the file does not say, the C3D default) to m; frames in which
the file marks a marker invalid (residual < 0) are NaN.
"""

from __future__ import annotations

import shutil
import struct
import tempfile
import warnings
from pathlib import Path

import ezc3d
import numpy as np

from service.domain.movements import MovementError

from .c3d_header import C3DLayout, inspect_c3d
from .capture import Capture
from .units import LENGTH_UNITS, length_unit_of

__all__ = ["read_c3d"]


def _with_frames(path: Path, layout: C3DLayout, frames: int, folder: Path) -> Path:
    """A copy of ``path`` announcing ``frames`` frames (header word 5, ``POINT:FRAMES``)."""
    copy = folder / "frames.c3d"
    shutil.copyfile(path, copy)
    order = ">" if layout.processor == "mips" else "<"
    with copy.open("r+b") as f:
        last = layout.header_first + frames - 1
        if last <= 0xFFFF:
            f.seek(8)
            f.write(struct.pack(order + "H", last))
        parameter = layout.parameters.get("POINT:FRAMES")
        if parameter is not None and parameter.kind in (2, 4):
            f.seek(parameter.offset)
            if parameter.kind == 2:
                f.write(struct.pack(order + "H", min(frames, 0xFFFF)))
            else:
                f.write(struct.pack(order + "f", float(frames)))
    return copy


def read_c3d(path: Path) -> Capture:
    """The capture of a C3D file (module notes).

    Raises
    ------
    MovementError
        The file is not a readable C3D file, holds no readable frame, has a rate outside
        [1, 100000] Hz or an unknown unit; the message says what the file announces.
    """
    layout = inspect_c3d(path.read_bytes())
    layout.check()
    announced, present = layout.frames_announced, layout.frames_in_body
    with tempfile.TemporaryDirectory(prefix="armopt-c3d-") as folder:
        source = path if present >= announced else _with_frames(path, layout, present, Path(folder))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                c3d = ezc3d.c3d(str(source))
            except Exception as exc:  # ezc3d raises ValueError/RuntimeError/IOError alike
                raise MovementError(
                    f"not a readable C3D file: {exc}; {layout.describe()}"
                ) from None
    parameters = c3d["parameters"]
    point = parameters["POINT"]
    labels = [str(v).strip() for v in point["LABELS"]["value"]]
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        if extra in point:
            labels += [str(v).strip() for v in point[extra]["value"]]
    points = np.asarray(c3d["data"]["points"], dtype=float)
    if points.ndim != 3 or points.shape[2] == 0:
        raise MovementError(f"the C3D file holds no readable frame; {layout.describe()}")
    units = point["UNITS"]["value"] if "UNITS" in point else []
    unit_text = str(units[0]).strip() if len(units) else ""
    unit = length_unit_of(unit_text, "the C3D file's POINT:UNITS") if unit_text else "mm"
    scale = LENGTH_UNITS[unit]
    markers: dict[str, np.ndarray] = {}
    notes = []
    for i, label in enumerate(labels[: points.shape[1]]):
        base = label or f"point{i + 1}"
        name, copy = base, 1
        while name in markers:
            copy += 1
            name = f"{base}#{copy}"
        if copy > 1:
            notes.append(f"marker label {base!r} appears again: this one is {name!r}")
        markers[name] = points[:3, i, :].T * scale
    frames = points.shape[2]
    if frames != announced:
        notes.append(
            f"the C3D file announces {announced} frames and holds {frames} "
            f"({layout.size} bytes, {layout.frame_bytes} bytes per frame)"
        )
    manufacturer = parameters["MANUFACTURER"] if "MANUFACTURER" in parameters else {}
    vendor = " ".join(
        str(manufacturer[k]["value"][0]).strip()
        for k in ("COMPANY", "SOFTWARE")
        if k in manufacturer and len(manufacturer[k]["value"])
    )
    return Capture(
        format="c3d",
        reader=f"ezc3d {ezc3d.__version__}",
        t=np.arange(frames) / layout.rate,
        markers=markers,
        rate=layout.rate,
        vendor=vendor,
        length_unit=unit,
        unit_source="POINT:UNITS" if unit_text else "C3D default (no POINT:UNITS)",
        frames_announced=announced,
        frames_read=frames,
        columns=tuple(markers),
        notes=tuple(notes),
    )
