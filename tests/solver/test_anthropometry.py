"""Subject scaling (solver.formulation.anthropometry) against values computed by hand from
de Leva's (1996) Table 4: masses, centres of mass and radii of gyration as fractions, mean
segment lengths over mean stature (1741 mm male, 1735 mm female)."""

from __future__ import annotations

import pytest

from solver import solve_spec
from solver.contract.spec import Arm4Spec, Planar2Spec
from solver.formulation.anthropometry import SOURCE, scaled, scaled_parameters
from solver.pipeline import validate_spec

MAN = {"mass": 80.0, "height": 1.80, "sex": "male"}
WOMAN = {"mass": 60.0, "height": 1.65, "sex": "female"}


def _by_name(params):
    return {p["name"]: p for p in params}


def test_arm4_of_a_man_from_the_table():
    spec = scaled(Arm4Spec.model_validate({"type": "arm4", "anthropometry": MAN}))
    l1 = 0.2817 * 1.80 / 1.741
    lf, lh = 0.2689 * 1.80 / 1.741, 0.0862 * 1.80 / 1.741
    m1, mf, mh = 0.0271 * 80, 0.0162 * 80, 0.0061 * 80
    cf, ch = 0.4574 * lf, lf + 0.7900 * lh
    c2 = (mf * cf + mh * ch) / (mf + mh)
    assert spec.l1 == pytest.approx(l1, rel=1e-12) and spec.l2 == pytest.approx(lf, rel=1e-12)
    assert spec.m1 == pytest.approx(2.168, rel=1e-12)
    assert spec.m2 == pytest.approx(1.296 + 0.488, rel=1e-12)
    assert spec.r1 == pytest.approx(0.5772 * l1, rel=1e-12)
    assert spec.r2 == pytest.approx(c2, rel=1e-12)
    assert spec.I1x == pytest.approx(m1 * l1**2 * (0.285**2 + 0.269**2) / 2, rel=1e-12)
    assert spec.I1z == pytest.approx(m1 * (0.158 * l1) ** 2, rel=1e-12)
    transverse = (
        mf * lf**2 * (0.276**2 + 0.265**2) / 2
        + mf * (c2 - cf) ** 2
        + mh * lh**2 * (0.628**2 + 0.513**2) / 2
        + mh * (ch - c2) ** 2
    )
    assert spec.I2x == pytest.approx(transverse, rel=1e-12)
    assert spec.I2z == pytest.approx(mf * (0.121 * lf) ** 2 + mh * (0.401 * lh) ** 2, rel=1e-12)
    # the figures: a 1.80 m, 80 kg man's upper arm 0.291 m, 2.17 kg; forearm and hand 1.78 kg
    assert (round(spec.l1, 3), round(spec.m2, 3), round(spec.r2, 3)) == (0.291, 1.784, 0.188)


def test_measured_lengths_take_precedence_and_scale_the_rest():
    """A woman's planar arm with l1, l2 measured from markers: the lengths are hers, the
    centres of mass and moments scale with them; the result says which is which."""
    spec = Planar2Spec.model_validate(
        {"type": "planar2", "l1": 0.30, "l2": 0.25, "anthropometry": WOMAN}
    )
    full = scaled(spec)
    lh = 0.0780 * 1.65 / 1.735
    mf, mh = 0.0138 * 60, 0.0056 * 60
    cf, ch = 0.4559 * 0.25, 0.25 + 0.7474 * lh
    c2 = (mf * cf + mh * ch) / (mf + mh)
    assert (full.l1, full.l2) == (0.30, 0.25)
    assert full.r1 == pytest.approx(0.5754 * 0.30, rel=1e-12)
    assert full.r2 == pytest.approx(c2, rel=1e-12)
    assert full.I1 == pytest.approx(0.0255 * 60 * 0.30**2 * (0.278**2 + 0.260**2) / 2, rel=1e-12)
    params = _by_name(scaled_parameters(spec))
    assert list(params) == ["l1", "l2", "m1", "m2", "r1", "r2", "I1", "I2"]
    assert params["l1"] == {"name": "l1", "value": 0.30, "unit": "m", "source": "given"}
    assert params["m1"]["source"] == f"{SOURCE}: female, 60 kg, 1.65 m, measured l1 and l2"
    assert params["I2"]["unit"] == "kg m^2" and params["m2"]["value"] == pytest.approx(mf + mh)
    # scaling again changes nothing; the sources read from a scaled (stored) spec are the same
    assert scaled(full) == full
    assert scaled_parameters(full) == scaled_parameters(spec)


def test_a_given_mass_is_kept_and_defaults_are_named():
    spec = Arm4Spec.model_validate({"type": "arm4", "m2": 1.5, "anthropometry": MAN})
    params = _by_name(scaled_parameters(spec))
    assert params["m2"] == {"name": "m2", "value": 1.5, "unit": "kg", "source": "given"}
    assert params["l1"]["source"] == f"{SOURCE}: male, 80 kg, 1.8 m"
    plain = _by_name(scaled_parameters(Arm4Spec(type="arm4")))
    assert plain["I1x"] == {"name": "I1x", "value": 0.0983, "unit": "kg m^2", "source": "default"}


def test_a_scaled_spec_validates_and_its_result_lists_the_parameters():
    spec = {
        "model": {"type": "planar2", "l1": 0.31, "anthropometry": MAN},
        "cost": {"type": "mctc", "plane": "vertical"},
        "duration": 1.0,
        "boundary": {"type": "discrete", "start": {"q": [0.3, 1.2]}, "end": {"q": [0.9, 0.8]}},
        "solver": {"order_max": 8, "intervals": 20},
        "output": {"samples": 11},
    }
    validated = validate_spec(spec)
    assert validated.model.l1 == 0.31
    assert validated.model.m1 == pytest.approx(0.0271 * 80, rel=1e-12)
    result = solve_spec(validated)
    assert result.success
    params = _by_name(result.model_dump(mode="json")["model_parameters"])
    assert params["l1"]["source"] == "given"
    assert params["l2"]["source"] == f"{SOURCE}: male, 80 kg, 1.8 m, measured l1"
    plain = solve_spec({**spec, "model": {"type": "planar2"}}).model_dump(mode="json")
    assert "model_parameters" not in plain


def test_bad_anthropometry_is_refused_with_the_field():
    with pytest.raises(ValueError, match="anthropometry.sex"):
        Arm4Spec.model_validate({"type": "arm4", "anthropometry": {**MAN, "sex": "x"}})
    with pytest.raises(ValueError, match="anthropometry.height"):
        Arm4Spec.model_validate({"type": "arm4", "anthropometry": {**MAN, "height": 18.0}})
