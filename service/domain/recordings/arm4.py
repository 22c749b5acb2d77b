"""The 4-DOF arm's joint angles from 3-D shoulder, elbow and hand markers (model ``arm4``).

A capture whose upload names ``model: arm4`` keeps its markers in 3-D: after they are
matched, windowed and their gaps filled (:mod:`.assemble`), the angles ``(theta, eta, zeta,
phi)`` of eqs 87-115 come from :func:`solver.formulation.models.arm4.marker_angles`, unique
given the elbow marker, and the model's ``l1``, ``l2`` are the segment lengths measured in
3-D (explicit ``l1``/``l2`` of the request win, as for the planar arm).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from service.domain.movements import MovementError, Recording
from solver.formulation.models import arm4

__all__ = ["arm4_recording", "is_arm4"]


def is_arm4(model: dict[str, Any] | None) -> bool:
    """Whether the upload's model is the 4-DOF arm."""
    return model is not None and model.get("type") == "arm4"


def arm4_recording(
    template: Recording,
    shoulder: np.ndarray | None,
    elbow: np.ndarray | None,
    hand: np.ndarray,
    given: tuple[str, ...] = (),
) -> Recording:
    """The joint-angle recording of the 4-DOF arm from its markers.

    Parameters
    ----------
    template : Recording
        The hand path of the window (times, labels, units, details), as the planar path has
        it; its values are replaced by the angles.
    shoulder, elbow, hand : ndarray, shape (K, 3)
        Marker positions in metres, z up (gravity along -z).
    given : tuple of str
        The lengths the request gave (``l1``, ``l2``): they win over the measured ones.

    Returns
    -------
    Recording
        ``source = "trajectory"``, ``(theta, eta, zeta, phi)`` in rad; ``details`` gain
        ``lengths_from_markers``, ``marker_residual`` (per sample, m: the markers' distance
        from rigid segments) and ``singular_samples`` (indices at a singular posture).

    Raises
    ------
    MovementError
        Without a shoulder or an elbow marker (a hand path alone does not fix the arm's
        posture: the sec. 2.7.1 rule fixes only the final posture of a computed movement),
        or markers that do not make an arm.
    """
    if shoulder is None or elbow is None:
        missing = [n for n, p in (("shoulder", shoulder), ("elbow", elbow)) if p is None]
        raise MovementError(
            f"the 4-DOF arm needs an elbow marker and a shoulder marker (missing: "
            f"{', '.join(missing)}): a hand path alone does not fix the arm's posture "
            "(sec. 2.7.1 fixes only the final posture of a computed movement)"
        )
    try:
        angles = arm4.marker_angles(shoulder.T, elbow.T, hand.T)
    except ValueError as exc:
        raise MovementError(f"arm4 inverse kinematics: {exc}") from None
    model = {"type": "arm4", **(template.model or {})}
    for name, value in (("l1", angles.l1), ("l2", angles.l2)):
        if name not in given:
            model[name] = value
    units = {"time": template.units.get("time", "s"), "angle": "rad"}
    if "length" in template.units:
        units["length"] = template.units["length"]
    details = {
        **template.details,
        "lengths_from_markers": [angles.l1, angles.l2],
        "marker_residual": angles.residual.tolist(),
        "singular_samples": np.flatnonzero(angles.singular).tolist(),
    }
    return replace(
        template, source="trajectory", values=angles.q, model=model, units=units, details=details
    )
