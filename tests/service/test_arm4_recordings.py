"""The 3-D chain of the 4-DOF arm: markers in a CSV -> joint angles (service.domain.recordings)
-> a fit of cost mixtures, on a synthetic subject whose mixture is known; and the same
subject forced into the plane of the two-link arm."""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import pytest

from service.domain.movements import MovementError
from service.domain.recordings import FileOptions, Recording, read_file
from solver import solve_spec
from solver.applications.inverse import MixturePredictor, residual_fit
from solver.contract.spec import Arm4Spec, Planar2Spec, ProblemSpec
from solver.formulation.models import arm4, planar2

MCTC = {"type": "mctc", "plane": "vertical"}
JOINT_JERK = {"type": "expression", "m": 3, "lagrangian": "d3q1**2+d3q2**2+d3q3**2+d3q4**2"}
PLANAR_JERK = {"type": "expression", "m": 3, "lagrangian": "d3q1**2+d3q2**2"}
#: Four reaches (start, end postures) of the Table 6 arm, none in a plane of the lab's axes.
REACHES = [
    ([0.9, -0.4, 0.5, 1.5], [1.8, 0.2, 0.1, 0.7]),
    ([1.7, 0.3, 0.2, 0.6], [1.0, -0.5, 0.6, 1.6]),
    ([1.0, 0.0, 0.3, 1.2], [1.6, -0.6, -0.2, 0.9]),
    ([1.5, -0.5, -0.1, 1.0], [0.9, 0.3, 0.5, 1.7]),
]
SHOULDER_MM = np.array([[100.0], [200.0], [1400.0]])
RATE = 200.0
HEADER = "trial,t," + ",".join(f"{m}_{c}" for m in ("shoulder", "elbow", "hand") for c in "xyz")


def read_csv(text: str, options: FileOptions) -> list[Recording]:
    """The movements of a CSV file holding ``text`` (the upload route's reader)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "markers.csv"
        path.write_text(text)
        return read_file(path, options)


def _spec(model: dict, terms: list[tuple[float, dict]], start, end) -> dict:
    return {
        "model": model,
        "cost": {"type": "sum", "terms": [{"weight": w, "cost": c} for w, c in terms]},
        "duration": 1.0,
        "boundary": {"type": "discrete", "start": {"q": start}, "end": {"q": end}},
        "solver": {"order_max": 15, "intervals": 50},
        "output": {"samples": int(RATE) + 1},
    }


def _csv(t: np.ndarray, reaches: list[np.ndarray], noise_mm: float, seed: int) -> str:
    """A CSV of reaches (joint angles at ``t``): the shoulder, elbow and hand markers in mm
    with N(0, noise_mm^2) on every coordinate, one trial per reach."""
    rng = np.random.default_rng(seed)
    rows = [HEADER]
    for k, q in enumerate(reaches, start=1):
        points = [
            np.repeat(SHOULDER_MM, t.size, axis=1),
            SHOULDER_MM + 1e3 * arm4.elbow_position(q),
            SHOULDER_MM + 1e3 * arm4.forward_kinematics(q),
        ]
        noisy = np.vstack([p + noise_mm * rng.standard_normal(p.shape) for p in points])
        rows += [
            f"{k},{t[j]:.4f}," + ",".join(f"{v:.4f}" for v in noisy[:, j]) for j in range(t.size)
        ]
    return "\n".join(rows) + "\n"


def _minimum_jerk() -> tuple[np.ndarray, list[np.ndarray]]:
    t = np.linspace(0.0, 1.0, int(RATE) + 1)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    return t, [np.array(a)[:, None] + np.outer(np.subtract(b, a), s) for a, b in REACHES]


@functools.cache
def _subject() -> str:
    """The synthetic subject: each reach the optimum of 0.5 MCTC with gravity + 0.5 joint
    jerk (hybrid solve), markers with 2 mm noise."""
    reaches = []
    for start, end in REACHES:
        doc = solve_spec(_spec({"type": "arm4"}, [(0.5, MCTC), (0.5, JOINT_JERK)], start, end))
        assert doc.success, doc.message
        reaches.append(np.array(doc.trajectory.q).T)
    return _csv(np.array(doc.trajectory.t), reaches, noise_mm=2.0, seed=5)


def _markers(text: str, trial: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    data = np.array([[float(v) for v in line.split(",")] for line in text.splitlines()[1:]])
    rows = data[data[:, 0] == trial]
    return tuple(rows[:, 2 + 3 * i : 5 + 3 * i].T / 1e3 for i in range(3))  # type: ignore[return-value]


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=0))))


def _prediction(model, costs, fit, times: np.ndarray) -> np.ndarray:
    """The optimum of the fitted mixture (Newton within the expansion) at ``times``."""
    t, q = MixturePredictor(model, costs, fit.movement).trajectory(fit.raw_weights)
    return np.array([np.interp(times, t, row) for row in q.T])


def _costs(model: dict, terms: list[dict]):
    spec = ProblemSpec.model_validate(_spec(model, [(1.0, c) for c in terms], *REACHES[0]))
    return [term.cost for term in spec.cost.terms]


def test_marker_csv_becomes_arm4_joint_angles():
    t, truth = _minimum_jerk()
    text = _csv(t, truth, noise_mm=0.0, seed=0)
    recordings = read_csv(text, FileOptions(model={"type": "arm4"}, length_unit="mm"))
    assert [r.labels["trial"] for r in recordings] == ["1", "2", "3", "4"]
    for rec, q in zip(recordings, truth, strict=True):
        assert rec.source == "trajectory" and rec.units["length"] == "mm"
        assert rec.model["l1"] == pytest.approx(0.30, abs=1e-5)
        assert rec.model["l2"] == pytest.approx(0.32, abs=1e-5)
        np.testing.assert_allclose(rec.t, t)
        # the CSV holds the markers to 1e-4 mm: the angles to about 1e-6 rad
        np.testing.assert_allclose(rec.values, q, atol=1e-5)
        assert max(rec.details["marker_residual"]) < 1e-6
        assert rec.details["singular_samples"] == []
        assert rec.details["columns"][0] == "shoulder_x"


def test_marker_csv_errors_say_what_is_wrong():
    t, reaches = _minimum_jerk()
    text = _csv(t, reaches[:1], noise_mm=0.0, seed=0)
    no_elbow = "\n".join(
        ",".join(line.split(",")[:5] + line.split(",")[8:]) for line in text.splitlines()
    )
    with pytest.raises(MovementError, match=r"needs an elbow marker.*sec\. 2\.7\.1"):
        read_csv(no_elbow, FileOptions(model={"type": "arm4"}, length_unit="mm"))
    partial = text.replace("hand_z", "hand_w", 1)
    with pytest.raises(MovementError, match=r"columns that cannot be mapped: \['hand_w'\]"):
        read_csv(partial, FileOptions(model={"type": "arm4"}, length_unit="mm"))


@pytest.mark.slow
def test_synthetic_3d_subject_recovered_and_worse_in_the_plane():
    """Acceptance: 4 reaches of 0.5 MCTC with gravity + 0.5 joint jerk, markers in mm with
    2 mm noise, one CSV: converted and fitted reach by reach (projection order 2 m = 6; the
    GCV order of reach 3 is 13, which fits its noise); the subject's raw weights (the mean
    over its reaches) within 0.05 of 0.5 / 0.5, each reach's within 0.06, and each predicted
    hand within the markers' noise of the recorded one. Forced into the two-link arm's
    plane (the best plane through the shoulder and the reach, the angles of the projected
    markers, the planar candidates), the predictions miss the recorded hand by more: over 2
    times the 3-D model's RMS on every reach, 3 times on average."""
    text = _subject()
    recordings = read_csv(text, FileOptions(model={"type": "arm4"}, length_unit="mm"))
    arm_costs = _costs({"type": "arm4"}, [MCTC, JOINT_JERK])
    plane_costs = _costs({"type": "planar2"}, [MCTC, PLANAR_JERK])
    weights, ratios = [], []
    for k, rec in enumerate(recordings, start=1):
        shoulder, elbow, hand = _markers(text, k)
        measured = hand - shoulder.mean(axis=1, keepdims=True)  # the shoulder is at rest
        model = Arm4Spec.model_validate(rec.model)
        fit = residual_fit(model, arm_costs, rec.t, rec.values, bootstrap=0, order=6)
        assert fit.raw_weights == pytest.approx([0.5, 0.5], abs=0.06), (k, fit.raw_weights)
        weights.append(fit.raw_weights)
        space_rms = _rms(
            arm4.forward_kinematics(_prediction(model, arm_costs, fit, rec.t), model), measured
        )
        # the markers' noise alone is 2 mm per coordinate, 2 sqrt(3) = 3.46 mm per point
        assert space_rms < 1.2 * 2e-3 * np.sqrt(3), (k, space_rms)

        # the two-link arm in the best plane through the shoulder (gravity's projection -y)
        upper, fore = elbow - shoulder, hand - elbow
        print(
            f"reach {k}: raw weights {fit.raw_weights.round(3).tolist()}, "
            f"residual {fit.residual_norm:.4f} rad, hand rms {1e3 * space_rms:.2f} mm"
        )
        normal = np.linalg.svd(np.hstack([upper, hand - shoulder]))[0][:, 2]
        e2 = np.array([0.0, 0.0, 1.0]) - normal[2] * normal
        e2 /= np.linalg.norm(e2)
        e1 = np.cross(e2, normal)
        flat = [np.stack([e1 @ v, e2 @ v]) for v in (upper, fore)]
        a1 = np.unwrap(np.arctan2(flat[0][1], flat[0][0]))
        a2 = np.unwrap(np.arctan2(flat[1][1], flat[1][0]))
        arm = Planar2Spec(
            type="planar2",
            l1=float(np.median(np.hypot(*flat[0]))),
            l2=float(np.median(np.hypot(*flat[1]))),
        )
        q2 = np.stack([a1, a2 - a1])
        flat_fit = residual_fit(arm, plane_costs, rec.t, q2, bootstrap=0, order=6)
        xy = planar2.forward_kinematics(_prediction(arm, plane_costs, flat_fit, rec.t), arm)
        plane_rms = _rms(np.outer(e1, xy[0]) + np.outer(e2, xy[1]), measured)
        print(
            f"reach {k} in a plane: raw weights {flat_fit.raw_weights.round(3).tolist()}, "
            f"residual {flat_fit.residual_norm:.4f} rad, hand rms {1e3 * plane_rms:.2f} mm"
        )
        assert plane_rms > 2 * space_rms, (k, plane_rms, space_rms)
        ratios.append(plane_rms / space_rms)
    assert np.mean(weights, axis=0) == pytest.approx([0.5, 0.5], abs=0.05)
    assert np.mean(ratios) > 3


def test_a_fit_of_an_arm4_hand_path_alone_is_refused_saying_why():
    """A hand path without the elbow leaves the arm4 posture open at every sample."""
    from service.domain.fits import FitError, FitRequest, validate

    t, (q, *_) = _minimum_jerk()
    body = FitRequest.model_validate(
        {
            "model": {"type": "arm4"},
            "samples": {"t": t.tolist(), "hand": arm4.forward_kinematics(q).tolist()},
            "terms": [
                {"cost": JOINT_JERK},
                {"cost": {**JOINT_JERK, "lagrangian": "d3q1**2 + 2*d3q4**2"}},
            ],
        }
    )
    with pytest.raises(FitError, match=r"redundant.*sec\. 2\.7\.1.*elbow markers") as info:
        validate(body)
    assert info.value.field == "samples.hand[:][0]"
