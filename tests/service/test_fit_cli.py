"""``armopt fit``: the terms' syntax, and a residual fit through a running service with the
table printed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from service.client import Client
from service.client import cli as client_cli
from service.client.cli import main, parse_term
from tests.fit_subjects import HAND_JERK, JOINT_JERK, subject, task
from tests.service.conftest import Stack


@pytest.mark.parametrize(
    "text, spec",
    [
        ("msd:3", {"type": "msd", "m": 3}),
        (
            "expression:d3q1**2+d3q2**2",
            {"type": "expression", "m": 3, "lagrangian": "d3q1**2+d3q2**2"},
        ),
        (
            "expression:ddq1**2+dq2**2",
            {"type": "expression", "m": 2, "lagrangian": "ddq1**2+dq2**2"},
        ),
        ("mctc", {"type": "mctc", "plane": "horizontal"}),
        ("geodesic:0.5", {"type": "geodesic", "gravity_weight": 0.5}),
        ('{"type": "msd", "m": 2}', {"type": "msd", "m": 2}),
    ],
)
def test_parse_term(text: str, spec: dict) -> None:
    assert parse_term(text) == spec


def test_bad_term_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "s.csv"
    csv.write_text("t,q1,q2\n0,0,0\n1,1,1\n")
    assert main(["fit", str(csv), "--model", "planar2", "--term", "msd:x", "--term", "mctc"]) == 2
    assert "--term 'msd:x'" in capsys.readouterr().err


@pytest.mark.slow
def test_fit_command_prints_the_weights(
    stack: Stack,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    t, q = subject("msd-m3", [(0.8, HAND_JERK), (0.2, JOINT_JERK)], noise=0.003)
    csv = tmp_path / "samples.csv"
    lines = [f"{a:.17g},{b:.17g},{c:.17g}" for a, b, c in zip(t, *q, strict=True)]
    csv.write_text("t,q1,q2\n" + "\n".join(lines) + "\n")
    monkeypatch.setattr(
        client_cli,
        "_client",
        lambda args: Client("http://testserver", transport=stack.client._transport),
    )
    model = json.dumps(task("msd-m3")["model"])
    code = main(
        [
            "fit",
            str(csv),
            "--model",
            model,
            "--term",
            "msd:3",
            "--term",
            "expression:d3q1**2+d3q2**2",
            "--method",
            "residual",
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    rows = [line.split() for line in out.splitlines() if line.startswith("{")]
    assert len(rows) == 2
    assert float(rows[0][1]) == pytest.approx(0.8, abs=0.05)
    assert float(rows[1][1]) == pytest.approx(0.2, abs=0.05)
    assert "d_AB" in out and "deg" in out and "hand" in out
    # the verdict comes first
    assert out.splitlines()[1].startswith("verdict explained:"), out


def test_fit_command_from_a_stored_movement(
    stack: Stack, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    t, q = subject("msd-m3", [(0.8, HAND_JERK), (0.2, JOINT_JERK)], noise=0.003)
    stored = stack.client.post(
        "/v1/movements",
        json={
            "model": task("msd-m3")["model"],
            "trajectory": {"t": t.tolist(), "values": q.tolist()},
        },
    )
    assert stored.status_code == 201, stored.text
    monkeypatch.setattr(
        client_cli,
        "_client",
        lambda args: Client("http://testserver", transport=stack.client._transport),
    )
    terms = ["--term", "msd:3", "--term", "expression:d3q1**2+d3q2**2"]
    code = main(
        [
            "fit",
            "--movement",
            stored.json()["id"],
            *terms,
            "--method",
            "residual",
            "--quiet",
            "--json",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    fit = json.loads(out)
    assert fit["movement_id"] == stored.json()["id"]
    assert fit["result"]["raw_weights"] == pytest.approx([0.8, 0.2], abs=0.05)
    assert main(["fit", *terms]) == 2  # neither samples nor --movement
    assert "--movement" in capsys.readouterr().err
