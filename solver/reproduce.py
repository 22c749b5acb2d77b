"""``armopt reproduce``: run the paper's cases in ``examples/`` and print one table each."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from solver.contract.result import EMAX_LEGEND, ResultDocument
from solver.pipeline import solve_spec

__all__ = ["TABLES", "TABLE4", "table4", "reproduce"]

#: File-name prefix -> title of the paper table the cases belong to.
TABLES = {
    "msd-": "Table 1: mean-squared derivative costs (sec. 2.4)",
    "mctc-h-": "Table 3: minimum commanded torque change, horizontal plane (sec. 2.5)",
    "mctc-v-": "Table 3: minimum commanded torque change, vertical plane (sec. 2.5)",
    "ellipse-": "Table 5: minimum jerk along an ellipse (sec. 2.6.1)",
    "cloverleaf": "Sec. 2.6.2: minimum jerk along a cloverleaf",
    "geodesic-w1-": "Table 7: geodesics with gravity, C_w=1 (sec. 2.7)",
    "redundancy-": "Sec. 2.7.1: redundancy resolution at the final target",
    "geodesic-": "Table 7: geodesics, C (sec. 2.7)",
}


#: Title of Table 4 (sec. 2.5), computed from the MCTC cases of Table 3.
TABLE4 = "Table 4: distance of hand paths, MJ - MCTC(h) and MCTC(h) - MCTC(v) (eq. 73)"


def table4(
    results: Mapping[str, ResultDocument | dict[str, Any]],
) -> list[tuple[str, float, float]]:
    """Rows ``(targets, d(MJ, MCTC(h)), d(MCTC(h), MCTC(v)))`` of Table 4 (eq. 73).

    ``results`` maps case names (``mctc-h-T1-T4``, ...) to result documents; a target pair
    is a row when both planes are there. The hand paths are the paper's ``y(x)`` form
    (``analysis.hand_path``: eq. 72, axes interchanged only when ``x_0 = x_f``, footnote 1);
    the minimum-jerk path is straight, the null vector, so its distance is ``|c_h|``.
    """
    rows = []
    for name, result in results.items():
        if not name.startswith("mctc-h-") or name.replace("-h-", "-v-") not in results:
            continue
        other = results[name.replace("-h-", "-v-")]
        c_h = np.asarray(result["analysis"]["hand_path"]["coefficients"])
        c_v = np.asarray(other["analysis"]["hand_path"]["coefficients"])
        targets = name.removeprefix("mctc-h-").replace("-", "->")
        rows.append((targets, float(np.linalg.norm(c_h)), float(np.linalg.norm(c_h - c_v))))
    return rows


def _table_of(name: str) -> str | None:
    for prefix, title in TABLES.items():
        if name.startswith(prefix):
            return title
    return None


def _nan(value: float | None) -> float:
    return float("nan") if value is None else value


def reproduce(
    examples: Path, only: str | None = None, cache_dir: str | None = None, paper: bool = False
) -> int:
    """Solve every example spec and print a table per paper table; exit 1 if any failed.

    The columns are the paper's (N, then C and E_max of eq. 58 for parameter optimization
    and for multiple shooting, each on its own trajectory as in Table 1), then the shooting
    solution's relative residual on its node jets with its interpolation floor
    (:func:`solver.method.hybrid.relative_residual`), time, verdict and status.

    ``paper``: parameter optimization by the paper's successive BFGS over every order
    (``"paramopt": "bfgs"``) instead of the default Newton.
    """
    groups: dict[str, list[Path]] = {}
    for path in sorted(examples.glob("*.json")):
        title = _table_of(path.name)
        if title and (only is None or only in path.name):
            groups.setdefault(title, []).append(path)
    failed = 0
    solved: dict[str, ResultDocument] = {}
    for title in TABLES.values():
        if title not in groups:
            continue
        print(f"\n{title}")
        print(
            f"  {'case':<24} {'N':>3} {'C (param.opt.)':>15} {'E_max':>9} "
            f"{'C (shooting)':>15} {'E_max':>9} {'rel. res.':>9} {'floor':>9} "
            f"{'extra':>12} {'seconds':>8}  "
            f"{'verdict':<12}  status"
        )
        for path in groups[title]:
            spec = json.loads(path.read_text())
            if paper:
                spec.setdefault("solver", {})["paramopt"] = "bfgs"
            result = solve_spec(spec, cache_dir=cache_dir)
            solved[path.stem] = result
            po, sh = result.stages.paramopt, result.stages.shooting
            beta = result.analysis.beta if result.analysis is not None else None
            extra_s = f"beta={beta:.4f}" if beta is not None else ""
            sh_cost = _nan(sh.cost) if sh else float("nan")
            sh_emax = _nan(sh.emax) if sh else float("nan")
            rel = _nan(sh.relative_residual) if sh else float("nan")
            floor = _nan(sh.relative_residual_floor) if sh else float("nan")
            verdict = result.certificate.verdict if result.certificate is not None else "none"
            print(
                f"  {path.stem:<24} {po.order:>3} {_nan(po.cost):>15.8g} {_nan(po.emax):>9.1e} "
                f"{sh_cost:>15.10g} {sh_emax:>9.1e} {rel:>9.1e} {floor:>9.1e} "
                f"{extra_s:>12} {result.seconds['total']:>8.2f}  {verdict:<12}  {result.status}"
            )
            failed += not result.success
        for text in EMAX_LEGEND:
            print(f"  {text}")
    rows = table4({k: v for k, v in solved.items() if v.success})
    if rows:
        print(f"\n{TABLE4}")
        print(f"  {'targets':<24} {'MJ - MCTC(h)':>13} {'MCTC(h) - MCTC(v)':>18}")
        for targets, d_mj, d_hv in rows:
            print(f"  {targets:<24} {d_mj:>13.4f} {d_hv:>18.4f}")
    return 1 if failed else 0
