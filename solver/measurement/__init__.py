"""Layer 2, measurement: recordings of the arm made ready for the expansion (pure numpy/scipy).

- :mod:`solver.measurement.segmentation`  movements found from the hand's speed; at-rest and
  speed-peak checks of a movement
- :mod:`solver.measurement.plane`         the movement plane (principal components), segment
  lengths in 3-D and the elbow's inverse-kinematics branch

It sits beside the expansion and imports only the support and contract layers.
"""

from solver.measurement.plane import (
    AXIS_PLANES,
    OUT_OF_PLANE_FRACTION,
    OUT_OF_PLANE_NOISE,
    ElbowBranch,
    PlaneFit,
    SegmentLengths,
    axis_plane,
    elbow_branch,
    fit_plane,
    in_plane,
    segment_lengths,
)
from solver.measurement.segmentation import (
    PEAK_PROMINENCE,
    MovementCheck,
    Segment,
    Segmentation,
    SegmentationOptions,
    check_movement,
    hand_speed,
    marker_noise,
    segment_movements,
)

__all__ = [
    "AXIS_PLANES",
    "OUT_OF_PLANE_FRACTION",
    "OUT_OF_PLANE_NOISE",
    "ElbowBranch",
    "PlaneFit",
    "SegmentLengths",
    "axis_plane",
    "elbow_branch",
    "fit_plane",
    "in_plane",
    "segment_lengths",
    "PEAK_PROMINENCE",
    "MovementCheck",
    "Segment",
    "Segmentation",
    "SegmentationOptions",
    "check_movement",
    "hand_speed",
    "marker_noise",
    "segment_movements",
]
