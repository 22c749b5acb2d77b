"""Answers that say when they do not explain the movement: the noise of the samples
independent of the order cap, degenerate samples refused, the verdict of a fit, a bilevel
refinement that converges with its own uncertainty."""

from __future__ import annotations

import re

import numpy as np
import pytest

from solver.applications.assessment import (
    Reason,
    assess,
    assess_prediction,
    hand_error,
    movement_warnings,
    rest_window,
)
from solver.applications.inverse import (
    MixturePredictor,
    bilevel_fit,
    bilevel_uncertainty,
    effort_shares,
    joint_rms,
    measure,
    shares_to_weights,
)
from solver.contract.spec import ProblemSpec
from solver.expansion.projection import (
    NoiseEstimate,
    SampleError,
    estimate_noise,
    noise_distance,
    project_hand_path,
    project_trajectory,
)
from solver.formulation.models import MODELS
from tests.fit_subjects import (
    HAND_JERK,
    JOINT_JERK,
    MCTC,
    concatenated,
    precise_reach,
    specs,
    subject,
    truncated,
)

TABLE1_MIX = [(0.8, HAND_JERK), (0.2, JOINT_JERK)]
SNAP = {"type": "msd", "m": 4}
EXP_JERK = {"type": "expression", "m": 3, "lagrangian": "exp(2*t)*(d3x**2+d3y**2)"}
CANDIDATES = [HAND_JERK, JOINT_JERK, MCTC]


def _lift(noise: float = 5e-4, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A lift-like hand path: 1.2 s at 100 Hz, 0.35 m, a 6 cm bow and an S-shaped twist of
    1.5 cm (the deviation needs several coefficients), at rest at both ends."""
    t = np.linspace(0.0, 1.2, 121)
    tau = t / 1.2
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    x = 0.35 * s
    y = 0.06 * np.sin(np.pi * s) + 0.015 * np.sin(3 * np.pi * s) ** 3
    rng = np.random.default_rng(seed)
    return x + noise * rng.standard_normal(t.size), y + noise * rng.standard_normal(t.size)


# --- the noise and the order ---------------------------------------------------------------


@pytest.mark.parametrize("noise", [0.001, 0.003, 0.01])
def test_noise_of_the_samples_is_their_noise(noise: float) -> None:
    t, q = subject("msd-m3", TABLE1_MIX, noise=noise)
    truth = float(np.std(q - subject("msd-m3", TABLE1_MIX, noise=0.0)[1]))
    assert estimate_noise(t, q).sigma == pytest.approx(truth, rel=0.2)
    # noise-free samples: the differences leave a trend far below the recordings' noise
    assert estimate_noise(*subject("msd-m3", TABLE1_MIX, noise=0.0)).sigma < 1e-5


def test_lift_hand_path_is_projected_at_its_order_with_its_noise() -> None:
    """The lift's order does not collapse to 0 and its noise does not depend on the cap."""
    x, y = _lift()
    out = project_hand_path(x, y)
    assert out.order_rule["rule"] == "noise"
    assert out.order >= 5 and not out.order_rule["at_cap"]
    assert out.order_rule["noise"] < 5e-3
    assert out.order_rule["noise"] == pytest.approx(5e-4, rel=0.25)
    assert out.rms_residual == pytest.approx(5e-4, rel=0.3)
    # the noise is the same whatever the cap; a cap below the movement's order says so
    capped = project_hand_path(x, y, order_max=2)
    assert capped.order_rule["noise"] == out.order_rule["noise"]
    assert capped.order == 2 and capped.order_rule["at_cap"] is True


def test_joint_order_rule_says_when_it_stopped_at_the_cap() -> None:
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.001)
    free = project_trajectory(t, q, m=3)
    assert free.order_rule["at_cap"] is False and free.order < 20
    capped = project_trajectory(t, q, m=3, order_max=1)
    assert capped.order == 1 and capped.order_rule["at_cap"] is True
    assert capped.order_rule["noise"] == free.order_rule["noise"]
    assert measure(t, q, 3).projection.order_rule["at_cap"] is False


def test_degenerate_samples_are_refused_saying_which() -> None:
    rng = np.random.default_rng(0)
    rest = 0.4 + 1e-4 * rng.standard_normal((2, 50))
    with pytest.raises(SampleError, match="no movement"):
        project_hand_path(rest[0], rest[1])
    with pytest.raises(SampleError, match="no movement"):
        project_trajectory(np.linspace(0, 1, 50), rest)
    with pytest.raises(SampleError, match="no movement"):
        measure(np.linspace(0, 1, 50), rest, 3)
    s = np.linspace(0, 2 * np.pi, 60)  # a loop: ends where it starts
    loop = 0.1 * np.vstack([np.cos(s) - 1, np.sin(s)]) + 1e-4 * rng.standard_normal((2, 60))
    with pytest.raises(SampleError, match="ends where it starts"):
        project_hand_path(loop[0], loop[1])
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.003)
    with pytest.raises(SampleError, match="too few samples for order 9: 10 given"):
        measure(t[::12], q[:, ::12], 3, order=9)


def test_noise_distance_is_the_distance_between_two_recordings() -> None:
    """The d_AB noise alone puts a projection at: two recordings of one movement (other noise
    seeds) are about sqrt(2) of it apart, on joint samples and on a hand path."""
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.003)
    one = project_trajectory(t, q, m=3)
    apart = []
    for seed in range(20, 30):
        t2, q2 = subject("msd-m3", TABLE1_MIX, noise=0.003, seed=seed)
        other = project_trajectory(t2, q2, m=3, order=one.order)
        apart.append(np.sum((np.asarray(other.values) - np.asarray(one.values)) ** 2))
    assert np.sqrt(np.mean(apart)) == pytest.approx(np.sqrt(2) * noise_distance(one, t), rel=0.4)
    x, y = _lift()
    path = project_hand_path(x, y)
    x2, y2 = _lift(seed=2)
    other = project_hand_path(x2, y2, order=path.order)
    gap = np.linalg.norm(np.asarray(other.values) - np.asarray(path.values))
    assert 0.3 < gap / (np.sqrt(2) * noise_distance(path)) < 3


# --- the verdict -------------------------------------------------------------------------


def _fit(task: str, terms: list[dict], t: np.ndarray, q: np.ndarray) -> tuple:
    """The bilevel fit on the shares, its prediction and its assessment."""
    model, costs = specs(task, terms)
    movement = measure(t, q, 3)
    predictor = MixturePredictor(model, costs, movement)
    scales = predictor.min_costs()
    fit = bilevel_fit(predictor, len(terms), grid=4, scales=scales)
    tp, qp = predictor.trajectory(fit.raw_weights)
    shares = effort_shares(fit.raw_weights, scales)
    sd = bilevel_uncertainty(predictor, fit.raw_weights, scales)
    hand = hand_error(movement, tp, qp, lambda x: MODELS[model.type].hand(model, x))
    verdict = assess_prediction(
        movement,
        joint_rms(movement, tp, qp),
        len(terms),
        hand=hand,
        shares=shares,
        uncertainty=None if sd is None else sd[0],
        landscape=[d for _, d in fit.landscape],
        converged=fit.converged,
        evaluations=fit.evaluations,
    )
    return fit, shares, sd, verdict


@pytest.mark.slow
@pytest.mark.parametrize("noise", [0.001, 0.003, 0.01])
def test_recovered_subjects_are_explained(noise: float) -> None:
    t, q = subject("msd-m3", TABLE1_MIX, noise=noise)
    fit, _, _, verdict = _fit("msd-m3", [HAND_JERK, JOINT_JERK], t, q)
    assert fit.raw_weights == pytest.approx([0.8, 0.2], abs=0.05)
    assert verdict.verdict == "explained", verdict
    assert verdict.rms_over_noise == pytest.approx(1.0, abs=0.15)
    assert verdict.rms_over_noise <= verdict.noise_bound
    assert verdict.rms_over_amplitude < 0.01
    assert not [r for r in verdict.reasons if r.code in ("several_peaks", "not_at_rest_end")]


@pytest.mark.slow
@pytest.mark.parametrize("cost", [SNAP, EXP_JERK], ids=["hand-snap", "exp2t-hand-jerk"])
@pytest.mark.parametrize("noise", [0.001, 0.003])
def test_costs_not_among_the_candidates_are_not_explained(cost: dict, noise: float) -> None:
    """msd(4) and exp(2t) hand jerk fitted by msd(3), joint jerk and MCTC: the best mixture
    misses by 4.4 % and 6.4 % of the movement's amplitude, 40-175 times the noise."""
    t, q = subject("msd-m3", [(1.0, cost)], noise=noise)
    _, shares, sd, verdict = _fit("msd-m3", CANDIDATES, t, q)
    assert verdict.verdict == "not_explained", verdict
    assert verdict.rms_over_noise > 30 and verdict.rms_over_amplitude > 0.03
    codes = {r.code for r in verdict.reasons}
    assert {"noise_misfit", "amplitude_misfit"} <= codes
    assert codes & {"vertex", "edge"}  # the best mixture is on a face of the simplex
    # the weights of a wrong model are not reported as precise: their uncertainty is
    # scaled by the misfit
    assert verdict.uncertainty_scale == pytest.approx(verdict.rms_over_noise)


def test_several_movements_and_a_movement_cut_short_are_not_explained() -> None:
    t, q = concatenated("msd-m3", TABLE1_MIX)
    codes = {w.code for w in movement_warnings(t, q)}
    assert "several_peaks" in codes
    t, q = truncated("msd-m3", TABLE1_MIX, fraction=0.8)
    found = movement_warnings(t, q)
    assert [w.code for w in found] == ["not_at_rest_end"]
    assert 50 < int(re.search(r"is (\d+)% of the peak", found[0].message).group(1)) < 80
    noise = NoiseEstimate(0.003, 80.0)
    # the premise fails whatever the misfit (here: a prediction at the noise)
    verdict = assess(
        noise=noise, samples=240, parameters=5, rms=0.003, amplitude=2.0, warnings=found
    )
    assert verdict.verdict == "not_explained"
    assert verdict.reasons[0].code == "not_at_rest_end"
    # a warning stored with the movement counts like one found in the samples
    stored = Reason("several_peaks", "stored with the movement")
    verdict = assess(
        noise=noise, samples=240, parameters=5, rms=0.003, amplitude=2.0, warnings=[stored]
    )
    assert verdict.verdict == "not_explained" and verdict.reasons == [stored]
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.01)
    assert movement_warnings(t, q) == []
    # a fit's assessment finds them in the samples: the cut-short movement's prediction (the
    # movement itself, at its noise) is still not explained
    t, q = truncated("msd-m3", TABLE1_MIX, fraction=0.8)
    movement = measure(t, q, 3)
    verdict = assess_prediction(movement, movement.noise.sigma, 2)
    assert verdict.verdict == "not_explained"
    assert [r.code for r in verdict.reasons] == ["not_at_rest_end"]
    t, q = concatenated("msd-m3", TABLE1_MIX)
    verdict = assess_prediction(measure(t, q, 3), 0.003, 2)
    assert verdict.verdict == "not_explained"
    assert "several_peaks" in {r.code for r in verdict.reasons}


def test_verdict_thresholds_combine_noise_and_amplitude() -> None:
    noise = NoiseEstimate(1e-4, 100.0)
    common = {"noise": noise, "samples": 400, "parameters": 5, "amplitude": 1.0}
    assert assess(rms=1.05e-4, **common).verdict == "explained"  # the noise test
    precise = assess(rms=0.008, **common)  # 80x the noise but 0.8 % of the amplitude
    assert precise.verdict == "explained"
    assert [r.code for r in precise.reasons] == ["noise_misfit", "amplitude_fit"]
    assert assess(rms=0.02, **common).verdict == "partly"
    assert assess(rms=0.05, **common).verdict == "not_explained"
    # the hand's error over the reach, where there is a hand
    hand = assess(rms=0.05, hand_rms=0.001, reach=0.2, **common)
    assert hand.verdict == "explained" and hand.rms_over_amplitude == pytest.approx(0.005)
    flat = assess(
        rms=1e-4,
        landscape=[0.0146, 0.0196, 0.0170],
        converged=False,
        evaluations=300,
        shares=[0.5, 0.5],
        uncertainty=[0.2, 0.2],
        **common,
    )
    assert flat.verdict == "explained"
    assert [r.code for r in flat.reasons] == [
        "unidentifiable",
        "flat_landscape",
        "budget_exhausted",
    ]
    disagree = assess(
        rms=1e-4,
        shares=[0.7, 0.3],
        uncertainty=[0.01, 0.01],
        residual_shares=([1.0, 0.0], [0.0, 0.0]),
        **common,
    )
    assert [r.code for r in disagree.reasons] == ["methods_disagree"]
    moved = assess(
        rms=1e-4,
        shares=[0.77, 0.23],
        uncertainty=[0.009, 0.009],
        perturbed={"window_sensitive": [0.42, 0.58]},
        **common,
    )
    assert [r.code for r in moved.reasons] == ["window_sensitive"]


@pytest.mark.slow
def test_precise_device_reach_is_not_called_unexplained() -> None:
    """20 um of hand noise, a minimum-jerk path with a 1 % timing distortion and 20 ms of
    rest at each end: minimum jerk misses it by 3.2 mm (2.3 % of the 0.14 m reach, 69 times
    the joint noise): partly explained, not unexplained; three candidate terms: the weights
    are reported as not identifiable (their spread scaled by the misfit), not +/- 0.00."""
    model, t, q, _ = precise_reach()
    for terms in ([HAND_JERK, JOINT_JERK], CANDIDATES):
        spec = ProblemSpec.model_validate(
            {
                "model": model,
                "duration": 1.0,
                "cost": {"type": "sum", "terms": [{"weight": 1.0, "cost": c} for c in terms]},
                "boundary": {
                    "type": "discrete",
                    "start": {"q": [0.0, 0.0]},
                    "end": {"q": [1.0, 1.0]},
                },
            }
        )
        costs = [x.cost for x in spec.cost.terms]
        movement = measure(t, q, 3)
        predictor = MixturePredictor(spec.model, costs, movement)
        scales = predictor.min_costs()
        fit = bilevel_fit(predictor, len(terms), grid=4, scales=scales)
        tp, qp = predictor.trajectory(fit.raw_weights)
        arm = spec.model
        hand = hand_error(movement, tp, qp, lambda x, arm=arm: MODELS["planar2"].hand(arm, x))
        sd = bilevel_uncertainty(predictor, fit.raw_weights, scales)
        assert sd is not None
        verdict = assess_prediction(
            movement,
            joint_rms(movement, tp, qp),
            len(terms),
            hand=hand,
            shares=effort_shares(fit.raw_weights, scales),
            uncertainty=sd[0],
        )
        assert verdict.verdict in ("explained", "partly"), verdict
        assert 1e-3 < hand[0] < 5e-3 and verdict.rms_over_noise > 10
        codes = {r.code for r in verdict.reasons}
        if len(terms) == 3:
            assert "unidentifiable" in codes, verdict


def test_rest_window_cuts_rest_padding_only() -> None:
    """The precise-device reach moves from 0.02 to 0.34 s in a 0.36 s window: the window's
    ends move to where the speed crosses 5 % of its peak (minimum jerk: 5 % of the course
    in); a subject without padding keeps its window."""
    _, t, q, _ = precise_reach()
    start, end = rest_window(t, q)
    assert start == pytest.approx(0.02 + 0.05 * 0.32, abs=0.008)
    assert end == pytest.approx(0.34 - 0.05 * 0.32, abs=0.008)
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.003)
    assert rest_window(t, q) == (t[0], t[-1])


# --- the bilevel refinement --------------------------------------------------------------

THREE = [HAND_JERK, MCTC, JOINT_JERK]
TWO = [HAND_JERK, JOINT_JERK]


def _shares_subject(terms: list[dict], shares: list[float], seed: int) -> tuple:
    model, costs = specs("mctc-h-T1-T2", terms)
    t, q = subject("mctc-h-T1-T2", [(1.0 / len(terms), c) for c in terms], noise=0.0)
    scales = MixturePredictor(model, costs, measure(t, q, 3)).min_costs()
    w = shares_to_weights(np.array(shares), np.array(scales))
    mixture = list(zip(w.tolist(), terms, strict=True))
    t, q = subject("mctc-h-T1-T2", mixture, noise=0.003, seed=seed)
    predictor = MixturePredictor(model, costs, measure(t, q, 3))
    return predictor, predictor.min_costs(), w


@pytest.mark.slow
@pytest.mark.parametrize(
    ("terms", "shares"),
    [(THREE, [0.2, 0.3, 0.5]), (TWO, [0.6, 0.4])],
    ids=["msd3-mctc-jj", "msd3-jj-near-a-vertex"],
)
def test_bilevel_converges_to_the_truth_and_covers_it(terms: list, shares: list) -> None:
    """The two cases that stopped on the budget before (d_AB 0.0044 and 0.0144 against
    0.0007 at the truth): recovered within 0.05 of each share at 0.003 rad, the refinement
    stopping on its tolerances; over 10 seeds the truth is inside 2 sigma of the
    delta-method uncertainty (every share) in at least 8."""
    predictor, scales, w = _shares_subject(terms, shares, seed=7)
    if len(terms) == 2:
        assert w[1] < 0.05  # near the joint-jerk vertex in raw weights
    fit = bilevel_fit(predictor, len(terms), grid=4, scales=scales)
    assert fit.converged and fit.evaluations < 300
    assert effort_shares(fit.raw_weights, scales) == pytest.approx(shares, abs=0.05)
    assert fit.distance <= predictor(w) + 1e-9
    covered = 0
    for seed in range(10):
        predictor, scales, _ = _shares_subject(terms, shares, seed)
        fit = bilevel_fit(predictor, len(terms), grid=4, scales=scales)
        found = np.asarray(effort_shares(fit.raw_weights, scales))
        sd = bilevel_uncertainty(predictor, fit.raw_weights, scales)
        assert sd is not None and np.all(sd[0] > 0) and np.all(sd[0] < 0.1)
        covered += bool(np.all(np.abs(found - shares) <= 2 * sd[0]))
    assert covered >= 8
