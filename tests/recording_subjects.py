"""A synthetic 3-D motion-capture trial with known movements, plane and arm.

Four reaches of a planar two-link arm (l1 0.31 m, l2 0.24 m), each minimum jerk in joint
space between five postures, separated by rests, in a plane tilted 20 degrees off the
file's xz plane about the diagonal of x and z (so that no file axis lies in it), sampled at
200 Hz with Gaussian marker noise (2 mm per coordinate) on the shoulder, elbow and hand
markers; in mm, as motion capture writes them, and with two 50 ms gaps (NaN) in the hand
marker: one during a reach, one at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

L1, L2 = 0.31, 0.24
#: Joint postures (theta1, theta2) the four reaches join, elbow_down (theta2 in (0, pi)).
POSTURES = np.array([[-0.9, 1.6], [-0.2, 1.0], [-0.7, 2.0], [0.1, 1.4], [-0.5, 1.2]])
DURATIONS = (0.6, 0.8, 0.7, 0.9)
RESTS = (0.6, 0.5, 0.7, 0.5, 0.6)
SHOULDER = np.array([0.25, 0.40, 1.35])
TILT = np.radians(20.0)
RATE = 200.0
NOISE = 2e-3
#: Starts (s) and lengths (samples) of the hand marker's gaps.
GAPS = ((1.95, 10), (2.9, 10))


@dataclass
class Trial:
    """The recording and its truth (markers name -> (K, 3), in mm like the file)."""

    t: np.ndarray
    markers_mm: dict[str, np.ndarray]
    clean: dict[str, np.ndarray]  # noise-free, m, no gaps
    windows: list[tuple[float, float]]
    normal: np.ndarray
    axes: np.ndarray  # the plane's in-plane axes (u, v), u ~ x and v ~ z
    q: np.ndarray


def plane_axes(tilt: float = TILT) -> tuple[np.ndarray, np.ndarray]:
    """The normal (along -y of xz, tilted by ``tilt`` about the diagonal of x and z) and the
    in-plane axes (u: the projection of x, v completing u, v, n right-handed)."""
    diagonal = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    normal = np.cos(tilt) * np.array([0.0, -1.0, 0.0]) + np.sin(tilt) * diagonal
    u = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    u /= np.linalg.norm(u)
    return normal, np.stack([u, np.cross(normal, u)])


def _minimum_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def trial(seed: int = 0, noise: float = NOISE, gaps: bool = True) -> Trial:
    """The synthetic trial (module notes)."""
    rng = np.random.default_rng(seed)
    total = sum(DURATIONS) + sum(RESTS)
    t = np.arange(int(round(total * RATE)) + 1) / RATE
    q = np.repeat(POSTURES[0][:, None], t.size, axis=1)
    windows = []
    start = RESTS[0]
    for i, duration in enumerate(DURATIONS):
        windows.append((start, start + duration))
        later = t >= start
        s = np.clip((t[later] - start) / duration, 0.0, 1.0)
        step = (POSTURES[i + 1] - POSTURES[i])[:, None]
        q[:, later] = POSTURES[i][:, None] + step * _minimum_jerk(s)
        start += duration + RESTS[i + 1]
    normal, axes = plane_axes()
    elbow = L1 * np.array([np.cos(q[0]), np.sin(q[0])])
    hand = elbow + L2 * np.array([np.cos(q[0] + q[1]), np.sin(q[0] + q[1])])
    clean = {
        "RSHO": np.repeat(SHOULDER[None, :], t.size, axis=0),
        "RELB": SHOULDER + elbow.T @ axes,
        "RWRA": SHOULDER + hand.T @ axes,
    }
    markers = {k: 1e3 * (v + rng.normal(scale=noise, size=v.shape)) for k, v in clean.items()}
    if gaps:
        for begin, length in GAPS:
            j = int(round(begin * RATE))
            markers["RWRA"][j : j + length] = np.nan
    return Trial(t, markers, clean, windows, normal, axes, q)


def to_c3d(trial: Trial, rate: float = RATE) -> bytes:
    """The trial as a C3D file (``POINT:UNITS`` mm; a gap's frames have residual -1)."""
    import io

    import c3d

    names = list(trial.markers_mm)
    writer = c3d.Writer(point_rate=rate, point_units="mm  ")
    for j in range(trial.t.size):
        points = np.zeros((len(names), 5))
        for row, name in enumerate(names):
            xyz = trial.markers_mm[name][j]
            if np.all(np.isfinite(xyz)):
                points[row, :3] = xyz
            else:
                points[row, 3] = -1.0
        writer.add_frames([(points, np.zeros((0, 0)))])
    writer.set_point_labels(names)
    out = io.BytesIO()
    writer.write(out)
    return out.getvalue()
