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

from dataclasses import dataclass, field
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

__all__ = [
    "MovementError",
    "InvalidCursor",
    "Recording",
    "MovementFilters",
    "IK_BRANCHES",
    "joint_angles",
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


class MovementError(ValueError):
    """A recording that cannot be stored; the message says why (the API answers 422)."""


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


@dataclass(frozen=True)
class MovementFilters:
    """Optional restrictions of a movement listing or search; ``None`` means any."""

    subject: str | None = None
    session: str | None = None
    trial: str | None = None
    label: str | None = None
    model: str | None = None
    #: A movement to leave out (the query's own).
    exclude: str | None = None


def _planar2(model: dict[str, Any] | None) -> Planar2Spec | None:
    return Planar2Spec.model_validate(model) if model and model.get("type") == "planar2" else None


def joint_angles(hand: np.ndarray, arm: Planar2Spec, branch: str) -> np.ndarray:
    """Planar2 joint angles of hand positions (eqs 56-57) on an :data:`IK_BRANCHES` branch.

    Raises
    ------
    MovementError
        A position out of the arm's reach (the message names it) or an unknown branch.
    """
    if branch not in IK_BRANCHES:
        raise MovementError(f"ik must be one of {', '.join(IK_BRANCHES)}, got {branch!r}")
    try:
        q = planar2.inverse_kinematics(hand, arm)
    except ValueError as exc:
        raise MovementError(str(exc)) from None
    if branch == "elbow_up":  # mirror the elbow in the shoulder-to-hand line
        q = np.stack([2 * np.arctan2(hand[1], hand[0]) - q[0], -q[1]])
    return np.unwrap(q, axis=1)


def _assumed_arm(shoulder: list[float] | None, arm: Planar2Spec) -> str:
    """The note of a hand path with an arm but no shoulder marker: its joint-space answers
    (the ``ik`` angles, the joint projection, fits of the movement) depend on the shoulder
    position and the arm lengths the request stated or left to defaults."""
    where = (
        f"at {shoulder} m (shoulder_position)"
        if shoulder is not None
        else "at the origin of the hand coordinates"
    )
    return (
        f"no shoulder marker: the shoulder is taken {where} and the arm as l1 = {arm.l1:g} m, "
        f"l2 = {arm.l2:g} m; the joint angles, the joint projection and fits of this movement "
        "depend on them"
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
            q = joint_angles(values, arm, recording.ik)
            samples["q"] = q.tolist()
            projections.append(project_trajectory(t, q, **recording.joint))
        if arm is not None and recording.details.get("shoulder") is None:
            notes.append(_assumed_arm(recording.details.get("shoulder_position"), arm))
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
    session: Session, recording: Recording
) -> tuple[Movement, list[MovementFeature], list[str]]:
    """Project a recording and add its movement and feature rows to the session."""
    projections, samples, notes = project(recording)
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
            "hand": recording.details.get("hand"),
            "hand_options": recording.hand,
            "notes": [*recording.details.get("notes", []), *notes],
        },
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
