"""The client and CLI a new user meets first: ``submit --quiet``, ``project`` of an ``x,y`` file,
tqdm progress, ``to_dataframe()``, a sweep's default label."""

from __future__ import annotations

import copy
import functools
import io
import json
import subprocess
import sys
import uuid
from pathlib import Path

import pandas as pd
import pytest

from service.client import cli as client_cli
from service.client.http import Answer, Client, _Bar, _progress_bar, _TqdmBar, to_dataframe
from service.core.config import ROOT
from service.domain.sweeps import default_label, grid
from tests.service.conftest import FAST_SPEC, Stack


@pytest.fixture()
def cli(stack: Stack, monkeypatch: pytest.MonkeyPatch) -> Stack:
    monkeypatch.setattr(
        client_cli, "Client", functools.partial(Client, transport=stack.client._transport)
    )
    return stack


@pytest.fixture()
def api(stack: Stack) -> Client:
    return Client("http://testserver", transport=stack.client._transport)


def test_submit_quiet_without_wait_prints_only_the_id(
    cli: Stack, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    spec = {**copy.deepcopy(FAST_SPEC), "label": f"quiet-{uuid.uuid4().hex[:6]}"}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    capsys.readouterr()
    assert client_cli.main(["submit", str(tmp_path / "spec.json"), "--quiet"]) == 0
    captured = capsys.readouterr()
    job_id = captured.out.strip()
    assert captured.out == job_id + "\n" and captured.err == ""
    assert cli.client.get(f"/v1/jobs/{job_id}").json()["label"] == spec["label"]
    # Without --quiet: the state line and the job, as before.
    assert client_cli.main(["submit", str(tmp_path / "spec.json")]) == 0
    captured = capsys.readouterr()
    assert captured.err.startswith("job ") and json.loads(captured.out)["label"] == spec["label"]


def test_project_a_hand_csv_with_an_x_y_header(
    cli: Stack, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """``armopt project hand.csv`` reads x,y columns as a hand path (no time column)."""
    xs = [0.1 + 0.02 * i for i in range(30)]
    ys = [0.3 + 0.05 * x - 0.2 * x * x for x in xs]
    (tmp_path / "hand.csv").write_text(
        "x,y\n" + "\n".join(f"{x},{y}" for x, y in zip(xs, ys, strict=True))
    )
    capsys.readouterr()
    assert client_cli.main(["project", str(tmp_path / "hand.csv"), "--order", "4"]) == 0
    implicit = json.loads(capsys.readouterr().out)
    assert (
        client_cli.main(["project", str(tmp_path / "hand.csv"), "--order", "4", "--hand-path"]) == 0
    )
    explicit = json.loads(capsys.readouterr().out)
    # a hand path is projected in the chord frame by default
    assert implicit == explicit and implicit["kind"] == "hand_chord"
    assert client_cli.is_hand_path_file(str(tmp_path / "hand.csv"))
    (tmp_path / "joints.csv").write_text("t,q1\n0,0\n0.5,0.2\n1,0.4\n")
    assert not client_cli.is_hand_path_file(str(tmp_path / "joints.csv"))


def test_progress_uses_tqdm_and_falls_back_without_it(api: Client) -> None:
    assert isinstance(_progress_bar(io.StringIO()), _TqdmBar)
    job = api.submit(
        {**copy.deepcopy(FAST_SPEC), "label": f"tqdm-{uuid.uuid4().hex[:6]}"}, fresh=True
    )
    stream = io.StringIO()
    assert api.wait(job["id"], interval=0.1, stream=stream)["state"] == "succeeded"
    text = stream.getvalue()
    assert "succeeded" in text.rsplit("\r", 1)[-1] and "\r" in text  # tqdm rewrites its line
    code = (
        "import sys, io\n"
        "sys.modules['tqdm'] = None\n"  # as if not installed
        "from service.client.http import _progress_bar, _Bar, _TqdmBar\n"
        "bar = _progress_bar(io.StringIO())\n"
        "print(type(bar) is _Bar)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.stdout.strip() == "True", done.stderr
    assert issubclass(_TqdmBar, _Bar)


def test_to_dataframe_of_search_hits_and_sweep_tables(api: Client) -> None:
    label = f"frame-{uuid.uuid4().hex[:6]}"
    spec = {**copy.deepcopy(FAST_SPEC), "label": label}
    sweep = api.sweep(spec, {"duration": [0.9, 1.1]}, wait=True, interval=0.2, progress=False)
    assert isinstance(sweep, Answer)
    table = sweep.to_dataframe()
    assert isinstance(table, pd.DataFrame)
    assert list(table["duration"]) == [0.9, 1.1]
    assert list(table["cost"]) == [row["cost"] for row in sweep["items"]]
    assert list(table["job_id"]) == [row["job_id"] for row in sweep["items"]]
    hits = api.search(sweep["items"][0]["job_id"], k=2)
    frame = hits.to_dataframe()
    assert list(frame["job_id"]) == [h["job_id"] for h in hits["items"]]
    assert list(frame["distance"]) == [h["distance"] for h in hits["items"]]
    assert frame["distance"].iloc[0] < 1e-9  # the query job itself
    assert list(to_dataframe(hits["items"])["job_id"]) == list(frame["job_id"])
    with pytest.raises(ValueError, match="no rows"):
        to_dataframe({"id": "x"})


def test_a_sweeps_default_label_drops_what_the_grid_changes() -> None:
    base = json.loads((ROOT / "examples" / "ellipse-eps0.5.json").read_text())
    assert base["label"] == "minimum jerk along an ellipse, eps=0.5, Table 5"
    parameters = [{"path": "model.eps", "values": [0.9]}]
    assert default_label(base, parameters) == "minimum jerk along an ellipse"
    ((_, spec),) = grid(base, parameters)
    assert spec.label == "minimum jerk along an ellipse [model.eps=0.9]"
    assert grid(base, parameters, "mine")[0][1].label == "mine [model.eps=0.9]"
    assert default_label({"label": "Table 5"}, parameters) == "sweep"


def test_to_dataframe_of_a_fit_has_one_row_per_term() -> None:
    fit = Answer(
        {
            "id": "f",
            "state": "succeeded",
            "result": {
                "terms": [
                    {"type": "msd", "m": 3},
                    {"type": "expression", "lagrangian": "d3q1**2", "m": 3},
                ],
                "raw_weights": [0.8, 0.2],
                "weights": [0.9, 0.1],
                "uncertainty": [0.01, 0.02],
                "min_costs": [796.6, 12.5],
                "assessment": {"verdict": "partly", "reasons": []},
            },
        }
    )
    frame = fit.to_dataframe()
    assert list(frame.columns[:2]) == ["verdict", "term"]  # the verdict first
    assert list(frame["verdict"]) == ["partly", "partly"]
    assert list(frame["term"]) == [0, 1] and list(frame["type"]) == ["msd", "expression"]
    assert list(frame["raw_weight"]) == [0.8, 0.2] and list(frame["weight"]) == [0.9, 0.1]
    assert list(frame["uncertainty"]) == [0.01, 0.02] and list(frame["min_cost"]) == [796.6, 12.5]
