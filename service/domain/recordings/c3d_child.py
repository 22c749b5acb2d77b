"""Run as a script, never imported: read one C3D file with ezc3d in a process of its own.

``python c3d_child.py SOURCE TARGET`` writes ``TARGET.npy`` (the points, shape (4, n,
frames), NaN where invalid) and ``TARGET.json`` (labels, units, manufacturer). ezc3d is C++:
a malformed parameter section can crash it (a segmentation fault, an abort) or make it
allocate without end; in this process that ends the process, not the service. The process
limits its own address space to :data:`MEMORY_BYTES` before it imports the reader. Exit
status 3 with the reader's message on stderr: the file was refused.
"""

from __future__ import annotations

import json
import resource
import sys

#: Address space the reading process may use.
MEMORY_BYTES = 3 << 30


def main(source: str, target: str) -> None:
    """Read ``source`` and write ``target.npy`` and ``target.json`` (module notes)."""
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))
    import ezc3d  # after the limit
    import numpy as np

    c3d = ezc3d.c3d(source)
    parameters = c3d["parameters"]
    point = parameters["POINT"]
    labels = [str(v) for v in point["LABELS"]["value"]]
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        if extra in point:
            labels += [str(v) for v in point[extra]["value"]]
    units = point["UNITS"]["value"] if "UNITS" in point else []
    manufacturer = parameters["MANUFACTURER"] if "MANUFACTURER" in parameters else {}
    vendor = [
        str(manufacturer[k]["value"][0]).strip()
        for k in ("COMPANY", "SOFTWARE")
        if k in manufacturer and len(manufacturer[k]["value"])
    ]
    np.save(f"{target}.npy", np.asarray(c3d["data"]["points"], dtype=float))
    with open(f"{target}.json", "w") as f:
        json.dump(
            {
                "labels": labels,
                "unit": str(units[0]).strip() if len(units) else "",
                "vendor": " ".join(vendor),
                "version": ezc3d.__version__,
            },
            f,
        )


if __name__ == "__main__":
    try:
        main(sys.argv[1], sys.argv[2])
    except Exception as exc:  # ezc3d raises ValueError, RuntimeError, IOError alike
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        sys.exit(3)
