"""Whether a fitted cost mixture explains a measured movement: the verdict of a fit.

A fit always ends with weights and a prediction; this module says whether they explain the
movement (:func:`assess`) and why not (its ``reasons``), from figures the fit has already
computed. The thresholds and their justification are in ``docs/fit-verdicts.md``.

- **Misfit.** The prediction's RMS over the samples against the noise of the samples
  (:func:`solver.expansion.projection.estimate_noise`, independent of any expansion): for a
  model that explains the movement, ``(rms / sigma)^2`` is a ratio of two variance
  estimates, F-distributed with ``(samples - parameters, noise dof)`` degrees of freedom, so
  the prediction is consistent with the noise when ``rms / sigma <= sqrt(F_0.99)``. A
  precise recording (encoders, a manipulandum) fails that test for any model, however
  good; the error relative to the movement's amplitude ``rms_over_amplitude`` (hand RMS over
  the reach where there is a hand, else joint RMS over the largest joint excursion) is the
  second criterion. ``explained``: the noise test passes, or the error is at most
  :data:`EXPLAINED_AMPLITUDE` of the amplitude; ``partly``: the error is at most
  :data:`PARTLY_AMPLITUDE` of it; ``not_explained`` otherwise.
- **Premise.** The fitted costs predict one discrete movement between two rests: a
  movement not at rest at an end, or holding several speed peaks (:func:`movement_warnings`,
  or the stored movement's ``warnings``), is ``not_explained`` whatever the misfit.
- **The weights.** Reasons that qualify the weights without changing the verdict on the
  movement: an optimum on a vertex or an edge of the simplex, residual and bilevel answers
  that disagree beyond their uncertainty, weights that are not identifiable (a share's
  uncertainty above :data:`UNIDENTIFIABLE_SD`, or a ``d_AB`` landscape that varies by less
  than :data:`FLAT_LANDSCAPE` of its largest value over the grid), shares that move beyond
  their uncertainty when the window or the assumed shoulder moves, and a refinement that
  stopped on its evaluation budget. The uncertainty of the weights assumes that the
  mixture explains the movement; when the prediction misses by more than the noise it is
  scaled by ``rms / sigma`` (the Birge ratio: the residual variance stands for the noise
  variance), so that a wrong model's weights are not reported as precise.

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from scipy.signal import find_peaks
from scipy.stats import f as f_dist

from solver.applications.inverse import MeasuredMovement
from solver.expansion.projection import NoiseEstimate

__all__ = [
    "Reason",
    "Assessment",
    "Verdict",
    "movement_warnings",
    "speed_profile",
    "rest_window",
    "RESTING",
    "assess",
    "assess_prediction",
    "hand_error",
    "EXPLAINED_AMPLITUDE",
    "PARTLY_AMPLITUDE",
    "NOISE_LEVEL",
    "REST_FRACTION",
    "PEAK_PROMINENCE",
    "VERTEX_SHARE",
    "UNIDENTIFIABLE_SD",
    "FLAT_LANDSCAPE",
    "SHIFT_SHARE",
]

Verdict = Literal["explained", "partly", "not_explained"]

#: Significance level of the noise test of the prediction's residual.
NOISE_LEVEL = 0.01
#: Error relative to the amplitude below which a prediction explains the movement whatever
#: the noise (a precise device's textbook case misses by 0.8-2 % of the reach).
EXPLAINED_AMPLITUDE = 0.01
#: Error relative to the amplitude up to which a movement is partly explained (costs that
#: are not the subject's miss by 4.4 % (hand snap) to 6.4 % (exp(2t) hand jerk)).
PARTLY_AMPLITUDE = 0.03
#: A movement is at rest at an end when its mean speed over the first (last) tenth of the
#: window is below this fraction of its peak (minimum jerk: 4.6 %; the recovery subjects up
#: to 11 % at 0.01 rad; a movement cut at 80 % of its course: 66 %).
REST_FRACTION = 0.2
#: Speed below this fraction of the peak is rest (:func:`rest_window`: the threshold by which
#: a recording's window is cut to the movement).
RESTING = 0.05
#: A speed peak counts when it stands out by this fraction of the highest peak.
PEAK_PROMINENCE = 0.3
#: Width of the windows of the speed estimate, as a fraction of the duration.
SPEED_WINDOW = 0.1
#: Points of the speed profile.
SPEED_POINTS = 201
#: A share below this is on a face of the simplex (vertex or edge).
VERTEX_SHARE = 0.01
#: A share's uncertainty above this: the weights are not identifiable.
UNIDENTIFIABLE_SD = 0.15
#: A d_AB landscape whose range is below this fraction of its largest value is flat.
FLAT_LANDSCAPE = 0.5
#: Shares that move less than this are not said to move, whatever their uncertainty.
SHIFT_SHARE = 0.05


@dataclass(frozen=True)
class Reason:
    """Why a fit's answer should not be taken as it is: a ``code`` and a message."""

    code: str
    message: str

    def as_dict(self) -> dict[str, str]:
        return {"code": self.code, "message": self.message}


#: Codes of the reasons that make a movement ``not_explained`` (its premise fails).
PREMISE = ("not_at_rest_start", "not_at_rest_end", "several_peaks")


@dataclass(frozen=True)
class Assessment:
    """The verdict of a fit (:func:`assess`) and its figures."""

    verdict: Verdict
    rms_over_noise: float
    residual_over_noise: float | None
    rms_over_amplitude: float
    noise_bound: float
    reasons: list[Reason] = field(default_factory=list)
    #: ``max(1, rms_over_noise)``: the factor on the weights' uncertainty (module notes).
    uncertainty_scale: float = 1.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "verdict": self.verdict,
            "rms_over_noise": self.rms_over_noise,
            "residual_over_noise": self.residual_over_noise,
            "rms_over_amplitude": self.rms_over_amplitude,
            "noise_bound": self.noise_bound,
            "uncertainty_scale": self.uncertainty_scale,
            "reasons": [r.as_dict() for r in self.reasons],
        }


def speed_profile(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Speed of sampled positions, independent of any expansion.

    At :data:`SPEED_POINTS` times ``t_c`` from ``t_0 + h / 2`` to ``t_K - h / 2``, the
    slope of the least-squares line through the samples within ``|t - t_c| <= h / 2``
    (``h``: :data:`SPEED_WINDOW` of the duration, widened to 5 samples where they are
    sparse), the norm over the coordinates: the first and last values are the mean
    speeds over the first and last ``h`` of the window (a minimum-jerk movement's: 4.6 %
    of its peak).

    Returns
    -------
    centres, speed : ndarray, shape (SPEED_POINTS,)
        In the units of ``values`` per second.
    """
    t = np.asarray(t, dtype=float)
    q = np.atleast_2d(np.asarray(values, dtype=float))
    half = SPEED_WINDOW * (t[-1] - t[0]) / 2
    centres = np.linspace(t[0] + half, t[-1] - half, SPEED_POINTS)
    speed = np.empty(SPEED_POINTS)
    for i, c in enumerate(centres):
        inside = np.flatnonzero(np.abs(t - c) <= half)
        if inside.size < 5:
            inside = np.sort(np.argsort(np.abs(t - c))[:5])
        dt = t[inside] - t[inside].mean()
        slope = (q[:, inside] - q[:, inside].mean(axis=1, keepdims=True)) @ dt / (dt @ dt)
        speed[i] = float(np.linalg.norm(slope))
    return centres, speed


def movement_warnings(t: np.ndarray, values: np.ndarray) -> list[Reason]:
    """What in the samples contradicts a discrete movement between two rests.

    ``not_at_rest_start`` / ``not_at_rest_end``: the speed at that end of the window
    (:func:`speed_profile`) is above :data:`REST_FRACTION` of the peak speed;
    ``several_peaks``: the speed has more than one peak standing out by
    :data:`PEAK_PROMINENCE` of the highest (a minimum-jerk movement has one; 5 % noise on the
    speed does not make another).
    """
    _, speed = speed_profile(t, values)
    peak = float(speed.max())
    out: list[Reason] = []
    if peak <= 0:
        return out
    for code, value, where in (
        ("not_at_rest_start", speed[0], "start"),
        ("not_at_rest_end", speed[-1], "end"),
    ):
        if value > REST_FRACTION * peak:
            out.append(
                Reason(
                    code,
                    f"the movement is not at rest at its {where}: its speed there is "
                    f"{value / peak:.0%} of the peak (rest: below {REST_FRACTION:.0%})",
                )
            )
    padded = np.r_[0.0, speed, 0.0]
    peaks, _ = find_peaks(padded, prominence=PEAK_PROMINENCE * peak)
    if peaks.size > 1:
        out.append(
            Reason(
                "several_peaks",
                f"the speed has {peaks.size} peaks (standing out by {PEAK_PROMINENCE:.0%} of "
                "the highest): several movements, not one",
            )
        )
    return out


def rest_window(t: np.ndarray, values: np.ndarray) -> tuple[float, float]:
    """The window's ends moved by one rest threshold: the first and last times where the
    speed (:func:`speed_profile`) crosses :data:`RESTING` of its peak, or the window's own
    end where the movement is already faster than that there (a window without rest
    padding stays as it is)."""
    centres, speed = speed_profile(t, values)
    moving = speed > RESTING * speed.max()
    start = float(t[0]) if moving[0] else float(centres[np.argmax(moving)])
    end = float(t[-1]) if moving[-1] else float(centres[moving.size - 1 - np.argmax(moving[::-1])])
    return start, end


def _faces(shares: np.ndarray) -> Reason | None:
    """An optimum on a vertex or an edge of the simplex."""
    hot = int(np.count_nonzero(shares >= VERTEX_SHARE))
    if hot == shares.size:
        return None
    where = "a vertex" if hot == 1 else "an edge"
    return Reason(
        "vertex" if hot == 1 else "edge",
        f"the optimum is on {where} of the simplex ({shares.size - hot} share(s) below "
        f"{VERTEX_SHARE:g}): the candidates may not contain the subject's cost",
    )


def _moved(
    code: str,
    what: str,
    shares: np.ndarray,
    sd: np.ndarray,
    other: np.ndarray,
    other_sd: np.ndarray | None = None,
) -> Reason | None:
    """Shares that differ beyond twice their combined uncertainty and :data:`SHIFT_SHARE`."""
    spread = np.sqrt(sd**2 + (0 if other_sd is None else other_sd**2))
    gap = np.abs(other - shares)
    if np.all((gap <= 2 * spread) | (gap <= SHIFT_SHARE)):
        return None
    k = int(np.argmax(gap - 2 * spread))
    return Reason(
        code,
        f"{what}: share {k} is {other[k]:.3f} against {shares[k]:.3f} (+/- {spread[k]:.3f})",
    )


def assess(
    *,
    noise: NoiseEstimate,
    samples: int,
    parameters: int,
    rms: float,
    amplitude: float,
    hand_rms: float | None = None,
    reach: float | None = None,
    residual_norm: float | None = None,
    shares: Sequence[float] | None = None,
    uncertainty: Sequence[float] | None = None,
    residual_shares: tuple[Sequence[float], Sequence[float]] | None = None,
    landscape: Sequence[float | None] | None = None,
    converged: bool = True,
    evaluations: int | None = None,
    perturbed: Mapping[str, Sequence[float]] | None = None,
    warnings: Sequence[Reason] = (),
) -> Assessment:
    """The verdict of a fit (module notes).

    Parameters
    ----------
    noise : NoiseEstimate
        Of the joint samples.
    samples : int
        Number of values (coordinates x sample times).
    parameters : int
        Fitted parameters of the prediction (the weights' ``K - 1`` and the estimated end
        positions).
    rms : float
        The prediction's joint RMS over the samples, rad.
    amplitude : float
        The largest range of a joint over the samples, rad.
    hand_rms, reach : float, optional
        The prediction's hand-space RMS and the hand's largest distance from its start, m:
        ``rms_over_amplitude`` is their ratio when given.
    residual_norm : float, optional
        Of the residual method (:class:`solver.applications.inverse.ResidualFit`), rad.
    shares, uncertainty : sequence of float, optional
        The answer's effort shares and their standard deviations (scaled here by
        ``max(1, rms / sigma)``).
    residual_shares : (shares, uncertainty), optional
        The residual method's, when the answer is the bilevel one.
    landscape : sequence, optional
        ``d_AB`` of the grid points (None where a solve failed).
    converged, evaluations :
        Of the bilevel refinement.
    perturbed : mapping, optional
        Reason code (``window_sensitive``, ``shoulder_sensitive``) -> the shares fitted
        on the perturbed input.
    warnings : sequence of Reason
        Of the movement (:func:`movement_warnings`, or stored with it).
    """
    sigma = max(noise.sigma, 1e-300)
    ratio = rms / sigma
    dof = max(samples - parameters, 1)
    bound = float(np.sqrt(f_dist.ppf(1.0 - NOISE_LEVEL, dof, noise.dof)))
    relative = hand_rms / reach if hand_rms is not None and reach else rms / amplitude
    reasons: list[Reason] = []
    by_noise = ratio <= bound
    if not by_noise:
        reasons.append(
            Reason(
                "noise_misfit",
                f"the prediction misses the samples by {ratio:.3g} times their noise "
                f"({sigma:.3g} rad; consistent with the noise up to {bound:.3g})",
            )
        )
    verdict: Verdict
    if by_noise or relative <= EXPLAINED_AMPLITUDE:
        verdict = "explained"
    elif relative <= PARTLY_AMPLITUDE:
        verdict = "partly"
    else:
        verdict = "not_explained"
    if not by_noise:
        reasons.append(
            Reason(
                "amplitude_misfit" if relative > EXPLAINED_AMPLITUDE else "amplitude_fit",
                f"the prediction's error is {relative:.2%} of the movement's amplitude "
                f"(explained up to {EXPLAINED_AMPLITUDE:.0%}, partly up to "
                f"{PARTLY_AMPLITUDE:.0%})",
            )
        )
    seen = set()
    for w in warnings:
        if w.code not in seen:
            reasons.append(w)
            seen.add(w.code)
    if seen & set(PREMISE):
        verdict = "not_explained"
    if shares is not None:
        s = np.asarray(shares, dtype=float)
        face = _faces(s)
        if face is not None:
            reasons.append(face)
        sd = np.zeros_like(s) if uncertainty is None else np.asarray(uncertainty, dtype=float)
        sd = sd * max(1.0, ratio)
        if uncertainty is not None and np.any(sd > UNIDENTIFIABLE_SD):
            k = int(np.argmax(sd))
            reasons.append(
                Reason(
                    "unidentifiable",
                    f"the weights are not identifiable: share {k} is {s[k]:.2f} +/- "
                    f"{sd[k]:.2f} (identifiable: +/- {UNIDENTIFIABLE_SD:g} at most)",
                )
            )
        if residual_shares is not None:
            other = _moved(
                "methods_disagree",
                "the residual and the bilevel answers disagree",
                s,
                sd,
                np.asarray(residual_shares[0], dtype=float),
                np.asarray(residual_shares[1], dtype=float),
            )
            if other is not None:
                reasons.append(other)
        what = {
            "window_sensitive": "the shares move when the window's ends move to the rest threshold",
            "shoulder_sensitive": "the shares move when the assumed shoulder moves by 5 cm",
        }
        for code, moved in (perturbed or {}).items():
            r = _moved(code, what.get(code, code), s, sd, np.asarray(moved, dtype=float))
            if r is not None:
                reasons.append(r)
    values = [d for d in (landscape or []) if d is not None]
    if len(values) >= 2 and max(values) > 0:
        spread = (max(values) - min(values)) / max(values)
        if spread < FLAT_LANDSCAPE:
            reasons.append(
                Reason(
                    "flat_landscape",
                    f"d_AB varies by only {spread:.0%} of its largest value over the simplex "
                    f"({min(values):.4g} to {max(values):.4g}): the weights are not "
                    "identifiable",
                )
            )
    if not converged:
        reasons.append(
            Reason(
                "budget_exhausted",
                f"the bilevel refinement stopped on its evaluation budget ({evaluations} "
                "evaluations), not on its tolerances",
            )
        )
    residual_ratio = None if residual_norm is None else residual_norm / sigma
    return Assessment(verdict, ratio, residual_ratio, relative, bound, reasons, max(1.0, ratio))


def hand_error(
    movement: MeasuredMovement,
    t: Sequence[float] | np.ndarray,
    q: Sequence[Any] | np.ndarray,
    hand: Callable[[np.ndarray], np.ndarray],
) -> tuple[float, float]:
    """Hand-space RMS (m) between the measured samples and a predicted movement (rows of
    ``q`` per time, interpolated at the sample times), and the measured hand's largest
    distance from its start (m). ``hand(q)``: positions, shape (dim, K), of joint angles of
    shape (n, K) (the model's forward kinematics)."""
    rows = np.asarray(q, dtype=float)
    pred = np.array([np.interp(movement.t, t, rows[:, i]) for i in range(rows.shape[1])])
    measured = np.asarray(hand(movement.values))
    error = np.asarray(hand(pred)) - measured
    reach = np.linalg.norm(measured - measured[:, :1], axis=0)
    return float(np.sqrt(np.mean(np.sum(error**2, axis=0)))), float(reach.max())


def assess_prediction(
    movement: MeasuredMovement,
    rms: float,
    terms: int,
    *,
    hand: tuple[float, float] | None = None,
    warnings: Sequence[Reason] = (),
    **figures: Any,
) -> Assessment:
    """:func:`assess` of a fit of ``terms`` candidate costs whose prediction misses the
    measured ``movement`` by ``rms`` (joint RMS, rad; :func:`solver.applications.inverse.
    joint_rms`), ``hand`` = ``(hand RMS, reach)`` (:func:`hand_error`) for a model with a
    hand. The movement's own warnings (:func:`movement_warnings`) are added to
    ``warnings`` (those stored with a movement); ``figures``: the rest of :func:`assess`'s
    arguments."""
    n, k = movement.values.shape
    estimated_ends = 0 if movement.projection.order_rule.get("ends") == "given" else 2 * n
    found = movement_warnings(movement.t, movement.values)
    given = {w.code for w in warnings}
    return assess(
        noise=movement.noise,
        samples=n * k,
        parameters=terms - 1 + estimated_ends,
        rms=rms,
        amplitude=float(np.max(np.ptp(movement.values, axis=1))),
        hand_rms=None if hand is None else hand[0],
        reach=None if hand is None else hand[1],
        warnings=[*warnings, *(w for w in found if w.code not in given)],
        **figures,
    )
