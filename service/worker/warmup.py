"""Worker warm-up: the example costs' compiled kernels, without holding jobs back.

Run in the worker's main process before its pool forks (Celery's ``worker_init``), on the
specs of ``ARMOPT_WARM_UP_EXAMPLES`` (the shipped examples by default), by :func:`start`:

- **cache present** (the compiled libraries of this version are in ``ARMOPT_CACHE_DIR``:
  every start after the first): :func:`warm` in this process, loading each example's
  kernels from the cache (a fraction of a second each, a new cost compiles in seconds), so
  that every pool process starts with them in memory;
- **empty cache** (a first start): :func:`warm` in a background process that fills the
  cache (about 40 s of CPU for the 13 shipped costs), and the worker takes jobs at once;
  a job meanwhile loads what the background has compiled, or compiles its own cost.

A user's solve of an example cost after warm-up pays no compilation.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import time
from pathlib import Path

from solver import build_problem, compile_lagrangian
from solver.derivation.kernels import libraries_cached

__all__ = ["start", "warm"]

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


def start(cache_dir: str | None, examples: Path) -> subprocess.Popen[bytes] | None:
    """Warm up a worker: in this process if the cache is present (or there is no cache
    directory to fill), else in a background process; returns that process, if any."""
    if not cache_dir or libraries_cached(cache_dir):
        warm(cache_dir, examples)
        return None
    log.info("warm-up: empty kernel cache, compiling the examples in the background")
    code = "import sys; from pathlib import Path; from service.worker import warmup; "
    code += "warmup.warm(sys.argv[1], Path(sys.argv[2]))"
    return subprocess.Popen([sys.executable, "-c", code, cache_dir, str(examples)])
