"""Feature vectors of a result for nearest-movement search (DESIGN.md section 5).

A result carries the expansion coefficients of its joint trajectory (``coefficients``: one
list per coordinate at the output order, and ``features.joint`` at the fixed
:data:`~solver.pipeline.FEATURE_ORDER`) and, for planar hand paths, the m = 1 coefficients
of the path ``y(x)`` (``analysis.hand_path``, eqs 72-73). Each becomes one
:class:`~service.models.Feature` row.

The signature of a feature names the space it lives in, without the order: basis, m,
number of coordinates and layout version (``"jacobi/m3/n2/v1"``); ``Feature.order`` holds
its order. The coefficients are projections on an orthogonal basis (eqs 12-13, 18-19), so
the leading ones do not depend on the order they were computed at, and two vectors of one
signature are compared on their common leading coefficients (``service.search``).
"""

from __future__ import annotations

import re
from typing import Any

from service.models import Feature
from solver.pipeline import FEATURE_ORDER

__all__ = [
    "LAYOUT_VERSION",
    "FEATURE_ORDER",
    "SignatureError",
    "signature",
    "parse_signature",
    "per_coordinate",
    "order_of",
    "endpoints",
    "extract_features",
]

#: Version of the flat layout of ``Feature.vector`` (coordinate-major: all coefficients of
#: the first coordinate, then of the second, ...), the same as the solver's signature.
LAYOUT_VERSION = 1

_SIGNATURE = re.compile(r"^(jacobi|fourier)/m(\d+)/(?:N(\d+)/)?n(\d+)/v(\d+)$")


class SignatureError(ValueError):
    """A signature that does not parse, or a vector of the wrong length for it."""


def signature(basis: str, m: int, n: int) -> str:
    """The search signature of a coefficient vector, e.g. ``"jacobi/m3/n2/v1"`` (no order)."""
    return f"{basis}/m{m}/n{n}/v{LAYOUT_VERSION}"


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
    return {
        "basis": basis,
        "m": m,
        "order": None if match[3] is None else int(match[3]),
        "n": n,
        "v": v,
        "space": f"{basis}/m{m}/n{n}/v{v}",
    }


def per_coordinate(basis: str, order: int) -> int:
    """Coefficients per coordinate at ``order``: ``N + 1`` (Jacobi) or ``2 N`` (Fourier)."""
    return order + 1 if basis == "jacobi" else 2 * order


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
        return p["order"]
    per, rest = divmod(size, n)
    if rest or per < 1 or (basis == "fourier" and per % 2):
        unit = "N + 1" if basis == "jacobi" else "2 N"
        raise SignatureError(
            f"a vector of signature {sig} has n ({unit}) = {n} ({unit}) components "
            f"for some order N, got {size}"
        )
    return per - 1 if basis == "jacobi" else per // 2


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
    return [float(v) for v in [*start, *end]]


def _joint(document: dict[str, Any]) -> tuple[str, int, list[float], Any] | None:
    block = document.get("coefficients")
    if not block or not block.get("values"):
        return None
    stored = (document.get("features") or {}).get("joint") or {}
    order, values = (stored["order"], stored["values"]) if stored.get("values") else (
        block["order"], block["values"])
    vector = [float(v) for coordinate in values for v in coordinate]
    return (
        signature(block["basis"], block["m"], len(values)),
        int(order),
        vector,
        document.get("boundary"),
    )


def _hand_path(document: dict[str, Any]) -> tuple[str, int, list[float], Any] | None:
    analysis = document.get("analysis") or {}
    path = analysis.get("hand_path")
    if not path or not path.get("coefficients"):
        return None
    hand = analysis.get("hand") or []
    boundary = {
        "abscissa": path.get("abscissa"),
        "start": hand[0] if hand else None,
        "end": hand[-1] if hand else None,
    }
    vector = [float(v) for v in path["coefficients"]]
    return signature("jacobi", 1, 1), int(path["order"]), vector, boundary


def extract_features(document: dict[str, Any], result_id: str, job_id: str) -> list[Feature]:
    """The feature rows of a succeeded result document (none for a part it does not have,
    none for a failed solve: search compares succeeded movements only)."""
    if document.get("success") is False:
        return []
    rows = []
    for kind, extract in (("joint", _joint), ("hand_path", _hand_path)):
        found = extract(document)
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
                    label=str(document.get("label") or ""),
                    model=str(document.get("model") or ""),
                    cost_type=str(document.get("cost_type") or ""),
                )
            )
    return rows
