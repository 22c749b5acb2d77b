"""The ``armopt`` command (solver.cli.main): solve, --json, -o, spec errors, distance."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import EXAMPLES, exact_cost, table1_spec

from solver import __version__
from solver.cli import main


def test_solve_summary(capsys) -> None:
    code = main(["solve", str(EXAMPLES / "msd-m1.json")])
    text = capsys.readouterr().out
    assert code == 0
    assert "parameter optimization" in text and "multiple shooting" in text
    assert "E_max=" in text and "status converged" in text
    cost = float(text.split("multiple shooting")[1].split("C=")[1].split()[0])
    assert cost == pytest.approx(exact_cost(1), rel=1e-8)
    assert (
        "\n  verdict: minimum (a strict local minimum: the strengthened Legendre condition holds"
        in text
    )
    assert "integration error" in text and "rad" in text


def test_reproduce_prints_the_verdict_per_case(capsys) -> None:
    code = main(["reproduce", "--examples", str(EXAMPLES), "--only", "geodesic-1-2"])
    text = capsys.readouterr().out
    assert code == 0
    header, row = [line for line in text.splitlines() if line.strip()][1:3]
    assert "verdict" in header.split() and row.split()[0] == "geodesic-1-2"
    assert row.split()[-2:] == ["minimum", "converged"]


def test_solve_json_and_output_file(tmp_path, capsys) -> None:
    out = tmp_path / "result.json"
    code = main(["solve", str(EXAMPLES / "msd-m1.json"), "--json", "-o", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    result = json.loads(printed)
    assert json.loads(out.read_text()) == result
    assert result["success"] is True and result["status"] == "converged"
    assert isinstance(result["message"], str) and result["message"]
    assert result["cost"] == pytest.approx(exact_cost(1), rel=1e-8)
    po, sh = result["stages"]["paramopt"], result["stages"]["shooting"]
    assert result["emax"] == sh["emax"] and sh["emax_flow"] < 1e-10
    assert sh["integration_error"] < 1e-10 and result["certificate"]["verdict"] == "minimum"
    assert set(po) >= {"cost", "emax", "order", "seconds"} and po["order"] == 20
    assert set(sh) >= {"cost", "emax", "defect", "iterations", "seconds"}
    assert sh["cost"] == result["cost"] and sh["iterations"] >= 1 and sh["defect"] < 1e-9
    assert po["emax"] >= 1e3 * sh["emax"]
    c = result["coefficients"]
    assert c["basis"] == "jacobi" and c["m"] == 1 and c["order"] == 10
    assert len(c["values"]) == 2 and all(len(v) == 11 for v in c["values"])
    tr = result["trajectory"]
    assert len(tr["t"]) == 101 and tr["t"][0] == 0.0 and tr["t"][-1] == 1.0
    q = np.asarray(tr["q"])
    assert q.shape == (101, 2)
    np.testing.assert_allclose(q[0], [0.0, np.pi / 6], atol=1e-12)
    np.testing.assert_allclose(q[-1], [2 * np.pi / 3, np.pi / 3], atol=1e-10)
    assert result["solver_version"] == __version__


def _write(tmp_path, name, spec) -> str:
    path = tmp_path / name
    path.write_text(json.dumps(spec))
    return str(path)


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda s: s.__setitem__("cost", {"type": "msd", "m": 0}), "cost.msd.m"),
        (lambda s: s.__setitem__("colour", "red"), "colour"),
        (lambda s: s["solver"].__setitem__("intervals", 1), "solver.intervals"),
    ],
)
def test_bad_spec_names_the_field(tmp_path, capsys, change, field) -> None:
    spec = table1_spec(1, order_max=3, intervals=10)
    change(spec)
    code = main(["solve", _write(tmp_path, "bad.json", spec)])
    captured = capsys.readouterr()
    assert code != 0
    message = (captured.err + captured.out).strip()
    assert field in message
    assert "Traceback" not in message


def test_output_options_are_honoured(tmp_path, capsys) -> None:
    spec = table1_spec(2, order_max=4, intervals=20)
    spec["output"] = {"samples": 11, "order": 4}
    code = main(["solve", _write(tmp_path, "s.json", spec), "--json"])
    result = json.loads(capsys.readouterr().out)
    assert code == 0
    assert result["trajectory"]["t"] == pytest.approx(np.linspace(0, 1, 11).tolist(), abs=1e-15)
    assert len(result["trajectory"]["q"]) == 11
    assert result["coefficients"]["order"] == 4
    assert all(len(v) == 5 for v in result["coefficients"]["values"])


def test_distance(tmp_path, capsys) -> None:
    a = table1_spec(2, order_max=4, intervals=20)
    b = table1_spec(2, order_max=4, intervals=20)
    b["boundary"]["end"]["q"] = [2.0, 1.0]
    for name, spec in (("a", a), ("b", b)):
        assert (
            main(
                [
                    "solve",
                    _write(tmp_path, f"{name}.json", spec),
                    "-o",
                    str(tmp_path / f"{name}.out.json"),
                ]
            )
            == 0
        )
    capsys.readouterr()
    ra = json.loads((tmp_path / "a.out.json").read_text())
    rb = json.loads((tmp_path / "b.out.json").read_text())
    expected = float(
        np.sqrt(
            np.sum(
                (
                    np.asarray(ra["coefficients"]["values"])
                    - np.asarray(rb["coefficients"]["values"])
                )
                ** 2
            )
        )
    )
    assert expected > 1e-3
    code = main(["distance", str(tmp_path / "a.out.json"), str(tmp_path / "b.out.json")])
    text = capsys.readouterr().out
    assert code == 0
    assert "d_AB" in text
    assert float(text.split("=")[1].split()[0]) == pytest.approx(expected, rel=1e-5)
    code = main(["distance", str(tmp_path / "a.out.json"), str(tmp_path / "a.out.json")])
    assert float(capsys.readouterr().out.split("=")[1].split()[0]) == 0.0
