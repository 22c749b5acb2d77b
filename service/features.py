"""Feature vectors of a result for nearest-movement search (docs/design.md section 5).

A result carries the expansion coefficients of its joint trajectory (``coefficients``:
one list per coordinate) and, for planar hand paths, the m = 1 coefficients of the path
``y(x)`` (``analysis.hand_path``, eqs 72-73) and in the chord frame (``analysis.hand_chord``,
``solver.handpath``). Each becomes one
:class:`~service.models.Feature` row whose signature names the space it lives in.
"""

from __future__ import annotations

import math
from typing import Any

from service.models import Feature
from solver.basis import LAYOUT_VERSION, signature
from solver.result import ResultDocument

__all__ = ["LAYOUT_VERSION", "signature", "endpoints", "extract_features"]

def endpoints(kind: str, boundary: Any) -> list[float] | None:
    """Flat start and end positions of a feature's boundary: ``q(0), q(T)`` (the first
    row of the joint boundary's derivative rows), or the hand path's start and end x-y."""
    if not isinstance(boundary, dict):
        return None
    start, end = boundary.get("start"), boundary.get("end")
    if start is None or end is None:
        return None
    if kind == "joint":
        start = start[0] if start and isinstance(start[0], list) else start
        end = end[0] if end and isinstance(end[0], list) else end
    return _finite([*start, *end])


def _finite(values: Any) -> list[float] | None:
    """``values`` as floats, or ``None`` if one is missing, not a number or not finite (the
    result of a solve that diverged: stored, but not searchable)."""
    try:
        floats = [float(v) for v in values]
    except (TypeError, ValueError):
        return None
    return floats if all(math.isfinite(v) for v in floats) else None


def _joint(document: ResultDocument) -> tuple[str, list[float], Any] | None:
    block = document.coefficients
    if not block.values:
        return None
    vector = _finite(v for coordinate in block.values for v in coordinate)
    if vector is None:
        return None
    boundary = document.boundary.to_json()
    return signature(block.basis, block.m, block.order, len(block.values)), vector, boundary


def _hand(document: ResultDocument, key: str) -> tuple[str, list[float], Any] | None:
    """The hand path ``analysis.<key>``: ``hand_path`` (y(x), eq. 72) or ``hand_chord``
    (chord frame, signature ending in ``/chord``)."""
    analysis = document.analysis
    path = analysis[key] if analysis is not None and key in analysis else None
    if analysis is None or path is None or not path.coefficients:
        return None
    hand = analysis.hand
    boundary = {
        "abscissa": path.abscissa,
        "start": hand[0] if hand else None,
        "end": hand[-1] if hand else None,
    }
    vector = _finite(path.coefficients)
    if vector is None:
        return None
    frame = "chord" if key == "hand_chord" else None
    return signature("jacobi", 1, path.order, 1, frame), vector, boundary


def extract_features(
    document: ResultDocument | dict[str, Any], result_id: str, job_id: str
) -> list[Feature]:
    """The feature rows of a result document (none for a part it does not have, or whose
    coefficients are not all finite)."""
    document = ResultDocument.of(document)
    rows = []
    for kind in ("joint", "hand_path", "hand_chord"):
        found = _joint(document) if kind == "joint" else _hand(document, kind)
        if found is not None:
            sig, vector, boundary = found
            rows.append(
                Feature(
                    result_id=result_id,
                    job_id=job_id,
                    kind=kind,
                    signature=sig,
                    vector=vector,
                    boundary=boundary,
                    endpoints=endpoints(kind, boundary),
                )
            )
    return rows
