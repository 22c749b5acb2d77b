"""C3D motion capture read by ezc3d, after the file is checked against its own header.

:func:`~.c3d_header.inspect_c3d` reads the header and parameter section first and refuses a
file with no readable frame (:meth:`~.c3d_header.C3DLayout.check`). A file whose body holds
fewer whole frames than it announces is read from a copy whose frame count (header and
``POINT:FRAMES``) is set to the frames present, so that the reader reads exactly those; the
capture says how many were announced and read. ezc3d reads in a process of its own
(:mod:`.c3d_child`, at most :data:`READ_SECONDS`): a file that crashes it or makes it run on
is refused like any unreadable file. Marker positions are converted from ``POINT:UNITS``
(``mm`` when the file does not say, the C3D default) to m; frames in which the file marks a
marker invalid (residual < 0) are NaN.
"""

from __future__ import annotations

import json
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from service.domain.movements import MovementError

from .c3d_header import C3DLayout, inspect_c3d
from .capture import Capture
from .units import LENGTH_UNITS, length_unit_of

__all__ = ["READ_SECONDS", "read_c3d"]

#: Longest a C3D file may take to read, s.
READ_SECONDS = 20.0
CHILD = Path(__file__).with_name("c3d_child.py")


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


def _read(source: Path, folder: Path, layout: C3DLayout) -> tuple[np.ndarray, dict[str, Any]]:
    """Points and metadata of ``source`` read by ezc3d in its own process (module notes)."""
    target = folder / "points"
    try:
        run = subprocess.run(
            [sys.executable, str(CHILD), str(source), str(target)],
            capture_output=True,
            text=True,
            timeout=READ_SECONDS,
            check=False,
        )
    except subprocess.TimeoutExpired:
        raise MovementError(
            f"the C3D reader did not finish within {READ_SECONDS:g} s; {layout.describe()}"
        ) from None
    if run.returncode != 0:
        lines = run.stderr.strip().splitlines()
        if run.returncode < 0:
            reason = f"the reader stopped on signal {signal.Signals(-run.returncode).name}"
        else:
            reason = lines[-1] if lines else f"the reader exited with {run.returncode}"
        raise MovementError(f"not a readable C3D file: {reason}; {layout.describe()}")
    meta = json.loads(Path(f"{target}.json").read_text())
    return np.load(f"{target}.npy", allow_pickle=False), meta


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
    with tempfile.TemporaryDirectory(prefix="armopt-c3d-") as name:
        folder = Path(name)
        source = path if present >= announced else _with_frames(path, layout, present, folder)
        points, meta = _read(source, folder, layout)
    labels = [label.strip() for label in meta["labels"]]
    if points.ndim != 3 or points.shape[2] == 0:
        raise MovementError(f"the C3D file holds no readable frame; {layout.describe()}")
    unit_text = meta["unit"]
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
    return Capture(
        format="c3d",
        reader=f"ezc3d {meta['version']}",
        t=np.arange(frames) / layout.rate,
        markers=markers,
        rate=layout.rate,
        vendor=meta["vendor"],
        length_unit=unit,
        unit_source="POINT:UNITS" if unit_text else "C3D default (no POINT:UNITS)",
        frames_announced=announced,
        frames_read=frames,
        columns=tuple(markers),
        notes=tuple(notes),
    )
