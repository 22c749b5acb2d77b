"""Captures to measured movements: markers chosen, window cut, gaps filled, units checked.

For markers: the ``hand`` marker (the only one when the file has one), optionally the
``shoulder`` (the arm's origin; else the stated ``shoulder_position``, else the file's
origin) and the ``elbow``, named as :func:`~.matching.find_marker` matches them; cut to the
window ``start``-``end`` (s, a window reaching past the recording is cut to it and says so);
gaps of the markers used filled up to ``max_gap`` (:mod:`solver.measurement.gaps`). Then
:func:`~service.domain.movements.movements_of_markers` makes the movements of the window
(``segment: "auto"``: one per movement found from the hand's speed) in ``plane`` (``auto``:
fitted; ``xy``, ``xz`` or ``yz`` of the file's axes), with the segment lengths l1, l2
measured in 3-D (explicit ones win) and the elbow's inverse-kinematics branch; planar
markers (x, y) lie in the plane z = 0 and take plane ``xy``. A plain CSV hand path (``x,
y``) is kept as it is, relative to the ``shoulder_position`` (the upload route segments it).
For joint angles (CSV ``q1..qn``): the same window and gaps. Units not stated are checked
(:mod:`.units`), and every movement stays within the ranges of the JSON routes
(:func:`check_ranges`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from service.core.values import MAX_MAGNITUDE
from service.domain.movements import (
    PLANES,
    MarkerOptions,
    MovementError,
    Recording,
    movements_of_markers,
)
from solver.contract.spec import LIMITS, Planar2Spec
from solver.measurement import GapError, Segment, fill_gaps, segment_movements

from .arm4 import arm4_recording, is_arm4
from .capture import Capture, GapFill
from .files import FileOptions
from .matching import bare, find_marker
from .units import check_angles, check_reach

__all__ = ["MAX_SPAN", "check_ranges", "movement_of"]

#: Longest span of a stored movement, s (the fits' largest duration).
MAX_SPAN = 1e4


def check_ranges(t: np.ndarray, values: np.ndarray, what: str) -> None:
    """Refuse samples beyond the JSON routes' ranges: 2 to ``LIMITS["samples"]`` samples,
    magnitudes within ``MAX_MAGNITUDE``, a span within :data:`MAX_SPAN` s."""
    count = t.size
    if not 2 <= count <= LIMITS["samples"]:
        raise MovementError(
            f"{what} holds {count} samples; a movement has 2 to {LIMITS['samples']} "
            "(choose a window with start/end)"
        )
    largest = float(np.max(np.abs(values))) if values.size else 0.0
    if not largest <= MAX_MAGNITUDE or not float(np.max(np.abs(t))) <= MAX_MAGNITUDE:
        raise MovementError(f"{what}: values or times beyond ±{MAX_MAGNITUDE:g}")
    span = float(t[-1] - t[0])
    if not 0 < span <= MAX_SPAN:
        raise MovementError(f"{what} spans {span:g} s; a movement spans (0, {MAX_SPAN:g}] s")


def _window(capture: Capture, options: FileOptions) -> tuple[np.ndarray, dict[str, Any], str]:
    """The frames of the window, its details and a note when it was cut."""
    t = capture.t
    if not capture.timed:
        if options.start is not None or options.end is not None:
            raise MovementError("start/end need the sample times: the CSV has no t column")
        return np.ones(t.size, dtype=bool), {}, ""
    start = float(t[0]) if options.start is None else options.start
    end = float(t[-1]) if options.end is None else options.end
    if end < start:
        raise MovementError(f"the window ends ({end:g} s) before it starts ({start:g} s)")
    inside = (t >= start - 1e-9) & (t <= end + 1e-9)
    if inside.sum() < 4:
        raise MovementError(
            f"the window {start:g}-{end:g} s holds {int(inside.sum())} frames; {capture.describe()}"
        )
    used = [float(t[inside][0]), float(t[inside][-1])]
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    cut = (options.end is not None and end > t[-1] + step / 2) or (
        options.start is not None and start < t[0] - step / 2
    )
    note = (
        f"the window {start:g}-{end:g} s was cut to {used[0]:g}-{used[1]:g} s: the recording "
        f"runs from {t[0]:g} to {t[-1]:g} s"
        if cut
        else ""
    )
    details = {"window": used}
    if options.start is not None or options.end is not None:
        details["window_asked"] = [start, end]
    return inside, details, note


def _filled(
    t: np.ndarray, values: np.ndarray, name: str, role: str, max_gap: float
) -> tuple[np.ndarray, list[GapFill]]:
    try:
        filled, gaps = fill_gaps(t, values, max_gap)
    except GapError as exc:
        gap = exc.gap
        if gap is None:
            raise MovementError(f"{name!r} ({role}): {exc.reason} in the window") from None
        hint = (
            "raise max_gap or choose a window without it"
            if exc.reason.startswith("longer")
            else "nothing to fill it from on that side: move the window (start/end)"
        )
        raise MovementError(
            f"{name!r} ({role}) is missing for {gap.samples} frames ({gap.length:.3g} s) from "
            f"{gap.start:.6g} s to {gap.end:.6g} s, {exc.reason}; {hint}"
        ) from None
    return filled, [GapFill(name, g.start, g.end, g.samples) for g in gaps]


def _times(capture: Capture, t: np.ndarray) -> np.ndarray:
    """Stored times: from the window's first frame for motion capture, as written in a CSV."""
    return t if capture.format in ("csv", "marker_csv") else t - t[0]


def _arm(model: dict[str, Any] | None) -> float:
    """l1 + l2 of the model (planar2's defaults when it has none)."""
    defaults = Planar2Spec(type="planar2")
    model = model or {}
    return float(model.get("l1", defaults.l1)) + float(model.get("l2", defaults.l2))


def _common(capture: Capture, options: FileOptions) -> dict[str, Any]:
    details: dict[str, Any] = {
        "file": options.filename,
        "format": capture.format,
        "reader": capture.reader,
        "vendor": capture.vendor,
        "rate": capture.rate,
        "frames_announced": capture.frames_announced,
        "frames_read": capture.frames_read,
        "unit_source": capture.unit_source,
    }
    return details


def _labels(capture: Capture, options: FileOptions) -> dict[str, str]:
    return {
        "label": options.label,
        "subject": options.subject,
        "session": options.session,
        **capture.labels,
    }


def movement_of(capture: Capture, options: FileOptions) -> list[Recording]:
    """The measured movements of a capture (module notes): one, or one per movement found.

    Raises
    ------
    MovementError
        A marker the file does not have (with the closest names) or an ambiguous one, a
        window outside the recording, a gap too long, a unit that looks wrong, samples
        beyond the ranges of the JSON routes; from markers, no movement found (``segment:
        "auto"``), an ``ik`` branch the elbow marker contradicts, a plane that cannot be fitted.
    """
    inside, window, cut = _window(capture, options)
    t = capture.t[inside]
    notes = [*capture.notes, *([cut] if cut else [])]
    details = {**_common(capture, options), **window, "max_gap": options.max_gap}
    if capture.joints is not None:
        q = capture.joints[:, inside].T
        gaps: list[GapFill] = []
        for i, name in enumerate(capture.columns):
            q[:, i : i + 1], found = _filled(t, q[:, i : i + 1], name, "joint", options.max_gap)
            gaps += found
        if capture.unit_source == "assumed":
            check_angles(q.T, t)
        check_ranges(t, q, "the trajectory")
        return [
            Recording(
                "trajectory",
                _times(capture, t),
                q.T,
                model=options.model,
                ik=options.ik,
                joint=dict(options.joint),
                hand=dict(options.hand_options),
                labels=_labels(capture, options),
                units={"time": options.time_unit, "angle": capture.angle_unit},
                details={
                    **details,
                    "columns": list(capture.columns),
                    "samples": int(t.size),
                    "gaps_filled": [g.as_dict() for g in gaps],
                    "notes": notes,
                },
            )
        ]
    return _hand_movement(capture, options, inside, details, notes)


def _hand_movement(
    capture: Capture,
    options: FileOptions,
    inside: np.ndarray,
    details: dict[str, Any],
    notes: list[str],
) -> list[Recording]:
    where = capture.describe()
    labels = list(capture.markers)
    if is_arm4(options.model):
        options = _arm4_names(options, labels)
    if options.hand is not None:
        hand_label = find_marker(labels, options.hand, "hand", where)
    elif len(labels) == 1:
        hand_label = labels[0]
    else:
        raise MovementError(f"name the hand marker ('hand'); {where}")
    if options.plane not in PLANES:
        raise MovementError(f"plane must be one of {', '.join(PLANES)}, got {options.plane!r}")
    if capture.dims == 2 and options.plane != "xy":
        raise MovementError(
            f"plane {options.plane!r}: the file's markers are planar (x, y only); use plane xy"
        )
    t = capture.t[inside]
    gaps: list[GapFill] = []

    def marker(name: str | None, role: str) -> tuple[str | None, np.ndarray | None]:
        if name is None:
            return None, None
        label = name if role == "hand" else find_marker(labels, name, role, where)
        points, found = _filled(t, capture.markers[label][inside], label, role, options.max_gap)
        gaps.extend(found)
        return label, points

    _, hand3 = marker(hand_label, "hand")
    shoulder_label, shoulder3 = marker(options.shoulder, "shoulder")
    elbow_label, elbow3 = marker(options.elbow, "elbow")
    assert hand3 is not None
    position = options.shoulder_position
    if shoulder3 is None and position is not None:
        if len(position) != capture.dims:
            raise MovementError(
                f"shoulder_position has {len(position)} coordinates; the file's markers have "
                f"{capture.dims}"
            )
        shoulder3 = np.broadcast_to(np.asarray(position, dtype=float), hand3.shape)
    origin = shoulder3 if shoulder3 is not None else np.zeros_like(hand3)
    if capture.unit_source == "assumed":
        check_reach(np.linalg.norm(hand3 - origin, axis=1), _arm(options.model), t)
    roles = {"hand": hand_label, "shoulder": shoulder_label, "elbow": elbow_label}
    details.update(
        {
            "markers": labels,
            "units": capture.length_unit,
            **roles,
            "shoulder_position": None if position is None else list(position),
            "plane": options.plane,
            "gaps_filled": [g.as_dict() for g in gaps],
        }
    )
    if capture.format in ("csv", "marker_csv"):
        details.update({"columns": list(capture.columns), "samples": int(t.size)})
    details["notes"] = notes
    template = Recording(
        "hand_path",
        _times(capture, t) if capture.timed else None,
        (hand3 - origin).T,
        model=options.model,
        ik=options.ik,
        joint=dict(options.joint),
        hand=dict(options.hand_options),
        labels=_labels(capture, options),
        units={
            "time": options.time_unit if capture.format == "csv" else "s",
            "length": capture.length_unit,
        },
        details=details,
    )
    if is_arm4(options.model):
        return _arm4_movements(capture, options, t, template, (shoulder3, elbow3, hand3))
    if capture.format == "csv":  # a plain hand path: segmented, if asked, by the upload route
        if options.ik == "auto":
            raise MovementError(
                "ik 'auto' takes the branch of the elbow marker; an x, y hand path has none: "
                "use ik elbow_down or elbow_up"
            )
        check_ranges(t, template.values, "the hand path")
        return [template]
    points = {"hand": hand3, "shoulder": shoulder3, "elbow": elbow3}
    found = movements_of_markers(
        t,
        {role: _spatial(p) for role, p in points.items() if p is not None},
        MarkerOptions(
            hand="hand",
            shoulder=None if shoulder3 is None else "shoulder",
            elbow=None if elbow3 is None else "elbow",
            plane=options.plane,
            segment=options.segment,
            start=float(t[0]),
            end=float(t[-1]),
            ik=options.ik,
            model=options.model,
            given=options.given,
            segmentation=options.segmentation,
        ),
        template,
    )
    out = []
    for movement in found:
        assert movement.t is not None
        check_ranges(movement.t, movement.values, "the hand path")
        out.append(replace(movement, details={**movement.details, **roles}))
    return out


def _arm4_names(options: FileOptions, labels: list[str]) -> FileOptions:
    """The arm's markers named by their roles when the request names none (a marker CSV's
    ``shoulder_x, .., elbow_x, .., hand_x`` or ``wrist_x``, ...)."""
    present = {bare(label).lower(): label for label in labels}
    roles = {"hand": ("hand", "wrist"), "shoulder": ("shoulder",), "elbow": ("elbow",)}
    named = {
        role: next((present[n] for n in names if n in present), None)
        for role, names in roles.items()
        if getattr(options, role) is None
    }
    return replace(
        options,
        hand=options.hand or named.get("hand"),
        shoulder=options.shoulder or named.get("shoulder"),
        elbow=options.elbow or named.get("elbow"),
    )


def _arm4_movements(
    capture: Capture,
    options: FileOptions,
    t: np.ndarray,
    template: Recording,
    markers: tuple[np.ndarray | None, np.ndarray | None, np.ndarray],
) -> list[Recording]:
    """The 4-DOF arm's movements of 3-D markers (:mod:`.arm4`): the window as one, or each
    movement found from the hand's speed (``segment: "auto"``) with its own window."""
    if capture.dims != 3:
        raise MovementError("the 4-DOF arm needs 3-D markers; the file's are planar (x, y)")
    shoulder, elbow, hand = markers
    windows: list[tuple[int, int, Segment | None]] = [(0, t.size, None)]
    if options.segment == "auto":
        try:
            found = segment_movements(t, hand, options.segmentation)
        except ValueError as exc:
            raise MovementError(f"segmentation: {exc}") from None
        if not found.segments:
            raise MovementError("segment auto: no movement found in the window")
        windows = [
            (
                int(np.searchsorted(t, seg.window[0])),
                int(np.searchsorted(t, seg.window[1], side="right")),
                seg,
            )
            for seg in found.segments
        ]
    out = []
    for lo, hi, seg in windows:
        part = slice(lo, hi)
        piece = replace(
            template,
            t=None if template.t is None else template.t[part] - template.t[lo] * (seg is not None),
            values=template.values[:, part],
            segment=None if seg is None else seg.index,
            details={
                **template.details,
                "window": [float(t[lo]), float(t[hi - 1])],
                **({"segment": seg.as_dict()} if seg is not None else {}),
            },
        )
        recording = arm4_recording(
            piece,
            None if shoulder is None else shoulder[part],
            None if elbow is None else elbow[part],
            hand[part],
            options.given,
        )
        assert recording.t is not None
        check_ranges(recording.t, recording.values, "the joint angles")
        out.append(replace(recording, ik="none"))
    return out


def _spatial(points: np.ndarray) -> np.ndarray:
    """Marker positions ``(K, 3)``: planar ones (x, y) in the plane z = 0."""
    if points.shape[1] == 3:
        return points
    return np.column_stack([points, np.zeros(points.shape[0])])
