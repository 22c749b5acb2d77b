"""Worker warm-up: compile the example costs' Lagrangians before the first job.

Run once in the worker's main process before its pool forks (Celery's ``worker_init``),
on the specs of ``ARMOPT_WARM_UP_EXAMPLES`` (the shipped examples by default), so that
every pool process starts with their compiled kernels in memory, and the cross-process
cache (``ARMOPT_CACHE_DIR``) holds them for later processes.
A user's first solve of one of these costs then pays no compilation.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from solver import build_problem, compile_lagrangian

__all__ = ["warm"]

log = logging.getLogger(__name__)


def warm(cache_dir: str | None, examples: Path) -> list[str]:
    """Compile the Lagrangian of every example spec once; returns their expression keys.

    A spec that cannot be built is logged and skipped: warming never stops a worker.
    """
    start = time.monotonic()
    keys: list[str] = []
    for path in sorted(examples.glob("*.json")) if examples.is_dir() else []:
        try:
            spec = json.loads(path.read_text())
            if spec.get("boundary", {}).get("redundancy") is not None:
                continue  # its cost (geodesic on arm4) is warmed by the geodesic examples
            problem = build_problem(spec)
            compiled = compile_lagrangian(problem.lagrangian, problem.jet, problem.m, cache_dir)
        except (ValueError, OSError, AttributeError) as exc:
            log.warning("warm-up: skipped %s: %s", path.name, exc)
            continue
        if compiled.key not in keys:
            keys.append(compiled.key)
    log.info("warm-up: %d Lagrangians compiled in %.1f s", len(keys), time.monotonic() - start)
    return keys
