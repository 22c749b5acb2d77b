"""A small client of the armopt service for lab scripts (needs only ``httpx``).

It imports nothing of the server (no FastAPI, SQLAlchemy or Celery), so
``pip install 'armopt[client]'`` is enough::

    from service.client import Client

    api = Client("http://127.0.0.1:8000")            # token: ARMOPT_TOKEN, if the server wants one
    job = api.submit(spec)                           # a problem spec (dict or path of a JSON file)
    job = api.wait(job["id"])                        # progress bar on stderr
    result = api.result(job["id"])                   # the solver's result JSON
    hits = api.search(job_id=job["id"], k=5)["items"]
    proj = api.project(t, [q1, q2], m=3, order=10)   # measured samples -> coefficients
    hits = api.search(coefficients=proj, k=5)["items"]
    (mv,) = api.upload_movement("trial04.c3d", hand="RFIN", plane="xz")   # or CSV trials
    hits = api.search(movement_id=mv["id"], kind="hand_chord", k=5)["items"]
    sweep = api.sweep(spec, {"model.eps": [0.1, 0.5, 0.9]}, wait=True)
    hits.to_dataframe(); sweep.to_dataframe()        # pandas tables, when pandas is installed

Progress bars use ``tqdm`` when it is installed (``pip install 'armopt[extras]'``; in Jupyter
a notebook widget through ``tqdm.auto``), else one plain line per change.

Errors of the API raise :class:`ApiError` with the problem+json body (``status``,
``detail``, ``errors``).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TextIO, cast

import httpx

__all__ = ["DEFAULT_URL", "Answer", "ApiError", "Client", "to_dataframe"]

#: The local service (``armopt run``); ``ARMOPT_URL`` overrides it.
DEFAULT_URL = "http://127.0.0.1:8000"
TERMINAL = ("succeeded", "failed", "cancelled")


class ApiError(Exception):
    """An error answer of the service (problem+json)."""

    def __init__(self, status: int, problem: dict[str, Any]) -> None:
        self.status = status
        self.problem = problem
        super().__init__(f"{status} {problem.get('title', '')}: {problem.get('detail', problem)}")


def _spec(spec: dict[str, Any] | str | Path) -> dict[str, Any]:
    if isinstance(spec, (str, Path)):
        return cast("dict[str, Any]", json.loads(Path(spec).read_text()))
    return spec


def _list(values: Iterable[Any]) -> list[Any]:
    """Lists of floats from numpy arrays or any iterables (NaN kept: the server says why)."""
    if hasattr(values, "tolist"):
        return cast("list[Any]", values.tolist())
    return [_list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v for v in values]


class Client:
    """The service at ``url`` (default ``ARMOPT_URL`` or :data:`DEFAULT_URL`).

    Parameters
    ----------
    url : str, optional
    token : str, optional
        Bearer token (default ``ARMOPT_TOKEN``), needed when the server sets
        ``ARMOPT_API_TOKENS``.
    timeout : float
        Seconds per HTTP request.
    transport : httpx.BaseTransport, optional
        For tests (e.g. an ASGI/WSGI transport).
    """

    def __init__(
        self,
        url: str | None = None,
        *,
        token: str | None = None,
        timeout: float = 30.0,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.url = (url or os.environ.get("ARMOPT_URL") or DEFAULT_URL).rstrip("/")
        token = token if token is not None else os.environ.get("ARMOPT_TOKEN")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(
            base_url=self.url, headers=headers, timeout=timeout, transport=transport
        )

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- HTTP ------------------------------------------------------------------------

    def _request(self, method: str, path: str, body: Any = None, **kwargs: Any) -> Any:
        if body is not None:
            kwargs["content"] = json.dumps(body)  # NaN passes through; the server names it
            kwargs.setdefault("headers", {})["Content-Type"] = "application/json"
        response = self._http.request(method, path, **kwargs)
        if response.status_code >= 400:
            try:
                problem = response.json()
            except ValueError:
                problem = {"detail": response.text}
            raise ApiError(response.status_code, problem)
        if response.headers.get("content-type", "").startswith("application/json"):
            return response.json()
        return response.text

    # --- jobs ------------------------------------------------------------------------

    def submit(
        self,
        spec: dict[str, Any] | str | Path,
        *,
        fresh: bool = False,
        idempotency_key: str | None = None,
    ) -> dict[str, Any]:
        """Queue a solve of ``spec`` (a dict or the path of a JSON file); returns the job."""
        body = dict(_spec(spec))
        if fresh:
            body["fresh"] = True
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
        return cast("dict[str, Any]", self._request("POST", "/v1/jobs", body, headers=headers))

    def job(self, job_id: str) -> dict[str, Any]:
        """The job resource (state, progress, result summary)."""
        return cast("dict[str, Any]", self._request("GET", f"/v1/jobs/{job_id}"))

    def wait(
        self,
        job_id: str,
        *,
        timeout: float | None = None,
        interval: float = 0.5,
        progress: bool = True,
        stream: TextIO | None = None,
    ) -> dict[str, Any]:
        """Poll until the job is finished; returns the job. A progress line on stderr shows
        the state, the stage, the order N and the Newton iteration (``progress=False``: none).

        Raises ``TimeoutError`` after ``timeout`` seconds.
        """
        stream = stream or sys.stderr
        start = time.monotonic()
        bar = _progress_bar(stream) if progress else None
        while True:
            job = self.job(job_id)
            if bar is not None:
                bar.job(job, time.monotonic() - start)
            if job["state"] in TERMINAL:
                if bar is not None:
                    bar.close()
                return job
            if timeout is not None and time.monotonic() - start > timeout:
                if bar is not None:
                    bar.close()
                raise TimeoutError(f"job {job_id} still {job['state']} after {timeout:g} s")
            time.sleep(interval)

    def result(self, job_id: str) -> dict[str, Any]:
        """The solver's result JSON of a finished job."""
        return cast("dict[str, Any]", self._request("GET", f"/v1/jobs/{job_id}/result"))

    def solve(self, spec: dict[str, Any] | str | Path, **wait: Any) -> dict[str, Any]:
        """``submit``, ``wait`` and ``result`` in one call."""
        job = self.wait(self.submit(spec)["id"], **wait)
        if job["state"] != "succeeded":
            raise RuntimeError(f"job {job['id']} {job['state']}: {job.get('error')}")
        return self.result(job["id"])

    # --- similarity ------------------------------------------------------------------

    def project(
        self,
        t: Iterable[float] | None = None,
        values: Iterable[Iterable[float]] | None = None,
        *,
        hand_path: tuple[Iterable[float], Iterable[float]] | None = None,
        **options: Any,
    ) -> dict[str, Any]:
        """Coefficient vectors of sampled data (``POST /v1/projections``).

        Either ``t`` and ``values`` (one row per coordinate; options ``basis``, ``m``,
        ``order``, ``duration``, ``threshold``, ...) or ``hand_path=(x, y)`` (options
        ``order``, ``threshold``). The answer can be passed to :meth:`search` as
        ``coefficients``.
        """
        body = _samples(t, values, hand_path, options)
        projection: dict[str, Any] = self._request("POST", "/v1/projections", body)
        return projection

    def search(
        self,
        job_id: str | None = None,
        *,
        k: int = 10,
        vector: Iterable[float] | None = None,
        signature: str | None = None,
        coefficients: dict[str, Any] | None = None,
        samples: dict[str, Any] | None = None,
        **filters: Any,
    ) -> dict[str, Any]:
        """The ``k`` nearest stored movements (``POST /v1/search``); answer ``items``.

        Query: ``job_id``, ``movement_id`` (a stored measured movement), or ``vector`` +
        ``signature``, or ``coefficients`` (a result's or :meth:`project`'s), or ``samples``
        (a projection request body). ``filters``: ``model``, ``cost``, ``label``,
        ``boundary={"start": ..., "end": ..., "tolerance": ...}``, ``kind``, ``method``,
        ``target`` (``computed``, ``measured`` or ``all``), ``subject``, ``session``.
        """
        body: dict[str, Any] = {"k": k, **{n: v for n, v in filters.items() if v is not None}}
        if job_id is not None:
            body["job_id"] = job_id
        if vector is not None:
            body["vector"] = _list(vector)
            body["signature"] = signature
        if coefficients is not None:
            body["coefficients"] = coefficients
        if samples is not None:
            body["samples"] = samples
        return Answer(self._request("POST", "/v1/search", body))

    # --- measured movements -----------------------------------------------------------

    def store_movement(
        self,
        t: Iterable[float] | None = None,
        values: Iterable[Iterable[float]] | None = None,
        *,
        hand_path: tuple[Iterable[float], Iterable[float]] | None = None,
        labels: dict[str, str] | None = None,
        model: dict[str, Any] | None = None,
        units: dict[str, str] | None = None,
        ik: str | None = None,
        m: int | None = None,
        **options: Any,
    ) -> dict[str, Any]:
        """Store a measured movement with its projections (``POST /v1/movements``).

        Samples as for :meth:`project` (``hand_path=(x, y)`` may carry ``t=...`` among the
        options); ``labels``: ``label``, ``subject``, ``session``, ``trial``; ``units``:
        ``{"time": "ms", "angle": "deg", "length": "mm"}``; ``ik``: ``elbow_down`` or
        ``elbow_up`` (joint angles of a hand path, with a planar2 ``model``); ``m``: of the
        joint projection. Search from it with ``search(movement_id=...)``.
        """
        if hand_path is not None and t is not None:
            options["t"] = t
        if hand_path is None:  # m of the joint projection: of the samples, or of ik angles
            options["m"], m = m, None
        body = _samples(None if hand_path is not None else t, values, hand_path, options)
        extra = {"model": model, "units": units, "ik": ik, "m": m}
        body.update({**(labels or {}), **{n: v for n, v in extra.items() if v is not None}})
        return cast("dict[str, Any]", self._request("POST", "/v1/movements", body))

    def upload_movement(
        self, file: str | Path | bytes, *, format: str | None = None, **options: Any
    ) -> list[dict[str, Any]]:
        """Store the movements of a CSV (one per trial), C3D, TRC or Vicon Nexus CSV file
        (``POST /v1/movements:upload``; the format told by ``format``, a ``.c3d`` or
        ``.trc`` suffix, else recognised by the service); returns them. ``options``: the
        route's query parameters (``hand``, ``shoulder``, ``elbow``, ``plane``, ``start``,
        ``end``, ``max_gap``, ``model``, ``ik``, ``subject``, ``session``, ``label``, units,
        ``order``, ...)."""
        name = "" if isinstance(file, bytes) else Path(file).name
        data = file if isinstance(file, bytes) else Path(file).read_bytes()
        if format is None and name:
            suffix = Path(name).suffix.lower()
            format = {".c3d": "c3d", ".trc": "trc"}.get(suffix)
        params = {n: v for n, v in {**options, "format": format}.items() if v is not None}
        kind = "application/octet-stream" if format != "csv" else "text/csv"
        out = self._request(
            "POST",
            "/v1/movements:upload",
            content=data,
            params=params,
            headers={"Content-Type": kind, "X-Filename": name},
        )
        return cast("list[dict[str, Any]]", out["items"])

    def movements(
        self, *, limit: int = 50, cursor: str | None = None, **filters: Any
    ) -> dict[str, Any]:
        """One page of stored measured movements, newest first (``subject``, ``session``,
        ``trial``, ``label``, ``model`` filters); ``next_cursor`` for the next page."""
        query = {**filters, "limit": limit, "cursor": cursor}
        params = {n: v for n, v in query.items() if v is not None}
        return cast("dict[str, Any]", self._request("GET", "/v1/movements", params=params))

    def movement(self, movement_id: str) -> dict[str, Any]:
        """A stored measured movement with its samples and projections."""
        return cast("dict[str, Any]", self._request("GET", f"/v1/movements/{movement_id}"))

    # --- sweeps ----------------------------------------------------------------------

    def sweep(
        self,
        base: dict[str, Any] | str | Path,
        grid: dict[str, list[Any]] | list[dict[str, Any]],
        *,
        label: str = "",
        fresh: bool = False,
        wait: bool = False,
        timeout: float | None = None,
        interval: float = 1.0,
        progress: bool = True,
    ) -> dict[str, Any]:
        """Start a sweep over one or two parameters; with ``wait`` poll until done.

        ``grid`` maps dotted paths to values (``{"model.eps": [0.1, 0.5]}``) or is the list
        of ``{"path", "values", "names"}`` of the API.
        """
        parameters = (
            [{"path": path, "values": _list(values)} for path, values in grid.items()]
            if isinstance(grid, dict)
            else grid
        )
        body = {"base": _spec(base), "parameters": parameters, "label": label, "fresh": fresh}
        sweep = self._request("POST", "/v1/sweeps", body)
        if not wait:
            return Answer(sweep)
        start = time.monotonic()
        bar = _progress_bar(sys.stderr) if progress else None
        while True:
            sweep = self._request("GET", f"/v1/sweeps/{sweep['id']}")
            if bar is not None:
                bar.fraction(
                    sweep["progress"], f"sweep {sweep['counts']}", time.monotonic() - start
                )
            if sweep["done"]:
                break
            if timeout is not None and time.monotonic() - start > timeout:
                raise TimeoutError(f"sweep {sweep['id']} not done after {timeout:g} s")
            time.sleep(interval)
        if bar is not None:
            bar.close()
        return Answer(sweep)

    def get_sweep(self, sweep_id: str) -> dict[str, Any]:
        """Progress and table of a sweep."""
        return Answer(self._request("GET", f"/v1/sweeps/{sweep_id}"))

    # --- fits ------------------------------------------------------------------------

    def fit(
        self,
        model: dict[str, Any] | str | None = None,
        t: Iterable[float] | None = None,
        values: Iterable[Iterable[float]] | None = None,
        terms: Iterable[dict[str, Any]] = (),
        *,
        movement_id: str | None = None,
        hand: Iterable[Iterable[float]] | None = None,
        method: str = "auto",
        grid: int | None = None,
        tol: float | None = None,
        duration: float | None = None,
        label: str = "",
        wait: bool = True,
        timeout: float | None = None,
        interval: float = 1.0,
        progress: bool = True,
    ) -> dict[str, Any]:
        """Fit a mixture of the candidate cost specs ``terms`` to measured joint samples
        (``t`` and ``values[i][j] = q_i(t_j)``, or a planar ``hand`` path) or to the stored
        measured movement ``movement_id`` (its model is the default ``model``); with
        ``wait`` poll (with a progress bar) until the fit is finished and return it
        (``result`` holds ``weights``, ``raw_weights``, ``distance``, ``rms``,
        ``uncertainty``, ``landscape``, ...)."""
        body: dict[str, Any] = {
            "label": label,
            "terms": [{"cost": c} for c in terms],
            "method": method,
        }
        if model is not None:
            body["model"] = {"type": model} if isinstance(model, str) else model
        if movement_id is not None:
            body["movement_id"] = movement_id
        if t is not None or values is not None or hand is not None:
            samples: dict[str, Any] = {"t": [] if t is None else _list(t)}
            if values is not None:
                samples["values"] = [_list(v) for v in values]
            if hand is not None:
                samples["hand"] = [_list(v) for v in hand]
            body["samples"] = samples
        for name, value in (("grid", grid), ("tol", tol), ("duration", duration)):
            if value is not None:
                body[name] = value
        fit = Answer(self._request("POST", "/v1/fits", body))
        if not wait:
            return fit
        start = time.monotonic()
        bar = _Bar(sys.stderr) if progress else None
        while fit["state"] not in ("succeeded", "failed", "cancelled"):
            if timeout is not None and time.monotonic() - start > timeout:
                raise TimeoutError(f"fit {fit['id']} not done after {timeout:g} s")
            time.sleep(interval)
            fit = self.get_fit(fit["id"])
            if bar is not None:
                p = fit["progress"]
                done = p["jobs_finished"] / p["jobs"] if p.get("jobs") else 0.0
                bar.fraction(
                    done,
                    f"fit {fit['state']} {p.get('phase')} jobs {p['jobs_finished']}/{p['jobs']}",
                    time.monotonic() - start,
                )
        if bar is not None:
            bar.close()
        return fit

    def get_fit(self, fit_id: str) -> Answer:
        """State, progress and result of a fit (``.to_dataframe()``: one row per term)."""
        return Answer(self._request("GET", f"/v1/fits/{fit_id}"))

    def cancel_fit(self, fit_id: str) -> dict[str, Any]:
        """Cancel a fit and its unfinished jobs."""
        return cast("dict[str, Any]", self._request("POST", f"/v1/fits/{fit_id}:cancel"))


def _samples(
    t: Iterable[float] | None,
    values: Iterable[Iterable[float]] | None,
    hand_path: tuple[Iterable[float], Iterable[float]] | None,
    options: dict[str, Any],
) -> dict[str, Any]:
    options = {n: v for n, v in options.items() if v is not None}
    if hand_path is not None:
        x, y = hand_path
        return {"hand_path": {"x": _list(x), "y": _list(y), **options}}
    if t is None or values is None:
        raise ValueError("give t and values, or hand_path=(x, y)")
    return {"trajectory": {"t": _list(t), "values": _list(values), **options}}


class _Bar:
    """A one-line text progress bar (rewritten in place on a terminal)."""

    WIDTH = 24

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.last = ""

    def job(self, job: dict[str, Any], seconds: float) -> None:
        p = job.get("progress") or {}
        state = job["state"]
        done = {"succeeded": 1.0, "failed": 1.0, "cancelled": 1.0, "queued": 0.0}.get(state)
        parts = [state]
        if p.get("stage"):
            parts.append(str(p["stage"]))
        if p.get("order") is not None:
            parts.append(f"N={p['order']}")
        if p.get("iteration") is not None:
            parts.append(f"it={p['iteration']}")
        if p.get("residual") is not None:
            parts.append(f"res={p['residual']:.1e}")
        if done is None:  # running: paramopt is about half the work, shooting the rest
            done = 0.25 if p.get("stage") != "shooting" else 0.75
        self.fraction(done, " ".join(parts), seconds)

    def fraction(self, done: float, text: str, seconds: float) -> None:
        filled = int(round(done * self.WIDTH))
        line = f"[{'#' * filled}{'.' * (self.WIDTH - filled)}] {text} ({seconds:.0f} s)"
        if line == self.last:
            return
        if self.tty:
            self.stream.write("\r" + line.ljust(len(self.last)))
        elif line.split(" (")[0] != self.last.split(" (")[0]:
            self.stream.write(line + "\n")
        self.last = line
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.last:
            self.stream.write("\n")
            self.stream.flush()


class _TqdmBar(_Bar):
    """The same progress through ``tqdm.auto`` (a widget in Jupyter, a bar on a terminal)."""

    STEPS = 1000

    def __init__(self, stream: TextIO) -> None:
        from tqdm.auto import tqdm

        super().__init__(stream)
        self.bar = tqdm(
            total=self.STEPS,
            file=stream,
            leave=True,
            dynamic_ncols=True,
            bar_format="{bar} {desc} ({elapsed})",
        )

    def fraction(self, done: float, text: str, seconds: float) -> None:
        self.bar.set_description_str(text, refresh=False)
        self.bar.update(int(round(done * self.STEPS)) - self.bar.n)  # refreshes
        self.last = text

    def close(self) -> None:
        self.bar.close()


def _progress_bar(stream: TextIO) -> _Bar:
    """A tqdm bar when tqdm is installed, else the plain one."""
    try:
        import tqdm  # noqa: F401
    except ImportError:
        return _Bar(stream)
    return _TqdmBar(stream)


def to_dataframe(answer: Any) -> Any:
    """A ``pandas.DataFrame`` of an answer's rows (its ``items``: the hits of
    :meth:`Client.search`, the table of a sweep, any answer listing ``items``; for a fit of
    :meth:`Client.fit`, one row per candidate term with the fit's ``verdict`` first, its
    cost spec, ``raw_weight``, ``weight``, ``uncertainty`` and ``min_cost``), or of a plain
    list of dicts. Nested values (a sweep point's ``parameters``) become columns of their
    own, named by their keys (``model.eps``).

    Raises ``ImportError`` naming the extra to install when pandas is missing.
    """
    try:
        import pandas as pd
    except ImportError as exc:
        raise ImportError("to_dataframe needs pandas: pip install 'armopt[extras]'") from exc
    rows = answer
    if (
        isinstance(answer, dict)
        and isinstance(answer.get("result"), dict)
        and "raw_weights" in answer["result"]
    ):
        rows = _fit_rows(answer["result"])
    elif isinstance(answer, dict):
        if not isinstance(answer.get("items"), list):
            raise ValueError(f"no rows (items) in this answer (keys {sorted(answer)})")
        rows = answer["items"]
    flat = []
    for row in rows:
        out = {}
        for name, value in row.items():
            if isinstance(value, dict):
                out.update(value)
            else:
                out[name] = value
        flat.append(out)
    return pd.DataFrame(flat)


def _fit_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per term of a fit's ``result``, the fit's verdict first."""
    columns = {
        "raw_weight": "raw_weights",
        "weight": "weights",
        "uncertainty": "uncertainty",
        "min_cost": "min_costs",
    }
    verdict = (result.get("assessment") or {}).get("verdict")
    rows = []
    for k, term in enumerate(result.get("terms") or []):
        row: dict[str, Any] = {"verdict": verdict, "term": k, "cost": term}
        for column, key in columns.items():
            values = result.get(key)
            row[column] = values[k] if isinstance(values, list) and k < len(values) else None
        rows.append(row)
    return rows


class Answer(dict[str, Any]):
    """A JSON answer of the service (a plain ``dict``) with :meth:`to_dataframe`."""

    def to_dataframe(self) -> Any:
        """:func:`to_dataframe` of this answer."""
        return to_dataframe(self)
