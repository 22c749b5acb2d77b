"""The free model: ``n`` abstract coordinates without kinematics or dynamics.

For expression costs on coordinates that are not joint angles of an arm (an oscillator,
a test Lagrangian): no hand, no inertia, no torques; boundary values are given by ``q``
(and its derivatives) only. The coordinates are ``q1 .. qn`` or the spec's ``names``.
"""

from __future__ import annotations

import numpy as np

from solver.contract.spec import LIMITS, FreeSpec
from solver.formulation.models.base import Model

__all__ = ["FreeModel", "MODEL"]


class FreeModel(Model[FreeSpec]):
    """Abstract coordinates as a :class:`~solver.formulation.models.base.Model`."""

    type = "free"
    title = "free coordinates (no kinematics, for expression costs)"
    spec = FreeSpec
    hand_names = ()
    descriptions = {
        "coordinates": "number n of coordinates",
        "names": "optional names of the coordinates (usable in the Lagrangian)",
    }

    def default(self) -> FreeSpec:
        return FreeSpec(type="free", coordinates=1)

    def coordinates(self, spec: FreeSpec) -> tuple[str, ...]:
        return tuple(spec.names or (f"q{i + 1}" for i in range(spec.coordinates)))

    def coordinate_units(self, spec: FreeSpec) -> tuple[str, ...]:
        return ("",) * spec.coordinates

    def coordinate_counts(self) -> tuple[int, int]:
        return 1, int(LIMITS["coordinates"])

    def singular(self, spec: FreeSpec, q: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        """No posture of abstract coordinates is singular."""
        return np.zeros(np.shape(q)[1:], dtype=bool)


MODEL = FreeModel()
