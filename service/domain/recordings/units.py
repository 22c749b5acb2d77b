"""Units of recordings: the factors to SI, and the plausibility check of units not stated.

A motion-capture file says its length unit (C3D ``POINT:UNITS``, TRC ``Units``, the units
row of a Nexus export). A CSV's units are stated by the request (``length_unit``,
``angle_unit``) or assumed SI; assumed ones are checked: hand positions farther from the
shoulder than :data:`REACH_FACTOR` times the arm, or joint angles beyond ``±2 pi``, are
refused with the unit they look like.
"""

from __future__ import annotations

import numpy as np

from service.domain.movements import MovementError

__all__ = [
    "TIME_UNITS",
    "ANGLE_UNITS",
    "LENGTH_UNITS",
    "REACH_FACTOR",
    "unit_factor",
    "length_unit_of",
    "check_reach",
    "check_angles",
]

#: Factors to SI of the units samples may come in.
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
ANGLE_UNITS = {"rad": 1.0, "deg": np.pi / 180}
LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
#: A hand farther from the shoulder than this many arm lengths is in another unit.
REACH_FACTOR = 3.0


def unit_factor(table: dict[str, float], value: str, name: str) -> float:
    """The factor of unit ``value`` in ``table``; a :class:`MovementError` naming ``name``."""
    if value not in table:
        raise MovementError(f"{name} must be one of {', '.join(table)}, got {value!r}")
    return table[value]


def length_unit_of(text: str, where: str) -> str:
    """A file's length unit (``"mm"``, ``"MM "``, ``"meters"``) as a key of LENGTH_UNITS."""
    unit = text.strip().lower()
    unit = {"millimeters": "mm", "centimeters": "cm", "meters": "m", "metres": "m"}.get(unit, unit)
    if unit not in LENGTH_UNITS:
        raise MovementError(
            f"unknown length unit {text.strip()!r} in {where}; expected one of "
            f"{', '.join(LENGTH_UNITS)}"
        )
    return unit


def check_reach(distance: np.ndarray, arm: float, times: np.ndarray) -> None:
    """Refuse hand-to-shoulder distances (m, unit assumed) beyond ``REACH_FACTOR * arm``."""
    far = float(np.nanmax(distance)) if distance.size else 0.0
    if far <= REACH_FACTOR * arm:
        return
    k = int(np.nanargmax(distance))
    looks = next((u for u in ("mm", "cm") if far * LENGTH_UNITS[u] <= REACH_FACTOR * arm), None)
    raise MovementError(
        f"the hand is {far:.4g} m from the shoulder at {times[k]:.6g} s, more than "
        f"{REACH_FACTOR:g} x the arm ({arm:g} m), with no length unit stated"
        + (f": this looks like {looks}: set length_unit" if looks else ": set length_unit")
        + " (m, cm or mm)"
    )


def check_angles(q: np.ndarray, times: np.ndarray) -> None:
    """Refuse joint angles (rad, unit assumed) beyond ``±2 pi``."""
    largest = float(np.nanmax(np.abs(q))) if q.size else 0.0
    if largest <= 2 * np.pi:
        return
    i, k = np.unravel_index(int(np.nanargmax(np.abs(q))), q.shape)
    raise MovementError(
        f"joint angle q{i + 1} is {q[i, k]:.4g} rad at {times[k]:.6g} s, beyond ±2π, with no "
        "angle unit stated: this looks like degrees: set angle_unit (rad or deg)"
    )
