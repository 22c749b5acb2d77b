"""Marker names as labs write them: ``Subject:NAME`` or ``NAME``, in any case.

:func:`find_marker` takes the name a request gives (``WRIST``, ``daphnee:wrist``) to the
label the file has (``Daphnee:WRIST``): an exact label first, then the same label ignoring
case, then the bare name (the part after the last ``:``) ignoring case. Two labels with the
same bare name (two subjects) are ambiguous; a name that matches nothing is answered with
the closest labels.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Sequence

from service.domain.movements import MovementError

__all__ = ["bare", "find_marker"]


def bare(label: str) -> str:
    """A label without its subject prefix: ``"Daphnee:WRIST"`` -> ``"WRIST"``."""
    return label.rsplit(":", 1)[-1].strip()


def find_marker(labels: Sequence[str], name: str, role: str, where: str = "") -> str:
    """The label of ``labels`` that ``name`` means (module notes).

    Parameters
    ----------
    labels : sequence of str
        The file's marker labels.
    name : str
        The name the request gives.
    role : str
        What the marker is for (``hand``, ``shoulder``, ``elbow``), for the message.
    where : str
        What is in the file, appended to a message.

    Raises
    ------
    MovementError
        No label matches (the message suggests the closest ones) or several do (the
        message lists them).
    """
    if name in labels:
        return name
    wanted = name.strip().casefold()
    keys: list[Callable[[str], str]] = [lambda label: label.strip().casefold()]
    if ":" not in name:
        keys.append(lambda label: bare(label).casefold())
    for key in keys:
        found = [label for label in labels if key(label) == wanted]
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise MovementError(
                f"marker {name!r} ({role}) is ambiguous: the file has {found}; give the full label"
            )
    closest = difflib.get_close_matches(
        bare(name).casefold(), [bare(label).casefold() for label in labels], n=5, cutoff=0.5
    )
    suggestions = [label for label in labels if bare(label).casefold() in closest]
    raise MovementError(
        f"no marker {name!r} ({role})"
        + (f"; closest: {suggestions}" if suggestions else "")
        + (f"; {where}" if where else "")
    )
