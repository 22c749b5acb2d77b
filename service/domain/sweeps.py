"""Parameter sweeps: one job per point of a grid over one or two parameters of a base spec.

A sweep is a row of ``sweeps`` plus one ``sweep_points`` row per grid point, each pointing at
an ordinary job; the jobs are queued like any submission, so every worker on the queue takes
its share (Celery fan-out). Identical points reuse stored results as usual.
"""

from __future__ import annotations

import copy
import itertools
import json
import re
from collections import Counter
from typing import Any

from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.orm import Session, undefer

import solver
from service.core.tables import Job, JobState, Result, Sweep, SweepPoint, new_id, utcnow
from service.domain import jobs
from solver.contract.result import ResultDocument
from solver.contract.spec import ProblemSpec

__all__ = ["MAX_POINTS", "SweepError", "set_path", "grid", "create", "report"]

#: Largest number of grid points of one sweep.
MAX_POINTS = 400
#: Longest label of a sweep or a job (the column's length).
LABEL_MAX = 200


class SweepError(ValueError):
    """A grid that cannot be built; ``point`` is the grid position at fault, if any."""

    def __init__(self, message: str, point: int | None = None, **extra: Any) -> None:
        super().__init__(message)
        self.point = point
        self.extra = extra


def set_path(spec: dict[str, Any], path: str, value: Any) -> None:
    """Set ``spec[a][b]...`` for the dotted ``path`` ``"a.b..."`` (integers index lists)."""
    parts = path.split(".")
    node: Any = spec
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            try:
                index = int(part)
                if last:
                    node[index] = value
                    return
                node = node[index]
            except (ValueError, IndexError):
                raise SweepError(f"parameter {path!r}: no list element {part!r}") from None
            continue
        if not isinstance(node, dict):
            raise SweepError(f"parameter {path!r}: {'.'.join(parts[:depth])!r} is not an object")
        if last:
            node[part] = value
            return
        node = node.setdefault(part, {})


def _shown(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))


def default_label(base: dict[str, Any], parameters: list[dict[str, Any]]) -> str:
    """The base spec's label without the parts the grid changes: "minimum jerk along an
    ellipse, eps=0.5, Table 5" swept over ``model.eps`` gives "minimum jerk along an ellipse"
    (each point then adds "[model.eps=0.9]"; a table reference no longer applies either)."""
    leaves = {p["path"].rsplit(".", 1)[-1] for p in parameters}
    parts = [part.strip() for part in str(base.get("label") or "").split(",")]
    kept = [
        part
        for part in parts
        if part
        and not re.match(r"Table\s+\d+$", part)
        and not any(re.match(rf"{re.escape(leaf)}\s*=", part) for leaf in leaves)
    ]
    return ", ".join(kept) or "sweep"


def grid(
    base: dict[str, Any], parameters: list[dict[str, Any]], label: str = ""
) -> list[tuple[dict[str, Any], ProblemSpec]]:
    """The points of the grid: ``(parameter values by path, validated spec)``, in row-major
    order (the last parameter varies fastest).

    Raises :class:`SweepError` naming the first point whose spec is invalid.
    """
    sizes = [len(p["values"]) for p in parameters]
    total = 1
    for size in sizes:
        total *= size
    if total > MAX_POINTS:
        raise SweepError(f"the grid has {total} points; at most {MAX_POINTS} are allowed")
    base_label = base.get("label", "")
    if not isinstance(base_label, str) or len(base_label) > LABEL_MAX:
        raise SweepError(f"base.label: must be a string of at most {LABEL_MAX} characters")
    prefix = label or default_label(base, parameters)
    out: list[tuple[dict[str, Any], ProblemSpec]] = []
    for position, combo in enumerate(itertools.product(*(range(s) for s in sizes))):
        spec = copy.deepcopy(base)
        shown: dict[str, Any] = {}
        names = []
        for parameter, i in zip(parameters, combo, strict=True):
            value = parameter["values"][i]
            set_path(spec, parameter["path"], copy.deepcopy(value))
            name = parameter["names"][i] if parameter.get("names") else None
            shown[parameter["path"]] = name if name is not None else value
            names.append(f"{parameter['path']}={name if name is not None else _shown(value)}")
        spec["label"] = f"{prefix} [{', '.join(names)}]"[:LABEL_MAX]
        try:
            problem = solver.validate_spec(ProblemSpec.model_validate(spec))
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"])
            raise SweepError(
                f"grid point {position} ({', '.join(names)}): {where}: {first['msg']}",
                position,
            ) from None
        except ValueError as exc:
            raise SweepError(
                f"grid point {position} ({', '.join(names)}): {jobs.user_message(exc)}", position
            ) from None
        out.append((shown, problem))
    return out


def create(
    session: Session,
    base: dict[str, Any],
    parameters: list[dict[str, Any]],
    points: list[tuple[dict[str, Any], ProblemSpec]],
    *,
    label: str = "",
    fresh: bool = False,
) -> tuple[Sweep, list[str]]:
    """Create the sweep and its jobs in the caller's transaction, from the validated
    ``points`` of :func:`grid` (validated outside any transaction: the API does it off its
    request threads).

    Returns the sweep and the ids of the jobs to publish after commit (in bulk, by
    :class:`service.worker.outbox.Publisher`).
    """
    sweep = Sweep(
        id=new_id(),
        label=label or base.get("label") or "",
        base=base,
        parameters=parameters,
        created_at=utcnow(),
    )
    session.add(sweep)
    session.flush()
    submitted = jobs.submit_many(session, [spec for _, spec in points], fresh=fresh)
    session.add_all(
        SweepPoint(sweep_id=sweep.id, position=position, values=shown, job_id=job.id)
        for position, ((shown, _), (job, _)) in enumerate(zip(points, submitted, strict=True))
    )
    session.flush()
    to_enqueue = [job.id for job, needs_enqueue in submitted if needs_enqueue]
    return sweep, to_enqueue


def report(session: Session, sweep_id: str) -> dict[str, Any] | None:
    """Progress and table of a sweep (``None`` if there is no such sweep)."""
    sweep = session.get(Sweep, sweep_id)
    if sweep is None:
        return None
    rows = session.execute(
        select(SweepPoint.position, SweepPoint.values, Job.id, Job.state, Job.error, Job.result_id)
        .join(Job, Job.id == SweepPoint.job_id)
        .where(SweepPoint.sweep_id == sweep_id)
        .order_by(SweepPoint.position)
    ).all()
    result_ids = {row.result_id for row in rows if row.result_id}
    results = (
        {
            r.id: r
            for r in session.scalars(
                select(Result).options(undefer(Result.document)).where(Result.id.in_(result_ids))
            ).all()
        }
        if result_ids
        else {}
    )
    counts = Counter(row.state for row in rows)
    items = []
    for row in rows:
        result = results.get(row.result_id) if row.result_id else None
        analysis = ResultDocument.of(result.document).analysis if result is not None else None
        items.append(
            {
                "position": row.position,
                "parameters": row.values,
                "job_id": row.id,
                "state": row.state,
                "cost": result.cost if result is not None else None,
                "emax": result.emax if result is not None else None,
                "beta": analysis.beta if analysis is not None else None,
                "status": result.status if result is not None else None,
                "error": row.error,
            }
        )
    finished = sum(n for state, n in counts.items() if JobState(state).terminal)
    total = len(rows)
    return {
        "id": sweep.id,
        "label": sweep.label,
        "parameters": [p["path"] for p in sweep.parameters],
        "created_at": sweep.created_at,
        "total": total,
        "counts": dict(counts),
        "progress": finished / total if total else 1.0,
        "done": finished == total,
        "items": items,
        "links": {"self": f"/v1/sweeps/{sweep.id}"},
    }
