"""One status type for every stage of a solve, and one table of what each status means.

Every stage of Fig. 1 and around it reports a :class:`Status`: parameter optimization
(sec. 2.2), multiple shooting (eqs 40-46), the control of the integration error
(:mod:`solver.method.integration_error`), the second-variation certificate
(:mod:`solver.method.certificate`),
the redundancy resolution (sec. 2.7.1) and the solve as a whole
(:func:`solver.method.hybrid.solve`). :data:`MESSAGES` is the one table of human messages, per
stage and status; it also says which statuses a stage can report. The CLI, the service and
the dashboard (through ``GET /v1/catalog``, key ``statuses``) show these messages.

In the result JSON a status is its lower-case name (``"converged"``, ``"max_iterations"``,
...) and, at the top level, also its number (``status_code``); the numbers 0-9 are those of
the earlier ``solver.method.hybrid.Status`` and never change (members are added, not renumbered).
"""

from __future__ import annotations

import enum
from typing import Any

__all__ = ["Status", "Stage", "MESSAGES", "message", "status_of", "LEGACY_PARAMOPT"]


class Status(enum.IntEnum):
    """Outcome of a stage or of a solve; its JSON form is :attr:`key`."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    SINGULAR_JACOBIAN = 2
    DIVERGED = 3
    CANCELLED = 4
    TIME_LIMIT = 5
    NOT_MINIMUM = 6
    PARAMOPT_ONLY = 7
    TOO_COARSE = 8
    UNBOUNDED = 9
    MINIMUM = 10
    UNDETERMINED = 11

    @property
    def key(self) -> str:
        """The JSON form: the lower-case name, e.g. ``"max_iterations"``."""
        return self.name.lower()


class Stage(enum.Enum):
    """The stages that report a :class:`Status` (their keys in the result JSON)."""

    SOLVE = "solve"
    PARAMOPT = "paramopt"
    SHOOTING = "shooting"
    INTEGRATION = "integration"
    CERTIFICATE = "certificate"
    REDUNDANCY = "redundancy"


#: The one table: per stage, the statuses it reports and what each means. ``SOLVE`` holds
#: the messages of :attr:`solver.method.hybrid.Solution.message` (and of the result's ``message``).
MESSAGES: dict[Stage, dict[Status, str]] = {
    Stage.SOLVE: {
        Status.CONVERGED: "converged: the Euler-Lagrange equations and boundary conditions hold",
        Status.MAX_ITERATIONS: (
            "not converged: multiple shooting reached its Newton iteration limit"
        ),
        Status.SINGULAR_JACOBIAN: "not converged: the shooting Jacobian is singular",
        Status.DIVERGED: "not converged: the Newton iteration diverged (no descent step found)",
        Status.CANCELLED: "cancelled before convergence",
        Status.TIME_LIMIT: "stopped at the time limit before convergence",
        Status.NOT_MINIMUM: "the shooting solution is a stationary point that is not the minimum",
        Status.PARAMOPT_ONLY: (
            "parameter optimization only (shooting disabled): E_max is not small"
        ),
        Status.TOO_COARSE: (
            "not converged to the requested accuracy: the integration is too coarse even at "
            "the finest shooting grid allowed"
        ),
        Status.UNBOUNDED: (
            "the cost is unbounded below: parameter optimization found an indefinite Hessian "
            "and a cost running away, so there is no minimum"
        ),
    },
    Stage.PARAMOPT: {
        Status.CONVERGED: "converged: the gradient of eq. 23 is below its tolerance",
        Status.MAX_ITERATIONS: "not converged: the minimizer reached its iteration limit",
        Status.DIVERGED: "not converged: the minimizer found no descent step",
        Status.CANCELLED: "cancelled",
        Status.TIME_LIMIT: "stopped at the time limit",
        Status.UNBOUNDED: "the cost is unbounded below along a direction of negative curvature",
    },
    Stage.SHOOTING: {
        Status.CONVERGED: "converged: defects and boundary residual below the tolerance",
        Status.MAX_ITERATIONS: "not converged: Newton reached its iteration limit",
        Status.SINGULAR_JACOBIAN: "not converged: the shooting Jacobian is singular",
        Status.DIVERGED: "not converged: the Newton iteration diverged (no descent step found)",
        Status.CANCELLED: "cancelled",
        Status.TIME_LIMIT: "stopped at the time limit",
    },
    Stage.INTEGRATION: {
        Status.CONVERGED: "the estimated global integration error is within the tolerance",
        Status.TOO_COARSE: (
            "the integration error exceeds the tolerance even at the finest grid allowed"
        ),
        Status.TIME_LIMIT: "stopped at the time limit while refining the grid",
    },
    Stage.CERTIFICATE: {
        Status.MINIMUM: "a strict local minimum",
        Status.NOT_MINIMUM: "not a minimum",
        Status.UNDETERMINED: "undetermined",
    },
    Stage.REDUNDANCY: {
        Status.CONVERGED: "the grid of elbow angles was searched and refined",
        Status.CANCELLED: "cancelled during the search over elbow angles",
        Status.TIME_LIMIT: "stopped at the time limit during the search over elbow angles",
    },
}


def message(status: Status, stage: Stage = Stage.SOLVE, detail: str = "") -> str:
    """The message of ``status`` reported by ``stage``, followed by ``detail``.

    Raises
    ------
    KeyError
        ``stage`` never reports ``status`` (a bug of the stage, not of the input).
    """
    return MESSAGES[stage][status] + detail


#: What the parameter-optimization stage wrote as its ``status`` before it reported a
#: :class:`Status` (the optimizer's own text), and the status each text means; a stored
#: result document with such a value is read with the status, the text kept as ``message``.
LEGACY_PARAMOPT: dict[str, Status] = {
    "iteration limit": Status.MAX_ITERATIONS,
    "Maximum number of iterations has been exceeded.": Status.MAX_ITERATIONS,
}


def status_of(value: Any, stage: Stage) -> tuple[Status, str | None]:
    """A status from its JSON form (name in any case, or number), for a stage's report.

    Returns the status and, for a value written before stages reported a :class:`Status`
    (free text of the parameter optimization: :data:`LEGACY_PARAMOPT`, else ``diverged``
    or ``unbounded`` as the text says), that text, to be kept as the report's message.

    Raises
    ------
    ValueError
        ``value`` names no status, or one that ``stage`` does not report.
    """
    legacy: str | None = None
    if isinstance(value, Status):
        status = value
    elif isinstance(value, int) and not isinstance(value, bool):
        status = Status(value)
    elif isinstance(value, str) and value.upper() in Status.__members__:
        status = Status[value.upper()]
    elif isinstance(value, str) and stage is Stage.PARAMOPT:
        legacy = value
        if value in LEGACY_PARAMOPT:
            status = LEGACY_PARAMOPT[value]
        else:
            status = Status.UNBOUNDED if "unbounded" in value else Status.DIVERGED
    else:
        raise ValueError(f"{value!r} is not a status (one of {[s.key for s in Status]})")
    if status not in MESSAGES[stage]:
        raise ValueError(f"the {stage.value} stage does not report the status {status.key!r}")
    return status, legacy
