"""Readers of lab files (service.domain.recordings), without the service: real recordings of
three vendors (tests/data/README.md), marker names, gaps, CSV headers by name, units, and
hostile C3D files built with the reader's own writer (ezc3d) and patched bytes.

Every number is checked against an independent read: ezc3d's raw points for C3D, the CSV and
TRC cells split by hand for the text formats.
"""

from __future__ import annotations

import csv
import re
import struct
import time
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from service.domain.movements import MovementError
from service.domain.recordings import (
    Capture,
    FileOptions,
    find_marker,
    inspect_c3d,
    map_columns,
    read_captures,
    read_file,
)
from service.domain.recordings.columns import ColumnError
from solver.measurement import fill_gaps
from tests import recording_subjects as subjects

DATA = Path(__file__).resolve().parents[1] / "data"


def _capture(name: str, **options: object) -> Capture:
    (capture,) = read_captures(DATA / name, FileOptions(**options))  # type: ignore[arg-type]
    return capture


def _raw_c3d(name: str) -> tuple[list[str], np.ndarray, str]:
    """Labels, points (4, n, frames) in the file's unit, and the unit, read by ezc3d alone."""
    c3d = ezc3d.c3d(str(DATA / name))
    point = c3d["parameters"]["POINT"]
    return point["LABELS"]["value"], c3d["data"]["points"], point["UNITS"]["value"][0]


# --- real recordings ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, bare, label, unit, scale, vendor",
    [
        ("vicon_nexus_upper_limb.c3d", "wrist", "Daphnee:WRIST", "mm", 1e-3, "Vicon Vicon Nexus"),
        ("optitrack_tennis_serve.c3d", "rwra", "Derrick:RWRA", "m", 1.0, "OptiTrack Motive"),
        ("ktk_racing_propulsion.c3d", "armr1", "ArmR1", "m", 1.0, ""),
    ],
)
def test_real_c3d_files_read_by_ezc3d_in_metres(
    name: str, bare: str, label: str, unit: str, scale: float, vendor: str
) -> None:
    capture = _capture(name)
    labels, points, raw_unit = _raw_c3d(name)
    assert capture.reader.startswith("ezc3d ") and capture.vendor == vendor
    assert (capture.length_unit, capture.unit_source, raw_unit) == (unit, "POINT:UNITS", unit)
    assert capture.frames_announced == capture.frames_read == points.shape[2] == 300
    assert find_marker(list(capture.markers), bare, "hand") == label
    i = labels.index(label)
    for k in (0, 123, 299):
        np.testing.assert_allclose(capture.markers[label][k], points[:3, i, k] * scale, rtol=1e-12)
    assert capture.t[1] == pytest.approx(1 / capture.rate)


def test_the_vicon_trial_as_nexus_csv_equals_its_c3d() -> None:
    """The same Vicon trial exported as C3D and as Nexus CSV: the same positions (the CSV
    has six significant digits: within half of 0.01 mm), read from the header rows by name,
    units from its units row, gaps as blank cells where the C3D has NaN."""
    csv_capture = _capture("vicon_nexus_upper_limb.csv")
    c3d_capture = _capture("vicon_nexus_upper_limb.c3d")
    assert csv_capture.format == "nexus_csv" and csv_capture.unit_source == "units row"
    assert list(csv_capture.markers) == list(c3d_capture.markers)
    assert csv_capture.rate == 100.0 and csv_capture.frames_read == 300
    for label in csv_capture.markers:
        a, b = csv_capture.markers[label], c3d_capture.markers[label]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_allclose(a, b, atol=5e-6, equal_nan=True)  # 0.01 mm digits
    rows = list(csv.reader((DATA / "vicon_nexus_upper_limb.csv").open()))
    column = rows[2].index("Daphnee:STYLr")
    x_mm = float(rows[5 + 200][column])  # frame 201 of the file, 200 of the capture
    assert csv_capture.markers["Daphnee:STYLr"][200, 0] == pytest.approx(x_mm * 1e-3, abs=1e-12)


def test_a_trc_file_read_by_name_in_its_units_and_says_frames_missing() -> None:
    capture = _capture("pyomeca_upper_limb.trc")
    assert capture.format == "trc" and (capture.length_unit, capture.unit_source) == ("mm", "Units")
    assert (capture.frames_announced, capture.frames_read) == (652, 93)
    assert "announces 652 frames" in capture.notes[0]
    lines = (DATA / "pyomeca_upper_limb.trc").read_text().splitlines()
    names = lines[3].split(",")
    row = lines[6 + 40].split(",")
    at = names.index("WRIST")
    expected = [float(v) * 1e-3 for v in row[at : at + 3]]
    np.testing.assert_allclose(capture.markers["WRIST"][40], expected, rtol=1e-12)
    assert capture.t[40] == pytest.approx(float(row[1]) - float(lines[6].split(",")[1]))


def test_real_gaps_filled_or_refused_with_time_and_length() -> None:
    """Daphnee:STYLu misses 14 frames (0.14 s) from 0.37 s: refused at the default max_gap,
    filled at 0.15 s with its three gaps reported; the kineticstoolkit file's ScapulaR1
    misses 14 frames at 70 Hz (0.2 s)."""
    options = {"hand": "stylu", "shoulder": "acro_tip", "plane": "xz"}
    with pytest.raises(MovementError) as refused:
        read_file(DATA / "vicon_nexus_upper_limb.c3d", FileOptions(**options))
    message = str(refused.value)
    assert "'Daphnee:STYLu' (hand) is missing for 14 frames (0.14 s) from 0.37 s" in message
    assert "max_gap = 0.1 s" in message
    (movement,) = read_file(
        DATA / "vicon_nexus_upper_limb.c3d", FileOptions(**options, max_gap=0.15)
    )
    gaps = movement.details["gaps_filled"]
    assert [(g["start"], g["end"], g["frames"]) for g in gaps] == [
        (0.37, 0.5, 14),
        (0.52, 0.54, 3),
        (0.57, 0.68, 12),
    ]
    assert np.isfinite(movement.values).all()
    with pytest.raises(MovementError, match=r"'ScapulaR1' \(shoulder\) is missing for 14 frames"):
        read_file(
            DATA / "ktk_racing_propulsion.c3d", FileOptions(hand="GloveR1", shoulder="scapular1")
        )
    (glove,) = read_file(DATA / "ktk_racing_propulsion.c3d", FileOptions(hand="GloveR1"))
    assert [g["frames"] for g in glove.details["gaps_filled"]] == [1] * len(
        glove.details["gaps_filled"]
    ) and len(glove.details["gaps_filled"]) >= 5


def test_a_spline_fills_a_real_marker_within_a_millimetre() -> None:
    """Frames cut out of a complete real marker (Daphnee:STYLr, 100 Hz) are filled within
    a millimetre of the recorded positions (a 5-frame and a 9-frame gap; 0.56 mm found)."""
    capture = _capture("vicon_nexus_upper_limb.c3d")
    truth = capture.markers["Daphnee:STYLr"]
    holed = truth.copy()
    holed[100:105] = np.nan
    holed[200:209] = np.nan
    filled, gaps = fill_gaps(capture.t, holed, max_gap=0.1)
    assert [(g.first, g.samples) for g in gaps] == [(100, 5), (200, 9)]
    assert np.max(np.abs(filled - truth)) < 1e-3


# --- marker names -------------------------------------------------------------------------


def test_marker_names_with_or_without_prefix_any_case() -> None:
    labels = ["Daphnee:WRIST", "Daphnee:STYLr", "boite:gauche_ext", "Other:STYLr"]
    assert find_marker(labels, "WRIST", "hand") == "Daphnee:WRIST"
    assert find_marker(labels, "daphnee:wrist", "hand") == "Daphnee:WRIST"
    assert find_marker(labels, "Daphnee:STYLR", "hand") == "Daphnee:STYLr"
    with pytest.raises(MovementError) as ambiguous:
        find_marker(labels, "stylr", "hand")
    assert "ambiguous" in str(ambiguous.value)
    assert "'Daphnee:STYLr', 'Other:STYLr'" in str(ambiguous.value)
    with pytest.raises(MovementError) as missed:
        find_marker(labels, "WRST", "hand")
    assert "no marker 'WRST' (hand); closest: ['Daphnee:WRIST']" in str(missed.value)


# --- CSV headers by name ------------------------------------------------------------------


def _csv(tmp_path: Path, text: str, **options: object) -> list:
    path = tmp_path / "samples.csv"
    path.write_text(text)
    return read_file(path, FileOptions(**options))  # type: ignore[arg-type]


def test_joint_columns_by_name_not_position(tmp_path: Path) -> None:
    (movement,) = _csv(tmp_path, "t,q2,q1\n0,0.5,0.1\n0.1,0.6,0.2\n0.2,0.7,0.3\n0.3,0.8,0.4\n")
    np.testing.assert_allclose(movement.values[0], [0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(movement.values[1], [0.5, 0.6, 0.7, 0.8])
    assert movement.details["columns"] == ["q1", "q2"]


@pytest.mark.parametrize(
    "header, message",
    [
        ("t,q1,q1", "names 'q1' twice"),
        ("t,q1,q3", "missing ['q2']"),
        ("t,theta0,q1", "indices start at 1"),
        ("t,theta1,q1", "names 'q1' twice ('theta1' in column 2, 'q1' in column 3)"),
        ("t," + ",".join(f"q{i}" for i in range(1, 10)), "at most 8 coordinates"),
        ("t," + ",".join(f"q{i}" for i in range(1, 102)), "at most 8 coordinates"),
        ("time,wrist", "cannot be mapped: ['wrist']"),
        ("t,x,y,q1", "columns of hand_path and trajectory"),
        ("t,hand_x,hand_y,elbow_x", "every marker needs NAME_x, NAME_y"),
    ],
)
def test_headers_that_cannot_be_mapped_are_refused_naming_them(header: str, message: str) -> None:
    with pytest.raises(ColumnError, match=re.escape(message)) as e:
        map_columns(header.split(","))
    assert "expected" in str(e.value) or "NAME_" in str(e.value) or "q1..q" in str(e.value)


def test_marker_csv_columns_shoulder_and_elbow_as_from_c3d(tmp_path: Path) -> None:
    """``t, HAND_x, HAND_y, SHO_x, SHO_y`` (a 2-D marker CSV): the hand is taken relative to
    the shoulder column, as from a C3D marker."""
    t = np.linspace(0, 1, 21)
    x, y = 0.3 + 0.14 * t, 0.2 + 0.0 * t
    rows = "\n".join(f"{a:.4f},{b:.6f},{c:.6f},0.1,0.05" for a, b, c in zip(t, x, y, strict=True))
    (movement,) = _csv(
        tmp_path, "t,SHO_x,HAND_y,HAND_x,SHO_y\n" + _reorder(rows), hand="hand", shoulder="sho"
    )
    np.testing.assert_allclose(movement.values[0], x - 0.1, atol=1e-9)
    np.testing.assert_allclose(movement.values[1], y - 0.05, atol=1e-9)
    assert movement.details["hand"] == "HAND" and movement.details["shoulder"] == "SHO"


def _reorder(rows: str) -> str:
    """Rows ``t, hx, hy, sx, sy`` written in the header's order ``t, SHO_x, HAND_y, HAND_x,
    SHO_y``."""
    out = []
    for row in rows.splitlines():
        t, hx, hy, sx, sy = row.split(",")
        out.append(",".join([t, sx, hy, hx, sy]))
    return "\n".join(out) + "\n"


def test_csv_errors_give_line_and_column(tmp_path: Path) -> None:
    with pytest.raises(MovementError, match=r"line 3, column 2 \(x\): 'abc' is not a number"):
        _csv(tmp_path, "t,x,y\n0,0.1,0.2\n0.1,abc,0.2\n")
    with pytest.raises(MovementError, match=r"line 2, column 1 \(t\): a value is needed"):
        _csv(tmp_path, "t,x,y\n,0.1,0.2\n0.1,0.1,0.2\n")


def test_csv_blank_cells_are_gaps(tmp_path: Path) -> None:
    t = np.linspace(0, 1, 101)
    x, y = 0.3 + 0.1 * np.sin(t), 0.2 + 0.05 * t**2
    cells = [[f"{a:.3f}", f"{b:.9f}", f"{c:.9f}"] for a, b, c in zip(t, x, y, strict=True)]
    for k in (40, 41, 42):
        cells[k][1] = ""
    (movement,) = _csv(tmp_path, "t,x,y\n" + "\n".join(",".join(c) for c in cells) + "\n")
    assert movement.details["gaps_filled"] == [
        {"marker": "hand", "start": 0.4, "end": 0.42, "frames": 3}
    ]
    np.testing.assert_allclose(movement.values[0], x, atol=1e-7)


# --- units --------------------------------------------------------------------------------


def test_csv_in_mm_or_degrees_without_a_unit_is_refused_with_the_hint(tmp_path: Path) -> None:
    t = np.linspace(0, 1, 11)
    mm = "t,x,y\n" + "".join(f"{a:.2f},{300 + 140 * a:.3f},{200.0:.3f}\n" for a in t)
    with pytest.raises(MovementError) as refused:
        _csv(tmp_path, mm)
    assert "this looks like mm: set length_unit" in str(refused.value)
    assert "more than 3 x the arm (0.645 m)" in str(refused.value)
    (movement,) = _csv(tmp_path, mm, length_unit="mm")
    np.testing.assert_allclose(movement.values[0], 0.3 + 0.14 * t, atol=1e-9)
    deg = "t,q1,q2\n" + "".join(f"{a:.2f},{-97 + 30 * a:.3f},{45.0:.3f}\n" for a in t)
    with pytest.raises(MovementError) as refused:
        _csv(tmp_path, deg)
    assert "this looks like degrees: set angle_unit" in str(refused.value)
    (joints,) = _csv(tmp_path, deg, angle_unit="deg")
    np.testing.assert_allclose(joints.values[1], np.full(11, np.pi / 4))


def test_windows_past_the_end_are_cut_and_say_so() -> None:
    (movement,) = read_file(
        DATA / "optitrack_tennis_serve.c3d",
        FileOptions(hand="RWRA", shoulder="RSHO", plane="xz", start=4.0, end=12.0),
    )
    assert movement.details["window"] == pytest.approx([4.0, 5.98])
    assert movement.details["window_asked"] == [4.0, 12.0]
    assert "was cut to 4-5.98 s" in movement.details["notes"][0]
    with pytest.raises(MovementError, match="holds 0 frames"):
        read_file(DATA / "optitrack_tennis_serve.c3d", FileOptions(hand="RWRA", start=50, end=60))


def test_no_shoulder_marker_takes_the_stated_position(tmp_path: Path) -> None:
    t = np.linspace(0, 1, 11)
    text = "t,x,y\n" + "".join(f"{a:.2f},{0.3 + 0.14 * a:.4f},0.5\n" for a in t)
    (movement,) = _csv(tmp_path, text, shoulder_position=(0.1, 0.2))
    np.testing.assert_allclose(movement.values[0], 0.2 + 0.14 * t, atol=1e-9)
    np.testing.assert_allclose(movement.values[1], 0.3, atol=1e-9)
    assert movement.details["shoulder_position"] == [0.1, 0.2]


# --- hostile C3D files --------------------------------------------------------------------


def _written(tmp_path: Path, frames: int = 120) -> Path:
    """A C3D file written by ezc3d: 3 markers in mm at 100 Hz."""
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ["S:RSHO", "S:RELB", "S:RFIN"]
    points = np.ones((4, 3, frames))
    points[:3] = np.arange(frames)[None, None, :] + np.arange(3)[None, :, None] * 100.0
    c3d["data"]["points"] = points
    path = tmp_path / "written.c3d"
    c3d.write(str(path))
    return path


def _patched(path: Path, changes: list[tuple[int, bytes]], keep: int | None = None) -> Path:
    data = bytearray(path.read_bytes())
    for offset, value in changes:
        data[offset : offset + len(value)] = value
    out = path.with_name(f"patched-{len(list(path.parent.iterdir()))}.c3d")
    out.write_bytes(bytes(data[:keep] if keep is not None else data))
    return out


def _parameter(path: Path, name: str) -> int:
    return inspect_c3d(path.read_bytes()).parameters[name].offset


def test_hostile_c3d_files_are_refused_quickly(tmp_path: Path) -> None:
    """Each is refused by the check against its own header within a second: no points with
    2.1e9 frames announced, no points with 2000 frames, a body cut at the data block, a data
    pointer at block 60000, rates of 1e-30 and 1e30 Hz."""
    path = _written(tmp_path)
    layout = inspect_c3d(path.read_bytes())
    start = (layout.data_start - 1) * 512
    used, frames, rate = (_parameter(path, n) for n in ("POINT:USED", "POINT:FRAMES", "POINT:RATE"))
    cases = {
        "POINT:USED is 0": [
            (used, struct.pack("<h", 0)),
            (2, struct.pack("<H", 0)),
            (8, struct.pack("<H", 0xFFFF)),
            (frames, struct.pack("<h", -1)),
        ],
        "POINT:USED is 0 ": [(used, struct.pack("<h", 0)), (frames, struct.pack("<h", 2000))],
        "data block starts at byte 30719488": [(16, struct.pack("<H", 60000))],
        "outside [1, 100000] Hz": [(rate, struct.pack("<f", 1e-30))],
        "outside [1, 100000] Hz ": [(rate, struct.pack("<f", 1e30))],
    }
    for message, changes in cases.items():
        hostile = _patched(path, changes)
        began = time.monotonic()
        with pytest.raises(MovementError, match=message.strip().replace("[", r"\[")):
            read_file(hostile, FileOptions(hand="RFIN"))
        assert time.monotonic() - began < 1.0
    assert ezc3d.c3d(str(_patched(path, cases["outside [1, 100000] Hz"])))["parameters"]["POINT"][
        "RATE"
    ]["value"][0] == pytest.approx(1e-30)  # the patch is where ezc3d reads
    cut = _patched(path, [], keep=start)
    with pytest.raises(MovementError, match="past the end of the file|no readable frame"):
        read_file(cut, FileOptions(hand="RFIN"))
    with pytest.raises(MovementError, match="not a C3D file"):
        read_file(_patched(path, [(1, b"\x00")]), FileOptions(hand="RFIN", format="c3d"))


def test_a_c3d_body_shorter_than_announced_is_read_as_far_as_it_goes(tmp_path: Path) -> None:
    """Header and POINT:FRAMES say 120 frames, the body holds 60: 60 are read and the
    capture says so; the window past them is cut and says so."""
    path = _written(tmp_path)
    layout = inspect_c3d(path.read_bytes())
    half = _patched(path, [], keep=(layout.data_start - 1) * 512 + 60 * layout.frame_bytes)
    (capture,) = read_captures(half, FileOptions())
    assert (capture.frames_announced, capture.frames_read) == (120, 60)
    assert "announces 120 frames and holds 60" in capture.notes[0]
    np.testing.assert_allclose(capture.markers["S:RFIN"][59], [0.259, 0.259, 0.259])
    (movement,) = read_file(half, FileOptions(hand="rfin", start=0.0, end=1.19))
    assert movement.details["window"] == pytest.approx([0.0, 0.59])
    assert any("was cut" in n for n in movement.details["notes"])


def test_formats_recognised_by_content() -> None:
    from service.domain.recordings import detect_format

    assert detect_format((DATA / "vicon_nexus_upper_limb.c3d").read_bytes()[:4096]) == "c3d"
    assert detect_format((DATA / "pyomeca_upper_limb.trc").read_bytes()[:4096]) == "trc"
    assert detect_format((DATA / "vicon_nexus_upper_limb.csv").read_bytes()[:4096]) == "nexus_csv"
    assert detect_format(b"SPEED,t\n1,2\n") == "csv"  # byte 2 is 'P', but text


def test_the_looping_file_of_no_points_and_two_billion_frames_is_refused(tmp_path: Path) -> None:
    """The real Vicon file with POINT:USED 0, header word 2 = 0, and
    TRIAL:ACTUAL_END_FIELD = 2.1e9 frames (two 16-bit words, low first): refused from its
    header in well under a second, before any frame is read."""
    source = tmp_path / "vicon.c3d"
    source.write_bytes((DATA / "vicon_nexus_upper_limb.c3d").read_bytes())
    end = inspect_c3d(source.read_bytes()).parameters["TRIAL:ACTUAL_END_FIELD"]
    frames = 2_100_000_000
    hostile = _patched(
        source,
        [
            (_parameter(source, "POINT:USED"), struct.pack("<h", 0)),
            (2, struct.pack("<H", 0)),
            (end.offset, struct.pack("<HH", frames & 0xFFFF, frames >> 16)),
        ],
    )
    assert inspect_c3d(hostile.read_bytes()).parameters["TRIAL:ACTUAL_END_FIELD"].values == (
        float(frames & 0xFFFF),
        float(frames >> 16),
    )
    began = time.monotonic()
    with pytest.raises(MovementError, match="holds no 3-D points"):
        read_file(hostile, FileOptions(hand="WRIST"))
    assert time.monotonic() - began < 1.0


def test_duplicate_c3d_labels_are_kept_apart(tmp_path: Path) -> None:
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ["A", "A", "A", "B"]
    points = np.ones((4, 4, 10))
    points[0] = np.arange(4)[:, None]
    c3d["data"]["points"] = points
    c3d.write(str(tmp_path / "dup.c3d"))
    (capture,) = read_captures(tmp_path / "dup.c3d", FileOptions())
    assert list(capture.markers) == ["A", "A#2", "A#3", "B"]
    assert [capture.markers[n][0, 0] for n in capture.markers] == [0.0, 1e-3, 2e-3, 3e-3]
    assert capture.unit_source == "C3D default (no POINT:UNITS)"


def test_a_file_that_crashes_ezc3d_is_a_refusal_not_a_crash(tmp_path: Path) -> None:
    """One byte of the OptiTrack file's parameter section (the record of POINT:DESCRIPTIONS,
    byte 652, 1 -> 236: the group id turns negative) makes ezc3d 1.7.2 fault (SIGSEGV, found
    by mutating the test files); read in its own process, it is a refusal naming the
    signal, and this process goes on."""
    source = tmp_path / "tennis.c3d"
    source.write_bytes((DATA / "optitrack_tennis_serve.c3d").read_bytes())
    hostile = _patched(source, [(651, bytes([236]))])
    assert "POINT:DESCRIPTIONS" not in inspect_c3d(hostile.read_bytes()).parameters
    with pytest.raises(
        MovementError, match="not a readable C3D file: the reader stopped on signal SIGSEGV"
    ):
        read_file(hostile, FileOptions(hand="RWRA"))


# --- the readers' markers into movements: segments, plane, lengths ------------------------


def _marker_csv(tmp_path: Path, markers_mm: dict[str, np.ndarray], t: np.ndarray) -> Path:
    """``t, NAME_x, NAME_y[, NAME_z]`` in mm, NaN written as blank cells."""
    dims = next(iter(markers_mm.values())).shape[1]
    header = ["t", *(f"{name}_{axis}" for name in markers_mm for axis in "xyz"[:dims])]
    rows = [
        [
            f"{ti:.6f}",
            *("" if np.isnan(v) else f"{v:.5f}" for m in markers_mm.values() for v in m[j]),
        ]
        for j, ti in enumerate(t)
    ]
    path = tmp_path / "trial.csv"
    with path.open("w", newline="") as f:
        csv.writer(f).writerows([header, *rows])
    return path


def test_a_3d_marker_csv_with_gaps_becomes_its_four_reaches(tmp_path: Path) -> None:
    """The synthetic acceptance trial as a marker CSV in mm with its two 50 ms gaps: the
    readers fill the gaps (listed), then segmentation finds the 4 reaches within 20 ms, the
    plane within 1 deg of the truth, the lengths within 3 mm; markers named by bare names."""
    trial = subjects.trial(seed=0)
    path = _marker_csv(tmp_path, trial.markers_mm, trial.t)
    options = FileOptions(
        hand="rwra",
        shoulder="rsho",
        elbow="relb",
        length_unit="mm",
        plane="auto",
        segment="auto",
        model={"type": "planar2"},
        ik="auto",
    )
    found = read_file(path, options)
    assert [m.segment for m in found] == [0, 1, 2, 3]
    normal, _ = subjects.plane_axes()
    for movement, (start, end) in zip(found, trial.windows, strict=True):
        details = movement.details
        assert (details["hand"], details["shoulder"], details["elbow"]) == ("RWRA", "RSHO", "RELB")
        assert abs(details["window"][0] - start) < 0.02 and abs(details["window"][1] - end) < 0.02
        assert movement.t is not None and movement.t[0] == 0.0
        angle = np.degrees(np.arccos(min(1.0, abs(np.dot(details["plane_fit"]["normal"], normal)))))
        assert angle < 1.0
        l1, l2 = details["lengths_from_markers"]
        assert abs(l1 - subjects.L1) < 3e-3 and abs(l2 - subjects.L2) < 3e-3
        assert movement.model == {"type": "planar2", "l1": l1, "l2": l2}
        assert movement.ik == "elbow_down" and movement.warnings == []
    gaps = found[0].details["gaps_filled"]
    assert [(g["marker"], g["frames"]) for g in gaps] == [("RWRA", 10), ("RWRA", 10)]
    assert [g["start"] for g in gaps] == pytest.approx([s for s, _ in subjects.GAPS], abs=1e-6)


def test_a_planar_marker_csv_lies_in_z_0_and_keeps_its_coordinates(tmp_path: Path) -> None:
    """The trial's in-plane coordinates as ``t, RWRA_x, RWRA_y, RSHO_x, RSHO_y``: plane xy
    gives 4 movements whose samples are hand minus shoulder as written; plane auto is refused
    for planar markers, and ik auto for a plain x, y hand path (no elbow)."""
    trial = subjects.trial(seed=0)
    _, axes = subjects.plane_axes()
    planar = {name: trial.markers_mm[name] @ axes.T for name in ("RWRA", "RSHO")}
    path = _marker_csv(tmp_path, planar, trial.t)
    found = read_file(
        path, FileOptions(hand="RWRA", shoulder="RSHO", length_unit="mm", segment="auto")
    )
    assert len(found) == 4
    written = 1e-3 * (planar["RWRA"] - planar["RSHO"])
    for movement in found:
        inside = (trial.t >= movement.details["window"][0] - 1e-9) & (
            trial.t <= movement.details["window"][1] + 1e-9
        )
        present = np.all(np.isfinite(written[inside]), axis=1)
        np.testing.assert_allclose(movement.values.T[present], written[inside][present], atol=1e-8)
        assert movement.details["plane_fit"]["mode"] == "xy"
    with pytest.raises(MovementError, match="planar .*use plane xy"):
        read_file(path, FileOptions(hand="RWRA", length_unit="mm", plane="auto"))
    hand = tmp_path / "hand.csv"
    hand.write_text("t,x,y\n" + "".join(f"{0.01 * i},{0.3 + 0.001 * i},0.2\n" for i in range(50)))
    with pytest.raises(MovementError, match="ik 'auto' .* elbow_down or elbow_up"):
        read_file(hand, FileOptions(model={"type": "planar2"}, ik="auto"))
