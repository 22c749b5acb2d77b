"""Acceptance tests: the paper's cases in ``examples/`` solved end to end by ``solve_spec``.

Each example is solved once per session (``_solve`` is cached) and every criterion below is
asserted on real numbers:

- MCTC (sec. 2.5, Table 3): converged, shooting E_max <= 1e-8, shooting cost <= the
  parameter-optimization cost (docs/design.md sec. 6: the printed shooting column is not a
  minimum, so the verified minimum is the target);
- ellipse (sec. 2.6.1, Table 5): shooting E_max <= 1e-10, the costs agree with every printed
  digit of Table 5, beta -> 30/91 + 0.000336 eps^2 (eq. 84), a_2(eps = 0.1) ~ 0.00182 (the
  exact optimum, docs/design.md sec. 6), only even harmonics;
- cloverleaf (sec. 2.6.2): converged, only a_4 and a_8 significantly non-zero;
- geodesics (sec. 2.7, Table 7), with C and C_w=1: E_max <= 1e-12;
- minimum jerk (Table 1, m = 3): a straight hand path, i.e. the null hand-path vector of
  eq. 72, while the MCTC hand path is curved.

Runtime: about 25-35 s on two cores (each case is 0.3-3 s).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest

from solver import solve_spec
from solver.expansion.projection import project_hand_path
from solver.reproduce import table4

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

#: Shooting may land a rounding error above parameter optimization when both are exact.
ROUNDING = 1e-12

MCTC = [
    f"mctc-{plane}-{move}"
    for plane in ("h", "v")
    for move in ("T1-T2", "T1-T4", "T1-T6", "T3-T6", "T5-T4")
]
#: Table 5 (sec. 2.6.1): minimal squared-jerk cost along the ellipse, a = 0.15 m, T = 1 s.
TABLE5 = {0.1: 1315.18, 0.2: 1245.94, 0.5: 1038.14, 0.7: 899.50, 0.9: 760.70}
GEODESICS = [
    "geodesic-1-2",
    "geodesic-1-4",
    "geodesic-3-4",
    "geodesic-w1-1-3",
    "geodesic-w1-2-4",
    "geodesic-w1-3-4",
]


@functools.cache
def _solve(name: str) -> dict:
    return solve_spec(json.loads((EXAMPLES / f"{name}.json").read_text()))


def _stages(result: dict) -> tuple[dict, dict]:
    return result["stages"]["paramopt"], result["stages"]["shooting"]


def _assert_minimum(result: dict) -> None:
    po, sh = _stages(result)
    assert sh is not None and sh["status"] == "converged", sh
    assert sh["cost"] <= po["cost"] * (1.0 + ROUNDING), (sh["cost"], po["cost"])


def _fourier(result: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(a_k, b_k)`` for k = 1..N of the single coordinate (values = [a1, b1, a2, b2, ...])."""
    assert result["coefficients"]["basis"] == "fourier"
    v = np.asarray(result["coefficients"]["values"][0])
    return v[0::2], v[1::2]


# --- minimum commanded torque change (sec. 2.5) -----------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", MCTC)
def test_mctc_converges_to_a_verified_minimum(name):
    result = _solve(name)
    assert result["success"] and result["status"] == "converged", result["message"]
    _, sh = _stages(result)
    assert sh["emax_flow"] <= 1e-8 and sh["integration_error"] <= 1e-10
    assert result["emax"] == sh["emax"] and result["certificate"]["verdict"] == "minimum"
    _assert_minimum(result)


def test_mctc_hand_path_is_curved_and_min_jerk_hand_path_is_straight():
    """Eq. 72: the minimum-jerk hand path is a line (null vector); MCTC's is not."""
    jerk = _solve("msd-m3")
    assert jerk["success"]
    c_jerk = np.asarray(jerk["analysis"]["hand_path"]["coefficients"])
    assert np.linalg.norm(c_jerk) < 1e-6
    mctc = _solve("mctc-h-T1-T2")
    c_mctc = np.asarray(mctc["analysis"]["hand_path"]["coefficients"])
    assert np.linalg.norm(c_mctc) > 1e-3
    assert c_mctc.size == c_jerk.size == mctc["analysis"]["hand_path"]["order"] + 1


def test_min_jerk_reaches_the_analytic_minimum():
    """Table 1, m = 3: 720 |x_f - x_0|^2 = 796.636 (docs/design.md sec. 6 erratum)."""
    result = _solve("msd-m3")
    hand = np.asarray(result["analysis"]["hand"])
    exact = 720.0 * float(np.sum((hand[-1] - hand[0]) ** 2))  # hand: (K, 2)
    assert exact == pytest.approx(796.636, abs=1e-3)
    assert result["cost"] == pytest.approx(exact, rel=1e-8)
    _assert_minimum(result)


# --- ellipse (sec. 2.6.1) ---------------------------------------------------------------


@pytest.mark.parametrize("eps", sorted(TABLE5))
def test_ellipse_cost_matches_table5(eps):
    result = _solve(f"ellipse-eps{eps}")
    assert result["success"], result["message"]
    _, sh = _stages(result)
    assert sh["emax_flow"] <= 1e-10 and result["certificate"]["verdict"] == "minimum"
    # Every printed digit: |C - C_printed| <= half a unit in the last place (0.005).
    assert abs(sh["cost"] - TABLE5[eps]) <= 0.005, sh["cost"]
    assert f"{sh['cost']:.5g}" == f"{TABLE5[eps]:.5g}"
    _assert_minimum(result)


@pytest.mark.parametrize("eps", [0.1, 0.2])
def test_ellipse_power_law_exponent_small_eps(eps):
    """Eq. 84: beta = 30/91 + 0.000336 eps^2 + O(eps^3) (30/91 = 0.32967)."""
    beta = _solve(f"ellipse-eps{eps}")["analysis"]["beta"]
    assert abs(beta - (30 / 91 + 0.000336 * eps**2)) < 2e-4, beta


@pytest.mark.slow
def test_ellipse_power_law_exponent_stays_near_two_thirds_law():
    """Sec. 2.6.1: the asymptotic result extends in good approximation to large eps."""
    betas = [_solve(f"ellipse-eps{eps}")["analysis"]["beta"] for eps in sorted(TABLE5)]
    assert all(abs(b - 30 / 91) < 2e-3 for b in betas), betas
    assert betas == sorted(betas)


def test_ellipse_fourier_representation():
    """One significant coefficient a_2; a_2(0.1) ~ 0.00182 (docs/design.md sec. 6, not 0.0017)."""
    a, b = _fourier(_solve("ellipse-eps0.1"))
    assert a[1] == pytest.approx(0.00182, rel=0.05)
    assert np.pi * 0.1 / 182 < a[1]  # above the first-order value printed in the paper
    assert np.max(np.abs(b)) < 1e-9  # phi(t) - 2 pi t / T is odd: no cosine part
    assert np.max(np.abs(a[0::2])) < 1e-9  # the ellipse's symmetry: only even harmonics
    assert np.max(np.abs(a[3:])) < 0.01 * a[1]


# --- cloverleaf (sec. 2.6.2) ------------------------------------------------------------


def test_cloverleaf_two_fourier_coefficients():
    result = _solve("cloverleaf")
    assert result["success"], result["message"]
    _, sh = _stages(result)
    assert sh["emax_flow"] <= 1e-10 and result["certificate"]["verdict"] == "minimum"
    _assert_minimum(result)
    a, b = _fourier(result)
    a4, a8 = a[3], a[7]
    assert abs(a4) > 1e-2 and abs(a8) > 1e-3, (a4, a8)
    others = np.delete(a, [3, 7])
    assert np.max(np.abs(others)) < 1e-6 and np.max(np.abs(b)) < 1e-6
    # No two-thirds power law along the cloverleaf (sec. 3).
    assert abs(result["analysis"]["beta"] - 30 / 91) > 0.05


# --- geodesics (sec. 2.7) ---------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", GEODESICS)
def test_geodesic_satisfies_euler_lagrange(name):
    result = _solve(name)
    assert result["success"], result["message"]
    _, sh = _stages(result)
    assert sh["emax_flow"] <= 1e-12 and sh["emax"] <= 1e-3
    assert result["certificate"]["verdict"] == "minimum"
    _assert_minimum(result)
    q = np.asarray(result["trajectory"]["q"])
    end = np.asarray(result["boundary"]["end"][0])
    assert np.max(np.abs(q[-1] - end)) < 1e-9


def test_table7_theta2_theta4_with_gravity_is_2_7392585():
    """The recomputed value nearest the "2.793" attributed to Table 7 (docs/design.md
    section 6): C_w=1 from theta2 to theta4, a verified minimum; parameter optimization at
    the paper's N = 15 agrees to 1e-9, so no stopping point of either method gives 2.793."""
    result = _solve("geodesic-w1-2-4")
    po, sh = _stages(result)
    assert result["certificate"]["verdict"] == "minimum" and sh["emax_flow"] <= 1e-12
    assert result["cost"] == pytest.approx(2.7392585202, abs=2e-10)
    assert po["order"] == 15 and po["cost"] == pytest.approx(result["cost"], rel=1e-9)
    assert abs(result["cost"] - 2.793) > 0.05


@pytest.mark.slow
def test_geodesic_kinetic_energy_is_conserved():
    """Without gravity the geodesic has constant speed in the metric M: F(t) = C / T."""
    result = _solve("geodesic-1-4")
    from solver.formulation.models import arm4

    q = np.asarray(result["trajectory"]["q"]).T
    dq = np.asarray(result["trajectory"]["dq"]).T
    energy = arm4.kinetic_energy(q, dq)
    assert np.ptp(energy) < 1e-8 * np.mean(energy)
    assert np.mean(energy) * result["duration"] == pytest.approx(result["cost"], rel=1e-8)


# --- hand paths (sec. 2.5): Table 4 with footnote 1, noisy recordings in the chord frame --

#: Table 4 (MJ - MCTC(h), MCTC(h) - MCTC(v)) on the verified minima with the paper's rule
#: (axes interchanged only when x_0 = x_f): T1->T4 and T1->T6 are the rows the former
#: |dy| > |dx| rule changed (0.0450 and 0.0177 then); the other rows are as before.
TABLE4 = {
    "T1->T2": (0.00755, 0.00274),
    "T1->T4": (0.0675, None),
    "T1->T6": (0.0221, None),
    "T3->T6": (0.04212, 0.01129),
    "T5->T4": (0.07067, 0.01521),
}


def test_table4_with_the_paper_axis_rule():
    rows = {targets: (d_mj, d_hv) for targets, d_mj, d_hv in table4({n: _solve(n) for n in MCTC})}
    assert set(rows) == set(TABLE4)
    for targets, (mj, hv) in TABLE4.items():
        assert rows[targets][0] == pytest.approx(mj, abs=5e-4 if hv is None else 5e-5), targets
        if hv is not None:
            assert rows[targets][1] == pytest.approx(hv, abs=5e-5), targets
    assert _solve("mctc-h-T1-T4")["analysis"]["hand_path"]["abscissa"] == "x"
    assert _solve("mctc-h-T1-T2")["analysis"]["hand_path"]["abscissa"] == "y"


def _nearest(query: np.ndarray, library: dict[str, np.ndarray]) -> str:
    """The library entry nearest ``query`` by d_AB (eq. 73) on their common leading
    coefficients (an orthogonal expansion's leading coefficients do not depend on N)."""

    def d(v: np.ndarray) -> float:
        k = min(v.size, query.size)
        return float(np.linalg.norm(v[:k] - query[:k]))

    return min(library, key=lambda name: d(library[name]))


def test_noisy_hand_paths_project_and_find_their_source():
    """4 MCTC examples x 5 seeds, Gaussian noise of 0.5 % of the path's range on x and y,
    projected in the chord frame with the default order rule; the library is every stored
    MCTC hand path (both planes: h and v paths are only 0.003-0.015 apart) and minimum jerk."""
    names = [*MCTC, "msd-m3"]
    library = {n: np.asarray(_solve(n)["analysis"]["hand_chord"]["coefficients"]) for n in names}
    found, rules = 0, set()
    for name in ("mctc-h-T1-T4", "mctc-h-T1-T6", "mctc-h-T3-T6", "mctc-h-T5-T4"):
        hand = np.asarray(_solve(name)["analysis"]["hand"]).T
        for seed in range(5):
            noise = np.random.default_rng(seed).normal(size=hand.shape)
            noisy = hand + 0.005 * np.ptp(hand, axis=1).max() * noise
            projection = project_hand_path(*noisy)
            assert projection.kind == "hand_chord"
            rules.add(projection.order_rule["rule"])
            found += _nearest(np.asarray(projection.values[0]), library) == name
    assert rules == {"noise"}
    assert found >= 19, found
