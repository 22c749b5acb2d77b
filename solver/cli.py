"""The ``armopt`` command: ``solve``, ``distance``, ``reproduce`` and plugin commands.

Subcommands of other packages (the service's ``serve``, ``worker``, ``run``, ...) are
discovered through the entry-point group ``armopt.commands``; the solver never imports
them.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import sys
import time
from collections.abc import Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from solver.contract.result import EMAX_LEGEND, ResultDocument
from solver.derivation.kernels import using_cache_dir
from solver.expansion.basis import distance, signature
from solver.support.resources import EXAMPLES_DIR
from solver.support.version import __version__

__all__ = ["main", "format_validation_error", "verdict_line"]


def format_validation_error(exc: ValidationError) -> str:
    """One line per bad field: ``field.path: reason``."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        lines.append(f"{loc or '(spec)'}: {err['msg']}")
    return "\n".join(lines)


def _load_json(path: str) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise SystemExit(f"armopt: no such file: {path}") from None
    except json.JSONDecodeError as exc:
        raise SystemExit(f"armopt: {path} is not valid JSON: {exc}") from None


def _summary(result: ResultDocument) -> str:
    """Figures and status of every stage; the messages are those of the one table
    (:data:`solver.contract.status.MESSAGES`) that the result's blocks carry."""
    po, sh, integration = result.stages.paramopt, result.stages.shooting, result.stages.integration
    lines = [
        f"{result.label or result.cost_type + ' on ' + result.model}",
        f"  parameter optimization  N={po.order:<3d} C={_num(po.cost, '.10g')}  "
        f"E_max={_num(po.emax, '.2e')}  {po.seconds:.2f} s  [{po.status}]",
    ]
    stages = [("parameter optimization", po.status, po.message)]
    if sh:
        lines.append(
            f"  multiple shooting       it={sh.iterations:<3d} C={_num(sh.cost, '.10g')}  "
            f"E_max={_num(sh.emax, '.2e')}  defect={_num(sh.defect, '.1e')}  {sh.seconds:.2f} s"
            f"  [{sh.status}]"
        )
        stages.append(("multiple shooting", sh.status, sh.message))
        if sh.relative_residual is not None:
            lines.append(
                f"  relative residual       {_num(sh.relative_residual, '.1e')} on the node jets "
                f"(interpolation floor {_num(sh.relative_residual_floor, '.1e')})"
            )
        if sh.integration_error is not None:
            lines.append(
                f"  integration error       {sh.integration_error:.1e} rad, cost "
                f"{_num(sh.cost_error, '.1e')} ({sh.intervals} intervals x {sh.substeps} substeps)"
                + (f"  [{integration.status}]" if integration else "")
            )
    if integration:
        stages.append(("integration error", integration.status, integration.message))
    if result.redundancy is not None and result.redundancy.status is not None:
        stages.append(("redundancy", result.redundancy.status, result.redundancy.message))
    for name, status, text in stages:
        if status != "converged" and text:
            lines.append(f"  {name}: {text}")
    if sh:
        lines += [f"  {text}" for text in EMAX_LEGEND]
    lines.append(f"  {result.message} (status {result.status})")
    if result.backend == "dual":
        lines.append(
            "  derivatives by Dual numbers (this Lagrangian's numba kernels are not compiled yet)"
        )
    lines.append(f"  {verdict_line(result)}")
    if result.analysis is not None and result.analysis.beta is not None:
        lines.append(f"  power law beta = {result.analysis.beta:.6f}")
    return "\n".join(lines)


def verdict_line(result: ResultDocument) -> str:
    """``verdict: minimum | not_minimum | undetermined | none`` with the certificate's reason."""
    cert = result.certificate
    if cert is None:
        return f"verdict: none (no certificate: status {result.status})"
    return f"verdict: {cert.verdict} ({cert.message}; {cert.seconds:.3f} s)"


def _num(value: float | None, fmt: str) -> str:
    """A figure of the summary; ``nan`` for a non-finite one (null in the JSON)."""
    return format(float("nan") if value is None else value, fmt)


def _cmd_solve(args: argparse.Namespace) -> int:
    from solver.pipeline import solve_spec

    spec = _load_json(args.spec)
    try:
        with _cache(args):
            result = solve_spec(spec)
    except ValidationError as exc:
        print(f"armopt: invalid spec {args.spec}:\n{format_validation_error(exc)}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"armopt: invalid spec {args.spec}: {exc}", file=sys.stderr)
        return 2
    text = result.model_dump_json()
    if args.output:
        Path(args.output).write_text(text)
    if args.json:
        print(text)
    else:
        print(_summary(result))
    return 0 if result.success else 1


def _load_result(path: str) -> ResultDocument:
    try:
        return ResultDocument.model_validate(_load_json(path))
    except ValidationError as exc:
        raise SystemExit(
            f"armopt: {path} is not a result document:\n{format_validation_error(exc)}"
        ) from None


def _vector(result: ResultDocument, hand_path: bool, name: str) -> tuple[str, np.ndarray]:
    if hand_path:
        hp = result.analysis.hand_path if result.analysis is not None else None
        if hp is None:
            raise SystemExit(
                f"armopt: {name} has no hand path features (planar discrete movements only)"
            )
        return signature("jacobi", 1, hp.order, 1), np.asarray(hp.coefficients, dtype=float)
    c = result.coefficients
    return c.signature, np.asarray(c.values, dtype=float)


def _cmd_distance(args: argparse.Namespace) -> int:
    a, b = _load_result(args.a), _load_result(args.b)
    sa, va = _vector(a, args.hand_path, args.a)
    sb, vb = _vector(b, args.hand_path, args.b)
    if sa != sb:
        print(f"armopt: feature vectors differ in basis: {sa} vs {sb}", file=sys.stderr)
        return 2
    print(f"d_AB = {distance(va, vb):.6g}  ({sa})")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from solver.reproduce import reproduce

    with _cache(args):
        return reproduce(
            Path(args.examples) if args.examples else EXAMPLES_DIR, args.only, paper=args.paper
        )


def _cache(args: argparse.Namespace) -> contextlib.AbstractContextManager[None]:
    """The kernel cache of a command: ``--cache-dir``, none with ``--no-cache``, else the
    per-user cache (:func:`solver.derivation.kernels.user_cache_dir`: ``ARMOPT_CACHE_DIR``
    or the platform's cache directory)."""
    if args.no_cache:
        return using_cache_dir(None)
    return using_cache_dir(args.cache_dir) if args.cache_dir else contextlib.nullcontext()


def _cache_options(p: argparse.ArgumentParser) -> None:
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--cache-dir",
        default=None,
        help="keep compiled Lagrangians here (default: ARMOPT_CACHE_DIR, else the per-user "
        "cache directory, e.g. ~/.cache/armopt)",
    )
    group.add_argument(
        "--no-cache", action="store_true", help="read and write no cache (compile in memory)"
    )


#: The commands of this module; any other is a plugin's (entry-point group ``armopt.commands``).
BUILTIN = ("solve", "distance", "reproduce")


def _parser(plugins: bool = True) -> argparse.ArgumentParser:
    """The command-line parser; ``plugins``: with the commands of the ``armopt.commands``
    entry points (loading them imports their packages: the service's takes seconds, so a
    built-in command does without)."""
    parser = argparse.ArgumentParser(
        prog="armopt", description="Optimal arm movements by the hybrid method (Biess et al. 2006)."
    )
    parser.add_argument("--version", action="version", version=f"armopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("solve", help="solve a problem spec (JSON) and print a summary")
    p.add_argument("spec", help="path of the problem spec")
    p.add_argument("--json", action="store_true", help="print the result JSON to stdout")
    p.add_argument("-o", "--output", help="write the result JSON to this file")
    _cache_options(p)
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("distance", help="d_AB between two result JSON files (eqs 22, 73)")
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--hand-path", action="store_true", help="compare hand-path features (eq. 73)")
    p.set_defaults(func=_cmd_distance)

    p = sub.add_parser("reproduce", help="run the paper's cases in examples/ and print tables")
    p.add_argument(
        "--examples", default=None, help="folder of example specs (default: the packaged examples)"
    )
    p.add_argument("--only", default=None, help="only specs whose file name contains this text")
    _cache_options(p)
    p.add_argument(
        "--paper",
        action="store_true",
        help="the paper's successive BFGS at every order (paramopt = bfgs) instead of Newton",
    )
    p.set_defaults(func=_cmd_reproduce)

    for ep in entry_points(group="armopt.commands") if plugins else ():
        try:
            register = ep.load()
        except ImportError as exc:
            print(f"armopt: commands of {ep.name!r} unavailable ({exc})", file=sys.stderr)
            continue
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``armopt`` console script.

    Run as the process's command (``argv`` None) it leaves the heap to the operating system
    at exit (:func:`gc.freeze`): the interpreter's final collection of numba's and LLVM's
    objects took 0.2-0.25 s of every ``armopt solve`` (0.03 s frozen).
    """
    words = list(sys.argv[1:] if argv is None else argv)
    command = next((w for w in words if not w.startswith("-")), None)
    args = _parser(plugins=command not in BUILTIN).parse_args(words)
    started = time.monotonic()
    code = int(args.func(args) or 0)
    if getattr(args, "command", "") == "solve" and not getattr(args, "json", False):
        print(f"  wall time {time.monotonic() - started:.2f} s")
    if argv is None:
        gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(main())
