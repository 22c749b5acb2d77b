"""Segmentation, movement plane, segment lengths and elbow branch of 3-D recordings
(:mod:`solver.measurement`), against the known truth of synthetic trials."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import make_smoothing_spline

from solver.expansion.projection import project_hand_path
from solver.measurement import (
    SegmentationOptions,
    check_movement,
    elbow_branch,
    fit_plane,
    in_plane,
    marker_noise,
    segment_lengths,
    segment_movements,
)
from tests import recording_subjects as subjects


def _filled(trial: subjects.Trial) -> dict[str, np.ndarray]:
    """The markers in m with their gaps filled by a smoothing cubic spline of the valid
    samples (the test's own filler: the service's readers fill gaps before segmentation)."""
    out = {}
    for name, mm in trial.markers_mm.items():
        ok = np.all(np.isfinite(mm), axis=1)
        filled = mm.copy()
        for axis in range(3):
            spline = make_smoothing_spline(trial.t[ok], mm[ok, axis])
            filled[~ok, axis] = spline(trial.t[~ok])
        out[name] = 1e-3 * filled
    return out


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(a @ b), 0.0, 1.0))))


@pytest.fixture(scope="module")
def trial() -> subjects.Trial:
    return subjects.trial(seed=0)


def test_synthetic_trial_four_segments_plane_lengths_and_noise(trial: subjects.Trial) -> None:
    """The acceptance trial: 4 reaches with rests in a plane 20 deg off every file axis,
    2 mm noise, mm units, two 50 ms gaps: 4 segments within 20 ms of the truth, the plane
    within 1 deg, the lengths within 3 mm, projections whose noise is that of the markers
    within a factor 2."""
    gaps = ~np.all(np.isfinite(trial.markers_mm["RWRA"]), axis=1)
    assert gaps.sum() == 20  # two gaps of 50 ms at 200 Hz
    markers = _filled(trial)
    # the filled gaps follow the clean hand within a few marker noises (an interpolating
    # spline through noisy samples swings by several noise levels mid-gap)
    error = np.linalg.norm(markers["RWRA"][gaps] - trial.clean["RWRA"][gaps], axis=1)
    assert np.sqrt(np.mean(error**2)) < 4 * subjects.NOISE and error.max() < 0.02
    found = segment_movements(trial.t, markers["RWRA"])
    assert len(found.segments) == 4
    assert found.noise == pytest.approx(subjects.NOISE, rel=0.15)
    for segment, (start, end) in zip(found.segments, trial.windows, strict=True):
        assert abs(segment.window[0] - start) < 0.02, (segment.window, start)
        assert abs(segment.window[1] - end) < 0.02, (segment.window, end)
        # the threshold crossings are late by the padding the window cuts off
        assert segment.detected[0] > segment.window[0] and segment.detected[1] < segment.window[1]
        assert segment.check.warnings == []
        assert segment.check.at_rest == {"start": True, "end": True}
        assert len(segment.check.peak_times) == 1

    # the plane, of the whole trial and of each movement
    normal, _ = subjects.plane_axes()
    whole = fit_plane(markers["RWRA"], markers["RSHO"], markers["RELB"])
    assert _angle(whole.normal, normal) < 1.0
    assert np.degrees(whole.plane_angles["xz"]) == pytest.approx(20.0, abs=1.0)
    assert whole.closest == "xz" and whole.warnings == []
    # out of the plane: the noise of hand minus shoulder (2 mm each: 2.8 mm)
    assert whole.out_of_plane_rms == pytest.approx(np.sqrt(2) * subjects.NOISE, rel=0.2)
    lengths = segment_lengths(markers["RSHO"], markers["RELB"], markers["RWRA"])
    assert lengths.l1 == pytest.approx(subjects.L1, abs=3e-3)
    assert lengths.l2 == pytest.approx(subjects.L2, abs=3e-3)

    truth = np.sqrt(2) * subjects.NOISE  # per in-plane coordinate of hand - shoulder
    for segment in found.segments:
        inside = (trial.t >= segment.window[0]) & (trial.t <= segment.window[1])
        plane = fit_plane(markers["RWRA"][inside], markers["RSHO"][inside], markers["RELB"][inside])
        assert _angle(plane.normal, normal) < 1.0
        hand = in_plane(markers["RWRA"][inside] - markers["RSHO"][inside], plane)
        elbow = in_plane(markers["RELB"][inside] - markers["RSHO"][inside], plane)
        assert elbow_branch(elbow, hand).branch == "elbow_down"
        # order_max 10: the noise taken at the top order of the default 20 swings with the
        # clipped high-order basis (the order-rule's own defect, fixed with its estimator)
        projection = project_hand_path(hand[0], hand[1], order_max=10)
        assert truth / 2 < projection.order_rule["noise"] < 2 * truth, projection.order_rule


def test_plane_axes_follow_the_closest_file_plane_and_noise_free_is_exact() -> None:
    """Noise-free markers: the plane's normal to 1e-9, the in-plane coordinates are the
    arm's own (x along the projection of the file's x), lengths exact, both branches."""
    clean = subjects.trial(seed=1, noise=0.0, gaps=False).clean
    normal, axes = subjects.plane_axes()
    plane = fit_plane(clean["RWRA"], clean["RSHO"], clean["RELB"])
    np.testing.assert_allclose(plane.normal, normal, atol=1e-9)
    np.testing.assert_allclose(plane.axes, axes, atol=1e-9)
    assert plane.out_of_plane_rms < 1e-12
    hand = in_plane(clean["RWRA"] - clean["RSHO"], plane)
    elbow = in_plane(clean["RELB"] - clean["RSHO"], plane)
    assert np.linalg.norm(elbow, axis=0) == pytest.approx(subjects.L1, abs=1e-12)
    lengths = segment_lengths(clean["RSHO"], clean["RELB"], clean["RWRA"])
    assert (lengths.l1, lengths.l2) == pytest.approx((subjects.L1, subjects.L2), abs=1e-12)
    assert elbow_branch(elbow, hand).as_dict() == {"branch": "elbow_down", "agreement": 1.0}
    # the elbow mirrored in the shoulder-to-hand line: elbow_up
    direction = hand / np.linalg.norm(hand, axis=0)
    mirrored = 2 * np.sum(elbow * direction, axis=0) * direction - elbow
    assert elbow_branch(mirrored, hand).branch == "elbow_up"
    # in the file's own xz plane the axes are x and z exactly
    flat = np.array([[0.3, 0.0, 0.1], [0.1, 0.0, 0.4], [0.25, 0.0, 0.3]])
    plane = fit_plane(flat, np.zeros((3, 3)))
    np.testing.assert_allclose(plane.axes, [[1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert plane.closest == "xz" and plane.plane_angles["xz"] == pytest.approx(0.0, abs=1e-9)


def test_a_movement_out_of_its_plane_is_warned() -> None:
    """A reach whose hand leaves any plane through the shoulder by several cm: out_of_plane."""
    s = np.linspace(0.0, 1.0, 200)
    hand = np.column_stack([0.3 + 0.2 * s, 0.1 * np.sin(2 * np.pi * s), 0.3 * s])
    plane = fit_plane(hand, np.zeros_like(hand), noise=1e-3)
    (warning,) = plane.warnings
    assert warning["code"] == "out_of_plane" and warning["suggest"] == "arm4"
    assert warning["rms"] > warning["threshold"] == pytest.approx(0.05 * plane.amplitude)


def test_checks_of_one_movement() -> None:
    """The whole trial as one movement holds four speed peaks; cut in a reach, it does not
    end at rest; one reach with its rests passes."""
    trial = subjects.trial(seed=2, gaps=False)
    hand = 1e-3 * trial.markers_mm["RWRA"]
    whole = check_movement(trial.t, hand)
    assert [w["code"] for w in whole.warnings] == ["several_peaks"]
    assert whole.warnings[0]["peaks"] == 4
    for peak, (start, end) in zip(whole.peak_times, trial.windows, strict=True):
        assert start < peak < end
    (start, end) = trial.windows[3]
    cut = trial.t < 0.5 * (start + end)
    codes = [w["code"] for w in check_movement(trial.t[cut], hand[cut]).warnings]
    assert codes == ["not_at_rest_end", "several_peaks"]
    late = trial.t > 0.5 * sum(trial.windows[0])
    warning = check_movement(trial.t[late], hand[late]).warnings[0]
    assert warning["code"] == "not_at_rest_start" and warning["speed"] > warning["threshold"]
    (start, end) = trial.windows[1]
    one = (trial.t > start - 0.3) & (trial.t < end + 0.3)
    assert check_movement(trial.t[one], hand[one]).warnings == []


def test_short_twitches_and_short_rests() -> None:
    """A 1 cm twitch is discarded (below min_amplitude); two reaches 30 ms apart (90 ms
    between their 5 % crossings) are one movement with two peaks unless min_rest is lower."""
    rate = 500.0
    t = np.arange(0, 3.0, 1 / rate)

    def reach(start: float, duration: float, amplitude: float) -> np.ndarray:
        s = np.clip((t - start) / duration, 0, 1)
        return amplitude * (10 * s**3 - 15 * s**4 + 6 * s**5)

    x = reach(0.3, 0.05, 0.01) + reach(0.8, 0.5, 0.2) + reach(1.33, 0.5, 0.2)
    path = np.column_stack([x, np.zeros_like(x)])
    found = segment_movements(t, path)
    assert len(found.segments) == 1 and len(found.discarded) == 1
    assert found.discarded[0]["amplitude"] == pytest.approx(0.01, abs=1e-3)
    assert found.segments[0].check.warnings[0]["code"] == "several_peaks"
    # noise-free minimum jerk: the window is exact
    assert found.segments[0].window == pytest.approx((0.8, 1.83), abs=5e-3)
    split = segment_movements(t, path, SegmentationOptions(min_rest=0.04))
    assert [s.window for s in split.segments] == [
        pytest.approx((0.8, 1.3), abs=5e-3),
        pytest.approx((1.33, 1.83), abs=5e-3),
    ]
    assert marker_noise(path) < 1e-6


def test_bad_samples_and_options_say_why() -> None:
    t = np.arange(20) / 100.0
    with pytest.raises(ValueError, match="fill the gaps"):
        segment_movements(t, np.full((20, 3), np.nan))
    with pytest.raises(ValueError, match="times must increase"):
        segment_movements(t[::-1], np.zeros((20, 3)))
    with pytest.raises(ValueError, match="onset_fraction must be between 0 and 1"):
        SegmentationOptions(onset_fraction=1.5)
    with pytest.raises(ValueError, match="at least 8 samples"):
        check_movement(t[:5], np.zeros((5, 2)))
    with pytest.raises(ValueError, match="elbow marker needs the shoulder"):
        fit_plane(np.zeros((5, 3)), elbow=np.zeros((5, 3)))


def test_irregular_times_are_resampled_for_the_filter() -> None:
    """Jittered sample times (a CSV's): the speed is filtered on a regular grid and read
    back at the samples; the movements and their windows are those of regular times."""
    trial = subjects.trial(seed=3, gaps=False)
    jitter = np.random.default_rng(4).uniform(-0.3, 0.3, trial.t.size) / subjects.RATE
    jitter[[0, -1]] = 0.0
    t = trial.t + jitter
    hand = np.column_stack([np.interp(t, trial.t, c) for c in (1e-3 * trial.markers_mm["RWRA"]).T])
    regular = segment_movements(trial.t, 1e-3 * trial.markers_mm["RWRA"])
    jittered = segment_movements(t, hand)
    assert len(jittered.segments) == len(regular.segments) == 4
    for a, b in zip(jittered.segments, regular.segments, strict=True):
        assert a.window == pytest.approx(b.window, abs=0.01)
