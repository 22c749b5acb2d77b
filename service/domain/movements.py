"""Measured movements: from samples or files to stored rows with their projections.

A :class:`Recording` is one measured movement in SI units: joint samples
(``source = "trajectory"``) or x-y samples of the hand (``"hand_path"``), with its labels
(subject, session, trial), the model its coordinates belong to and how it was made. It comes
from the JSON body of ``POST /v1/movements`` or from a file (:mod:`service.domain.recordings`:
CSV with several trials, C3D motion capture). :func:`store` projects it and writes a
:class:`~service.core.tables.Movement` with one :class:`~service.core.tables.MovementFeature` per
coefficient vector:

- joint samples: the joint projection (``solver.expansion.projection.project_trajectory``); with a
  planar2 model also the hand path of its forward kinematics;
- hand samples: the hand path in the chord frame (always) and in the paper's y(x) form
  (when its abscissa is monotone, which noise usually prevents); with ``ik`` and a planar2
  model also the joint angles by inverse kinematics and their joint projection.

The stored measured movements are searched by :func:`service.domain.search.nearest` (``target
"measured"``): the same exact KNN index and filters as computed ones.

The functions take a session inside a transaction and never commit.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from sqlalchemy import and_, or_, select
from sqlalchemy.orm import Session, undefer

from service.core.tables import Movement, MovementFeature
from service.domain import search
from service.domain.jobs import InvalidCursor
from service.domain.jobs import (
    _decode_cursor as decode_cursor,  # (created_at, id) cursors, as jobs'
)
from service.domain.jobs import _encode_cursor as encode_cursor
from solver.contract.spec import Planar2Spec
from solver.expansion.projection import (
    Projection,
    SampleError,
    project_hand_path,
    project_trajectory,
)
from solver.formulation.models import planar2
from solver.measurement import (
    PlaneFit,
    Segment,
    SegmentationOptions,
    axis_plane,
    check_movement,
    elbow_branch,
    fit_plane,
    in_plane,
    marker_noise,
    segment_lengths,
    segment_movements,
)

__all__ = [
    "MovementError",
    "InvalidCursor",
    "Recording",
    "MovementFilters",
    "IK_BRANCHES",
    "IK_CHOICES",
    "PLANES",
    "SEGMENT_MODES",
    "BRANCH_AGREEMENT",
    "MarkerOptions",
    "joint_angles",
    "hand_positions",
    "movements_of_markers",
    "segment_recording",
    "segmented",
    "project",
    "store",
    "get_movement",
    "list_movements",
    "query_of_movement",
]

#: Inverse-kinematics branches of the planar2 arm. ``elbow_down``: ``0 <= theta2 <= pi``,
#: the branch of ``solver.formulation.models.planar2.inverse_kinematics`` and of the computed
#: movements
#: (the elbow lies clockwise of the shoulder-to-hand line, below it when y points up);
#: ``elbow_up``: its mirror image in that line, ``-pi <= theta2 <= 0``.
IK_BRANCHES = ("elbow_down", "elbow_up")
#: Values of ``ik``: none, a branch, or ``auto``: the branch the elbow marker lies on.
IK_CHOICES = ("none", "auto", *IK_BRANCHES)
#: Movement planes of 3-D markers: fitted (``auto``) or one of the file's axis planes.
PLANES = ("auto", "xy", "xz", "yz")
#: ``none``: the trial (or window) is one movement; ``auto``: the movements found in it.
SEGMENT_MODES = ("none", "auto")
#: Below this fraction of samples on the elbow marker's branch, ``elbow_branch_mixed``.
BRANCH_AGREEMENT = 0.9


class MovementError(ValueError):
    """A recording that cannot be stored; the message says why (the API answers 422).

    ``fields``: figures the answer carries beside the message (a sample's time, ...).
    """

    def __init__(self, message: str, **fields: Any) -> None:
        super().__init__(message)
        self.fields = fields


@dataclass
class Recording:
    """One measured movement, in SI units (s, rad, m).

    Attributes
    ----------
    source : "trajectory" or "hand_path"
    t : ndarray, shape (K,), or None
        Sample times (a hand path may come without them).
    values : ndarray, shape (n, K)
        Joint angles (trajectory) or hand x, y (hand path).
    model : dict or None
        Model spec (``{"type": "planar2", "l1": ..., "l2": ...}``) of the coordinates or of
        the inverse kinematics.
    ik : "none", "elbow_down" or "elbow_up"
        Joint angles of a hand path by planar2 inverse kinematics (:data:`IK_BRANCHES`).
    joint : dict
        Options of the joint projection (``basis``, ``m``, ``order``, ``rule``, ...).
    hand : dict
        Options of the hand-path projections (``order``, ``threshold``, ``order_max``, ``rule``).
    labels : dict
        ``label``, ``subject``, ``session``, ``trial``.
    units : dict
        The units the samples were given in.
    details : dict
        Where the movement came from (file, markers, plane, window, ...).
    segment : int or None
        Its index among the movements found in its trial (``segment: "auto"``).
    warnings : list of dict or None
        ``{"code", "message", ...}`` of the checks; ``None``: :func:`store` checks the
        hand's samples itself.
    extra_samples : dict
        Per-sample series stored with the samples (``out_of_plane``, m).
    """

    source: Literal["trajectory", "hand_path"]
    t: np.ndarray | None
    values: np.ndarray
    model: dict[str, Any] | None = None
    ik: str = "none"
    joint: dict[str, Any] = field(default_factory=dict)
    hand: dict[str, Any] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    details: dict[str, Any] = field(default_factory=dict)
    segment: int | None = None
    warnings: list[dict[str, Any]] | None = None
    extra_samples: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class MarkerOptions:
    """How 3-D markers become movements (:func:`movements_of_markers`).

    Attributes
    ----------
    hand, shoulder, elbow : str or None
        Marker names (keys of the markers); the shoulder is the arm's origin.
    plane : "auto", "xy", "xz" or "yz"
        The movement plane: fitted by principal components, or a file axis plane.
    segment : "none" or "auto"
        The window as one movement, or the movements found in it.
    start, end : float or None
        The window, s from the first sample.
    ik : "none", "auto", "elbow_down" or "elbow_up"
        Joint angles by planar2 inverse kinematics; ``auto``: the elbow marker's branch.
    model : dict or None
        The model spec; ``given`` names the lengths the request gave (they win over
        measured ones).
    segmentation : SegmentationOptions
    """

    hand: str
    shoulder: str | None = None
    elbow: str | None = None
    plane: str = "xy"
    segment: str = "none"
    start: float | None = None
    end: float | None = None
    ik: str = "none"
    model: dict[str, Any] | None = None
    given: tuple[str, ...] = ()
    segmentation: SegmentationOptions = field(default_factory=SegmentationOptions)


@dataclass(frozen=True)
class MovementFilters:
    """Optional restrictions of a movement listing or search; ``None`` means any."""

    subject: str | None = None
    session: str | None = None
    trial: str | None = None
    label: str | None = None
    model: str | None = None
    #: The movements of one upload.
    upload_id: str | None = None
    #: A movement to leave out (the query's own).
    exclude: str | None = None


def _planar2(model: dict[str, Any] | None) -> Planar2Spec | None:
    return Planar2Spec.model_validate(model) if model and model.get("type") == "planar2" else None


def joint_angles(
    hand: np.ndarray, arm: Planar2Spec, branch: str, t: np.ndarray | None = None
) -> np.ndarray:
    """Planar2 joint angles of hand positions (eqs 56-57) on an :data:`IK_BRANCHES` branch.

    Raises
    ------
    MovementError
        A position out of the arm's reach (the message gives its time, its distance from
        the shoulder and the reach; so do the error's ``fields``) or an unknown branch.
    """
    if branch not in IK_BRANCHES:
        raise MovementError(f"ik must be one of {', '.join(IK_BRANCHES)}, got {branch!r}")
    distance = np.hypot(hand[0], hand[1])
    reach = (abs(arm.l1 - arm.l2), arm.l1 + arm.l2)
    tol = 1e-12 * reach[1]
    out = np.flatnonzero((distance > reach[1] + tol) | (distance < reach[0] - tol))
    if out.size:
        j = int(out[0])
        when = f"at t = {t[j]:.4g} s" if t is not None else f"at sample {j}"
        raise MovementError(
            f"the hand {when} is {distance[j]:.4g} m from the shoulder, outside the reach "
            f"{reach[0]:.4g}-{reach[1]:.4g} m of the arm (l1 = {arm.l1:.4g} m, l2 = "
            f"{arm.l2:.4g} m; {out.size} of {distance.size} samples are out of reach): check "
            "l1, l2 and the shoulder position, or store the hand path without 'ik'",
            time=None if t is None else float(t[j]),
            sample=j,
            distance=float(distance[j]),
            reach=[float(reach[0]), float(reach[1])],
            samples_out_of_reach=int(out.size),
        )
    try:
        q = planar2.inverse_kinematics(hand, arm)
    except ValueError as exc:
        raise MovementError(str(exc)) from None
    if branch == "elbow_up":  # mirror the elbow in the shoulder-to-hand line
        q = np.stack([2 * np.arctan2(hand[1], hand[0]) - q[0], -q[1]])
    return np.unwrap(q, axis=1)


def hand_positions(recording: Recording) -> np.ndarray | None:
    """The hand's positions ``(K, 2)`` of a recording: its hand path, or the planar2 forward
    kinematics of its joint samples; ``None`` without either."""
    values = np.asarray(recording.values, dtype=float)
    if recording.source == "hand_path":
        return values.T
    arm = _planar2(recording.model)
    if arm is None or values.shape[0] != 2:
        return None
    return np.asarray(planar2.forward_kinematics(values, arm)).T


def _checked(recording: Recording) -> list[dict[str, Any]]:
    """The at-rest and speed-peak warnings of a recording's hand samples (none without
    times or hand positions)."""
    hand = hand_positions(recording)
    if recording.t is None or hand is None or hand.shape[0] < 8:
        return []
    try:
        return check_movement(recording.t, hand).warnings
    except ValueError:
        return []  # samples the projection refuses with its own message


def _segmentation_error(exc: ValueError) -> MovementError:
    return MovementError(f"cannot find movements: {exc}")


def segment_recording(
    recording: Recording, options: SegmentationOptions
) -> tuple[list[Recording], dict[str, Any]]:
    """The movements found in a recording's hand samples, each a recording of its own.

    Joint samples are cut where their planar2 hand moves; the times of each movement start
    at 0 (its window, in the recording's times, is in ``details``).

    Raises
    ------
    MovementError
        No times, no hand positions, or no movement found.
    """
    hand = hand_positions(recording)
    if recording.t is None or hand is None:
        raise MovementError(
            "segment 'auto' needs sample times and the hand's positions (a hand path, or "
            "planar2 joint samples)"
        )
    t = np.asarray(recording.t, dtype=float)
    try:
        found = segment_movements(t, hand, options)
    except ValueError as exc:
        raise _segmentation_error(exc) from None
    report = _found(found.as_dict(), t, hand, options)
    out = []
    for segment in found.segments:
        inside = _inside(t, segment.window)
        out.append(
            replace(
                recording,
                t=t[inside] - t[inside][0],
                values=np.asarray(recording.values)[:, inside],
                segment=segment.index,
                warnings=segment.check.warnings,
                details={
                    **recording.details,
                    "window": [float(t[inside][0]), float(t[inside][-1])],
                    "segment": segment.as_dict(),
                    "segmentation": report,
                },
            )
        )
    return out, report


def segmented(
    recordings: list[Recording], options: SegmentationOptions
) -> list[tuple[Recording, dict[str, Any]]]:
    """Each recording's movements (:func:`segment_recording`) with its trial's report;
    recordings of markers, already cut by :func:`movements_of_markers`, are kept."""
    out = []
    for recording in recordings:
        if "segmentation" in recording.details:
            out.append((recording, recording.details["segmentation"]))
            continue
        parts, report = segment_recording(recording, options)
        out += [(part, report) for part in parts]
    return out


def _inside(t: np.ndarray, window: tuple[float, float]) -> np.ndarray:
    return (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)


def _found(
    report: dict[str, Any], t: np.ndarray, hand: np.ndarray, options: SegmentationOptions
) -> dict[str, Any]:
    """The trial's segmentation report without its segments (each movement has its own);
    no movement found is an error naming the figures."""
    if not report["segments"]:
        moved = float(np.max(np.linalg.norm(hand - hand[0], axis=1)))
        raise MovementError(
            f"segment 'auto' found no movement in {t[-1] - t[0]:.3g} s: the hand moves at "
            f"most {moved:.3g} m from where it starts (min_amplitude {options.min_amplitude:g}"
            f" m), the speed threshold is {report['threshold']:.3g} m/s; "
            f"{len(report['discarded'])} shorter runs were discarded",
            discarded=report["discarded"],
        )
    return {
        "mode": "auto",
        "found": len(report["segments"]),
        **{k: v for k, v in report.items() if k != "segments"},
    }


def _marker(
    markers: dict[str, np.ndarray], name: str | None, role: str, t: np.ndarray, window: np.ndarray
) -> np.ndarray | None:
    """A named marker's positions, without gaps in the window."""
    if name is None:
        return None
    if name not in markers:
        raise MovementError(f"no marker {name!r} ({role}); the markers are {sorted(markers)}")
    points = np.asarray(markers[name], dtype=float)
    if points.shape != (t.size, 3):
        raise MovementError(
            f"marker {name!r} ({role}) has shape {points.shape}, expected ({t.size}, 3)"
        )
    missing = np.flatnonzero(window & ~np.all(np.isfinite(points), axis=1))
    if missing.size:
        raise MovementError(
            f"marker {name!r} ({role}) is missing in {missing.size} frames of the window, "
            f"the first at {t[missing[0]]:g} s; fill its gaps first",
            time=float(t[missing[0]]),
        )
    return points


def movements_of_markers(
    t: np.ndarray, markers: dict[str, np.ndarray], options: MarkerOptions, template: Recording
) -> list[Recording]:
    """The movements of 3-D markers as hand-path recordings in their plane.

    Within the window ``start``-``end``, the movements are found from the hand marker's
    speed (``segment: "auto"``) or the window is one movement; each gets its plane (fitted
    or an axis plane) and the hand's coordinates in it relative to the shoulder, the
    segment lengths measured from the markers in 3-D (explicit ``l1``, ``l2`` win), the
    inverse-kinematics branch of the elbow marker, and its warnings.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Sample times, s.
    markers : dict
        Marker name -> positions ``(K, 3)`` in m, gaps filled.
    options : MarkerOptions
    template : Recording
        Labels, projection options, units and the file's details, copied to each movement.

    Raises
    ------
    MovementError
        Markers that are missing or have gaps, a window without samples, no movement found,
        an explicit branch the elbow marker contradicts, ``ik: "auto"`` without an elbow.
    """
    t = np.asarray(t, dtype=float)
    window = _window(t, options.start, options.end)
    hand = _marker(markers, options.hand, "hand", t, window)
    shoulder = _marker(markers, options.shoulder, "shoulder", t, window)
    elbow = _marker(markers, options.elbow, "elbow", t, window)
    assert hand is not None
    if elbow is not None and shoulder is None:
        raise MovementError("the elbow marker needs the shoulder marker (the arm's origin)")
    if options.ik == "auto" and elbow is None:
        raise MovementError("ik 'auto' takes the branch of the elbow marker: name it ('elbow')")
    rel_t = t[window]
    if options.segment == "auto":
        try:
            found = segment_movements(rel_t, hand[window], options.segmentation)
        except ValueError as exc:
            raise _segmentation_error(exc) from None
        report = _found(found.as_dict(), rel_t, hand[window], options.segmentation)
        pieces: list[tuple[np.ndarray, Segment | None]] = [
            (window & _inside(t, s.window), s) for s in found.segments
        ]
    else:
        report = {"mode": "none"}
        pieces = [(window, None)]
    noise = marker_noise(hand[window])
    out = []
    for inside, segment in pieces:
        part = {
            name: None if points is None else points[inside]
            for name, points in (("hand", hand), ("shoulder", shoulder), ("elbow", elbow))
        }
        out.append(_marker_movement(t[inside], part, noise, segment, report, options, template))
    return out


def _window(t: np.ndarray, start: float | None, end: float | None) -> np.ndarray:
    first = 0.0 if start is None else start
    last = t[-1] if end is None else end
    window = (t >= first - 1e-9) & (t <= last + 1e-9)
    if window.sum() < 4:
        raise MovementError(
            f"the window {first:g}-{last:g} s holds {int(window.sum())} frames; the "
            f"recording has {t.size} frames from {t[0]:g} to {t[-1]:g} s"
        )
    return window


def _plane(options: MarkerOptions, part: dict[str, np.ndarray | None], noise: float) -> PlaneFit:
    relative_noise = noise * np.sqrt(2.0) if part["shoulder"] is not None else noise
    try:
        if options.plane == "auto":
            return fit_plane(part["hand"], part["shoulder"], part["elbow"], relative_noise)
        return axis_plane(options.plane, part["hand"], part["shoulder"], relative_noise)
    except ValueError as exc:
        raise MovementError(f"plane: {exc}") from None


def _lengths(
    options: MarkerOptions, part: dict[str, np.ndarray | None]
) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """The model with the lengths used, and the lengths report."""
    model = options.model
    if part["elbow"] is None or part["shoulder"] is None:
        if model is None or model.get("type") != "planar2":
            return model, {}
        source = {n: "given" if n in options.given else "default" for n in ("l1", "l2")}
        arm = Planar2Spec.model_validate(model)
        used = {"l1": arm.l1, "l2": arm.l2}
        note = "no shoulder and elbow markers: the lengths are not measured; joint-space "
        note += "answers depend on " + ", ".join(
            f"{n} = {used[n]:.4g} m ({source[n]})" for n in used
        )
        return model, {"lengths": {"used": used, "source": source, "note": note}}
    measured = segment_lengths(part["shoulder"], part["elbow"], part["hand"])
    report: dict[str, Any] = {"measured": measured.as_dict()}
    if model is None or model.get("type") != "planar2":
        return model, {"lengths": report}
    used = {
        name: float(model[name]) if name in options.given else getattr(measured, name)
        for name in ("l1", "l2")
    }
    source = {name: "given" if name in options.given else "measured" for name in used}
    report.update(used=used, source=source)
    if options.given:
        report["note"] = (
            f"{' and '.join(options.given)} as given win over the measured "
            + ", ".join(f"{n} = {getattr(measured, n):.4g} m" for n in options.given)
        )
    return {**model, **used}, {
        "lengths": report,
        "lengths_from_markers": [measured.l1, measured.l2],
    }


def _branch(
    options: MarkerOptions, part: dict[str, np.ndarray | None], plane: PlaneFit, xy: np.ndarray
) -> tuple[str, dict[str, Any], list[dict[str, Any]]]:
    """The ik branch to use, its report and warnings."""
    if part["elbow"] is None or part["shoulder"] is None:
        return options.ik, {}, []
    found = elbow_branch(in_plane(part["elbow"] - part["shoulder"], plane), xy)
    warnings = []
    if found.agreement < BRANCH_AGREEMENT:
        warnings.append(
            {
                "code": "elbow_branch_mixed",
                "message": f"the elbow marker lies on the {found.branch} side of the "
                f"shoulder-to-hand line in only {found.agreement:.0%} of the samples (the arm "
                "passes near full extension, or the markers are not in one plane)",
                "agreement": found.agreement,
            }
        )
    if options.ik in IK_BRANCHES and options.ik != found.branch:
        raise MovementError(
            f"ik {options.ik!r} contradicts the elbow marker, which lies on the "
            f"{found.branch} side of the shoulder-to-hand line in {found.agreement:.0%} of the "
            f"samples: use ik 'auto' (or {found.branch!r})",
            branch=found.branch,
            agreement=found.agreement,
        )
    ik = found.branch if options.ik == "auto" else options.ik
    return ik, {"elbow_branch": found.as_dict()}, warnings


def _marker_movement(
    t: np.ndarray,
    part: dict[str, np.ndarray | None],
    noise: float,
    segment: Segment | None,
    report: dict[str, Any],
    options: MarkerOptions,
    template: Recording,
) -> Recording:
    hand = part["hand"]
    assert hand is not None
    plane = _plane(options, part, noise)
    relative = hand - part["shoulder"] if part["shoulder"] is not None else hand
    xy = in_plane(relative, plane)
    model, lengths = _lengths(options, part)
    ik, branch, branch_warnings = _branch(options, part, plane, xy)
    if segment is None:
        try:
            check = check_movement(t, hand, options.segmentation)
        except ValueError as exc:
            raise _segmentation_error(exc) from None
    else:
        check = segment.check
    plane_report = {"mode": options.plane, **plane.as_dict(), "warnings": plane.warnings}
    details = {
        **template.details,
        "hand": options.hand,
        "shoulder": options.shoulder,
        "elbow": options.elbow,
        "plane": options.plane,
        "plane_fit": plane_report,
        "window": [float(t[0]), float(t[-1])],
        "segment": segment.as_dict() if segment is not None else check.as_dict(),
        "segmentation": report,
        **lengths,
        **branch,
    }
    return replace(
        template,
        source="hand_path",
        t=t - t[0],
        values=xy,
        model=model,
        ik=ik,
        details=details,
        segment=None if segment is None else segment.index,
        warnings=[*check.warnings, *plane.warnings, *branch_warnings],
        extra_samples={"out_of_plane": plane.out_of_plane.tolist()},
    )


def _hand_projections(
    hand: np.ndarray, options: dict[str, Any], notes: list[str]
) -> list[Projection]:
    out = [project_hand_path(hand[0], hand[1], frame="chord", **options)]
    try:
        out.append(project_hand_path(hand[0], hand[1], frame="xy", **options))
    except SampleError as exc:
        notes.append(f"no hand path in the paper's y(x) form: {exc}")
    return out


def project(recording: Recording) -> tuple[list[Projection], dict[str, Any], list[str]]:
    """The projections of a recording, the samples to store and notes.

    The samples to store carry ``fitted``: each projection's expansion at the samples, by
    kind (joint values, or hand x-y), for plots of the fit and its residual.

    Raises
    ------
    MovementError
        Samples that do not project (the message is the projection's), a model or ``ik``
        that does not fit the samples.
    """
    projections, samples, notes = _projections(recording)
    samples["fitted"] = {p.kind: p.fitted.tolist() for p in projections if p.fitted is not None}
    return projections, samples, notes


def _projections(recording: Recording) -> tuple[list[Projection], dict[str, Any], list[str]]:
    notes: list[str] = []
    arm = _planar2(recording.model)
    values = np.asarray(recording.values, dtype=float)
    t = None if recording.t is None else np.asarray(recording.t, dtype=float)
    samples: dict[str, Any] = {"t": None if t is None else t.tolist()}
    try:
        if recording.source == "trajectory":
            if recording.ik != "none":
                raise MovementError("'ik' applies to hand paths; these are joint samples")
            assert t is not None
            projections = [project_trajectory(t, values, **recording.joint)]
            samples["values"] = values.tolist()
            if arm is not None:
                if values.shape[0] != 2:
                    raise MovementError(
                        "a planar2 movement has 2 joint angles, these samples have "
                        f"{values.shape[0]}"
                    )
                hand = planar2.forward_kinematics(values, arm)
                projections += _hand_projections(hand, recording.hand, notes)
            return projections, samples, notes
        if values.shape[0] != 2:
            raise MovementError(f"a hand path has x and y, got {values.shape[0]} rows")
        samples["x"], samples["y"] = values[0].tolist(), values[1].tolist()
        projections = _hand_projections(values, recording.hand, notes)
        if recording.ik != "none":
            if arm is None:
                raise MovementError("'ik' needs a planar2 model (its l1 and l2)")
            if t is None:
                raise MovementError("'ik' needs the sample times 't' of the hand path")
            q = joint_angles(values, arm, recording.ik, t)
            samples["q"] = q.tolist()
            projections.append(project_trajectory(t, q, **recording.joint))
        return projections, samples, notes
    except SampleError as exc:
        raise MovementError(f"bad samples: {exc}") from None


def _endpoints(projection: Projection, samples: dict[str, Any]) -> list[float]:
    """Start then end positions: joint values, or the hand's x-y (as ``Feature.endpoints``)."""
    if projection.kind == "joint":
        q = np.asarray(samples.get("q") or samples["values"])
        return [*q[:, 0].tolist(), *q[:, -1].tolist()]
    assert projection.frame is not None
    return [float(v) for v in (*projection.frame["start"], *projection.frame["end"])]


def store(
    session: Session, recording: Recording, upload_id: str | None = None
) -> tuple[Movement, list[MovementFeature], list[str]]:
    """Project a recording and add its movement and feature rows to the session.

    Its warnings are the recording's, or those of :func:`check_movement` on its hand."""
    projections, samples, notes = project(recording)
    samples.update(recording.extra_samples)
    labels = recording.labels
    movement = Movement(
        label=labels.get("label", ""),
        subject=labels.get("subject", ""),
        session=labels.get("session", ""),
        trial=labels.get("trial", ""),
        model=(recording.model or {}).get("type", ""),
        source=recording.source,
        samples=samples,
        units=recording.units,
        details={
            **recording.details,
            "model": recording.model,
            "ik": recording.ik,
            "joint": recording.joint,
            "hand": recording.hand,
            "notes": notes,
        },
        segment=recording.segment,
        upload_id=upload_id,
        warnings=_checked(recording) if recording.warnings is None else recording.warnings,
    )
    session.add(movement)
    session.flush()
    rows = [
        MovementFeature(
            movement_id=movement.id,
            kind=p.kind,
            signature=search.parse_signature(p.signature)["space"],
            order=p.order,
            vector=p.vector,
            projection=p.as_dict(),
            endpoints=_endpoints(p, samples),
            label=movement.label,
            model=movement.model,
            subject=movement.subject,
            session=movement.session,
            trial=movement.trial,
        )
        for p in projections
    ]
    session.add_all(rows)
    session.flush()
    return movement, rows, notes


def get_movement(
    session: Session, movement_id: str, *, with_samples: bool = False
) -> Movement | None:
    """The movement ``movement_id`` (with its samples if asked), or ``None``."""
    options = [undefer(Movement.samples)] if with_samples else []
    return session.get(Movement, movement_id, options=options)


def features_of(session: Session, movement_ids: list[str]) -> dict[str, list[MovementFeature]]:
    """The feature rows of the given movements, by movement id."""
    out: dict[str, list[MovementFeature]] = {i: [] for i in movement_ids}
    if movement_ids:
        query = (
            select(MovementFeature)
            .where(MovementFeature.movement_id.in_(movement_ids))
            .order_by(MovementFeature.id)
        )
        for row in session.scalars(query):
            out[row.movement_id].append(row)
    return out


def _filtered(query: Any, filters: MovementFilters) -> Any:
    for column, value in (
        (Movement.subject, filters.subject),
        (Movement.session, filters.session),
        (Movement.trial, filters.trial),
        (Movement.label, filters.label),
        (Movement.model, filters.model),
        (Movement.upload_id, filters.upload_id),
    ):
        if value is not None:
            query = query.where(column == value)
    if filters.exclude is not None:
        query = query.where(Movement.id != filters.exclude)
    return query


def list_movements(
    session: Session, filters: MovementFilters, *, limit: int, cursor: str | None = None
) -> tuple[list[Movement], str | None]:
    """Movements newest first, ``limit`` per page; returns the page and the next cursor."""
    query = _filtered(select(Movement), filters)
    if cursor is not None:
        created, movement_id = decode_cursor(cursor)
        query = query.where(
            or_(
                Movement.created_at < created,
                and_(Movement.created_at == created, Movement.id < movement_id),
            )
        )
    query = query.order_by(Movement.created_at.desc(), Movement.id.desc()).limit(limit + 1)
    rows = list(session.scalars(query))
    more = len(rows) > limit
    next_cursor = encode_cursor(rows[limit - 1]) if more else None
    return rows[:limit], next_cursor


def query_of_movement(
    session: Session, movement_id: str, kind: str
) -> tuple[Movement | None, MovementFeature | None]:
    """The movement and its stored feature of ``kind``."""
    movement = session.get(Movement, movement_id)
    if movement is None:
        return None, None
    feature = session.scalars(
        select(MovementFeature)
        .where(MovementFeature.movement_id == movement_id, MovementFeature.kind == kind)
        .order_by(MovementFeature.id)
        .limit(1)
    ).first()
    return movement, feature
