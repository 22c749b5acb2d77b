"""The plane of a movement and the arm of the subject, from 3-D markers (pure numpy).

- :func:`fit_plane`: the plane of the hand relative to the shoulder over a movement, by
  principal components. With a shoulder marker the plane passes through the shoulder (the
  planar arm's origin lies in its plane): the components are those of the uncentred points
  ``hand - shoulder`` (and ``elbow - shoulder`` when the elbow is known, which lies in the
  arm's plane too and fixes the plane of a straight reach). Without one, the plane passes
  through the hand's mean position.
- :func:`in_plane`: 2-D coordinates in that plane. Its axes follow the file's closest axis
  plane ``ab`` (of ``xy``, ``xz``, ``yz``): the first is the projection of the file's
  ``a`` axis, the second completes a right-handed frame with the normal oriented along
  ``e_a x e_b``, so a movement in the file's ``xz`` plane gets the coordinates ``(x, z)``
  that ``plane: "xz"`` gives it.
- :func:`segment_lengths`: upper arm and forearm as the median 3-D marker distances.
- :func:`elbow_branch`: which planar inverse-kinematics branch the elbow marker lies on.

Lengths in metres, angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "AXIS_PLANES",
    "OUT_OF_PLANE_FRACTION",
    "OUT_OF_PLANE_NOISE",
    "PlaneFit",
    "fit_plane",
    "axis_plane",
    "in_plane",
    "SegmentLengths",
    "segment_lengths",
    "ElbowBranch",
    "elbow_branch",
]

#: The file's axis planes and the axis each one leaves out.
AXIS_PLANES = {"xy": 2, "xz": 1, "yz": 0}
#: ``out_of_plane`` is warned when the RMS distance of the hand from the plane exceeds this
#: fraction of the movement's amplitude (a planar arm then misses the hand by 5 % of the
#: reach on average, as much as a poorly fitting cost model) ...
OUT_OF_PLANE_FRACTION = 0.05
#: ... and this many times the marker noise of the hand relative to the shoulder (which
#: alone puts a planar movement about one noise level off its plane).
OUT_OF_PLANE_NOISE = 3.0


def _points(name: str, value: object, rows: int | None = None) -> np.ndarray:
    p = np.asarray(value, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must be (K, 3) marker positions, got shape {p.shape}")
    if rows is not None and p.shape[0] != rows:
        raise ValueError(f"{name} has {p.shape[0]} samples, the hand {rows}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} has missing or non-finite samples (fill the gaps first)")
    return p


@dataclass(frozen=True)
class PlaneFit:
    """A movement plane in the file's coordinates.

    Attributes
    ----------
    normal : ndarray, shape (3,)
        Unit normal, oriented along ``e_a x e_b`` of the closest axis plane ``ab``.
    axes : ndarray, shape (2, 3)
        The in-plane unit axes (module notes).
    origin : ndarray, shape (3,)
        A point of the plane relative to the shoulder (zero with a shoulder marker), or the
        hand's mean position without one.
    through_shoulder : bool
    out_of_plane : ndarray, shape (K,)
        Signed distance of each hand sample from the plane, m.
    amplitude : float
        The farthest the hand moves from its first sample, m.
    noise : float
        The marker noise of the hand relative to the origin, per coordinate, m (``nan`` when
        not given).
    singular_values : ndarray, shape (3,)
        Of the points about the origin (the third over the second: how flat they are).
    """

    normal: np.ndarray
    axes: np.ndarray
    origin: np.ndarray
    through_shoulder: bool
    out_of_plane: np.ndarray
    amplitude: float
    noise: float
    singular_values: np.ndarray

    @property
    def out_of_plane_rms(self) -> float:
        """RMS distance of the hand from the plane, m."""
        return float(np.sqrt(np.mean(self.out_of_plane**2)))

    @property
    def plane_angles(self) -> dict[str, float]:
        """Angle between the plane and each of the file's axis planes, rad."""
        return {
            plane: float(np.arccos(np.clip(abs(self.normal[axis]), 0.0, 1.0)))
            for plane, axis in AXIS_PLANES.items()
        }

    @property
    def axis_angles(self) -> dict[str, float]:
        """Angle between each of the file's axes and the plane, rad (0: the axis lies in it)."""
        return {
            a: float(np.arcsin(np.clip(abs(self.normal[i]), 0.0, 1.0))) for i, a in enumerate("xyz")
        }

    @property
    def closest(self) -> str:
        """The file's axis plane closest to this one."""
        angles = self.plane_angles
        return min(angles, key=angles.__getitem__)

    @property
    def threshold(self) -> float:
        """The out-of-plane RMS above which the movement is not planar, m (module notes)."""
        noise = 0.0 if np.isnan(self.noise) else OUT_OF_PLANE_NOISE * self.noise
        return max(OUT_OF_PLANE_FRACTION * self.amplitude, noise)

    @property
    def warnings(self) -> list[dict[str, Any]]:
        """``out_of_plane`` when the hand leaves the plane by more than :attr:`threshold`."""
        rms = self.out_of_plane_rms
        if rms <= self.threshold:
            return []
        return [
            {
                "code": "out_of_plane",
                "message": f"the hand leaves the fitted plane by {rms * 1e3:.1f} mm RMS, more "
                f"than {self.threshold * 1e3:.1f} mm ({OUT_OF_PLANE_FRACTION:.0%} of the "
                f"movement's {self.amplitude:.3f} m amplitude): the movement is not planar; "
                "the 3-D arm model arm4 describes it",
                "rms": rms,
                "threshold": self.threshold,
                "suggest": "arm4",
            }
        ]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready report (the per-sample distances apart)."""
        return {
            "normal": self.normal.tolist(),
            "axes": self.axes.tolist(),
            "through_shoulder": self.through_shoulder,
            "plane_angles": self.plane_angles,
            "axis_angles": self.axis_angles,
            "closest_axis_plane": self.closest,
            "tilt": self.plane_angles[self.closest],
            "out_of_plane_rms": self.out_of_plane_rms,
            "out_of_plane_max": float(np.max(np.abs(self.out_of_plane))),
            "threshold": self.threshold,
            "amplitude": self.amplitude,
            "flatness": float(self.singular_values[2] / max(self.singular_values[1], 1e-300)),
        }


def _oriented(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The normal oriented along ``e_a x e_b`` of its closest axis plane, and the axes."""
    dropped = int(np.argmax(np.abs(normal)))
    plane = next(p for p, axis in AXIS_PLANES.items() if axis == dropped)
    a, b = ("xyz".index(c) for c in plane)
    reference = np.cross(np.eye(3)[a], np.eye(3)[b])
    n = normal * np.sign(normal @ reference)
    u = np.eye(3)[a] - n[a] * n
    u /= np.linalg.norm(u)
    return n, np.stack([u, np.cross(n, u)])


def fit_plane(
    hand: object,
    shoulder: object | None = None,
    elbow: object | None = None,
    noise: float | None = None,
) -> PlaneFit:
    """The movement plane by principal components (module notes).

    Parameters
    ----------
    hand : array_like, shape (K, 3)
        Hand marker positions over the movement, m.
    shoulder, elbow : array_like, shape (K, 3), optional
        Shoulder and elbow markers at the same samples.
    noise : float, optional
        Marker noise per coordinate, m (for the out-of-plane threshold).

    Returns
    -------
    PlaneFit

    Raises
    ------
    ValueError
        Marker arrays of the wrong shape or with gaps, an elbow without a shoulder, fewer
        than 3 samples.
    """
    h = _points("hand", hand)
    if h.shape[0] < 3:
        raise ValueError(f"a plane needs at least 3 hand samples, got {h.shape[0]}")
    if shoulder is None:
        if elbow is not None:
            raise ValueError("the elbow marker needs the shoulder marker (the arm's origin)")
        origin = h.mean(axis=0)
        relative = h - origin
        points = relative
    else:
        s = _points("shoulder", shoulder, h.shape[0])
        origin = np.zeros(3)
        relative = h - s
        points = relative
        if elbow is not None:
            points = np.vstack([relative, _points("elbow", elbow, h.shape[0]) - s])
    _, singular, vt = np.linalg.svd(points, full_matrices=False)
    normal, axes = _oriented(vt[2])
    return PlaneFit(
        normal,
        axes,
        origin,
        shoulder is not None,
        relative @ normal,
        float(np.max(np.linalg.norm(h - h[0], axis=1))),
        float("nan") if noise is None else float(noise),
        singular,
    )


def axis_plane(
    name: str,
    hand: object,
    shoulder: object | None = None,
    noise: float | None = None,
) -> PlaneFit:
    """One of the file's axis planes (``xy``, ``xz``, ``yz``) as a :class:`PlaneFit`.

    Its axes are the file's (``x, y`` for ``xy``); the hand's distance from it is its
    dropped coordinate relative to the shoulder, or to its mean without a shoulder.
    """
    if name not in AXIS_PLANES:
        raise ValueError(f"plane must be one of {', '.join(AXIS_PLANES)}, got {name!r}")
    h = _points("hand", hand)
    a, b = ("xyz".index(c) for c in name)
    normal = np.cross(np.eye(3)[a], np.eye(3)[b])
    relative = h - _points("shoulder", shoulder, h.shape[0]) if shoulder is not None else h
    distance = relative @ normal
    if shoulder is None:
        distance = distance - distance.mean()
    spread = np.linalg.svd(relative - (0.0 if shoulder is not None else relative.mean(0)))
    return PlaneFit(
        normal,
        np.stack([np.eye(3)[a], np.eye(3)[b]]),
        np.zeros(3),
        shoulder is not None,
        distance,
        float(np.max(np.linalg.norm(h - h[0], axis=1))),
        float("nan") if noise is None else float(noise),
        spread.S,
    )


def in_plane(points: object, plane: PlaneFit) -> np.ndarray:
    """2-D coordinates ``(2, K)`` in the plane of points ``(K, 3)`` relative to its origin."""
    p = np.asarray(points, dtype=float)
    return np.asarray(plane.axes @ (p - plane.origin).T)


@dataclass(frozen=True)
class SegmentLengths:
    """Upper arm ``l1`` and forearm ``l2`` measured from markers (m).

    ``spread``: half the interquartile range of each distance over the samples (rigid
    segments and marker noise alone keep it near the noise).
    """

    l1: float
    l2: float
    spread: tuple[float, float]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {"l1": self.l1, "l2": self.l2, "spread": list(self.spread)}


def segment_lengths(shoulder: object, elbow: object, hand: object) -> SegmentLengths:
    """``l1 = median |elbow - shoulder|``, ``l2 = median |hand - elbow|``, in 3-D.

    Distances in a plane the segments are not parallel to are shorter: only the 3-D
    distances measure the segments.
    """
    h = _points("hand", hand)
    s = _points("shoulder", shoulder, h.shape[0])
    e = _points("elbow", elbow, h.shape[0])
    upper = np.linalg.norm(e - s, axis=1)
    fore = np.linalg.norm(h - e, axis=1)

    def half_iqr(d: np.ndarray) -> float:
        q1, q3 = np.percentile(d, [25, 75])
        return float(0.5 * (q3 - q1))

    return SegmentLengths(
        float(np.median(upper)), float(np.median(fore)), (half_iqr(upper), half_iqr(fore))
    )


@dataclass(frozen=True)
class ElbowBranch:
    """The planar inverse-kinematics branch the elbow marker lies on.

    ``branch``: ``elbow_down`` (``0 <= theta2 <= pi``: the elbow clockwise of the
    shoulder-to-hand line) or ``elbow_up``; ``agreement``: the fraction of samples on it.
    """

    branch: str
    agreement: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {"branch": self.branch, "agreement": self.agreement}


def elbow_branch(elbow: object, hand: object) -> ElbowBranch:
    """The branch of in-plane elbow and hand positions ``(2, K)`` relative to the shoulder.

    With the elbow at ``l1 (cos theta1, sin theta1)`` and the hand at the end of the
    forearm, ``elbow x hand = l1 l2 sin theta2``: positive on ``elbow_down``.
    """
    e = np.asarray(elbow, dtype=float)
    h = np.asarray(hand, dtype=float)
    if e.shape != h.shape or e.ndim != 2 or e.shape[0] != 2:
        raise ValueError(f"elbow and hand must be (2, K) alike, got {e.shape} and {h.shape}")
    cross = e[0] * h[1] - e[1] * h[0]
    down = float(np.mean(cross > 0))
    return ElbowBranch("elbow_down", down) if down >= 0.5 else ElbowBranch("elbow_up", 1 - down)
