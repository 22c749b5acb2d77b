"""Feature vectors of a result for nearest-movement search (docs/design.md section 5).

A result carries the expansion coefficients of its joint trajectory (``coefficients``: one
list per coordinate at the output order, and ``features.joint`` at the fixed
:data:`~solver.pipeline.FEATURE_ORDER`) and, for planar hand paths, the m = 1 coefficients
of the path ``y(x)`` (``analysis.hand_path``, eqs 72-73) and in the chord frame
(``analysis.hand_chord``, ``solver.expansion.handpath``), at the output order and again at
``FEATURE_ORDER`` (``features.hand_path``, ``features.hand_chord``). Each becomes one
:class:`~service.core.tables.Feature` row at ``FEATURE_ORDER`` (a result stored before the hand
features had their own block keeps the output order: compared on the common leading
coefficients all the same).

The signature of a feature names the space it lives in, without the order: basis, m,
number of coordinates and layout version (``"jacobi/m3/n2/v1"``,
:func:`~solver.expansion.basis.space_signature`); ``Feature.order`` holds
its order. The coefficients are projections on an orthogonal basis (eqs 12-13, 18-19), so
the leading ones do not depend on the order they were computed at, and two vectors of one
signature are compared on their common leading coefficients (``service.domain.search``).
"""

from __future__ import annotations

import math
import re
from typing import Any

from service.core.tables import Feature
from solver.contract.result import ResultDocument
from solver.expansion.basis import BASES, LAYOUT_VERSION, signature, space_signature
from solver.pipeline import FEATURE_ORDER

__all__ = [
    "LAYOUT_VERSION",
    "FEATURE_ORDER",
    "SignatureError",
    "signature",
    "space_signature",
    "parse_signature",
    "per_coordinate",
    "order_at",
    "order_of",
    "endpoints",
    "extract_features",
]

_SIGNATURE = re.compile(r"^([a-z][a-z0-9_]*)/m(\d+)/(?:N(\d+)/)?n(\d+)/v(\d+)(/chord)?$")


class SignatureError(ValueError):
    """A signature that does not parse, or a vector of the wrong length for it."""


def parse_signature(sig: str) -> dict[str, Any]:
    """``"jacobi/m3/n2/v1"`` -> ``{"basis": "jacobi", "m": 3, "order": None, "n": 2,
    "v": 1, "space": "jacobi/m3/n2/v1"}``; the solver's form with the order
    (``"jacobi/m3/N10/n2/v1"``) gives ``"order": 10`` and the same ``space``."""
    match = _SIGNATURE.match(sig) if isinstance(sig, str) else None
    if match is None or int(match[4]) < 1:
        raise SignatureError(
            f"signature {sig!r} is not of the form basis/m<m>/n<coordinates>/v<layout> "
            '(or basis/m<m>/N<order>/n<coordinates>/v<layout>), e.g. "jacobi/m3/n2/v1"'
        )
    basis, m, n, v = match[1], int(match[2]), int(match[4]), int(match[5])
    if basis not in BASES:
        raise SignatureError(
            f"signature {sig!r} names the unknown basis {basis!r}; known: {', '.join(BASES)}"
        )
    return {
        "basis": basis,
        "m": m,
        "order": None if match[3] is None else int(match[3]),
        "n": n,
        "v": v,
        "space": f"{basis}/m{m}/n{n}/v{v}" + (match[6] or ""),
        **({"frame": "chord"} if match[6] else {}),
    }


def per_coordinate(basis: str, order: int) -> int:
    """Coefficients per coordinate at ``order`` in a basis of :data:`BASES` (``N + 1``:
    Jacobi, ``2 N``: Fourier)."""
    return BASES[basis].size_of(order)


def order_at(basis: str, per: int) -> int | None:
    """The order of ``per`` coefficients per coordinate in a basis of :data:`BASES`
    (``None`` if no order has that many: an odd count in the Fourier basis)."""
    return BASES[basis].order_of(per)


def order_of(sig: str, size: int) -> int:
    """The order of a flat vector of ``size`` components of signature ``sig``.

    Raises :class:`SignatureError` when ``size`` fits no order (or not the order the
    signature names)."""
    p = parse_signature(sig)
    n, basis = p["n"], p["basis"]
    if p["order"] is not None:
        expected = n * per_coordinate(basis, p["order"])
        if size != expected:
            raise SignatureError(
                f"a vector of signature {sig} has {expected} components, got {size}"
            )
        return int(p["order"])
    per, rest = divmod(size, n)
    order = None if rest else order_at(basis, per)
    if order is None:
        first = BASES[basis].first_order
        sizes = ", ".join(str(n * per_coordinate(basis, first + k)) for k in range(3))
        raise SignatureError(
            f"a vector of signature {sig} has n = {n} times the {basis} coefficients of one "
            f"coordinate ({sizes}, ... components) for some order N, got {size}"
        )
    return order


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


def _joint(document: ResultDocument) -> tuple[str, int, list[float], Any] | None:
    block = document.coefficients
    if not block.values:
        return None
    stored = document.features.joint if document.features is not None else None
    order, values = (
        (stored.order, stored.values) if stored and stored.values else (block.order, block.values)
    )
    vector = _finite(v for coordinate in values for v in coordinate)
    if vector is None:
        return None
    boundary = document.boundary.to_json()
    return space_signature(block.basis, block.m, len(values)), int(order), vector, boundary


def _hand(document: ResultDocument, key: str) -> tuple[str, int, list[float], Any] | None:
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
    features = document.features
    stored = getattr(features, key, None) if features is not None else None
    order, values = (stored.order, stored.values[0]) if stored else (path.order, path.coefficients)
    vector = _finite(values)
    if vector is None:
        return None
    frame = "chord" if key == "hand_chord" else None
    return space_signature("jacobi", 1, 1, frame), int(order), vector, boundary


def extract_features(
    document: ResultDocument | dict[str, Any], result_id: str, job_id: str, purpose: str = "user"
) -> list[Feature]:
    """The feature rows of a succeeded result document (none for a part it does not have,
    none whose coefficients are not all finite, none for a failed solve: search compares
    succeeded movements only), with the ``purpose`` of the jobs that have it."""
    document = ResultDocument.of(document)
    if not document.success:
        return []
    rows = []
    for kind in ("joint", "hand_path", "hand_chord"):
        found = _joint(document) if kind == "joint" else _hand(document, kind)
        if found is not None:
            sig, order, vector, boundary = found
            rows.append(
                Feature(
                    result_id=result_id,
                    job_id=job_id,
                    kind=kind,
                    signature=sig,
                    order=order,
                    vector=vector,
                    boundary=boundary,
                    endpoints=endpoints(kind, boundary),
                    label=document.label,
                    model=document.model,
                    cost_type=document.cost_type,
                    purpose=purpose,
                )
            )
    return rows
