"""CSV headers mapped by name, never by position.

A header row names its columns: ``t`` (or ``time``), optional ``trial``, ``subject``,
``session``, then one kind of data:

- ``x, y``: a hand path (relative to the shoulder);
- ``q1 .. qn`` (or ``theta1 .. thetan``): joint angles, n <= :data:`MAX_COORDINATES`, each
  index once and none skipped;
- ``NAME_x, NAME_y`` and optionally ``NAME_z``: markers (``hand_x``, ``RSHO_x``, ...), all
  with the same axes.

Names are matched ignoring case and surrounding blanks. A header with a column that is none
of these, a duplicate, a gap in ``q1..qn`` or two kinds of data is refused with the names
expected.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

from solver.contract.spec import LIMITS

__all__ = ["MAX_COORDINATES", "ColumnError", "Columns", "map_columns", "EXPECTED"]

#: Most joint coordinates of a trajectory (the JSON routes' limit).
MAX_COORDINATES = int(LIMITS["coordinates"])
LABEL_COLUMNS = ("trial", "subject", "session")
EXPECTED = (
    "t (or time), optional trial/subject/session, then x, y (a hand path), "
    f"q1..qn (joint angles, n <= {MAX_COORDINATES}) or NAME_x, NAME_y[, NAME_z] (markers)"
)
_JOINT = re.compile(r"^(?:q|theta)(\d+)$")
_MARKER = re.compile(r"^(.+?)[_.]([xyz])$", re.IGNORECASE)


class ColumnError(ValueError):
    """A header that cannot be mapped; the message names what was expected."""


@dataclass(frozen=True)
class Columns:
    """Where each named column of a header is (0-based indices).

    Attributes
    ----------
    kind : "hand_path", "trajectory" or "markers"
    header : tuple of str
        The header as written (stripped).
    time : int or None
        The ``t`` column.
    labels : dict
        ``trial`` / ``subject`` / ``session`` -> column.
    joints : tuple of int
        Columns of ``q1..qn`` in the order of the index.
    hand : tuple of int
        Columns of ``x, y``.
    markers : dict
        Marker name (as written) -> its columns ``(x, y)`` or ``(x, y, z)``.
    """

    kind: str
    header: tuple[str, ...]
    time: int | None
    labels: dict[str, int] = field(default_factory=dict)
    joints: tuple[int, ...] = ()
    hand: tuple[int, ...] = ()
    markers: dict[str, tuple[int, ...]] = field(default_factory=dict)

    @property
    def data(self) -> tuple[int, ...]:
        """The data columns, in order (hand x, y; q1..qn; each marker's axes)."""
        if self.kind == "markers":
            return tuple(i for axes in self.markers.values() for i in axes)
        return self.joints if self.kind == "trajectory" else self.hand


def map_columns(
    header: Sequence[str], kinds: Sequence[str] = ("hand_path", "trajectory", "markers")
) -> Columns:
    """The :class:`Columns` of a header row (module notes); ``kinds`` that may be read.

    Raises
    ------
    ColumnError
        Unknown or duplicate columns, ``q`` indices with gaps or beyond the limit, mixed or
        missing data columns, markers missing an axis; the message names the columns and
        what was expected.
    """
    names = tuple(str(h).strip() for h in header)
    seen: dict[str, int] = {}
    time = None
    labels: dict[str, int] = {}
    joints: dict[int, int] = {}
    hand: dict[str, int] = {}
    markers: dict[str, dict[str, int]] = {}
    spelled: dict[str, str] = {}
    unknown = []
    for i, name in enumerate(names):
        key = name.lower()
        joint = _JOINT.match(key)
        marker = _MARKER.match(name)
        canonical = f"q{int(joint.group(1))}" if joint else key
        if canonical in seen:
            first = seen[canonical]
            raise ColumnError(
                f"the CSV header {list(names)} names {canonical!r} twice ({names[first]!r} in "
                f"column {first + 1}, {name!r} in column {i + 1}); expected {EXPECTED}"
            )
        seen[canonical] = i
        if key in ("t", "time"):
            if time is not None:
                raise ColumnError(f"the CSV header {list(names)} has two time columns (t and time)")
            time = i
        elif key in LABEL_COLUMNS:
            labels[key] = i
        elif joint:
            joints[int(joint.group(1))] = i
        elif key in ("x", "y"):
            hand[key] = i
        elif marker:
            base = marker.group(1).strip()
            spelled.setdefault(base.lower(), base)
            markers.setdefault(base.lower(), {})[marker.group(2).lower()] = i
        else:
            unknown.append(name)
    if unknown:
        raise ColumnError(
            f"the CSV header {list(names)} has columns that cannot be mapped: {unknown}; "
            f"expected {EXPECTED}"
        )
    present = [
        k for k, v in (("hand_path", hand), ("trajectory", joints), ("markers", markers)) if v
    ]
    if len(present) != 1 or present[0] not in kinds:
        what = "no data columns" if not present else f"columns of {' and '.join(present)}"
        raise ColumnError(
            f"the CSV header {list(names)} has {what}; expected "
            + (EXPECTED if len(kinds) == 3 else _expected(kinds))
        )
    kind = present[0]
    if kind == "hand_path":
        if set(hand) != {"x", "y"}:
            raise ColumnError(f"the CSV header {list(names)} has {sorted(hand)} of x, y")
        return Columns(kind, names, time, labels, hand=(hand["x"], hand["y"]))
    if kind == "trajectory":
        indices = sorted(joints)
        if indices != list(range(1, len(indices) + 1)):
            missing = sorted(set(range(1, max(indices) + 1)) - set(indices))
            raise ColumnError(
                f"the CSV header {list(names)} has joint columns "
                f"{[names[joints[k]] for k in indices]}: expected q1..qn, each once, none "
                "skipped"
                + (f" (missing {['q' + str(k) for k in missing]})" if missing else "")
                + ("; indices start at 1" if 0 in joints else "")
            )
        if len(indices) > MAX_COORDINATES:
            raise ColumnError(
                f"the CSV header has {len(indices)} joint columns; at most {MAX_COORDINATES} "
                "coordinates (q1..q8) are allowed"
            )
        return Columns(kind, names, time, labels, joints=tuple(joints[k] for k in indices))
    axes = {name: "".join(sorted(a)) for name, a in markers.items()}
    for name, a in axes.items():
        if a not in ("xy", "xyz") or a != axes[next(iter(axes))]:
            raise ColumnError(
                f"marker {spelled[name]!r} has columns {[spelled[name] + '_' + c for c in a]}: "
                "every marker needs NAME_x, NAME_y and, if any has one, NAME_z"
            )
    return Columns(
        kind,
        names,
        time,
        labels,
        markers={spelled[n]: tuple(a[c] for c in sorted(a)) for n, a in markers.items()},
    )


def _expected(kinds: Sequence[str]) -> str:
    parts = {
        "hand_path": "x, y (a hand path)",
        "trajectory": f"q1..qn (joint angles, n <= {MAX_COORDINATES})",
        "markers": "NAME_x, NAME_y[, NAME_z] (markers)",
    }
    return "t (or time), then " + " or ".join(parts[k] for k in kinds)
