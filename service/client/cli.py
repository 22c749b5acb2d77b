"""``armopt submit | search | project | fit``: commands that talk to a running service.

They need only ``httpx`` (``pip install 'armopt[client]'``) and are registered through the
entry point ``armopt.commands: client``; ``python -m service.client.cli ...`` runs the same
without the console script. ``--url`` defaults to ``ARMOPT_URL`` or the local service
(http://127.0.0.1:8000); ``--token`` to ``ARMOPT_TOKEN``.

- ``armopt submit spec.json [--wait] [--fresh] [--result out.json]``
- ``armopt search (JOB_ID | --result result.json | --coefficients proj.json | --samples s.csv)
  [-k 10] [--model M] [--cost C] [--label L] [--kind joint|hand_path] [--json]``
- ``armopt project samples.csv|samples.json [--basis BASIS] [--m 3] [--order N]
  [--hand-path] [--store]`` prints the coefficients JSON (ready for ``search
  --coefficients``); with ``--store`` it stores the samples as a measured movement instead.
- ``armopt movements upload FILE.csv|FILE.c3d [--hand M --shoulder M --elbow M --plane xz
  --start S --end S --model planar2 --ik elbow_down ...]``, ``armopt movements list
  [--subject S ...]``, ``armopt movements show ID``: measured movements.
- ``armopt search --movement ID [--target computed|measured|all]``: search from a stored
  measured movement, or among them.
- ``armopt fit samples.csv --model planar2 --term msd:3 --term 'expression:d3q1**2+d3q2**2'
  [--method auto|residual|bilevel] [--grid G] [--tol TOL] [--duration T] [--json]`` fits a
  mixture of the terms (``TYPE[:ARG]``: ``msd:M``, ``mctc:PLANE``, ``geodesic[:W]``,
  ``expression:TEXT``, or a cost spec as JSON) and prints the weights as a table (or JSON);
  ``armopt fit --movement ID --term ...`` fits a stored measured movement (its model unless
  ``--model`` is given).

Samples files: CSV whose columns are mapped by their header names, never by position: ``t``
(or ``time``), then ``x, y`` (a hand path) or ``q1..qn`` (joint angles); another column is
refused naming it. Or JSON ``{"t": [...], "values": [[...], ...]}`` / ``{"x": [...], "y":
[...]}``. Marker files (C3D, TRC, Nexus CSV, ``NAME_x`` columns) go through ``armopt movements
upload``.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path
from typing import Any, cast

from service.client.http import ApiError, Client

__all__ = ["register", "main", "read_samples", "parse_term", "SamplesError"]

#: Options of ``armopt movements upload`` passed as query parameters.
UPLOAD_OPTIONS = (
    "format",
    "segment",
    "onset_fraction",
    "min_rest",
    "min_amplitude",
    "peak_fraction",
    "hand",
    "shoulder",
    "elbow",
    "ik",
    "plane",
    "time_unit",
    "angle_unit",
    "length_unit",
    "rule",
    "start",
    "end",
    "max_gap",
    "shoulder_x",
    "shoulder_y",
    "shoulder_z",
    "l1",
    "l2",
    "m",
    "order",
    "label",
    "subject",
    "session",
    "model",
)


class SamplesError(ValueError):
    """A samples file whose columns cannot be mapped by name, or a cell that is not a number."""


_JOINT = re.compile(r"^(?:q|theta)(\d+)$")
EXPECTED = "t (or time), then x, y (a hand path) or q1..qn (joint angles)"


def _columns(path: str, header: list[str]) -> dict[str, int]:
    """Column of each name of a samples CSV header: ``t``, ``x``, ``y``, ``q1``.. (by name)."""
    out: dict[str, int] = {}
    unknown = []
    for i, cell in enumerate(header):
        name = cell.strip().lower()
        joint = _JOINT.match(name)
        key = "t" if name in ("t", "time") else f"q{int(joint.group(1))}" if joint else name
        if key not in ("t", "x", "y") and not joint:
            unknown.append(cell.strip())
        elif key in out:
            raise SamplesError(f"{path}: the CSV header {header} names {key!r} twice")
        out[key] = i
    if unknown:
        raise SamplesError(
            f"{path}: the CSV header {header} has columns that cannot be mapped: {unknown}; "
            f"expected {EXPECTED}"
        )
    return out


def read_samples(path: str, hand_path: bool = False) -> dict[str, Any]:
    """Samples from a CSV or JSON file, as lists, its columns mapped by their header names.

    CSV: ``t`` (or ``time``), then ``x, y`` (``hand_path``: ``{"x", "y"}`` and ``"t"`` when
    the file has it) or ``q1..qn`` (``{"t", "values"}``, the rows in the order of the
    index). JSON: ``{"t", "values"}`` or ``{"x", "y"}`` (with ``"t"`` if given).

    Raises
    ------
    SamplesError
        A header with other columns, a duplicate, ``q`` indices with gaps, the columns the
        samples need missing, a cell that is not a number (line and column).
    """
    text = Path(path).read_text()
    if path.endswith(".json"):
        data = json.loads(text)
        if hand_path:
            return {k: data[k] for k in ("x", "y", "t") if k in data}
        return {"t": data["t"], "values": data["values"]}
    rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), 1) if row]
    if not rows:
        raise SamplesError(f"{path}: the file is empty; expected a header {EXPECTED}")
    header = rows[0][1]
    columns = _columns(path, header)
    joints = sorted(int(k[1:]) for k in columns if k.startswith("q"))
    if hand_path:
        wanted = ["x", "y"] + (["t"] if "t" in columns else [])
    else:
        wanted = ["t"] + [f"q{k}" for k in joints]
    missing = [k for k in (["x", "y"] if hand_path else ["t", "q1"]) if k not in columns]
    if missing or (not hand_path and joints != list(range(1, len(joints) + 1))):
        raise SamplesError(
            f"{path}: the CSV header {header} has no {missing or 'q1..qn without gaps'}; "
            f"expected {'t, x, y (or x, y)' if hand_path else 't, q1..qn'}"
        )
    values: dict[str, list[float]] = {k: [] for k in wanted}
    for line, row in rows[1:]:
        for key in wanted:
            column = columns[key]
            cell = row[column].strip() if column < len(row) else ""
            try:
                values[key].append(float(cell))
            except ValueError:
                raise SamplesError(
                    f"{path}: line {line}, column {column + 1} ({header[column].strip()}): "
                    f"{cell[:40]!r} is not a number"
                ) from None
    if hand_path:
        return values
    return {"t": values["t"], "values": [values[f"q{k}"] for k in joints]}


def _client(args: argparse.Namespace) -> Client:
    return Client(args.url, token=args.token)


def _print(data: Any) -> None:
    print(json.dumps(data, indent=2, allow_nan=True))


def _submit(args: argparse.Namespace) -> int:
    with _client(args) as api:
        job = api.submit(args.spec, fresh=args.fresh)
        if not (args.wait or args.result):
            if args.quiet:  # for scripts: JOB=$(armopt submit spec.json --quiet)
                print(job["id"])
            else:
                print(f"job {job['id']} {job['state']}", file=sys.stderr)
                _print(job)
            return 0
        print(f"job {job['id']} {job['state']}", file=sys.stderr)
        job = api.wait(job["id"], progress=not args.quiet)
        if args.result and job["state"] == "succeeded":
            Path(args.result).write_text(json.dumps(api.result(job["id"])))
            print(f"result written to {args.result}", file=sys.stderr)
        summary = job.get("result") or {}
        print(
            f"job {job['id']} {job['state']}: cost {summary.get('cost')}, "
            f"E_max {summary.get('emax')}{'; ' + job['error'] if job.get('error') else ''}"
        )
        return 0 if job["state"] == "succeeded" else 1


def is_hand_path_file(path: str) -> bool:
    """A CSV whose header names ``x`` and ``y`` and no joint (or a JSON with ``x`` and ``y``
    but no ``values``) holds hand positions, whatever ``--hand-path`` says."""
    text = Path(path).read_text()
    if path.endswith(".json"):
        data = json.loads(text)
        return isinstance(data, dict) and "x" in data and "y" in data and "values" not in data
    first = next((row for row in csv.reader(text.splitlines()) if row), [])
    names = {c.strip().lower() for c in first}
    return {"x", "y"} <= names and not any(_JOINT.match(n) for n in names)


def _projection_body(args: argparse.Namespace, path: str) -> dict[str, Any]:
    hand_path = args.hand_path or is_hand_path_file(path)
    samples = read_samples(path, hand_path)
    if hand_path:
        order = {"order": args.order} if args.order is not None else {}
        return {"hand_path": {**samples, **order}}
    options = {"basis": args.basis, "m": args.m}
    if args.order is not None:
        options["order"] = args.order
    if args.duration is not None:
        options["duration"] = args.duration
    return {"trajectory": {**samples, **options}}


def _project(args: argparse.Namespace) -> int:
    with _client(args) as api:
        body = _projection_body(args, args.samples)
        if args.store:
            labels = {
                "label": args.label,
                "subject": args.subject,
                "session": args.session,
                "trial": args.trial,
            }
            out = api._request("POST", "/v1/movements", {**body, **labels})
            print(f"movement {out['id']} stored: {', '.join(out['projections'])}", file=sys.stderr)
        else:
            out = api._request("POST", "/v1/projections", body)
    _print(out)
    return 0


def _movement_line(movement: dict[str, Any]) -> str:
    kinds = ", ".join(f"{k} N={p['order']}" for k, p in movement["projections"].items())
    names = "/".join(v for v in (movement["subject"], movement["session"], movement["trial"]) if v)
    label = movement["label"] or "-"
    if movement.get("segment") is not None:
        names = f"{names or '-'}#{movement['segment']}"
    line = f"{movement['id']}  {movement['source']:10}  {names or '-':20}  {label:16}  {kinds}"
    codes = [w["code"] for w in movement.get("warnings") or []]
    return f"{line}  warnings: {', '.join(codes)}" if codes else line


def _movements(args: argparse.Namespace) -> int:
    if args.action in ("upload", "show") and not args.file:
        what = "a CSV or C3D file" if args.action == "upload" else "a movement id"
        print(f"armopt movements {args.action}: give {what}", file=sys.stderr)
        return 2
    with _client(args) as api:
        if args.action == "upload":
            options = {n: getattr(args, n) for n in UPLOAD_OPTIONS}
            items = api.upload_movement(args.file, **options)
            if args.json:
                _print(items)
            for movement in items if not args.json else []:
                print(_movement_line(movement))
            return 0
        if args.action == "show":
            _print(api.movement(args.file))
            return 0
        page = api.movements(
            subject=args.subject,
            session=args.session,
            label=args.label,
            model=args.model,
            limit=args.limit,
        )
    if args.json:
        _print(page)
        return 0
    for movement in page["items"]:
        print(_movement_line(movement))
    if page["next_cursor"]:
        print(f"(more: cursor {page['next_cursor']})")
    return 0


def _search(args: argparse.Namespace) -> int:
    query: dict[str, Any] = {}
    if args.job_id:
        query["job_id"] = args.job_id
    elif args.movement:
        query["movement_id"] = args.movement
    elif args.result:
        query["coefficients"] = json.loads(Path(args.result).read_text())["coefficients"]
    elif args.coefficients:
        query["coefficients"] = json.loads(Path(args.coefficients).read_text())
    elif args.samples:
        query["samples"] = _projection_body(args, args.samples)
    else:
        print(
            "armopt search: give a job id, --movement, --result, --coefficients or --samples",
            file=sys.stderr,
        )
        return 2
    filters = {
        "model": args.model,
        "cost": args.cost,
        "label": args.label,
        "kind": args.kind,
        "target": args.target,
    }
    with _client(args) as api:
        out = api.search(k=args.k, **query, **filters)
    if args.json:
        _print(out)
        return 0
    print(
        f"signature {out['signature']} ({out['kind']}), {out['method']} search"
        + "".join(f"; {note}" for note in out["notes"])
    )
    if out.get("message"):
        print(out["message"])
    if out["items"]:
        print(f"{'rank':>4}  {'d_AB':>12}  {'job or movement':36}  {'model':8}  {'cost':6}  label")
    for rank, item in enumerate(out["items"], 1):
        source = item["job_id"] or item.get("movement_id") or ""
        print(
            f"{rank:>4}  {item['distance']:12.6g}  {source:36}  {item['model'] or '-':8}  "
            f"{item['cost_type'] or 'meas.':6}  {item['label']}"
        )
    return 0


def parse_term(text: str) -> dict[str, Any]:
    """A ``--term`` of ``armopt fit``: ``msd:3``, ``mctc`` / ``mctc:vertical``,
    ``geodesic`` / ``geodesic:W`` (gravity weight), ``expression:TEXT`` (its order ``m`` is
    the highest derivative named in TEXT: ``d3q1`` -> 3, ``ddq1`` -> 2, ``dq1`` -> 1), or a
    cost spec as JSON.

    Raises
    ------
    ValueError
        Naming the term.
    """
    if text.lstrip().startswith("{"):
        try:
            out = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--term {text!r}: not valid JSON ({exc})") from None
        if not isinstance(out, dict):
            raise ValueError(f"--term {text!r}: a JSON cost spec must be an object")
        return out
    kind, _, arg = text.partition(":")
    try:
        if kind == "msd":
            return {"type": "msd", "m": int(arg or 3)}
        if kind == "mctc":
            return {"type": "mctc", "plane": arg or "horizontal"}
        if kind == "geodesic":
            return {"type": "geodesic", **({"gravity_weight": float(arg)} if arg else {})}
    except ValueError:
        raise ValueError(f"--term {text!r}: {arg!r} is not a number") from None
    if kind == "expression" and arg:
        orders = [int(d) if d else 1 for d in re.findall(r"\bd(\d*)[a-z]", arg)]
        orders += [2 for _ in re.findall(r"\bdd[a-z]", arg)]
        return {"type": "expression", "m": max(orders, default=1), "lagrangian": arg}
    raise ValueError(
        f"--term {text!r}: expected msd:M, mctc[:PLANE], geodesic[:W], "
        f"expression:TEXT or a JSON cost spec"
    )


def _fit(args: argparse.Namespace) -> int:
    try:
        if (args.samples is None) == (args.movement is None):
            raise ValueError("give a SAMPLES file or --movement ID (a stored movement), not both")
        if args.samples is not None and args.model is None:
            raise ValueError("--model is needed with a SAMPLES file")
        terms = [parse_term(t) for t in args.term]
        model = args.model
        if model is not None and model.lstrip().startswith("{"):
            model = json.loads(model)
    except ValueError as exc:
        print(f"armopt fit: {exc}", file=sys.stderr)
        return 2
    columns: dict[str, Any] = {"movement_id": args.movement}
    if args.samples is not None:
        samples = read_samples(args.samples, hand_path=args.hand)  # mapped by header name
        if args.hand and "t" not in samples:
            print(f"armopt fit: {args.samples} needs a time column t", file=sys.stderr)
            return 2
        columns["t"] = samples["t"]
        if args.hand:
            columns["hand"] = [samples["x"], samples["y"]]
        else:
            columns["values"] = samples["values"]
    with _client(args) as api:
        fit = api.fit(
            model,
            terms=terms,
            method=args.method,
            grid=args.grid,
            tol=args.tol,
            duration=args.duration,
            label=args.label,
            progress=not args.quiet,
            **columns,
        )
    if args.json:
        _print(fit)
        return 0 if fit["state"] == "succeeded" else 1
    print(f"fit {fit['id']} {fit['state']}" + (f": {fit['error']}" if fit.get("error") else ""))
    result = fit.get("result") or {}
    if not result:
        return 1
    assessment = result.get("assessment")
    if assessment:
        print(
            f"verdict {assessment['verdict']}: {assessment['rms_over_noise']:.3g} x the noise, "
            f"{100 * assessment['rms_over_amplitude']:.3g} % of the amplitude"
        )
        for reason in assessment["reasons"]:
            print(f"  {reason['code']}: {reason['message']}")
    hand = result["rms"].get("hand_m")
    print(
        f"method {result['method']}; d_AB {result['distance']:.6g}; rms "
        f"{result['rms']['rad']:.4g} rad ({result['rms']['deg']:.3g} deg"
        + ("" if hand is None else f", hand {1000 * hand:.3g} mm")
        + f"); prediction job {result['prediction_job_id']}"
    )
    print(f"{'term':40}  {'raw weight':>10}  {'share':>8}  {'+/-':>8}")
    shares = result.get("weights") or [None] * len(result["raw_weights"])
    for term, raw, share, err in zip(
        result["terms"], result["raw_weights"], shares, result["uncertainty"], strict=True
    ):
        name = json.dumps(term, separators=(",", ":"))[:40]
        shown = f"{share:8.3f}" if share is not None else f"{'-':>8}"
        spread = f"{err:8.3f}" if err is not None else f"{'inf':>8}"
        print(f"{name:40}  {raw:10.4f}  {shown}  {spread}")
    for failed in result.get("failed") or []:
        print(f"failed grid point {failed['weights']}: {failed['error']}")
    return 0


def _connection(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--url", default=None, help="service URL (default ARMOPT_URL or http://127.0.0.1:8000)"
    )
    parser.add_argument("--token", default=None, help="bearer token (default ARMOPT_TOKEN)")


def _projection_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--hand-path", action="store_true", help="samples are x,y of the hand")
    parser.add_argument(
        "--basis",
        default="jacobi",
        help="a basis of the server's catalog: jacobi (discrete), fourier (rhythmic), ...",
    )
    parser.add_argument("--m", type=int, default=3, help="Jacobi basis order m (default 3)")
    parser.add_argument(
        "--order",
        type=int,
        default=None,
        help="expansion order N (default: threshold rule of eq. 21)",
    )
    parser.add_argument("--duration", type=float, default=None, help="T (default t[-1]-t[0])")


def _guard(func: Any) -> Any:
    def run(args: argparse.Namespace) -> int:
        try:
            return int(func(args))
        except ApiError as exc:
            print(f"armopt: {exc}", file=sys.stderr)
            for error in exc.problem.get("errors") or []:
                print(f"  {error.get('field')}: {error.get('message')}", file=sys.stderr)
            return 1
        except OSError as exc:  # an unreadable file
            print(f"armopt: {exc}", file=sys.stderr)
            return 1
        except SamplesError as exc:
            print(f"armopt: {exc}", file=sys.stderr)
            return 2

    return run


def _connect_guard(func: Any) -> Any:
    import httpx

    inner = _guard(func)

    def run(args: argparse.Namespace) -> int:
        try:
            return cast("int", inner(args))
        except httpx.HTTPError as exc:
            print(f"armopt: cannot reach the service: {exc}", file=sys.stderr)
            return 1

    return run


def register(subparsers: Any) -> None:
    """Add ``submit``, ``search``, ``project`` and ``fit`` to the ``armopt`` parser's
    ``subparsers``."""
    submit = subparsers.add_parser("submit", help="submit a spec to a running service")
    submit.add_argument("spec", help="problem spec (JSON file)")
    submit.add_argument("--wait", action="store_true", help="wait with a progress bar")
    submit.add_argument("--fresh", action="store_true", help="solve even if a result is stored")
    submit.add_argument("--result", metavar="FILE", help="wait, then write the result JSON")
    submit.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar; without --wait, print only the job id",
    )
    _connection(submit)
    submit.set_defaults(func=_connect_guard(_submit))

    search = subparsers.add_parser("search", help="nearest stored movements by d_AB")
    search.add_argument("job_id", nargs="?", help="query: the movement of this job")
    search.add_argument("--result", metavar="FILE", help="query: a result JSON's coefficients")
    search.add_argument("--coefficients", metavar="FILE", help="query: `armopt project` output")
    search.add_argument("--samples", metavar="FILE", help="query: samples (CSV or JSON)")
    search.add_argument("-k", type=int, default=10, help="number of neighbours (default 10)")
    search.add_argument("--model", default=None)
    search.add_argument("--cost", default=None, help="cost type, e.g. msd")
    search.add_argument("--label", default=None)
    search.add_argument("--movement", metavar="ID", help="query: a stored measured movement")
    search.add_argument("--kind", choices=["joint", "hand_path", "hand_chord"], default=None)
    search.add_argument(
        "--target",
        choices=["computed", "measured", "all"],
        default=None,
        help="search computed movements (default), measured ones, or both",
    )
    search.add_argument("--json", action="store_true", help="print the JSON answer")
    _projection_options(search)
    _connection(search)
    search.set_defaults(func=_connect_guard(_search))

    project = subparsers.add_parser("project", help="coefficients of measured samples")
    project.add_argument("samples", help="CSV (t,q1,..,qn or x,y) or JSON samples file")
    project.add_argument(
        "--store",
        action="store_true",
        help="store the samples as a measured movement (POST /v1/movements)",
    )
    for name in ("label", "subject", "session", "trial"):
        project.add_argument(f"--{name}", default="", help=f"{name} of a stored movement")
    _projection_options(project)
    _connection(project)
    project.set_defaults(func=_connect_guard(_project))

    fit = subparsers.add_parser("fit", help="which mixture of costs explains measured samples")
    fit.add_argument(
        "samples", nargs="?", help="CSV t,q1,..,qn (or t,x,y with --hand) or JSON samples"
    )
    fit.add_argument(
        "--movement",
        metavar="ID",
        help="fit the stored measured movement ID (/v1/movements) instead of SAMPLES",
    )
    fit.add_argument(
        "--model",
        help="model type (e.g. planar2, default parameters) or a model spec JSON; "
        "needed with SAMPLES, default the movement's with --movement",
    )
    fit.add_argument(
        "--term",
        action="append",
        required=True,
        help="candidate cost (2 to 8): msd:3, mctc, geodesic, expression:TEXT, JSON",
    )
    fit.add_argument("--method", choices=["auto", "residual", "bilevel"], default="auto")
    fit.add_argument("--grid", type=int, default=None, help="points per edge of the simplex")
    fit.add_argument("--tol", type=float, default=None, help="refinement tolerance on weights")
    fit.add_argument("--duration", type=float, default=None, help="T (default the span)")
    fit.add_argument("--hand", action="store_true", help="samples are t,x,y of the hand")
    fit.add_argument("--label", default="")
    fit.add_argument("--json", action="store_true", help="print the fit JSON")
    fit.add_argument("--quiet", action="store_true", help="no progress bar")
    _connection(fit)
    fit.set_defaults(func=_connect_guard(_fit))

    movements = subparsers.add_parser("movements", help="measured movements: upload, list, show")
    movements.add_argument("action", choices=["upload", "list", "show"])
    movements.add_argument(
        "file", nargs="?", help="upload: C3D, TRC, Nexus CSV or CSV file; show: movement id"
    )
    upload = movements.add_argument_group("upload (query parameters of /v1/movements:upload)")
    upload.add_argument("--format", choices=["csv", "c3d", "trc", "nexus_csv"], default=None)
    for name, text in (
        ("hand", "hand marker (NAME or Subject:NAME, any case)"),
        ("shoulder", "shoulder marker (the origin)"),
        ("elbow", "elbow marker (l1, l2 and the ik branch)"),
        ("ik", "elbow_down, elbow_up or auto (the elbow marker's branch)"),
        ("plane", "movement plane: auto (fitted), xy, xz or yz"),
        ("segment", "none (the window is one movement) or auto (one per movement found)"),
        ("time_unit", "s or ms"),
        ("angle_unit", "rad or deg (CSV q columns; default rad, checked)"),
        ("length_unit", "m, cm or mm (CSV lengths; default m, checked)"),
        ("rule", "order rule: auto, threshold, noise, gcv"),
    ):
        upload.add_argument(f"--{name.replace('_', '-')}", dest=name, default=None, help=text)
    for name, text in (
        ("start", "trial window, s"),
        ("end", "trial window, s"),
        ("max_gap", "longest gap filled, s (default 0.1)"),
        ("shoulder_x", "no shoulder marker: the shoulder's x, m"),
        ("shoulder_y", "the shoulder's y, m"),
        ("shoulder_z", "the shoulder's z, m (3-D markers)"),
        ("l1", "m"),
        ("l2", "m"),
        ("onset_fraction", "segment auto: onset/offset at this fraction of the peak speed"),
        ("min_rest", "segment auto: the rest between two movements, s"),
        ("min_amplitude", "segment auto: the least a movement moves the hand, m"),
        ("peak_fraction", "speed peaks above this fraction of the peak count"),
    ):
        upload.add_argument(
            f"--{name.replace('_', '-')}", dest=name, type=float, default=None, help=text
        )
    upload.add_argument("--m", type=int, default=None, help="m of joint projections")
    upload.add_argument("--order", type=int, default=None, help="N (default: order rule)")
    for name in ("label", "subject", "session", "model"):
        movements.add_argument(f"--{name}", default=None)
    movements.add_argument("--limit", type=int, default=50, help="list: page size")
    movements.add_argument("--json", action="store_true", help="print the JSON answer")
    _connection(movements)
    movements.set_defaults(func=_connect_guard(_movements))


def main(argv: list[str] | None = None) -> int:
    """``python -m service.client.cli submit | search | project | fit ...``."""
    parser = argparse.ArgumentParser(prog="python -m service.client.cli")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
