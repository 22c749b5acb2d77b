"""From a validated spec to a :class:`~solver.formulation.problem.Problem`: boundary values (the
model's inverse kinematics for hand targets) and the Lagrangian, derived once
(:mod:`solver.derivation.cache`: per process, and across processes in the cache directory).

Used by :mod:`solver.pipeline` (one problem per spec) and :mod:`solver.applications.redundancy` (one
problem per candidate final posture); it imports neither.
"""

from __future__ import annotations

import numpy as np

from solver.contract.spec import EndpointSpec, ProblemSpec
from solver.derivation.cache import MODEL_SPEC, derive, lagrangian
from solver.formulation.models import MODELS
from solver.formulation.problem import Boundary, Problem

__all__ = [
    "MODEL_SPEC",
    "joint_values",
    "endpoint_rows",
    "boundary_values",
    "lagrangian",
    "problem_of",
]


def joint_values(spec: ProblemSpec, end: EndpointSpec, where: str, n: int) -> np.ndarray:
    """Joint values of an endpoint: ``q`` as given, or inverse kinematics of ``hand``."""
    if end.q is not None:
        if len(end.q) != n:
            raise ValueError(
                f"boundary.{where}.q: model {spec.model.type!r} has {n} coordinates, "
                f"got {len(end.q)}"
            )
        return np.asarray(end.q, dtype=float)
    hand = np.asarray(end.hand, dtype=float)
    try:
        return MODELS[spec.model.type].inverse_kinematics(spec.model, hand)
    except ValueError as exc:
        raise ValueError(f"boundary.{where}.hand: {exc}") from None


def endpoint_rows(spec: ProblemSpec, end: EndpointSpec, where: str, n: int, m: int) -> np.ndarray:
    """``q, q', ..., q^(m-1)`` of an endpoint (eq. 3), shape (m, n); omitted derivatives zero."""
    rows = np.zeros((m, n))
    rows[0] = joint_values(spec, end, where, n)
    for k, name in enumerate(("dq", "ddq", "dddq"), start=1):
        value = getattr(end, name)
        if value is None:
            continue
        if k >= m:
            raise ValueError(
                f"boundary.{where}.{name}: a cost with m = {m} fixes derivatives below "
                f"order {m} only (eq. 3)"
            )
        rows[k] = value
    return rows


def boundary_values(spec: ProblemSpec, n: int, m: int) -> Boundary:
    """The boundary values of a spec for ``n`` coordinates and a cost of order ``m``.

    Raises
    ------
    ValueError
        A coordinate count, a derivative or a hand target that does not fit; the message
        names the field (``boundary.end.hand: ...``).
    """
    b = spec.boundary
    if b.type == "discrete":
        return Boundary.discrete(
            endpoint_rows(spec, b.start, "start", n, m), endpoint_rows(spec, b.end, "end", n, m)
        )
    q0 = joint_values(spec, b.start, "start", n)
    if b.type == "periodic":
        return Boundary.rhythmic(q0, q0)
    return Boundary.rhythmic(q0, joint_values(spec, b.end, "end", n))


def problem_of(spec: ProblemSpec, cache_dir: str | None = None) -> Problem:
    """The :class:`Problem` of a spec that :func:`solver.pipeline.validate_spec` accepted,
    built from its record in the derivation cache (:func:`solver.derivation.cache.derive`)."""
    d = derive(spec.model.model_dump_json(), spec.cost.model_dump_json(), cache_dir).derivation
    name = spec.label or f"{spec.cost.type} on {spec.model.type}"
    return Problem.derived(d, spec.duration, boundary_values(spec, d.n, d.m), name)
