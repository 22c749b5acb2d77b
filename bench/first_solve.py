"""First solves as a new user meets them: ``armopt solve`` without flags, new processes.

Run by hand (not a test)::

    .venv/bin/python bench/first_solve.py            # 3 rounds
    .venv/bin/python bench/first_solve.py --rounds 5

Each round uses a fresh per-user cache (a temporary ``XDG_CACHE_HOME``, no
``ARMOPT_CACHE_DIR``) and runs, as new processes, next to the peer process
``import numpy, scipy.integrate`` (its ratio is what stays comparable under load):

1. ``armopt solve examples/msd-m3.json`` on the empty cache (nothing compiled: the solve
   runs on Dual numbers while a background process compiles the kernels);
2. the same again once the background compilation has finished (the kernels load from the
   cache) -- the README's "second run";
3. a never-seen expression cost (``d3q1**2 + d3q2**2 + w d3q1 d3q2`` with a new ``w`` each
   round) on the cache of step 2 (the libraries compiled, this Lagrangian not);
4. the same with ``--no-cache``.

Printed: wall seconds of each process, and the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARMOPT = [sys.executable, "-c", "import sys; from solver.cli import main; sys.exit(main())"]
PEER = [sys.executable, "-c", "import numpy, scipy.integrate"]


def _wall(cmd: list[str], env: dict[str, str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    if proc.returncode not in (0, 1):
        raise SystemExit(proc.stderr)
    return time.perf_counter() - t0, proc.stdout


def _wait_ready(cache: Path, seconds: float = 600.0) -> float:
    t0 = time.perf_counter()
    while not list(cache.glob("armoptready_*")) and time.perf_counter() - t0 < seconds:
        time.sleep(0.2)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()}", flush=True)
    base = {k: v for k, v in os.environ.items() if k not in ("ARMOPT_CACHE_DIR", "XDG_CACHE_HOME")}
    rows: dict[str, list[float]] = {}
    for r in range(args.rounds):
        with tempfile.TemporaryDirectory() as tmp:
            env = {**base, "XDG_CACHE_HOME": tmp, "PYTHONPATH": str(ROOT)}
            cache = Path(tmp) / "armopt"
            spec = Path(tmp) / "expression.json"
            doc = json.loads((ROOT / "examples" / "msd-m3.json").read_text())
            doc["cost"] = {
                "type": "expression",
                "m": 3,
                "lagrangian": f"d3q1**2 + d3q2**2 + {0.1 + 0.01 * r} * d3q1 * d3q2",
            }
            spec.write_text(json.dumps(doc))
            msd = str(ROOT / "examples" / "msd-m3.json")
            figures = {"peer": _wall(PEER, env)[0]}
            figures["msd-m3 empty cache"], out1 = _wall([*ARMOPT, "solve", msd], env)
            figures["(background compile)"] = _wait_ready(cache)
            figures["peer "] = _wall(PEER, env)[0]
            figures["msd-m3 second run"], out2 = _wall([*ARMOPT, "solve", msd], env)
            figures["new expression, cache"], out3 = _wall([*ARMOPT, "solve", str(spec)], env)
            figures["new expression, --no-cache"], _ = _wall(
                [*ARMOPT, "solve", str(spec), "--no-cache"], env
            )
            paths = ["dual" if "Dual numbers" in o else "numba" for o in (out1, out2, out3)]
            _wait_ready(cache)  # the background process of step 3 ends in this cache
        print(
            f"  round {r + 1}: "
            + ", ".join(f"{k} {v:.2f}" for k, v in figures.items())
            + f"  (paths {paths})",
            flush=True,
        )
        for k, v in figures.items():
            rows.setdefault(k, []).append(v)
    print(f"\nmedians of {args.rounds} rounds (wall s of new processes):")
    peer = statistics.median(rows["peer"] + rows["peer "])
    for k, v in rows.items():
        if k.strip() != "peer":
            m = statistics.median(v)
            print(f"  {k:<28} {m:6.2f} s = {m / peer:5.2f} peer")
    print(f"  peer `import numpy, scipy.integrate` {peer:.2f} s")
    print(f"load average at end: {os.getloadavg()}", flush=True)


if __name__ == "__main__":
    main()
