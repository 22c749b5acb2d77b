"""Movements in a recording from the speed of the hand (pure numpy/scipy).

A trial of motion capture holds the hand at rest, then moving, then at rest again, often
several times. :func:`segment_movements` finds the movements from the hand's speed:

1. **Speed.** The positions are low-passed by a zero-phase Butterworth filter (order 4,
   run forwards and backwards) at ``cutoff`` and differentiated; the marker noise
   ``sigma`` is estimated from second differences of the raw positions (robust: the median
   absolute deviation; a smooth movement adds ``a dt^2`` to them, far below marker noise
   at motion-capture rates), and the speed noise the filter lets through is computed from
   the filter's own impulse response. The speeds used below are corrected for the bias the
   noise adds to a vector's length, ``sqrt(max(s^2 - d sigma_v^2, 0))``.
2. **Detection.** A movement is a run of speed above the threshold
   ``max(onset_fraction * peak, noise_factor * rms speed noise)``; runs whose hand moves less
   than ``min_amplitude`` are discarded (noise, twitches; reported), runs closer than
   ``min_rest`` are one movement (the hand never rested between them).
3. **Window.** Each movement's speed is low-passed again at ``cutoff_cycles / D`` (D: its
   detected duration, between 2 and 12 Hz) so that a slow movement is smoothed more than a
   fast one, and its onset and offset are detected at ``onset_fraction`` of its own peak.
   A threshold crossing is late: minimum jerk reaches 5 % of its peak speed after 6 % of
   its duration. The window's ends are where the speed's rising (falling) edge,
   extrapolated, reaches zero: ``sqrt(speed)`` between the crossing and the peak is fitted
   by a quadratic in t whose root is the end. For a minimum-jerk profile ``sqrt(v)`` is
   exactly quadratic (``4 vp tau (1 - tau)``), and any movement that starts at rest with no
   acceleration has ``v ~ (t - t0)^2`` near its onset; the rest padding is cut off.
4. **Checks** (:func:`check_movement`): the speeds at the window's ends against the
   threshold (at rest or not), and the speed peaks above ``peak_fraction`` of the peak
   separated by a dip of at least ``PEAK_PROMINENCE`` of it (several peaks: several
   movements, or a corrected one).

All lengths in metres, times in seconds, speeds in m/s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, cast

import numpy as np
from scipy.signal import butter, find_peaks, sosfiltfilt

__all__ = [
    "SegmentationOptions",
    "Segment",
    "Segmentation",
    "MovementCheck",
    "PEAK_PROMINENCE",
    "marker_noise",
    "hand_speed",
    "segment_movements",
    "check_movement",
]

#: A second speed peak counts when the speed dips between the two by this fraction of the
#: movement's peak (filtered marker noise moves the speed by about 2 % of a reach's peak).
PEAK_PROMINENCE = 0.1
#: Bounds of the per-movement cutoff ``cutoff_cycles / D``, Hz.
CUTOFF_BOUNDS = (2.0, 12.0)


@dataclass(frozen=True)
class SegmentationOptions:
    """Thresholds of :func:`segment_movements` and :func:`check_movement` (module notes).

    Attributes
    ----------
    onset_fraction : float
        Onset and offset at this fraction of the movement's peak speed (0.05: the usual
        5 % of reaching studies).
    min_rest : float
        The hand must rest this long (s) between two movements, else they are one.
    min_amplitude : float
        A movement moves the hand at least this far (m) from where it started.
    peak_fraction : float
        Speed peaks above this fraction of the peak count as peaks of the movement.
    noise_factor : float
        The detection threshold is at least this many times the RMS speed noise.
    cutoff : float
        Low-pass cutoff (Hz) of the speed used for detection.
    cutoff_cycles : float
        The speed of a movement of detected duration D is low-passed at
        ``cutoff_cycles / D`` Hz for its window.
    """

    onset_fraction: float = 0.05
    min_rest: float = 0.1
    min_amplitude: float = 0.02
    peak_fraction: float = 0.3
    noise_factor: float = 3.0
    cutoff: float = 6.0
    cutoff_cycles: float = 2.5

    def __post_init__(self) -> None:
        checks = (
            ("onset_fraction", 0.0 < self.onset_fraction < 1.0, "between 0 and 1"),
            ("peak_fraction", 0.0 < self.peak_fraction < 1.0, "between 0 and 1"),
            ("min_rest", self.min_rest >= 0.0, ">= 0 s"),
            ("min_amplitude", self.min_amplitude >= 0.0, ">= 0 m"),
            ("noise_factor", self.noise_factor >= 0.0, ">= 0"),
            ("cutoff", self.cutoff > 0.0, "> 0 Hz"),
            ("cutoff_cycles", self.cutoff_cycles > 0.0, "> 0"),
        )
        for name, ok, what in checks:
            if not ok:
                raise ValueError(f"{name} must be {what}, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class MovementCheck:
    """Whether a movement starts and ends at rest and how many speed peaks it holds.

    Attributes
    ----------
    start_speed, end_speed : float
        Speed at the first and last sample of the movement, m/s.
    peak_speed, threshold : float
        The movement's peak speed and the rest threshold its end speeds are compared with.
    peak_times : list of float
        Times of the speed peaks (module notes).
    warnings : list of dict
        ``{"code", "message", ...}``: ``not_at_rest_start``, ``not_at_rest_end``,
        ``several_peaks``.
    """

    start_speed: float
    end_speed: float
    peak_speed: float
    threshold: float
    peak_times: list[float]
    warnings: list[dict[str, Any]]

    @property
    def at_rest(self) -> dict[str, bool]:
        """``{"start": ..., "end": ...}``."""
        return {
            "start": bool(self.start_speed <= self.threshold),
            "end": bool(self.end_speed <= self.threshold),
        }

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields (the warnings apart)."""
        return {
            "start_speed": self.start_speed,
            "end_speed": self.end_speed,
            "peak_speed": self.peak_speed,
            "rest_threshold": self.threshold,
            "at_rest": self.at_rest,
            "peak_times": self.peak_times,
        }


@dataclass(frozen=True)
class Segment:
    """One movement found in a recording.

    Attributes
    ----------
    index : int
        Its place among the movements of the recording, from 0.
    window : tuple of float
        Start and end of the movement (s): the extrapolated onset and offset.
    detected : tuple of float
        Where its speed crosses ``onset_fraction`` of its peak (s).
    amplitude : float
        The farthest the hand moved from where it started, m.
    cutoff : float
        The low-pass cutoff of its window's speed, Hz.
    check : MovementCheck
        End speeds and peaks within the window.
    """

    index: int
    window: tuple[float, float]
    detected: tuple[float, float]
    amplitude: float
    cutoff: float
    check: MovementCheck

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {
            "index": self.index,
            "window": list(self.window),
            "detected": list(self.detected),
            "amplitude": self.amplitude,
            "cutoff": self.cutoff,
            **self.check.as_dict(),
            "warnings": self.check.warnings,
        }


@dataclass(frozen=True)
class Segmentation:
    """The movements of a recording and what was left out.

    Attributes
    ----------
    segments : list of Segment
    discarded : list of dict
        Runs of speed above the threshold that moved the hand less than ``min_amplitude``:
        ``{"window": [s, s], "amplitude": m}``.
    noise : float
        Estimated marker noise per coordinate, m.
    speed_noise : float
        RMS speed noise after the detection filter, m/s.
    threshold : float
        The detection threshold, m/s.
    options : SegmentationOptions
    """

    segments: list[Segment]
    discarded: list[dict[str, Any]]
    noise: float
    speed_noise: float
    threshold: float
    options: SegmentationOptions = field(default_factory=SegmentationOptions)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {
            "segments": [s.as_dict() for s in self.segments],
            "discarded": self.discarded,
            "noise": self.noise,
            "speed_noise": self.speed_noise,
            "threshold": self.threshold,
            "options": asdict(self.options),
        }


def _samples(t: object, positions: object) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    p = np.asarray(positions, dtype=float)
    if p.ndim == 1:
        p = p[:, None]
    if t.ndim != 1 or p.ndim != 2 or p.shape[0] != t.size:
        raise ValueError(
            f"positions must be (K, d) with one row per time, got {p.shape} for {t.size} times"
        )
    if t.size < 8:
        raise ValueError(f"at least 8 samples are needed to find movements, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise ValueError("times and positions must be finite (fill the gaps first)")
    dt = np.diff(t)
    if np.any(dt <= 0):
        j = int(np.flatnonzero(dt <= 0)[0])
        raise ValueError(f"times must increase: t[{j + 1}] = {t[j + 1]:g} after {t[j]:g}")
    return t, p


def _uniform(t: np.ndarray) -> tuple[np.ndarray, float]:
    """A uniform grid over ``t`` at its median step (the filter needs one)."""
    dt = float(np.median(np.diff(t)))
    n = int(round((t[-1] - t[0]) / dt)) + 1
    return t[0] + dt * np.arange(n), dt


def _line(p: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """The least-squares line through ``p`` (rows at 0, 1, ...) evaluated at ``steps``."""
    x = np.arange(p.shape[0], dtype=float)
    slope, offset = np.polyfit(x, p, 1)
    return np.asarray(offset[None, :] + steps[:, None] * slope[None, :])


def _lowpass(p: np.ndarray, dt: float, cutoff: float) -> np.ndarray:
    """Zero-phase Butterworth low-pass of the rows of ``p``; the ends are extended by the
    line fitted to their last ``1 / cutoff`` seconds, so that an end sample's noise is not
    mirrored into the extension (as odd padding does) and an end's velocity is kept."""
    nyquist = 0.5 / dt
    if cutoff >= 0.99 * nyquist or p.shape[0] < 8:
        return p
    sos = butter(4, cutoff / nyquist, output="sos")
    fit = int(np.clip(round(1.0 / (cutoff * dt)), 4, p.shape[0]))
    pad = int(round(3.0 / (cutoff * dt))) + 1
    before = _line(p[:fit], np.arange(-pad, 0, dtype=float))
    after = _line(p[-fit:], np.arange(fit, fit + pad, dtype=float))
    out = sosfiltfilt(sos, np.concatenate([before, p, after]), axis=0, padtype=None)
    return np.asarray(out[pad : pad + p.shape[0]])


def _velocity(t: np.ndarray, p: np.ndarray, cutoff: float) -> np.ndarray:
    grid, dt = _uniform(t)
    regular = np.allclose(grid, t, rtol=0.0, atol=1e-3 * dt) if grid.size == t.size else False
    q = p if regular else np.column_stack([np.interp(grid, t, c) for c in p.T])
    v = np.gradient(_lowpass(q, dt, cutoff), dt, axis=0)
    return v if regular else np.column_stack([np.interp(t, grid, c) for c in v.T])


def _noise_gain(dt: float, cutoff: float) -> float:
    """RMS speed (per coordinate) of unit white position noise after filter and gradient."""
    n = 1001
    impulse = np.zeros((n, 1))
    impulse[n // 2] = 1.0
    h = np.gradient(_lowpass(impulse, dt, cutoff), dt, axis=0)
    return float(np.sqrt(np.sum(h**2)))


def marker_noise(positions: object) -> float:
    """Marker noise per coordinate (m) from second differences of the positions.

    ``p[j+1] - 2 p[j] + p[j-1]`` of white noise has variance ``6 sigma^2``; the median
    absolute deviation makes the estimate robust to the movement and to outliers.
    """
    p = np.asarray(positions, dtype=float)
    p = p[:, None] if p.ndim == 1 else p
    d2 = p[2:] - 2.0 * p[1:-1] + p[:-2]
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)))
    return float(1.4826 * mad / np.sqrt(6.0))


def hand_speed(t: object, positions: object, cutoff: float = 6.0) -> np.ndarray:
    """Speed of the low-passed positions (m/s), shape (K,) (module notes, step 1)."""
    t_, p = _samples(t, positions)
    return cast("np.ndarray", np.linalg.norm(_velocity(t_, p, cutoff), axis=1))


@dataclass(frozen=True)
class _Speed:
    raw: np.ndarray  # |v| of the filtered positions
    corrected: np.ndarray  # noise bias removed
    rms_noise: float  # RMS speed noise


def _speed(t: np.ndarray, p: np.ndarray, cutoff: float, sigma: float) -> _Speed:
    raw = np.linalg.norm(_velocity(t, p, cutoff), axis=1)
    per_axis = sigma * _noise_gain(float(np.median(np.diff(t))), cutoff)
    bias = p.shape[1] * per_axis**2
    corrected = np.sqrt(np.maximum(raw**2 - bias, 0.0))
    return _Speed(raw, corrected, float(per_axis * np.sqrt(p.shape[1])))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _amplitude(p: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(p - p[0], axis=1)))


def _edge(t: np.ndarray, speed: np.ndarray, first: int, peak: int) -> float | None:
    """Where ``sqrt(speed)``, fitted by a quadratic from ``first`` to ``peak``, is zero."""
    lo, hi = sorted((first, peak))
    if hi - lo < 3:
        return None
    x = t[lo : hi + 1] - t[first]
    coef = np.polyfit(x, np.sqrt(speed[lo : hi + 1]), 2)
    roots = np.roots(coef)
    roots = roots[np.abs(roots.imag) < 1e-12].real
    side = np.sign(t[peak] - t[first])
    behind = roots[roots * side <= 0.0]
    if behind.size == 0:
        return None
    return float(t[first] + behind[np.argmin(np.abs(behind))])


def _bounds(
    speed: np.ndarray, a: int, b: int, level: float, floor: int, ceiling: int
) -> tuple[int, int]:
    """The first and last sample at or above ``level`` of the run ``a..b``, followed out to
    where the speed falls below it (no farther than ``floor`` and ``ceiling``)."""
    above = a + np.flatnonzero(speed[a : b + 1] >= level)
    i0, i1 = int(above[0]), int(above[-1])
    while i0 > floor and speed[i0 - 1] >= level:
        i0 -= 1
    while i1 < ceiling and speed[i1 + 1] >= level:
        i1 += 1
    return i0, i1


def _edge_peaks(speed: np.ndarray, i0: int, i1: int, fraction: float) -> tuple[int, int]:
    """The first and the last speed peak above ``fraction`` of the maximum in ``i0..i1``:
    the tops of the rising and the falling edge."""
    window = speed[i0 : i1 + 1]
    found, _ = find_peaks(
        np.concatenate([[0.0], window, [0.0]]),
        height=fraction * window.max(),
        prominence=PEAK_PROMINENCE * window.max(),
    )
    if found.size == 0:
        top = i0 + int(np.argmax(window))
        return top, top
    return i0 + int(found[0]) - 1, i0 + int(found[-1]) - 1


def _check(t: np.ndarray, speed: _Speed, options: SegmentationOptions) -> MovementCheck:
    """The checks of a movement whose samples are ``t`` and speeds ``speed`` (its window)."""
    peak = float(speed.corrected.max())
    threshold = float(max(options.onset_fraction * peak, options.noise_factor * speed.rms_noise))
    padded = np.concatenate([[0.0], speed.corrected, [0.0]])
    found, _ = find_peaks(
        padded, height=options.peak_fraction * peak, prominence=PEAK_PROMINENCE * peak
    )
    peak_times = [float(t[i - 1]) for i in found]
    start, end = float(speed.raw[0]), float(speed.raw[-1])
    warnings: list[dict[str, Any]] = []
    for code, where, value in (
        ("not_at_rest_start", "starts", start),
        ("not_at_rest_end", "ends", end),
    ):
        if value > threshold:
            warnings.append(
                {
                    "code": code,
                    "message": f"the movement {where} at {value:.3g} m/s, above the rest "
                    f"threshold {threshold:.3g} m/s ({value / peak:.0%} of its peak speed "
                    f"{peak:.3g} m/s): it is not at rest there",
                    "speed": value,
                    "threshold": threshold,
                    "time": float(t[0] if code.endswith("start") else t[-1]),
                }
            )
    if len(peak_times) > 1:
        warnings.append(
            {
                "code": "several_peaks",
                "message": f"the speed has {len(peak_times)} peaks above "
                f"{options.peak_fraction:.0%} of its maximum {peak:.3g} m/s (at "
                + ", ".join(f"{p:.3g}" for p in peak_times)
                + " s): several movements, or a corrected one",
                "peaks": len(peak_times),
                "times": peak_times,
                "fraction": options.peak_fraction,
            }
        )
    return MovementCheck(start, end, peak, threshold, peak_times, warnings)


def check_movement(
    t: object, positions: object, options: SegmentationOptions | None = None
) -> MovementCheck:
    """Whether one movement starts and ends at rest and holds a single speed peak.

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times, s.
    positions : array_like, shape (K, d)
        Hand positions, m (any d: a planar hand path or 3-D markers).
    options : SegmentationOptions, optional

    Returns
    -------
    MovementCheck
        With ``warnings`` ``not_at_rest_start``, ``not_at_rest_end``, ``several_peaks``.
    """
    options = options or SegmentationOptions()
    t_, p = _samples(t, positions)
    return _check(t_, _speed(t_, p, options.cutoff, marker_noise(p)), options)


def segment_movements(
    t: object, positions: object, options: SegmentationOptions | None = None
) -> Segmentation:
    """The movements of a recording from the speed of the hand (module notes).

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times, s (increasing; a regular rate is assumed for the filter, irregular
        times are interpolated onto one).
    positions : array_like, shape (K, d)
        Hand positions, m, without gaps.
    options : SegmentationOptions, optional

    Returns
    -------
    Segmentation
        The movements in time order (none when the hand never moves more than
        ``min_amplitude``).

    Raises
    ------
    ValueError
        Samples that are not finite, times that do not increase, fewer than 8 samples.
    """
    options = options or SegmentationOptions()
    t_, p = _samples(t, positions)
    sigma = marker_noise(p)
    detect = _speed(t_, p, options.cutoff, sigma)
    peak = float(detect.raw.max())
    threshold = max(options.onset_fraction * peak, options.noise_factor * detect.rms_noise)
    kept: list[tuple[int, int]] = []
    discarded: list[dict[str, Any]] = []
    for a, b in _runs(detect.raw > threshold) if peak > 0 else []:
        amplitude = _amplitude(p[a : b + 1])
        if amplitude < options.min_amplitude:
            discarded.append({"window": [float(t_[a]), float(t_[b])], "amplitude": amplitude})
        elif kept and t_[a] - t_[kept[-1][1]] < options.min_rest:
            kept[-1] = (kept[-1][0], b)
        else:
            kept.append((a, b))
    segments: list[Segment] = []
    last = t_.size - 1
    floor = 0
    for number, (a, b) in enumerate(kept):
        ceiling = kept[number + 1][0] if number + 1 < len(kept) else last
        low, high = CUTOFF_BOUNDS
        rising, falling = _edge_peaks(detect.corrected, a, b, options.peak_fraction)
        # one movement's duration: of the first and the last when they are several
        duration = max(t_[rising] - t_[a], t_[b] - t_[falling], 1e-9) * 2.0
        cutoff = float(np.clip(options.cutoff_cycles / duration, low, high))
        speed = _speed(t_, p, cutoff, sigma)
        top = a + int(np.argmax(speed.raw[a : b + 1]))
        level = max(options.onset_fraction * speed.raw[top], options.noise_factor * speed.rms_noise)
        i0, i1 = _bounds(speed.raw, a, b, level, floor, ceiling)
        rising, falling = _edge_peaks(speed.corrected, i0, i1, options.peak_fraction)
        start = _edge(t_, speed.corrected, i0, rising)
        end = _edge(t_, speed.corrected, i1, falling)
        t0 = float(np.clip(start if start is not None else t_[i0], t_[floor], t_[i0]))
        t1 = float(np.clip(end if end is not None else t_[i1], t_[i1], t_[ceiling]))
        inside = (t_ >= t0 - 1e-12) & (t_ <= t1 + 1e-12)
        window = _Speed(speed.raw[inside], speed.corrected[inside], speed.rms_noise)
        check = _check(t_[inside], window, options)
        segments.append(
            Segment(
                number,
                (t0, t1),
                (float(t_[i0]), float(t_[i1])),
                _amplitude(p[inside]),
                cutoff,
                check,
            )
        )
        floor = i1
    return Segmentation(segments, discarded, sigma, detect.rms_noise, float(threshold), options)
